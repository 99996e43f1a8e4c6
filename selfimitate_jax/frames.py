"""Frame preprocessing shared by every path into Inc-KSFA: episode .npz, real video files, sweeps.

One conversion for all inputs (DESIGN.md "Frames"): grayscale, float in [0, 1], optionally steadied
against camera shake (:func:`stabilize_frames`) and cropped to a region of interest, resized with OpenCV's
``INTER_AREA`` (a box filter, which also averages sensor noise down) to ``size = (width, height)``,
then flattened row-major to ``(T, height * width)`` float32, and optionally divided by each frame's
global gain against flicker and auto-exposure (:func:`normalize_gain`). Sensor noise, when simulated, is added by
the caller *before* this step on the native-resolution frames (``sim.add_sensor_noise``), as a camera
would.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from selfimitate_jax.errors import InputError

DEFAULT_SIZE = (40, 30)  # (width, height); see ksfa.default_config for the size Inc-KSFA uses


def _to_float_gray(frames: np.ndarray) -> np.ndarray:
    """(T,H,W) or (T,H,W,3) of uint8 / float in [0,1] -> float32 (T,H,W) in [0,1]."""
    arr = np.asarray(frames)
    if arr.ndim == 4 and arr.shape[-1] == 3:
        color = True
    elif arr.ndim == 3:
        color = False
    else:
        raise InputError(
            f"frames must have shape (T,H,W) or (T,H,W,3), got {arr.shape}")
    if arr.shape[0] == 0 or arr.shape[1] == 0 or arr.shape[2] == 0:
        raise InputError(f"frames are empty: shape {arr.shape}")
    if arr.dtype == np.uint8:
        out = arr.astype(np.float32) / np.float32(255.0)
    elif np.issubdtype(arr.dtype, np.floating):
        out = arr.astype(np.float32)
        bad = ~np.isfinite(out)
        if bad.any():
            first = int(np.argwhere(bad.reshape(bad.shape[0], -1).any(axis=1))[0, 0])
            raise InputError(
                f"frames contain {int(bad.sum())} NaN/inf values (first in frame {first})")
        lo, hi = float(out.min()), float(out.max())
        if lo < -1e-6 or hi > 1.0 + 1e-6:
            raise InputError(f"float frames must lie in [0, 1], got range [{lo:.4g}, {hi:.4g}]")
        out = np.clip(out, 0.0, 1.0)
    else:
        raise InputError(f"frames must be uint8 or float in [0,1], got dtype {arr.dtype}")
    if color:
        # ITU-R BT.601 luma, the weights OpenCV's cvtColor(RGB2GRAY) uses.
        w = np.asarray([0.299, 0.587, 0.114], np.float32)
        out = np.tensordot(out, w, axes=([-1], [0])).astype(np.float32)
    return out


def parse_crop(text: str) -> tuple[int, int, int, int]:
    """``"X,Y,W,H"`` (pixels) as the tuple :func:`preprocess` takes.

    Raises:
      InputError: not four integers, or a negative corner or a width or height below 1.
    """
    parts = str(text).split(",")
    try:
        box = tuple(int(v) for v in parts)
    except ValueError:
        box = ()
    if len(box) != 4:
        raise InputError(f"crop must be X,Y,WIDTH,HEIGHT in pixels (four integers), got {text!r}")
    return check_crop(box)


def check_crop(crop, frame_shape: tuple[int, int] | None = None) -> tuple[int, int, int, int]:
    """``crop`` = (x, y, width, height) in pixels, the region of interest of frames of ``frame_shape``
    ``(H, W)`` (unchecked against the frame where None): corner ≥ 0, size ≥ 1, inside the frame.

    Raises:
      InputError: naming the box and the frame size.
    """
    try:
        x, y, w, h = (int(v) for v in crop)
    except (TypeError, ValueError):
        raise InputError(f"crop must be (x, y, width, height) in pixels, got {crop!r}") from None
    if x < 0 or y < 0 or w < 1 or h < 1:
        raise InputError(f"crop {x},{y},{w},{h} must have x, y ≥ 0 and a width and height of at least 1")
    if frame_shape is not None:
        fh, fw = (int(v) for v in frame_shape)
        if x + w > fw or y + h > fh:
            raise InputError(f"crop {x},{y},{w},{h} does not fit frames of {fw}×{fh} pixels (needs x + "
                             f"width ≤ {fw} and y + height ≤ {fh})")
    return x, y, w, h


#: Registration works on a copy at most this wide (INTER_AREA): a 1080p frame registers as fast as a
#: 320×180 one; the shift found is scaled back to the frame's pixels.
REGISTER_WIDTH = 320
#: Corners tracked (OpenCV ``goodFeaturesToTrack``: at most this many, quality 0.01 of the best, 4
#: pixels apart), and the fewest that must agree for a frame to be registered.
MAX_CORNERS, MIN_AGREE = 300, 5
#: Tracks within this many registration pixels of the median displacement agree (the rest moved with
#: the demonstrator, or were lost behind it).
AGREE_PX = 0.3
#: A shift larger than this fraction of the frame's width counts as failed.
MAX_SHIFT_FRACTION = 0.1
#: After this many failed frames in a row the reference is renewed from the current steadied frame.
RENEW_AFTER = 30
_LK = dict(winSize=(11, 11), maxLevel=2, criteria=(3, 30, 1e-3))  # COUNT | EPS


class StabilizeState(NamedTuple):
    """What :func:`stabilize_frames` carries from one frame (or chunk of a video) to the next."""

    reference: np.ndarray | None  # (h, w) uint8: the reference frame at registration size
    corners: np.ndarray | None    # (n, 1, 2) float32: its corners, in registration pixels
    origin: np.ndarray            # (2,) float64: the reference's own shift (0 unless renewed)
    shift: np.ndarray             # (2,) float64: the last frame's shift (dx, dy), in the frames' pixels
    run_failed: int               # failed frames in a row, up to the last
    num_frames: int               # frames seen
    num_failed: int               # frames not registered (each kept the previous shift)
    num_renewed: int              # times the reference was renewed
    last: np.ndarray | None = None  # (H, W) float32: the last frame as given (a copy of it keeps its shift)
    last_failed: bool = False       # whether that frame was not registered (nor then is its copy)


def stabilize_init() -> StabilizeState:
    return StabilizeState(None, None, np.zeros(2), np.zeros(2), 0, 0, 0, 0)


def _register_image(gray: np.ndarray) -> tuple[np.ndarray, float]:
    """uint8 copy of a [0, 1] frame at most :data:`REGISTER_WIDTH` wide, and its scale."""
    import cv2

    h, w = gray.shape
    scale = min(1.0, REGISTER_WIDTH / w)
    if scale < 1.0:
        gray = cv2.resize(gray, (REGISTER_WIDTH, max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
    return np.clip(np.rint(gray * 255.0), 0, 255).astype(np.uint8), scale


def _corners(image: np.ndarray) -> np.ndarray | None:
    import cv2

    pts = cv2.goodFeaturesToTrack(image, MAX_CORNERS, 0.01, 4, blockSize=5)
    return pts.astype(np.float32) if pts is not None and len(pts) >= MIN_AGREE else None


def _track(state: StabilizeState, image: np.ndarray, scale: float) -> np.ndarray | None:
    """The frame's displacement from the reference, in registration pixels (None: not registered)."""
    import cv2

    guess = ((state.shift - state.origin) * scale).astype(np.float32)
    moved, ok, _ = cv2.calcOpticalFlowPyrLK(state.reference, image, state.corners, state.corners + guess,
                                            flags=cv2.OPTFLOW_USE_INITIAL_FLOW, **_LK)
    d = (moved - state.corners).reshape(-1, 2)[ok.ravel() == 1]
    if len(d) < MIN_AGREE:
        return None
    agree = np.all(np.abs(d - np.median(d, axis=0)) <= AGREE_PX, axis=1)
    return d[agree].mean(axis=0).astype(np.float64) if agree.sum() >= MIN_AGREE else None


