"""Imitation end to end: episodes → Inc-KSFA segments → TGAR-HMM libraries → the observer imitates.

The drivers behind ``selfimitate imitate`` and ``selfimitate reproduce imitation``:

- :func:`learn_libraries`: segment simulated episodes online (the sweep's Inc-KSFA stages, one ζ pass per
  episode) and learn one action library per (ρ, γ) point, ``vmap``-ped over the grid. Each segment's
  ground-truth label (the true action it overlaps most) is kept for evaluation only.
- :func:`save_learned` / :func:`load_learned`: one library as ``library.save_library``'s ``.npz`` plus a
  sidecar ``<name>.segments.json`` naming the episodes, each segment's frames, the model that learned it
  and its ground-truth label (evaluation columns: which model learned which action's segments).
- :func:`recognise_demonstrations`: the observer is shown each action — its demonstrations, the true
  frames of the action in the episodes — and scores every one against every model of every library with
  the library's own rule (``library.score_segments``, per-frame log-likelihood; one program ``vmap``-ped
  over the grid).
- :func:`imitate`: per library and action, the model the action's demonstrations are recognised as
  (:func:`selfimitate_jax.imitate.recognise_action`: most demonstrations, ties by mean score) generates
  a motion (:func:`selfimitate_jax.imitate.generate_batch`, one program over libraries × actions); the
  observer executes all of them in one batched MJX rollout (groups of 32); each is scored against every
  demonstration of its action (:func:`selfimitate_jax.imitate.score`). Beside it, ``majority_model`` is
  the model whose learned segments' majority label is the action (:func:`selfimitate_jax.imitate.
  match_models`; −1 when the action's segments all went to models of other actions) and ``agrees``
  whether the two rules pick the same model.
- :func:`write_csv`, :func:`write_video` (OpenCV mp4, demonstrator | imitation), :func:`write_gif`.
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
import json
from pathlib import Path

import numpy as np

from selfimitate_jax import imitate as im
from selfimitate_jax.errors import InputError
from selfimitate_jax.io import atomic_path, write_text

SIDECAR_FORMAT = "selfimitate-jax library segments"
COLUMNS = ("label", "rho", "gamma", "model", "recognised", "num_demos", "recognition_score", "model_label",
           "model_segments", "model_purity", "majority_model", "agrees", "frames", "demo_frames", "joint_mse",
           "target_mse", "hand_error_cm", "foot_error_cm", "upright", "max_tilt_deg", "min_height_fraction",
           "truncated", "mirror")


@dataclasses.dataclass
class Learned:
    """Libraries learned on one segment table, one per grid point (leading axis of ``states``)."""

    states: object            # library.LibraryState, leading axis (G,)
    cfg: object               # library.LibraryConfig
    params: object            # library.LibraryParams, leading axis (G,)
    models: np.ndarray        # (G, S) int: model of each segment (−1: not learned)
    segments: list            # S × (episode index, start, end): frames of each segment (inclusive)
    labels: list              # S ground-truth labels ('' if a segment overlaps no action)
    specs: list               # the episodes' EpisodeSpec

    def library(self, g: int):
        import jax

        return jax.tree.map(lambda a: a[g], self.states)

    def matches(self, g: int) -> dict[str, int]:
        """``{label: model}`` by majority label of the learned segments (evaluation only)."""
        return im.match_models(self.models[g], self.labels)

    def segment_labels(self, g: int, m: int) -> list[str]:
        """Ground-truth labels of the segments model ``m`` of library ``g`` learned."""
        return [self.labels[i] for i in np.flatnonzero(self.models[g] == m)]


def _pad(arrays) -> tuple[np.ndarray, np.ndarray]:
    """(T_i, D) arrays stacked into (S, max T_i, D) float32 zeros-padded, with the (S, max T_i) valid mask."""
    length = max(len(a) for a in arrays)
    table = np.zeros((len(arrays), length, arrays[0].shape[1]), np.float32)
    valid = np.zeros((len(arrays), length), bool)
    for i, a in enumerate(arrays):
        table[i, :len(a)] = a
        valid[i, :len(a)] = True
    return table, valid


def segment_episodes(episodes, *, rule=(), show_progress: bool = True) -> list[list[tuple[int, int]]]:
    """Inc-KSFA segments of each episode at its default σ and τ (the sweep's ζ and boundary stages), under
    the package's decision rule with ``rule``'s (name, value) pairs in place (a bridge gets each episode's
    motion energy)."""
    from selfimitate_jax import boundaries, ksfa
    from selfimitate_jax.sweep import detect_segments, zeta_for_rule

    sigma = float(ksfa.default_params().sigma)
    tau = float(boundaries.replace_params(boundaries.default_params(), **dict(rule)).tau)
    zetas, turns, energies = zeta_for_rule(episodes, (sigma,), rule, show_progress)
    return detect_segments(zetas[0], turns, (tau,), rule, energies)[0]


def learn_libraries(episodes, segments, rhos, gammas, *, lib_cfg=None) -> Learned:
    """Learn one library per ``(rhos[g], gammas[g])`` on the segments' joint angles (``vmap`` over g)."""
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library
    from selfimitate_jax.sweep import segment_labels

    rhos = np.atleast_1d(np.asarray(rhos, np.float32))
    gammas = np.broadcast_to(np.asarray(gammas, np.float32), rhos.shape)
    flat, labels, arrays = [], [], []
    for e, (ep, segs) in enumerate(zip(episodes, segments)):
        segs = [(int(s), int(t)) for s, t in segs if t >= s]
        labels += segment_labels(segs, ep)
        flat += [(e, s, t) for s, t in segs]
        arrays += [ep.joints[s:t + 1] for s, t in segs]
    if not arrays:
        raise InputError("Inc-KSFA found no segment in the episodes: nothing to learn")
    table, valid = _pad(arrays)
    lib_cfg = library.default_config(dim=table.shape[-1]) if lib_cfg is None else lib_cfg
    params = library.make_params(rho=rhos, gamma=gammas)

    def one(p):
        state, info = library.learn_segments(lib_cfg, p, jnp.asarray(table), jnp.asarray(valid))
        return state, info.model

    states, models = jax.jit(jax.vmap(one))(params)
    return Learned(states, lib_cfg, params, np.asarray(models), flat, labels,
                   [ep.spec for ep in episodes])


def save_learned(path, learned: Learned, g: int = 0) -> tuple[Path, Path]:
    """Write library ``g`` as ``path`` (``.npz``) and its segment record beside it."""
    import jax

    from selfimitate_jax import library

    path = Path(path)
    params = jax.tree.map(lambda a: a[g], learned.params)
    library.save_library(path, learned.library(g), learned.cfg, params)
    side = sidecar_path(path)
    doc = {"format": SIDECAR_FORMAT, "version": 1,
           "episodes": [json.loads(s.to_json()) for s in learned.specs],
           "segments": [{"episode": e, "start": s, "end": t, "model": int(m), "label": lab}
                        for (e, s, t), m, lab in zip(learned.segments, learned.models[g], learned.labels)]}
    write_text(side, json.dumps(doc, indent=1))
    return path, side


def sidecar_path(path) -> Path:
    path = Path(path)
    return path.with_name(path.stem + ".segments.json")


def load_learned(path, *, show_progress: bool = True) -> tuple[Learned, list]:
    """Read a library and its segment record; the episodes are re-simulated or read from the cache.

    Returns ``(learned, episodes)`` with one grid point.
    """
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library
    from selfimitate_jax.sim import EpisodeSpec, simulate_batch

    state, cfg, params = library.load_library(path)
    side = sidecar_path(path)
    if not side.is_file():
        raise InputError(f"{path} has no segment record {side.name} beside it: the episodes it learned "
                         "from are unknown (pass them with --episodes, or play its models as learned with "
                         "--play, or write libraries with `selfimitate reproduce imitation` or "
                         "selfimitate_jax.imitate_run.save_learned)")
    try:
        doc = json.loads(side.read_text())
        if doc.get("format") != SIDECAR_FORMAT:
            raise InputError(f"{side} is not a library segment record")
        specs = [EpisodeSpec.from_json(json.dumps(e)) for e in doc["episodes"]]
        segs = [(int(r["episode"]), int(r["start"]), int(r["end"])) for r in doc["segments"]]
        models = np.array([[int(r["model"]) for r in doc["segments"]]], np.int64)
        labels = [str(r["label"]) for r in doc["segments"]]
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        if isinstance(err, InputError):
            raise
        raise InputError(f"{side} is damaged ({type(err).__name__}: {err})") from None
    episodes = simulate_batch(specs, progress=show_progress)
    for e, s, t in segs:
        if not (0 <= e < len(episodes) and 0 <= s <= t < episodes[e].num_frames):
            raise InputError(f"{side}: segment ({e}, {s}, {t}) is outside its episode")
    batch = jax.tree.map(lambda a: jnp.asarray(a)[None], state)
    pb = jax.tree.map(lambda a: jnp.asarray(a)[None], params)
    return Learned(batch, cfg, pb, models, segs, labels, specs), episodes


def recognise(path, episodes, segments=None) -> Learned:
    """A library without a segment record (e.g. from ``selfimitate learn``), with a model table rebuilt
    by recognition, for the evaluation columns.

    Imitation itself needs only the library and the episodes (:func:`imitate` recognises each action's
    demonstrations). The table of which model learned which labelled segment (``model_segments``,
    ``model_purity``, ``majority_model``) is unknown without the record; here each segment of the
    episodes (``segments`` per episode, default their true actions) is assigned to the model that
    explains it best now (the library's own rule: highest per-frame log-likelihood) — a proxy for the
    segments it learned, exact when the episodes are those it learned from and no model changed much
    after taking a segment.
    """
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library
    from selfimitate_jax.sweep import segment_labels

    state, cfg, params = library.load_library(path)
    if segments is None:
        segments = [[(int(s), int(e)) for s, e in zip(ep.starts, ep.ends)] for ep in episodes]
    flat, labels, arrays = [], [], []
    for e, (ep, segs) in enumerate(zip(episodes, segments)):
        labels += segment_labels(segs, ep)
        flat += [(e, int(s), int(t)) for s, t in segs]
        arrays += [ep.joints[s:t + 1] for s, t in segs]
    if not arrays:
        raise InputError("no segment to recognise")
    if arrays[0].shape[1] != cfg.tgarm.dim:
        raise InputError(f"{path} models {cfg.tgarm.dim} joints, the episodes have {arrays[0].shape[1]}")
    length = max(len(a) for a in arrays)
    table = np.zeros((len(arrays), length, cfg.tgarm.dim), np.float32)
    valid = np.zeros((len(arrays), length), bool)
    for i, a in enumerate(arrays):
        table[i, :len(a)] = a
        valid[i, :len(a)] = True
    scores = np.asarray(jax.jit(library.score_segments)(state, jnp.asarray(table), jnp.asarray(valid)))
    models = np.where(np.isfinite(scores.max(axis=1)), scores.argmax(axis=1), -1)
    batch = jax.tree.map(lambda a: jnp.asarray(a)[None], state)
    pb = jax.tree.map(lambda a: jnp.asarray(a)[None], params)
    return Learned(batch, cfg, pb, models[None], flat, labels, [ep.spec for ep in episodes])


def demonstrations(episodes, label: str) -> list[tuple[int, int, int]]:
    """Every true demonstration of ``label``: (episode index, first frame, last frame)."""
    out = []
    for e, ep in enumerate(episodes):
        for lab, s, t in zip(ep.labels, ep.starts, ep.ends):
            if lab == label:
                out.append((e, int(s), int(t)))
    return out


def demonstration_table(episodes, labels) -> tuple[dict, np.ndarray, np.ndarray, list]:
    """Every demonstration of each label as one padded table.

    Returns:
      ``(demos, table (S, L, D) f32, valid (S, L) bool, owner)``: ``demos[label]`` its demonstrations
      ``(episode, first frame, last frame)``, row ``i`` of the table the joints of demonstration ``i``
      (labels in the given order, demonstrations in episode order) and ``owner[i]`` its label.

    Raises:
      InputError: a label with no demonstration in the episodes.
    """
    demos, arrays, owner = {}, [], []
    for lab in labels:
        demos[lab] = demonstrations(episodes, lab)
        if not demos[lab]:
            raise InputError(f"the episodes hold no demonstration of {lab}")
        arrays += [np.asarray(episodes[e].joints[s:t + 1], np.float32) for e, s, t in demos[lab]]
        owner += [lab] * len(demos[lab])
    if not arrays:
        raise InputError("no action to recognise")
    table, valid = _pad(arrays)
    return demos, table, valid, owner


def recognise_demonstrations(learned: Learned, table, valid) -> np.ndarray:
    """``(G, S, M)`` per-frame log-likelihood of each demonstration under each model of each library of
    ``learned`` (``library.score_segments`` ``vmap``-ped over the grid; −inf for empty slots)."""
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library

    table = np.asarray(table, np.float32)
    if table.ndim != 3 or table.shape[-1] != learned.cfg.tgarm.dim:
        raise InputError(f"demonstrations {table.shape} do not match the library's "
                         f"{learned.cfg.tgarm.dim} joints")
    fn = _SCORE.get("fn")
    if fn is None:
        fn = _SCORE["fn"] = jax.jit(jax.vmap(library.score_segments, in_axes=(0, None, None)))
    return np.asarray(fn(learned.states, jnp.asarray(table), jnp.asarray(valid, bool)))


_SCORE: dict = {}


def recognise_actions(sets, episodes, actions=None) -> tuple[list, list, dict]:
    """Which model of each library performs each action: the one its demonstrations are recognised as.

    Every demonstration of every action (:func:`demonstration_table`) is scored against every model of
    every library of each set (:func:`recognise_demonstrations`, one program per set) and the action
    goes to :func:`selfimitate_jax.imitate.recognise_action`'s choice (most demonstrations recognised
    as it; ties by the mean score of all of them).

    Args:
      sets: :class:`Learned` objects.
      actions: labels (default: every Table 3 action demonstrated in the episodes, in Table 3 order).

    Returns:
      ``(items, recognitions, demos)``: ``items`` ``(set, library index, label, model)`` per set,
      library and action (in that order), ``recognitions`` the :class:`selfimitate_jax.imitate.
      Recognition` of each item, ``demos[label]`` the demonstrations ``(episode, first, last frame)``.

    Raises:
      InputError: an unknown label, a label with no demonstration, a library with no learned model.
    """
    from selfimitate_jax.sim import ACTION_LABELS
    from selfimitate_jax.sim.actions import check_labels

    if actions is not None:
        want = check_labels(actions)
    else:
        shown = {lab for ep in episodes for lab in ep.labels}
        want = [a for a in ACTION_LABELS if a in shown]
    demos, table, table_valid, owner = demonstration_table(episodes, want)
    owner = np.asarray(owner)
    items, recs = [], []
    for k, lset in enumerate(sets):
        scores = recognise_demonstrations(lset, table, table_valid)          # (G, S, M)
        for g in range(scores.shape[0]):
            for a in want:
                rec = im.recognise_action(scores[g][owner == a])
                if rec.model < 0:
                    raise InputError(f"library {g} has no learned model to recognise {a} with")
                items.append((k, g, a, rec.model))
                recs.append(rec)
    return items, recs, demos


@dataclasses.dataclass
class ImitationResult:
    rows: list                 # one dict per (library, action), COLUMNS
    rollout: im.ImitationRollout
    items: list                # (set, library index, label, model) of each rollout row
    demos: dict                # label → [(episode, start, end)]
    recognition: list          # per item: im.Recognition of its action's demonstrations


def imitate(cfg: im.ImitateConfig, learned, episodes, *, actions=None, mirror: bool = False, model=None,
            show_progress: bool = True) -> ImitationResult:
    """Recognise, generate, execute and score every requested action of every library (one batch).

    Each action is performed by the model its demonstrations in ``episodes`` are recognised as
    (:func:`recognise_demonstrations`, :func:`selfimitate_jax.imitate.recognise_action`), and scored
    against all of them.

    Args:
      learned: a :class:`Learned` or a list of them (e.g. libraries learned on Inc-KSFA segments and on
        the true segments); every grid point of each is imitated.
      actions: labels to imitate (default: every Table 3 action demonstrated in the episodes).
      mirror: imitate a partner facing the observer (see :mod:`selfimitate_jax.imitate`).

    Raises:
      InputError: an unknown label, a requested label with no demonstration in the episodes, or a
        library with no learned model.
    """
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library
    from selfimitate_jax.sim import load_model

    model = load_model() if model is None else model
    sets = list(learned) if isinstance(learned, (list, tuple)) else [learned]
    items, recs, demos = recognise_actions(sets, episodes, actions)
    hmms, occ = [], []
    for k, g, _, m in items:
        state = sets[k].library(g)
        hmms.append(library.model_hmm(state, m))
        occ.append(im.occupancy(state, [m])[0])
    batch = jax.tree.map(lambda *x: jnp.stack(x), *hmms)
    gen = im.generate_batch(cfg, batch, jnp.stack(occ),
                            key=jax.random.key(0) if cfg.method == "sample" else None)
    mm = im.mirror_map(model) if mirror else None
    ro = im.simulate_imitations(cfg, np.asarray(gen.targets), np.asarray(gen.valid),
                                np.asarray(gen.duration), mirror=mm, model=model,
                                show_progress=show_progress)
    points = {}
    rows = []
    from selfimitate_jax.io import progress

    for b, (k, g, lab, m) in enumerate(progress(items, desc="score", unit="action", enabled=show_progress)):
        lset = sets[k]
        dj = [np.asarray(episodes[e].joints[s:t + 1], np.float64) for e, s, t in demos[lab]]
        if lab not in points:
            points[lab] = [im.body_points(model, d) for d in dj]
        sc = im.score(cfg, model, ro.qpos[b], int(ro.num_valid[b]), int(ro.num_frames[b]), ro.targets[b],
                      dj, mirror=mm, demo_points=points[lab], start=ro.start)
        seg_labels = lset.segment_labels(g, m)
        majority = lset.matches(g).get(lab, -1)
        rec = recs[b]
        rows.append({
            "label": lab, "rho": float(lset.params.rho[g]), "gamma": float(lset.params.gamma[g]),
            "model": int(m), "recognised": rec.votes, "num_demos": len(dj),
            "recognition_score": rec.score, "model_label": _majority_label(seg_labels),
            "model_segments": len(seg_labels),
            "model_purity": seg_labels.count(lab) / max(len(seg_labels), 1),
            "majority_model": int(majority), "agrees": bool(majority == m), "frames": int(ro.num_valid[b]),
            "demo_frames": float(np.mean([len(d) for d in dj])),
            "joint_mse": sc.joint_mse, "target_mse": sc.target_mse, "hand_error_cm": sc.hand_error_cm,
            "foot_error_cm": sc.foot_error_cm, "upright": sc.upright, "max_tilt_deg": sc.max_tilt_deg,
            "min_height_fraction": sc.min_height_fraction, "truncated": bool(ro.truncated[b]),
            "mirror": bool(mirror),
        })
    return ImitationResult(rows, ro, items, demos, recs)


def _majority_label(labels) -> str:
    """The most frequent non-empty label (ties: first in sorted order, as match_models); '' if none."""
    labels = [lab for lab in labels if lab]
    return max(sorted(set(labels)), key=labels.count) if labels else ""


def summary(rows) -> dict:
    """Mean / max of the errors, the upright count and the labels that fell (space-separated) over rows."""
    if not rows:
        return {}
    j = np.array([r["joint_mse"] for r in rows])
    h = np.array([r["hand_error_cm"] for r in rows])
    f = np.array([r["foot_error_cm"] for r in rows])
    return {"actions": len(rows), "agrees": int(sum(bool(r["agrees"]) for r in rows)),
            "joint_mse_mean": float(j.mean()), "joint_mse_max": float(j.max()),
            "hand_cm_mean": float(h.mean()), "hand_cm_max": float(h.max()),
            "foot_cm_mean": float(f.mean()), "foot_cm_max": float(f.max()),
            "upright": int(sum(bool(r["upright"]) for r in rows)),
            "fallen": " ".join(str(r["label"]) for r in rows if not bool(r["upright"]))}


def upright_text(s: dict) -> str:
    """``"upright 29/30 (fell: RLAF90)"`` from a :func:`summary` (the parenthesis only when one fell)."""
    return f"upright {s['upright']}/{s['actions']}" + (f" (fell: {s['fallen']})" if s["fallen"] else "")


def write_csv(path, rows, columns=COLUMNS) -> Path:
    """Rows as a CSV (floats to 6 significant digits, booleans as 0/1)."""
    buf = _io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{r[k]:.6g}" if isinstance(r[k], float) else int(r[k]) if isinstance(r[k], bool)
                        else r[k]) for k in columns})
    path = Path(path)
    write_text(path, buf.getvalue())
    return path


