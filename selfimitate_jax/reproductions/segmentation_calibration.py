"""How the one Inc-KSFA + boundary setting of Table 3 was chosen, and how it holds on unseen episodes.

Calibration: the 2.5 rad/s episodes of both groups, each with three draws of the sensor noise (σ =
0.01, seeds ``CAL_SEEDS``: one draw alone was overfitted, see there). For each Inc-KSFA setting of a
small grid (RBF width σ × admission coherence × number of slow features J × lag of the temporal
difference), ζ is computed once per episode; then every point of a decision grid (τ, hysteresis, noise gate, onset gate, min
duration, min gap, ζ smoothing, join gap) is one row of one vmapped ``boundaries.detect``. The score is
mean (start + end accuracy) / 200 + F1@±3 (DESIGN.md's metrics), averaged over the six series; the
best point over both grids is the default (``ksfa.default_config/default_params``,
``boundaries.default_params``).

Held out (never used to choose): the 1.0 and 4.0 rad/s episodes (seed 0), all six with another noise
seed (1), six shuffled episodes at speeds no issue names (1.5, 2.0, 3.0 rad/s, seed 1), and four
shuffled ones at 1.75 and 3.25 rad/s with more sensor noise (σ 0.015, seed 2). Each set, and the
calibration episodes, is scored with the chosen setting and with the previous release's values (σ 0.025,
admit 0.9, J 16, lag 1; τ 0.3, hysteresis 0.3, noise gate 1.5, onset gate 1, min duration 4, min gap 2,
no smoothing, join gap 12, joined boundary at the frame of least ζ).

Writes results/segmentation_calibration.csv (every Inc-KSFA setting with its best decision point) and
results/segmentation_calibration.md. About 50 minutes on 2 CPU cores (the episodes are cached).
"""

from __future__ import annotations

import csv
import functools
import itertools
from pathlib import Path

import numpy as np

NAME = "segmentation_calibration"
HELP = "how the Inc-KSFA/boundary defaults were chosen (2.5 rad/s) and their held-out scores"

NOISE = 0.01
# Noise draws of the calibration episodes: with one draw (seed 0 alone) a 7,776-point decision grid chose
# a point that scored worse than the previous release on all three held-out sets (it fitted that draw:
# on draws 1 and 2 of the same episodes it lost 0.03-0.10 of score to the runner-up); 3 and 4 keep seed
# 1 free for the held-out "all six" set. Noise is added to the cached clean episodes: no new simulation.
CAL_SEEDS = (0, 3, 4)
# lag k: δ compares frames k apart (``KSFAConfig.lag``); for a slow motion it raises the motion-to-noise
# ratio of δ by about k², and the decision rule is re-chosen with it (a lag-3 difference tried alone,
# with lag 1's rule, had merged adjacent fluid actions).
KSFA_GRID = dict(sigma=(0.025, 0.03, 0.04), admit=(0.8, 0.9), num_slow=(8, 16), lag=(1, 2, 3))
# join_at_min is the rule, not an axis: before this grid, with the previous release's other values,
# join_at_min True scored higher than False at every join gap tried (2-12 frames) on the seed-0
# calibration episodes.
# τ 0.05, onset gate 0.75 and min duration 8 were dropped after the single-draw calibration, where no
# Inc-KSFA setting's best point used them but one (ranked 9th of 12).
# The lag-2 choice sits on the grid's lowest τ (0.1): with τ 0.05 / 0.075, min duration 8 and join gap 20
# added for that setting alone, the best point stayed τ 0.1 (0.075 scored 1.8321, join gap 20 1.8339).
DECISION_GRID = dict(tau=(0.1, 0.2, 0.3), hysteresis=(0.3, 0.5, 0.7), noise_gate=(1.5, 2.0, 4.0),
                     onset_gate=(1.0, 1.5), min_duration=(4, 6), min_gap=(1, 2, 4),
                     smooth=(1, 2), join_gap=(4, 8, 12, 16), join_at_min=(True,))
PREVIOUS = dict(ksfa=dict(sigma=0.025, admit=0.9, num_slow=16, lag=1),
                decision=dict(tau=0.3, hysteresis=0.3, noise_gate=1.5, onset_gate=1.0, min_duration=4,
                              min_gap=2, smooth=1, join_gap=12, join_at_min=True))