def _warp_back(frame: np.ndarray, shift: np.ndarray) -> np.ndarray:
    import cv2

    if not shift.any():
        return frame
    h, w = frame.shape
    m = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
    return cv2.warpAffine(frame, m, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)


def stabilize_frames(gray: np.ndarray, state: StabilizeState | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, StabilizeState]:
    """Steady the frames of a camera that shakes (a robot's head servos, a hand), online.

    A small rotation of the camera moves the whole picture by nearly a translation (1° ≈ 2.5 pixels
    of a 160-pixel, 58° frame), and Inc-KSFA's defaults see a shake of 0.02° (0.05 pixels) in the
    pauses as motion (results/camera_shake.md). Corners of the first frame that has some
    (``goodFeaturesToTrack``) are the reference; each frame's are found by pyramidal Lucas–Kanade
    (``calcOpticalFlowPyrLK``, from the previous frame's shift), the tracks within :data:`AGREE_PX`
    of their median displacement agree (those that moved with the demonstrator do not), and their mean
    is the frame's shift, which is warped back (bilinear, edges replicated). The reference stays fixed,
    so errors do not add up over the stream. It works on what stands still: in a room with texture the
    walls and floor; in a bare room only the demonstrator has corners, and while it moves as a whole (a
    squat, a kick) the tracks that agree follow its body, not the camera (shifts of up to 16 pixels with
    the camera still, results/camera_shake.md).

    Args:
      gray: ``(T, H, W)`` float32 grayscale in [0, 1] (:func:`preprocess` converts first).
      state: from the previous chunk of the same stream (None: a new stream).

    Returns:
      ``(steadied, shifts, failed, state)``: ``steadied`` like ``gray``; ``shifts`` ``(T, 2)`` float64,
      each frame's (dx, dy) in pixels, the way the picture moved (positive: right, down); ``failed``
      ``(T,)`` bool, frames not registered (fewer than :data:`MIN_AGREE` tracks agree, a flat frame,
      a shift beyond :data:`MAX_SHIFT_FRACTION` of the width), which keep the previous frame's shift
      and are counted in ``state.num_failed``. After :data:`RENEW_AFTER` failures in a row the current
      steadied frame becomes the reference (``state.num_renewed``). A frame identical to the one before
      it (a slower camera's or a recorder's copy) keeps that frame's shift and its failure, so that its
      copy stays a copy (:func:`selfimitate_jax.rate.find_repeats`).
    """
    gray = np.asarray(gray, np.float32)
    st = state or stabilize_init()
    out = np.empty_like(gray)
    shifts = np.empty((len(gray), 2))
    failed = np.zeros(len(gray), bool)
    width = gray.shape[2]
    for t, frame in enumerate(gray):
        if st.last is not None and np.array_equal(frame, st.last):  # a held frame has not moved: its copy
            out[t], shifts[t], failed[t] = _warp_back(frame, st.shift), st.shift, st.last_failed  # stays one
            if st.last_failed:
                st = st._replace(run_failed=st.run_failed + (st.reference is not None),
                                 num_failed=st.num_failed + 1)
            continue
        image, scale = _register_image(frame)
        if st.reference is None:
            found = None  # no reference yet: this frame may become it, at the shift it keeps
        else:
            d = _track(st, image, scale)
            found = None if d is None else st.origin + d / scale
            if found is not None and not np.hypot(*found) <= MAX_SHIFT_FRACTION * width:
                found = None
        if found is not None:
            st = st._replace(shift=found, run_failed=0)
        elif st.reference is not None:
            failed[t] = True
            st = st._replace(run_failed=st.run_failed + 1, num_failed=st.num_failed + 1)
        out[t] = _warp_back(frame, st.shift)
        shifts[t] = st.shift
        if st.reference is None or st.run_failed >= RENEW_AFTER:
            ref = _register_image(out[t])[0]
            corners = _corners(ref)
            if corners is not None:
                renewed = st.reference is not None
                st = st._replace(reference=ref, corners=corners, origin=st.shift.copy(), run_failed=0,
                                 num_renewed=st.num_renewed + int(renewed))
            elif st.reference is None:
                failed[t] = True
                st = st._replace(num_failed=st.num_failed + 1)
        st = st._replace(last=frame, last_failed=bool(failed[t]))
    st = st._replace(num_frames=st.num_frames + len(gray))
    return out, shifts, failed, st


