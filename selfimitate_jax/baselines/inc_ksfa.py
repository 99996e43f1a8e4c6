"""Inc-KSFA (the paper's method, §3) behind the baselines' interface, with its defaults unchanged.

frames → :func:`selfimitate_jax.frames.preprocess` (at ``ksfa.default_config().frame_size``) →
:func:`selfimitate_jax.ksfa.run` (ζ, Eqs. (8)–(18)) → :func:`selfimitate_jax.boundaries.detect` (online
start/end decisions, with the frames' motion cue :func:`selfimitate_jax.boundaries.motion_turn` for the
reversal rule) → segments, each with the frame at which its start was confirmed.
Nothing here re-tunes the method: ``ksfa.default_config()``, ``ksfa.default_params()`` and
``boundaries.default_params()`` are used as they are.
"""

from __future__ import annotations

import numpy as np

from selfimitate_jax.baselines import SegmentResult, check_fps, check_frames
from selfimitate_jax.errors import InputError


class IncKSFASegmenter:
    name = "inc_ksfa"

    def __init__(self):
        self.settings = dict(config="ksfa.default_config()", params="ksfa.default_params()",
                             boundaries="boundaries.default_params()")

    def describe(self) -> dict:
        """The default settings, spelled out (imports JAX)."""
        from selfimitate_jax import boundaries, ksfa

        cfg = ksfa.default_config()
        p = ksfa.default_params()
        b = boundaries.default_params()
        out = {f"ksfa.{k}": v for k, v in vars(cfg).items()}
        out.update({f"ksfa.{k}": float(f"{float(np.asarray(v)):.6g}") for k, v in p._asdict().items()})
        out.update({f"boundaries.{k}": float(f"{v:.6g}") if type(v) is float else v
                    for k, v in boundaries.to_python(b).items()})
        return out

    def segment(self, frames, joints, fps, *, zeta=None) -> SegmentResult:
        """Segment ``frames``; pass a precomputed ``zeta`` (T,) to skip the Inc-KSFA scan."""
        from selfimitate_jax import boundaries, ksfa
        from selfimitate_jax.frames import preprocess

        check_fps(fps)
        frames = check_frames(frames, self.name)
        cfg = ksfa.default_config()
        xs = np.asarray(preprocess(frames, size=cfg.frame_size))
        if zeta is None:
            _, zeta = ksfa.run_chunked(cfg, ksfa.default_params(), xs)
        zeta = np.asarray(zeta)
        if len(zeta) != xs.shape[0]:
            raise InputError(f"zeta has {len(zeta)} values for {xs.shape[0]} frames")
        segs, decided = boundaries.segment_series(zeta, boundaries.default_params(),
                                                  *boundaries.motion_cues(xs, cfg.lag))
        return SegmentResult(segs, [d[0] for d in decided], extra=dict(
            zeta=zeta, end_decided_at=[d[1] for d in decided]))