# ------------------------------------------------------------------------------------------ video

def panels(result: ImitationResult, episodes, model, *, rows=None, scale: int = 2,
           show_progress: bool = False) -> list[np.ndarray]:
    """Side-by-side frames (grey uint8, H × 2W): left the demonstration as the observer saw it (the
    episode's camera frames of the first demonstration of the action, without the sensor noise), right the imitation rendered from
    the same camera (the imitating robot stands where the demonstrator stood). One clip per rollout row
    in ``rows`` (default all), each held 10 frames at its end, captioned with the label."""
    import cv2

    from selfimitate_jax.sim import render_frames

    rows = range(len(result.items)) if rows is None else rows
    out = []
    for b in rows:
        _, _, lab, _ = result.items[b]
        e, s, t = result.demos[lab][0]
        demo = np.asarray(_clean_frames(episodes[e])[s:t + 1])
        n = int(result.rollout.num_frames[b])
        s0 = result.rollout.start
        imit = render_frames(model, result.rollout.qpos[b, s0:s0 + n], progress=show_progress)
        length = max(len(demo), len(imit)) + 10
        for k in range(length):
            left = demo[min(k, len(demo) - 1)]
            right = imit[min(k, len(imit) - 1)]
            frame = np.concatenate([left, np.full((left.shape[0], 2), 255, np.uint8), right], axis=1)
            frame = cv2.resize(frame, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
            for text, x in ((f"demonstrator {lab}", 4), ("imitation", frame.shape[1] // 2 + 4)):
                cv2.putText(frame, text, (x, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, 255, 1, cv2.LINE_AA)
            out.append(frame)
    return out


def _clean_frames(ep):
    """The episode's camera frames without sensor noise (the cached clean episode): a video to look at."""
    from selfimitate_jax.sim import simulate

    if getattr(ep.spec, "noise", 0.0) == 0.0:
        return ep.frames
    return simulate(ep.spec.clean(), progress=False).frames


def write_video(path, frames: list[np.ndarray], fps: float = 30.0) -> Path:
    """An mp4 (OpenCV, mp4v) of grey frames."""
    import cv2

    path = Path(path)
    if not frames:
        raise InputError("no frames to write")
    h, w = frames[0].shape
    with atomic_path(path, suffix=".mp4") as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h), isColor=False)
        if not writer.isOpened():
            raise RuntimeError(f"OpenCV cannot write an mp4 video at {tmp}")
        for f in frames:
            writer.write(f)
        writer.release()
    return path


def write_gif(path, frames: list[np.ndarray], fps: float = 30.0, step: int = 2) -> Path:
    """An animated GIF (Pillow) of every ``step``-th grey frame, played at the frames' real speed."""
    from PIL import Image

    path = Path(path)
    if not frames:
        raise InputError("no frames to write")
    imgs = [Image.fromarray(f) for f in frames[::step]]
    with atomic_path(path, suffix=".gif") as tmp:
        imgs[0].save(tmp, format="GIF", save_all=True, append_images=imgs[1:],
                     duration=int(round(1000.0 * step / fps)), loop=0, optimize=True)
    return path