def stabilize_report(shifts: np.ndarray, failed: np.ndarray, state: StabilizeState) -> dict:
    """The JSON summary of a stream's :func:`stabilize_frames`: counts, the first 100 failed frames, the
    largest and median |shift|, and every frame's shift (pixels, 3 decimals)."""
    mag = np.hypot(shifts[:, 0], shifts[:, 1]) if len(shifts) else np.zeros(0)
    return {"frames": int(len(shifts)), "failed": int(np.sum(failed)), "renewed": int(state.num_renewed),
            "failed_frames": np.flatnonzero(failed).tolist()[:100],
            "max_shift_px": float(mag.max()) if len(mag) else 0.0,
            "median_shift_px": float(np.median(mag)) if len(mag) else 0.0,
            "shift": np.round(shifts, 3).tolist()}


#: Reference pixels a frame's gain is measured on: neither near black (their ratio is mostly noise) nor
#: near white (clipped where the light rises).
GAIN_LO, GAIN_HI = 0.05, 0.95
#: The fewest such pixels, as a fraction of the frame, for a frame to become the reference.
GAIN_MIN_FRACTION = 0.25
#: ``selfimitate segment`` warns, with --deflicker off, where the median frame-to-frame change of the
#: gain is above FLICKER_STEP (flicker) or its largest over the smallest is above 1 + FLICKER_RANGE (a
#: drift, a light switched on); with steady light they are 0.025 % and about 0.2 % (results/flicker.md,
#: which shows what the defaults make of each).
FLICKER_STEP, FLICKER_RANGE = 0.002, 0.05
#: A gain below this (the picture nearly black: the light off, the lens covered) is not divided out: the
#: frame is left as it is and counted.
GAIN_MIN = 0.1