CHUNK = 1024  # decision points per vmapped call


def calibration_specs(quick: bool = False):
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    if quick:  # a two-action episode (smoke tests), the one the sweep tests use
        return [EpisodeSpec(("RAR90", "RAL90"), 4.0, "fixed", noise=NOISE, seed=0)]
    return [EpisodeSpec(ACTION_LABELS, 2.5, g, noise=NOISE, seed=seed)
            for seed in CAL_SEEDS for g in ("fixed", "fluid")]


def heldout_sets():
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    groups = ("fixed", "fluid")
    return {
        "1.0 and 4.0 rad/s, seed 0": [EpisodeSpec(ACTION_LABELS, s, g, noise=NOISE, seed=0)
                                      for g in groups for s in (1.0, 4.0)],
        "all six, noise seed 1": [EpisodeSpec(ACTION_LABELS, s, g, noise=NOISE, seed=1)
                                  for g in groups for s in (1.0, 2.5, 4.0)],
        "shuffled, 1.5/2.0/3.0 rad/s, seed 1": [
            EpisodeSpec(ACTION_LABELS, s, g, noise=NOISE, seed=1, shuffle=True)
            for g in groups for s in (1.5, 2.0, 3.0)],
        "shuffled, 1.75/3.25 rad/s, seed 2, noise 0.015": [
            EpisodeSpec(ACTION_LABELS, s, g, noise=0.015, seed=2, shuffle=True)
            for g in groups for s in (1.75, 3.25)],
    }


def zeta_series(specs, sigma, admit, num_slow, lag=1, progress=False):
    """ζ of each episode with one Inc-KSFA setting (the CLI's chunked path), with its ground truth."""
    import dataclasses

    from selfimitate_jax import ksfa
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.sim import simulate

    cfg = dataclasses.replace(ksfa.default_config(), num_slow=num_slow, lag=lag)
    base = ksfa.default_params()
    kp = ksfa.make_params(sigma=sigma, admit=admit, noise_floor=float(base.noise_floor),
                          forget=float(base.forget))
    out = []
    for spec in specs:
        ep = simulate(spec)
        r = segment_frames(ep.frames, cfg=cfg, kparams=kp, progress=progress)
        out.append((np.asarray(r["zeta"]), np.asarray(ep.starts), np.asarray(ep.ends)))
    return out


def decision_points(grid=DECISION_GRID):
    """All points of the decision grid as one batched ``BoundaryParams`` (and the list of dicts)."""
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import boundaries

    names = list(grid)
    points = [dict(zip(names, p)) for p in itertools.product(*grid.values())]
    params = boundaries.make_params(**{n: np.array([p[n] for p in points]) for n in names})
    params = jax.tree.map(lambda a: jnp.broadcast_to(a, (len(points),)), params)
    return points, params


@functools.cache
def _detect_over_points():
    """``boundaries.detect`` vmapped over a batch of decision points, jitted once for every call."""
    import jax

    from selfimitate_jax import boundaries

    return jax.jit(jax.vmap(boundaries.detect, in_axes=(None, None, 0)))


def score_grid(series, params, num):
    """Mean (start %, end %, F1@±3) over the episodes for each of ``num`` batched decision points."""
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import boundaries
    from selfimitate_jax.metrics import score_segments

    run = _detect_over_points()
    total = np.zeros((num, 3))
    for zeta, starts, ends in series:
        z, valid = jnp.asarray(zeta), jnp.ones(len(zeta), bool)
        for c in range(0, num, CHUNK):
            info = run(z, valid, jax.tree.map(lambda a: a[c:c + CHUNK], params))
            is_start, is_end = np.asarray(info.is_start), np.asarray(info.is_end)
            for k in range(is_start.shape[0]):
                segs = boundaries.flags_to_segments(is_start[k], is_end[k])
                sc = score_segments(segs, starts, ends, margin=3)
                total[c + k] += (sc.acc_start, sc.acc_end, sc.f1)
    return total / len(series)


def objective(scores):
    scores = np.asarray(scores)
    return (scores[..., 0] + scores[..., 1]) / 200.0 + scores[..., 2]


