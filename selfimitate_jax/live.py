"""Live segmentation: a camera's frames segmented as they come, each decision said when it is made.

What ``selfimitate segment SOURCE --live`` runs (SOURCE a camera index, a device, a URL or a video file).
Each frame OpenCV reads is converted as every frame input is (grayscale, INTER_AREA to Inc-KSFA's frame
size, [0, 1]; :func:`selfimitate_jax.frames.preprocess`), averaged in groups of ``round(fps / 30)`` as
``segment`` averages a faster camera's (:func:`selfimitate_jax.rate.group_frames`), and fed to
:func:`selfimitate_jax.segmenter.update` with the lag and the rule's frame counts matched to the rate
seen (:mod:`selfimitate_jax.rate`). Memory is constant in the stream's length but for the ζ series and
the decisions kept for the JSON (a few bytes a frame).

On a video file whose frames come at its stated rate, the segments are those of ``segment --native-rate``
at 30 fps and of ``segment`` without held copies and clock otherwise (tests/test_live.py): what live
leaves out is what needs frames not yet seen. Held copies (a camera that repeats pictures) are segmented
as they come, not blended; frame times are not placed on a clock. ``deflicker`` divides out the
brightness changes as ``segment --deflicker`` does, frame by frame.
"""

from __future__ import annotations

import functools
from typing import Callable, Iterable, NamedTuple

import numpy as np

from selfimitate_jax.errors import InputError


class LiveEvent(NamedTuple):
    """One decision as it is made, in the input's frames: ``kind`` "start" (an action began at
    ``frame``), "end" (the open action ended at ``frame``), "end_moved" (a start that joins the action
    before it moves that action's end from ``moved_from`` to ``frame``) or "end_withdrawn" (the bridge
    goes on with the last action: its end at ``frame`` is withdrawn); ``at``: the input frame at which it
    was decided (its latency is ``at − frame``)."""

    kind: str
    frame: int
    at: int
    moved_from: int = -1

    def to_json(self) -> dict:
        out = {"event": self.kind, "frame": self.frame, "at": self.at}
        if self.kind == "end_moved":
            out["moved_from"] = self.moved_from
        return out


def open_capture(source: str):
    """``cv2.VideoCapture`` of ``source``: a camera index (``"0"``), a device (``/dev/video0``), a URL
    (``rtsp://…``) or a video file; an :class:`InputError` where OpenCV cannot open it."""
    from pathlib import Path

    from selfimitate_jax.frames import _capture

    text = str(source)
    if not text.isdigit() and "://" not in text and not Path(text).exists():
        raise InputError(f"live source {text} does not exist (a camera index, a device, a URL or a video file)")
    cap = _capture(int(text) if text.isdigit() else text)
    if not cap.isOpened():
        cap.release()
        raise InputError(f"cannot open {text} as a camera or a video (OpenCV could not open it)")
    return cap


def capture_fps(cap) -> float:
    """The frame rate a capture reports (0 where it reports none)."""
    import cv2

    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    return fps if np.isfinite(fps) and fps > 0 else 0.0


def capture_frames(cap, source: str = "the live source") -> Iterable[np.ndarray]:
    """The frames of an open capture as grayscale uint8 ``(H, W)``, one at a time, until it ends
    (:func:`selfimitate_jax.frames.read_frames`)."""
    from selfimitate_jax.frames import read_frames

    return (frame for frame, _ in read_frames(cap, source))