class GainState(NamedTuple):
    """What :func:`normalize_gain` carries from one chunk of a stream to the next."""

    reference: np.ndarray | None  # (m,) float32: the reference frame (None until one qualifies)
    use: np.ndarray | None        # (m,) bool: its pixels inside [GAIN_LO, GAIN_HI]
    reference_frame: int          # the reference's index in the stream (-1: none yet)
    num_frames: int               # frames seen
    num_unreferenced: int         # frames before the reference, left as they are
    num_dark: int                 # frames whose gain was below GAIN_MIN, left as they are


def gain_init() -> GainState:
    return GainState(None, None, -1, 0, 0, 0)


def normalize_gain(xs: np.ndarray, state: GainState | None = None
                   ) -> tuple[np.ndarray, np.ndarray, GainState]:
    """Divide out the camera's global brightness changes, online: flicker of the room's lights,
    auto-exposure and auto-gain, a lamp switched on.

    Such a change multiplies every pixel by one gain g_t. Inc-KSFA sees it as motion of the whole
    picture, far larger than the demonstrator's: a frame-to-frame gain noise of 0.5 % or a 10 Hz beat of
    3 % (the 100 Hz flicker of 50 Hz mains lighting seen at 30 fps) costs Table 3's episodes 0.1–1.5 of
    score (results/flicker.md). The first frame with at least :data:`GAIN_MIN_FRACTION` of its pixels in
    [:data:`GAIN_LO`, :data:`GAIN_HI`] is the reference r; each frame's gain is the median over those
    pixels of x_t / r, which the demonstrator (a minority of the pixels) does not move, and the frame is
    divided by it (clipped to [0, 1]). The reference stays fixed, so errors do not add up over the
    stream; a lasting change of the scene itself (the camera turned to another wall) would be read as a
    gain.

    Args:
      xs: ``(T, m)`` float32 frames in [0, 1] (:func:`preprocess`'s output, before normalisation).
      state: from the previous chunk of the same stream (None: a new stream).

    Returns:
      ``(normalised, gains, state)``: ``normalised`` like ``xs``; ``gains`` ``(T,)`` float64, each
      frame's gain, nan where the frame was left as it is (before the reference, counted in
      ``state.num_unreferenced``; a gain below :data:`GAIN_MIN`, in ``state.num_dark``).
    """
    xs = np.asarray(xs, np.float32)
    st = state or gain_init()
    gains = np.full(len(xs), np.nan)
    first = 0
    if st.reference is None:
        inside = (xs >= GAIN_LO) & (xs <= GAIN_HI)
        ok = np.flatnonzero(inside.mean(axis=1) >= GAIN_MIN_FRACTION) if xs.size else np.zeros(0, int)
        if len(ok) == 0:
            return xs.copy(), gains, st._replace(num_frames=st.num_frames + len(xs),
                                                 num_unreferenced=st.num_unreferenced + len(xs))
        first = int(ok[0])
        st = st._replace(reference=xs[first].copy(), use=inside[first].copy(),
                         reference_frame=st.num_frames + first, num_unreferenced=st.num_unreferenced + first)
    out = xs.copy()
    g = np.median(xs[first:, st.use] / st.reference[st.use], axis=1).astype(np.float64)
    dark = g < GAIN_MIN
    g[dark] = np.nan
    gains[first:] = g
    fine = np.flatnonzero(~dark) + first
    out[fine] = np.clip(xs[fine] / g[~dark, None].astype(np.float32), 0.0, 1.0)
    return out, gains, st._replace(num_frames=st.num_frames + len(xs), num_dark=st.num_dark + int(dark.sum()))