def score_one(specs, ksfa_setting, decision):
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import boundaries

    params = jax.tree.map(lambda a: jnp.reshape(a, (1,)), boundaries.make_params(**decision))
    return score_grid(zeta_series(specs, **ksfa_setting), params, 1)[0]


def run(args) -> list[Path]:
    from selfimitate_jax.io import atomic_path, progress

    out = Path(args.out)
    quick = bool(getattr(args, "quick", False))
    kgrid = {k: v[:1] for k, v in KSFA_GRID.items()} if quick else KSFA_GRID
    dgrid = {k: v[:2] for k, v in DECISION_GRID.items()} if quick else DECISION_GRID
    points, params = decision_points(dgrid)
    cal = calibration_specs(quick)
    rows = []
    settings = [dict(zip(kgrid, v)) for v in itertools.product(*kgrid.values())]
    with progress(total=len(settings), unit="setting", desc="calibration") as bar:
        for ks in settings:
            scores = score_grid(zeta_series(cal, **ks), params, len(points))
            obj = objective(scores)
            b = int(np.argmax(obj))
            rows.append(dict(**ks, **points[b], acc_start=scores[b, 0], acc_end=scores[b, 1],
                             f1=scores[b, 2], objective=obj[b]))
            bar.update(1)
    best = max(rows, key=lambda r: r["objective"])
    chosen = dict(ksfa={k: best[k] for k in KSFA_GRID}, decision={k: best[k] for k in DECISION_GRID})

    held = {}
    if not quick:
        sets = {"calibration episodes (2.5 rad/s, noise seeds " + ", ".join(map(str, CAL_SEEDS)) + ")": cal,
                **heldout_sets()}
        for name, specs in sets.items():
            held[name] = {label: score_one(specs, s["ksfa"], s["decision"])
                          for label, s in (("chosen", chosen), ("previous release", PREVIOUS))}

    csv_path, md_path = out / "segmentation_calibration.csv", out / "segmentation_calibration.md"
    cols = [*KSFA_GRID, *DECISION_GRID, "acc_start", "acc_end", "f1", "objective"]
    with atomic_path(csv_path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for r in rows:
                w.writerow([f"{r[c]:.4f}" if isinstance(r[c], float) else int(r[c]) if isinstance(r[c], bool)
                            else r[c] for c in cols])
    command = "selfimitate reproduce segmentation_calibration" + (" --quick" if quick else "")
    lines = [
        "# Segmentation calibration — how the one setting was chosen",
        "",
        f"Command: `{command}`",
        "",
        ("Calibration episodes: 2.5 rad/s, fixed and fluid, " + (
            f"noise σ = {NOISE} drawn with seeds {', '.join(map(str, CAL_SEEDS))} (six series). "
            if not quick else f"noise σ = {NOISE}. ") +
         f"{len(settings)} Inc-KSFA settings × {len(points)} decision points; score = "
         "(start % + end %)/200 + F1@±3, mean over the series. Best decision point per Inc-KSFA setting:"),
        "",
        "| σ | admit | J | lag | τ | hyst. | noise gate | onset gate | min dur. | min gap | smooth | join "
        "| join at min ζ | start % | end % | F1 | score |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: -r["objective"]):
        lines.append("| " + " | ".join(f"{r[c]:g}" for c in [*KSFA_GRID, *DECISION_GRID])
                     + f" | {r['acc_start']:.2f} | {r['acc_end']:.2f} | {r['f1']:.3f} | "
                     f"{r['objective']:.4f} |")
    lines += ["", "Chosen: " + ", ".join(f"{k} {v:g}" for k, v in chosen["ksfa"].items())
              + "; " + ", ".join(f"{k} {v:g}" for k, v in chosen["decision"].items())
              + " (the package defaults; `tests/test_segmentation_calibration.py` checks they match)."]
    if held:
        lines += ["", "## The choice against the previous release; held out (never used to choose): all but "
                  "the first set", "",
                  "| episodes | setting | start % | end % | F1@±3 | score |", "|---|---|---|---|---|---|"]
        for name, by in held.items():
            for label, s in by.items():
                lines.append(f"| {name} | {label} | {s[0]:.2f} | {s[1]:.2f} | {s[2]:.3f} | "
                             f"{objective(s):.4f} |")
    with atomic_path(md_path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return [csv_path, md_path]
