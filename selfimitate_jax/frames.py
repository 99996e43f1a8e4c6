"""Frame preprocessing shared by every path into Inc-KSFA: episode .npz, real video files, sweeps.

One conversion for all inputs (DESIGN.md "Frames"): optionally cropped to a region of interest,
grayscale, float in [0, 1], resized with OpenCV's ``INTER_AREA`` (a box filter, which also averages
sensor noise down) to ``size = (width, height)``, then flattened row-major to ``(T, height * width)``
float32. Sensor noise, when simulated, is added by the caller *before* this step on the
native-resolution frames (``sim.add_sensor_noise``), as a camera would.
"""

from __future__ import annotations

from pathlib import Path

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


def preprocess(frames: np.ndarray, size: tuple[int, int] = DEFAULT_SIZE,
               crop: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Crop, grayscale, resize with ``INTER_AREA`` and flatten: the input of
    :func:`selfimitate_jax.ksfa.run`.

    Args:
      frames: ``(T, H, W)`` or ``(T, H, W, 3)`` (RGB), uint8 or float in [0, 1].
      size: ``(width, height)`` of the output, e.g. ``(40, 30)``.
      crop: ``(x, y, width, height)`` in pixels of ``frames``: the region of interest, taken before the
        resize (None: the whole frame). Where the demonstrator fills little of the picture, the resize
        would leave it a few pixels: results/camera_placement.md.

    Returns:
      float32 ``(T, height * width)`` in [0, 1].

    Raises:
      InputError: bad shape or dtype, NaN/inf values, values outside [0, 1], bad size, a crop outside the
        frame.
    """
    import cv2

    try:
        width, height = (int(s) for s in size)
    except (TypeError, ValueError):
        raise InputError(f"size must be (width, height), got {size!r}") from None
    if width < 1 or height < 1:
        raise InputError(f"size must be positive, got {size!r}")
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
    return np.clip(small, 0.0, 1.0).reshape(num, height * width)


CHUNK_BYTES = 64 << 20  # native-size float32 frames converted at once by preprocess_video


def iter_video(path: str | Path, max_frames: int | None = None, chunk_bytes: int = CHUNK_BYTES,
               stats: dict | None = None):
    """Read a video file with OpenCV as grayscale uint8 chunks ``(n, H, W)``, in order.

    Each chunk holds as many frames as fit ``chunk_bytes`` once converted to float32 (at least one), so
    a long or large video is never held whole. ``stats``, if given, receives ``frames_read`` and
    ``frames_reported`` (the container's frame count, −1 where it gives none): decoding that stops
    early (a damaged file) shows as fewer read than reported.

    Raises:
      InputError: the file is missing, unreadable as video, holds no frame, or its frames change size.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise InputError(f"video {path} does not exist")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise InputError(f"cannot read {path} as a video (OpenCV could not open it)")
        reported = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        chunk: list[np.ndarray] = []
        shape = None
        count = 0
        while max_frames is None or count < max_frames:
            ok, frame = cap.read()
            if not ok:
                break
            if frame.ndim == 3:
                frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            if shape is None:
                shape = frame.shape
                per_chunk = max(1, chunk_bytes // (4 * frame.size))
            elif frame.shape != shape:
                raise InputError(f"video {path} has frames of different sizes: frame {count} is "
                                 f"{frame.shape}, the first {shape}")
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
        stats.update(frames_read=count, frames_reported=reported if reported > 0 else -1)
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
                     crop: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """:func:`preprocess` of a video file, read and converted chunk by chunk: ``(T, height * width)``
    float32, the same values as ``preprocess(read_video(path), size, crop)``, in memory proportional to
    the output (a 10-minute 1080p video is 37 GB as grayscale frames, 86 MB at 40×30). ``stats``: as
    :func:`iter_video`."""
    return np.concatenate([preprocess(chunk, size, crop)
                           for chunk in iter_video(path, max_frames, stats=stats)])


def video_fps(path: str | Path, default: float = 30.0) -> float:
    """The frame rate OpenCV reports for a video file (``default`` where it reports none)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0) if cap.isOpened() else 0.0
    finally:
        cap.release()
    return fps if fps > 0 else default