def gain_steps(gains: np.ndarray) -> np.ndarray:
    """``(T − 1,)`` |g_t / g_{t−1} − 1| between consecutive frames' gains; nan where either was left as
    it is."""
    g = np.asarray(gains, np.float64)
    return np.abs(g[1:] / g[:-1] - 1.0)


def gain_report(gains: np.ndarray, state: GainState, normalised: bool) -> dict:
    """The JSON summary of a stream's :func:`normalize_gain`: whether the gains were divided out, the
    counts, the reference frame, the median and largest frame-to-frame change of the gain (the
    flicker), its least and largest value and ``range`` (largest / least − 1), and every frame's gain (4
    decimals, None where left as it is)."""
    steps = gain_steps(gains)
    steps = steps[np.isfinite(steps)]
    g = gains[np.isfinite(gains)]
    return {"normalised": bool(normalised), "frames": int(state.num_frames),
            "reference_frame": int(state.reference_frame), "unreferenced": int(state.num_unreferenced),
            "dark": int(state.num_dark),
            "median_step": float(np.median(steps)) if len(steps) else None,
            "max_step": float(steps.max()) if len(steps) else None,
            "min_gain": float(g.min()) if len(g) else None, "max_gain": float(g.max()) if len(g) else None,
            "range": float(g.max() / g.min() - 1.0) if len(g) else None,
            "gain": [None if not np.isfinite(v) else round(float(v), 4) for v in gains]}


def preprocess(frames: np.ndarray, size: tuple[int, int] = DEFAULT_SIZE,
               crop: tuple[int, int, int, int] | None = None, stabilize: bool = False,
               stats: dict | None = None, deflicker: bool = False) -> np.ndarray:
    """Grayscale, steady (where asked), crop, resize with ``INTER_AREA``, flatten and divide out the
    brightness changes (where asked): the input of :func:`selfimitate_jax.ksfa.run`.

    Args:
      frames: ``(T, H, W)`` or ``(T, H, W, 3)`` (RGB), uint8 or float in [0, 1].
      size: ``(width, height)`` of the output, e.g. ``(40, 30)``.
      crop: ``(x, y, width, height)`` in pixels of ``frames``: the region of interest, taken before the
        resize (None: the whole frame). Where the demonstrator fills little of the picture, the resize
        would leave it a few pixels: results/camera_placement.md.
      stabilize: steady a shaking camera first (:func:`stabilize_frames`, on the whole frame, before the
        crop).
      stats: receives ``stabilize`` (:func:`stabilize_report`) where ``stabilize`` is on, and
        ``brightness`` (:func:`gain_report`: the gains measured, divided out or not).
      deflicker: divide each frame by its global gain (:func:`normalize_gain`), after the resize.

    Returns:
      float32 ``(T, height * width)`` in [0, 1]. A uint8 stack is converted :data:`CHUNK_BYTES` at a time
      (as :func:`preprocess_video` converts a file), with the same values as at once.

    Raises:
      InputError: bad shape or dtype, NaN/inf values, values outside [0, 1], bad size, a crop outside the
        frame.
    """
    width, height = _check_size(size)
    return _preprocess_stream(_frame_chunks(frames), width, height, crop, stabilize, deflicker, stats)


CHUNK_BYTES = 64 << 20  # native-size float32 frames converted at once by preprocess(_video)


