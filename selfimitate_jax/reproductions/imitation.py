"""Imitation: the observer performs each of the 30 learned actions in MJX and is scored.

The 6 standard episodes (30 actions at 1.0, 2.5, 4.0 rad/s, fixed and fluid, sensor noise 0.01) are
segmented online by Inc-KSFA at its defaults; libraries are learned at the default (ρ, γ) and along a
small ρ grid (one vmapped program), and — as a reference that separates the imitation loop's own error
from the segmentation's — once more on the true segments at the default (ρ, γ). For every action of
every library the observer is shown the action's demonstrations (its true frames in the 6 episodes),
recognises them with the library (per-frame log-likelihood; the model most of them are recognised as,
ties by mean score) and performs that model; all of them run in one batched MJX rollout (groups of 32,
self-imitation). Writes:

- results/imitation.csv: one row per action (all 30) at the default (ρ, γ) from Inc-KSFA segments;
  ``majority_model`` / ``agrees`` compare the recognised model with the one whose learned segments'
  majority label is the action (−1: none — the action's segments were merged into other actions'
  models); the ``truth_*`` columns are the same action imitated from the library learned on the true
  segments;
- results/imitation_rho.csv: the Inc-KSFA libraries' errors summarised per ρ of the grid;
- results/imitation_preview.gif: demonstrator | imitation for a few actions (< 2 MB).

The default library (+ its segment record) goes to the cache (``cache_dir("imitation")``) for
``selfimitate imitate``. --quick: one episode (1.0 rad/s, fixed), no ρ grid.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

NAME = "imitation"
HELP = "the observer imitates all 30 learned actions in MJX: per-action errors and a preview"

RHO_GRID = (0.6, 0.85, 0.95)
PREVIEW = ("RAR90", "BOD", "RKE", "SQD", "LAR180")
NOISE = 0.01
TRUTH = ("model", "joint_mse", "hand_error_cm", "foot_error_cm", "upright", "frames")


def run(args) -> list[Path]:
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    quick = bool(getattr(args, "quick", False))
    speeds, groups = ((1.0,), ("fixed",)) if quick else ((1.0, 2.5, 4.0), ("fixed", "fluid"))
    specs = [EpisodeSpec(ACTION_LABELS, s, g, noise=NOISE) for s in speeds for g in groups]
    return run_on(args, specs, stem="imitation", preview=True, keep_library=True)


def run_on(args, specs, *, stem: str, preview: bool, keep_library: bool) -> list[Path]:
    """The imitation experiment on the episodes of ``specs``: writes ``OUT/{stem}.csv`` and (unless
    --quick) ``OUT/{stem}_rho.csv``; with ``preview`` the GIF, with ``keep_library`` the default library
    to the cache for ``selfimitate imitate``."""
    import numpy as np

    from selfimitate_jax import imitate as im
    from selfimitate_jax import imitate_run as run_mod
    from selfimitate_jax import library
    from selfimitate_jax.io import atomic_path
    from selfimitate_jax.runtime import cache_dir
    from selfimitate_jax.sim import ACTION_LABELS, load_model, simulate_batch

    quick = bool(getattr(args, "quick", False))
    out: Path = args.out
    t0 = time.perf_counter()
    episodes = simulate_batch(specs)
    segments = run_mod.segment_episodes(episodes)
    truth = [[(int(s), int(e)) for s, e in zip(ep.starts, ep.ends)] for ep in episodes]
    base = library.default_params()
    rho0, gamma0 = float(base.rho), float(base.gamma)
    rhos = (rho0,) if quick else (rho0,) + tuple(r for r in RHO_GRID if abs(r - rho0) > 1e-6)
    learned = run_mod.learn_libraries(episodes, segments, rhos, gamma0)
    learned_truth = run_mod.learn_libraries(episodes, truth, (rho0,), gamma0)
    t_learn = time.perf_counter() - t0
    model = load_model()
    cfg = im.ImitateConfig()
    result = run_mod.imitate(cfg, [learned, learned_truth], episodes, model=model)
    t_imitate = time.perf_counter() - t0 - t_learn

    rows_of = lambda k, g: [r for r, it in zip(result.rows, result.items) if it[:2] == (k, g)]  # noqa: E731
    rows0 = rows_of(0, 0)
    by_label = {r["label"]: r for r in rows_of(1, 0)}
    for r in rows0:
        ref = by_label.get(r["label"])
        for c in TRUTH:
            r[f"truth_{c}"] = ref[c] if ref is not None else ""
    cols = run_mod.COLUMNS + tuple(f"truth_{c}" for c in TRUTH)
    written = [run_mod.write_csv(out / f"{stem}.csv", rows0, columns=cols)]
    if not quick:
        path = out / f"{stem}_rho.csv"
        fields = ("rho", "gamma", "actions", "agrees", "joint_mse_mean", "joint_mse_max", "hand_cm_mean",
                  "hand_cm_max", "foot_cm_mean", "foot_cm_max", "upright", "fallen")
        with atomic_path(path) as tmp:
            with open(tmp, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=fields, lineterminator="\n")
                w.writeheader()
                for g in np.argsort(np.asarray(learned.params.rho)):
                    s = run_mod.summary(rows_of(0, int(g)))
                    w.writerow({"rho": f"{float(learned.params.rho[g]):.6g}", "gamma": gamma0, **{
                        k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in s.items()}})
        written.append(path)
    lib_path = None
    if keep_library:
        lib_path, _ = run_mod.save_learned(
            cache_dir("imitation") / ("quick_library.npz" if quick else "library.npz"), learned, 0)
    if preview:
        picks = [b for b, it in enumerate(result.items) if it[:2] == (0, 0) and it[2] in PREVIEW][:3]
        frames = run_mod.panels(result, episodes, model, rows=picks, scale=1)
        written.append(run_mod.write_gif(out / f"{stem}_preview.gif", frames, step=3))

    s = run_mod.summary(rows0)
    st = run_mod.summary(rows_of(1, 0))
    missing = [a for a in ACTION_LABELS if a not in {r["label"] for r in rows0}]
    merged = [r["label"] for r in rows0 if not r["agrees"]]
    print(f"imitation (Inc-KSFA segments): {s['actions']}/30 actions (missing: {', '.join(missing) or 'none'}); "
          f"recognised model = majority model for {s['agrees']}/{s['actions']} (others: "
          f"{', '.join(merged) or 'none'}); "
          f"joint MSE mean {s['joint_mse_mean']:.4g} max {s['joint_mse_max']:.4g} rad²; hand "
          f"{s['hand_cm_mean']:.2f} cm (max {s['hand_cm_max']:.2f}); foot {s['foot_cm_mean']:.2f} cm "
          f"(max {s['foot_cm_max']:.2f}); {run_mod.upright_text(s)}")
    print(f"imitation (true segments): {st['actions']}/30 actions; joint MSE mean {st['joint_mse_mean']:.4g} "
          f"max {st['joint_mse_max']:.4g} rad²; hand {st['hand_cm_mean']:.2f} cm (max {st['hand_cm_max']:.2f}); "
          f"foot {st['foot_cm_mean']:.2f} cm (max {st['foot_cm_max']:.2f}); {run_mod.upright_text(st)}")
    print(f"{stem}: learn {t_learn:.0f} s, imitate {t_imitate:.0f} s"
          + (f"; library for `selfimitate imitate`: {lib_path}" if lib_path else ""))
    return written