def segment_live(images: Iterable[np.ndarray], fps: float, *, sigma: float | None = None,
                 rule: dict | None = None, crop: tuple[int, int, int, int] | None = None,
                 deflicker: bool = False, on_event: Callable[[LiveEvent], None] | None = None) -> dict:
    """Segment ``images`` (any size, gray uint8 or float) as they come, at ``fps`` frames per second.

    ``rule``: :func:`selfimitate_jax.boundaries.make_params` values by name, frame counts in the input's
    frames (as ``segment``'s flags); ``sigma``: Inc-KSFA's kernel width; ``crop``: (x, y, w, h) of each
    frame; ``deflicker``: each frame divided by its brightness gain against the stream's reference frame
    (:func:`selfimitate_jax.frames.normalize_gain`, its state carried), which is measured either way.
    ``on_event`` is called with each :class:`LiveEvent` when it is decided. Reading stops at the
    end of ``images`` or at Ctrl-C (``interrupted``: after the frame being segmented; a second Ctrl-C, or a
    :class:`KeyboardInterrupt` where the frames are read, at once), and an action still open is closed at
    the last frame.

    Returns a dict: ``segments`` and ``decided`` (the frames at which each start and end was decided) in
    the input's frames, ``events``, ``zeta`` (one a frame seen), ``num_frames``, ``interrupted``, ``rate``,
    ``brightness`` (:func:`selfimitate_jax.frames.gain_report`) and the ``settings``.
    """
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import boundaries, ksfa, rate, segmenter
    from selfimitate_jax import frames as fr

    p = rate.plan(fps)
    m = rate.match(p, ksfa.default_config(), boundaries.default_params(), rule)
    cfg, bparams, energy_lag = m.cfg, m.bparams, m.energy_lag
    kparams = ksfa.default_params() if sigma is None else ksfa.replace_params(ksfa.default_params(), sigma=sigma)
    step = jax.jit(functools.partial(segmenter.update, cfg))
    state = segmenter.init(cfg, kparams, bparams, energy_lag)
    jax.block_until_ready(step(kparams, bparams, state, jnp.zeros(cfg.input_dim, jnp.float32)))  # compiled
    k = p.group
    events: list[LiveEvent] = []
    decisions, zeta, group, gains = [], [], [], []
    gstate = fr.gain_init()
    num = 0

    def say(kind, frame, at, moved_from=-1):
        ev = LiveEvent(kind, int(frame), int(at), int(moved_from))
        events.append(ev)
        if on_event is not None:
            on_event(ev)

    def feed(xs, last_input: int):
        nonlocal state
        state, info = step(kparams, bparams, state, jnp.asarray(rate.group_frames(np.stack(xs), k)[0]))
        d = jax.device_get(info.decision)
        decisions.append(d)
        zeta.append(float(info.ksfa.zeta))
        if d.resumed:
            say("end_withdrawn", min(last_input, int(d.moved_end) * k + k - 1), last_input)
        if d.started:
            if d.joined:
                say("end_moved", int(d.start) * k - 1, last_input, min(last_input, int(d.moved_end) * k + k - 1))
            say("start", int(d.start) * k, last_input)
        if d.ended:
            say("end", min(last_input, int(d.end) * k + k - 1), last_input)

    interrupted = False
    stop = _StopOnInterrupt()
    try:
        with stop:
            for image in images:
                x = fr.preprocess(np.asarray(image)[None], cfg.frame_size, crop)
                normalised, g, gstate = fr.normalize_gain(x, gstate)
                gains.append(g)
                group.append((normalised if deflicker else x)[0])
                num += 1
                if len(group) == k:
                    feed(group, num - 1)
                    group = []
                if stop.asked:
                    break
    except KeyboardInterrupt:  # raised where the frames are read (a second Ctrl-C, or the caller's)
        interrupted = True
    interrupted = interrupted or stop.asked
    if group:
        feed(group, num - 1)
    if not decisions:
        raise InputError("the live source gave no frame")
    final = jax.device_get(segmenter.finish(state))
    if final.ended:
        say("end", min(num - 1, int(final.end) * k + k - 1), num - 1)
    stacked = jax.tree.map(lambda *a: np.stack(a), *decisions)
    segs, decided = segmenter.decided_segments(stacked, final)
    segs, decided = rate.to_input_frames(p, num, segs, decided)
    return {"segments": segs, "decided": decided, "events": [e.to_json() for e in events],
            "zeta": zeta, "num_frames": num, "interrupted": interrupted,
            "brightness": fr.gain_report(np.concatenate(gains), gstate, deflicker),
            "rate": m.report(p, len(decisions)),
            "settings": segmenter.settings_json(cfg, kparams, bparams, energy_lag)}


class _StopOnInterrupt:
    """While entered (in the main thread), a first Ctrl-C asks the loop to stop after the frame it is on
    (``asked``), so that no step is cut in half; a second one raises :class:`KeyboardInterrupt` at once."""

    def __init__(self):
        self.asked = False
        self._old = None

    def _handle(self, signum, frame):
        if self.asked:
            raise KeyboardInterrupt
        self.asked = True

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc):
        import signal

        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False
