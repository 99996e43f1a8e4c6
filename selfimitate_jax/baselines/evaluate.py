"""Run every segmenter on the same episodes under the same conditions and score them with one function.

Episodes: the six standard simulated episodes (all 30 actions of Table 3, seed 0, speeds 1.0 / 2.5 /
4.0 rad/s, fixed-interval and fluid groups), from the simulator's cache.

Conditions (each applied to the frames only; joint angles are the recorded ones throughout):

- ``clean``: the three fixed-interval episodes as rendered;
- ``noise``: the same with Gaussian sensor noise σ = 0.01 (``sim.add_sensor_noise``, seed 0), the
  project's standard noise level;
- ``lighting``: the same with a global lighting change — the simulator has no lighting control, so
  from the middle of the pause nearest the episode's middle on, every frame is
  ``clip(1.2 · f + 12)`` (a gain and offset step, applied during stillness, never at a boundary);
- ``speed_1.0``, ``speed_2.5``, ``speed_4.0``: each clean fixed-interval episode alone;
- ``fluid``: the three fluid-group (no pause) episodes, clean.

Scores: :func:`selfimitate_jax.metrics.score_segments` (accuracy of start/end per DESIGN.md, F1 with a
±3-frame margin, latency from ``decided_at``) for every method. Runs are cached under
``cache_dir("baselines")`` keyed by the method, its settings, the episode, the condition and the source
of the code involved, so the table, the figure and the robustness table share one set of runs.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import time
from pathlib import Path

import numpy as np

from selfimitate_jax.baselines import SegmentResult, make
from selfimitate_jax.errors import InputError

CONDITIONS = ("clean", "noise", "lighting", "speed_1.0", "speed_2.5", "speed_4.0", "fluid")
NOISE_STD = 0.01
LIGHT_GAIN, LIGHT_OFFSET = 1.2, 12.0
MARGIN = 3


def standard_episodes(speeds=(1.0, 2.5, 4.0), groups=("fixed", "fluid")):
    """The standard episodes ``{(group, speed): Episode}`` (simulated once, then cached)."""
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate_batch

    specs = [EpisodeSpec(ACTION_LABELS, float(s), g) for g in groups for s in speeds]
    eps = simulate_batch(specs, progress=True)
    return {(sp.group, sp.speed): ep for sp, ep in zip(specs, eps)}


def lighting_frame(starts, ends) -> int:
    """The frame where the lighting step happens: the middle of the pause nearest the episode's middle."""
    starts, ends = np.asarray(starts), np.asarray(ends)
    gaps = [(int(e), int(s)) for e, s in zip(ends[:-1], starts[1:]) if s - e > 2]
    if not gaps:
        raise InputError("the lighting condition needs an episode with pauses between actions")
    mid = 0.5 * (starts[0] + ends[-1])
    e, s = min(gaps, key=lambda g: abs(0.5 * (g[0] + g[1]) - mid))
    return (e + s) // 2


def apply_lighting(frames: np.ndarray, at: int) -> np.ndarray:
    out = frames.copy()
    out[at:] = np.clip(np.rint(LIGHT_GAIN * frames[at:].astype(np.float32) + LIGHT_OFFSET), 0,
                       255).astype(np.uint8)
    return out


def condition_frames(ep, condition: str) -> np.ndarray:
    """The frames of ``ep`` under ``condition`` ("clean", "noise", "lighting"; others are clean)."""
    if condition == "noise":
        from selfimitate_jax.sim import add_sensor_noise

        return add_sensor_noise(ep.frames, NOISE_STD, 0)
    if condition == "lighting":
        return apply_lighting(ep.frames, lighting_frame(ep.starts, ep.ends))
    return ep.frames


def condition_episodes(condition: str) -> list[tuple[str, float]]:
    """Which standard episodes ``(group, speed)`` a condition uses."""
    if condition in ("clean", "noise", "lighting"):
        return [("fixed", 1.0), ("fixed", 2.5), ("fixed", 4.0)]
    if condition.startswith("speed_"):
        return [("fixed", float(condition.split("_", 1)[1]))]
    if condition == "fluid":
        return [("fluid", 1.0), ("fluid", 2.5), ("fluid", 4.0)]
    raise InputError(f"unknown condition {condition!r}; valid: {', '.join(CONDITIONS)}")


_SOURCES = {
    "optical_flow": ("baselines/optical_flow.py",),
    "joints": ("baselines/joints.py",),
    "kernelcpd": ("baselines/peers.py", "frames.py"),
    "kernelcpd_pen": ("baselines/peers.py", "frames.py"),
    "clasp": ("baselines/peers.py", "frames.py"),
    "clasp_stream": ("baselines/peers.py", "frames.py"),
    "inc_ksfa": ("baselines/inc_ksfa.py", "frames.py", "ksfa.py", "boundaries.py"),
}