def _frame_chunks(frames, chunk_bytes: int | None = None):
    """``frames`` in chunks of as many frames as fit ``chunk_bytes`` (default :data:`CHUNK_BYTES`) once
    converted to float32, where they are a uint8 stack: a long episode at a camera's size (640×480) is not
    converted whole (3,106 frames: 3.8 GB). Anything else comes as one chunk, checked whole by
    :func:`_to_float_gray` (a float stack already takes at least its float32 size)."""
    shape = np.shape(frames)
    if getattr(frames, "dtype", None) != np.uint8 or len(shape) not in (3, 4) or 0 in shape:
        yield frames
        return
    step = max(1, (CHUNK_BYTES if chunk_bytes is None else chunk_bytes) // (4 * int(np.prod(shape[1:]))))
    for i in range(0, shape[0], step):
        yield frames[i:i + step]


def _preprocess_stream(chunks, width: int, height: int, crop, stabilize: bool, deflicker: bool,
                       stats: dict | None) -> np.ndarray:
    """:func:`preprocess` of a stream given in chunks of frames, in order: the stabiliser's and the gain's
    states carry from chunk to chunk, so the values are those of the stream as one chunk."""
    state = stabilize_init() if stabilize else None
    measure = deflicker or stats is not None
    gstate = gain_init()
    parts, shifts, failed, gains = [], [], [], []
    for chunk in chunks:
        xs, sh, fa, state = _preprocess(chunk, width, height, crop, state)
        if measure:
            normalised, g, gstate = normalize_gain(xs, gstate)
            gains.append(g)
            if deflicker:
                xs = normalised
        parts.append(xs)
        if stabilize:
            shifts.append(sh)
            failed.append(fa)
    if stabilize and stats is not None:
        stats["stabilize"] = stabilize_report(np.concatenate(shifts), np.concatenate(failed), state)
    if stats is not None:
        stats["brightness"] = gain_report(np.concatenate(gains), gstate, deflicker)
    return np.concatenate(parts)


def _check_size(size) -> tuple[int, int]:
    try:
        width, height = (int(s) for s in size)
    except (TypeError, ValueError):
        raise InputError(f"size must be (width, height), got {size!r}") from None
    if width < 1 or height < 1:
        raise InputError(f"size must be positive, got {size!r}")
    return width, height


def _preprocess(frames, width: int, height: int, crop, state: StabilizeState | None):
    """:func:`preprocess` of one chunk, carrying the stabiliser's ``state`` (None: off)."""
    import cv2

    shifts = failed = None
    if state is not None:  # steadied on the whole frame, then cropped
        gray, shifts, failed, state = stabilize_frames(_to_float_gray(frames), state)
        if crop is not None:
            x, y, w, h = check_crop(crop, gray.shape[1:3])
            gray = gray[:, y:y + h, x:x + w]
    else:
        if crop is not None and np.ndim(frames) in (3, 4):  # other shapes: _to_float_gray says so
            x, y, w, h = check_crop(crop, np.shape(frames)[1:3])
            frames = np.asarray(frames)[:, y:y + h, x:x + w]
        gray = _to_float_gray(frames)
    num, h, w = gray.shape
    if (w, h) == (width, height):
        small = gray
    else:
        small = np.empty((num, height, width), np.float32)
        for i in range(num):
            small[i] = cv2.resize(gray[i], (width, height), interpolation=cv2.INTER_AREA)
    return np.clip(small, 0.0, 1.0).reshape(num, height * width), shifts, failed, state




def _capture(path: Path | int):
    """``cv2.VideoCapture`` of ``path`` (an ``int``: a camera index), with FFmpeg's own console messages
    off (``OPENCV_FFMPEG_LOGLEVEL`` −8, quiet, unless the environment sets it): a damaged file is reported
    once, by our error or by the frame counts of :func:`iter_video`'s ``stats``, not by lines of FFmpeg's
    on stderr. OpenCV reads the variable when its FFmpeg backend first opens a file in the process."""
    import os

    import cv2

    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    return cv2.VideoCapture(path if isinstance(path, int) else str(path))


def read_frames(cap, what: str):
    """The frames of an open ``cv2.VideoCapture`` one at a time, as they come, until it ends:
    ``(gray uint8 (H, W), time in ms)`` (``CAP_PROP_POS_MSEC``); frames that change size are an
    :class:`InputError` naming ``what`` ("video clip.mp4")."""
    import cv2

    shape = None
    count = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            return
        time_ms = float(cap.get(cv2.CAP_PROP_POS_MSEC))
        if frame.ndim == 3:
            frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        if shape is None:
            shape = frame.shape
        elif frame.shape != shape:
            raise InputError(f"{what} has frames of different sizes: frame {count} is {frame.shape}, the first "
                             f"{shape}")
        count += 1
        yield frame, time_ms


def iter_video(path: str | Path, max_frames: int | None = None, chunk_bytes: int = CHUNK_BYTES,
               stats: dict | None = None):
    """Read a video file with OpenCV as grayscale uint8 chunks ``(n, H, W)``, in order.

    Each chunk holds as many frames as fit ``chunk_bytes`` once converted to float32 (at least one), so
    a long or large video is never held whole. ``stats``, if given, receives ``frames_read`` and
    ``frames_reported`` (the container's frame count, −1 where it gives none): decoding that stops
    early (a damaged file) shows as fewer read than reported; the frames' ``height`` and ``width``; and
    ``times_ms``, each frame's time in milliseconds as the file gives it (``CAP_PROP_POS_MSEC``; a
    variable frame rate: :func:`selfimitate_jax.rate.clock`).

    Raises:
      InputError: the file is missing, unreadable as video, holds no frame, or its frames change size.
    """
    import cv2

    path = Path(path)
    from selfimitate_jax.io import check_file

    check_file(path, "video")
    cap = _capture(path)
    try:
        if not cap.isOpened():
            raise InputError(f"cannot read {path} as a video (OpenCV could not open it)")
        reported = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        chunk: list[np.ndarray] = []
        shape = None
        count = 0
        times: list[float] = []
        for frame, time_ms in read_frames(cap, f"video {path}"):
            if max_frames is not None and count >= max_frames:
                break
            times.append(time_ms)
            if shape is None:
                shape = frame.shape
                per_chunk = max(1, chunk_bytes // (4 * frame.size))
            chunk.append(frame)
            count += 1
            if len(chunk) >= per_chunk:
                yield np.stack(chunk).astype(np.uint8)
                chunk = []
        if chunk:
            yield np.stack(chunk).astype(np.uint8)
    finally:
        cap.release()
    if stats is not None:
        stats.update(frames_read=count, frames_reported=reported if reported > 0 else -1,
                     times_ms=np.asarray(times, np.float64))
        if shape is not None:
            stats.update(height=int(shape[0]), width=int(shape[1]))
    if count == 0:
        raise InputError(f"video {path} holds no readable frame")


def read_video(path: str | Path, max_frames: int | None = None) -> np.ndarray:
    """Read a video file with OpenCV as grayscale uint8 ``(T, H, W)`` (its rate: :func:`video_fps`).

    Holds every frame at the video's own size: for Inc-KSFA's input use :func:`preprocess_video`.

    Raises:
      InputError: the file is missing, unreadable as video, holds no frame, or its frames change size.
    """
    return np.concatenate(list(iter_video(path, max_frames)))


def preprocess_video(path: str | Path, size: tuple[int, int] = DEFAULT_SIZE,
                     max_frames: int | None = None, stats: dict | None = None,
                     crop: tuple[int, int, int, int] | None = None, stabilize: bool = False,
                     deflicker: bool = False) -> np.ndarray:
    """:func:`preprocess` of a video file, read and converted chunk by chunk: ``(T, height * width)``
    float32, the same values as ``preprocess(read_video(path), size, crop, stabilize, deflicker=...)``,
    in memory proportional to the output (a 10-minute 1080p video is 37 GB as grayscale frames, 86 MB
    at 40×30). ``stats``: as :func:`iter_video`, and ``stabilize`` and ``brightness`` as
    :func:`preprocess`'s."""
    width, height = _check_size(size)
    return _preprocess_stream(iter_video(path, max_frames, stats=stats), width, height, crop, stabilize,
                              deflicker, stats)


def video_fps(path: str | Path, default: float = 30.0) -> float:
    """The frame rate OpenCV reports for a video file (``default`` where it reports none)."""
    import cv2

    cap = _capture(Path(path))
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0) if cap.isOpened() else 0.0
    finally:
        cap.release()
    return fps if fps > 0 else default