def _code_fingerprint(method: str) -> str:
    """A hash of the source a method's result depends on (a change there reruns it)."""
    import selfimitate_jax

    root = Path(selfimitate_jax.__file__).parent
    h = hashlib.sha256()
    for rel in ("baselines/__init__.py",) + _SOURCES.get(method, ("baselines/peers.py",)):
        p = root / rel
        h.update(p.read_bytes() if p.exists() else b"")
    return h.hexdigest()[:16]


def run_method(segmenter, frames, joints, fps, true_segments) -> tuple[SegmentResult, float]:
    """One run; the oracle-capable peers get ``true_segments`` (they state whether they use it)."""
    kw = {}
    if "true_segments" in inspect.signature(segmenter.segment).parameters:
        kw["true_segments"] = true_segments
    t0 = time.perf_counter()
    res = segmenter.segment(frames, joints, fps, **kw)
    return res, time.perf_counter() - t0


def cached_run(method: str, ep, condition: str, *, use_cache: bool = True) -> dict:
    """Segments of ``method`` on one episode under one condition (episode-level condition)."""
    from selfimitate_jax.io import write_text
    from selfimitate_jax.runtime import cache_dir

    seg = make(method)
    frame_cond = condition if condition in ("noise", "lighting") else "clean"
    key = hashlib.sha256(json.dumps([method, seg.settings, ep.spec.key(), frame_cond,
                                     _code_fingerprint(method)], sort_keys=True,
                                    default=str).encode()).hexdigest()[:24]
    path = cache_dir("baselines") / f"{key}.json"
    if use_cache and path.exists():
        try:
            return json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            path.unlink(missing_ok=True)
    frames = condition_frames(ep, frame_cond)
    true = list(zip(ep.starts.tolist(), ep.ends.tolist()))
    res, seconds = run_method(seg, frames, ep.joints, ep.fps, true)
    rec = dict(method=method, name=seg.name, settings=seg.settings, condition=frame_cond,
               group=ep.spec.group, speed=ep.spec.speed, segments=res.segments,
               decided_at=res.decided_at, seconds=seconds, num_frames=int(ep.frames.shape[0]))
    write_text(path, json.dumps(rec, default=str))
    return rec


def score(rec: dict, ep):
    from selfimitate_jax.metrics import score_segments

    return score_segments(rec["segments"], ep.starts, ep.ends, margin=MARGIN,
                          decided_at=rec["decided_at"])


def evaluate(methods, conditions, episodes=None, *, quick=False, use_cache=True, show_progress=True):
    """``{(method, condition): [(episode, record, scores), ...]}`` for every pair.

    ``quick``: only the 4.0 rad/s episodes (a smoke run of the same code, not the committed result).
    """
    from selfimitate_jax.io import progress

    speeds = (4.0,) if quick else (1.0, 2.5, 4.0)
    groups = tuple(sorted({k[0] for c in conditions for k in condition_episodes(c)}))
    episodes = episodes if episodes is not None else standard_episodes(speeds, groups)
    jobs = [(m, c, k) for c in conditions for m in methods for k in condition_episodes(c)
            if k in episodes]
    out: dict = {}
    for m, c, k in progress(jobs, desc="segmenters", unit="run", disable=not show_progress):
        ep = episodes[k]
        rec = cached_run(m, ep, c, use_cache=use_cache)
        out.setdefault((m, c), []).append((ep, rec, score(rec, ep)))
    return out


def summarize(runs) -> dict:
    """Means over the runs of a (method, condition): accuracies per action, F1, latency, time."""
    sc = [s for _, _, s in runs]
    lat = [s.latency for s in sc if np.isfinite(s.latency)]
    return dict(acc_start=float(np.mean([s.acc_start for s in sc])),
                acc_end=float(np.mean([s.acc_end for s in sc])),
                err_start=float(np.nanmean([s.err_start for s in sc])) if any(
                    np.isfinite(s.err_start) for s in sc) else float("nan"),
                err_end=float(np.nanmean([s.err_end for s in sc])) if any(
                    np.isfinite(s.err_end) for s in sc) else float("nan"),
                f1=float(np.mean([s.f1 for s in sc])),
                precision=float(np.mean([s.precision for s in sc])),
                recall=float(np.mean([s.recall for s in sc])),
                latency=float(np.mean(lat)) if lat else float("nan"),
                num_pred=int(sum(s.num_pred for s in sc)), num_true=int(sum(s.num_true for s in sc)),
                seconds=float(sum(r["seconds"] for _, r, _ in runs)))


def per_action(runs) -> dict[str, tuple[float, float]]:
    """``{label: (mean start accuracy, mean end accuracy)}`` over the runs (episodes)."""
    acc: dict[str, list] = {}
    for ep, _, s in runs:
        for lab, a, b in zip(ep.labels, s.per_action_acc_start, s.per_action_acc_end):
            acc.setdefault(str(lab), []).append((a, b))
    return {k: (float(np.mean([a for a, _ in v])), float(np.mean([b for _, b in v])))
            for k, v in acc.items()}
