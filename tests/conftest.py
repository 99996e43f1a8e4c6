"""Shared test settings.

- JAX's persistent compilation cache is on, so compiled MJX steps are shared across test processes.
- Every test runs under strict dtype promotion and ``rank_promotion="raise"`` (as equinox's tests do),
  which catches implicit broadcasts; a test that drives third-party JAX code which broadcasts on purpose
  (MJX) opts out with ``@pytest.mark.lenient_promotion``.
"""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("SELFIMITATE_NO_PROGRESS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_configure(config):
    config.addinivalue_line("markers", "lenient_promotion: run without strict JAX promotion rules")
    from selfimitate_jax.runtime import enable_compilation_cache

    enable_compilation_cache()


@pytest.fixture(autouse=True)
def _strict_promotion(request):
    if request.node.get_closest_marker("lenient_promotion"):
        yield
        return
    import jax

    with jax.numpy_rank_promotion("raise"), jax.numpy_dtype_promotion("strict"):
        yield


@pytest.fixture
def write_video():
    """``write_video(path, frames, fps=30)``: ``(T, H, W)`` uint8 grayscale frames to an MJPG ``.avi``;
    returns ``path``."""
    cv2 = pytest.importorskip("cv2")

    def write(path, frames, fps=30):
        frames = list(frames)
        h, w = frames[0].shape
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h), False)
        for f in frames:
            writer.write(f)
        writer.release()
        return path

    return write


@pytest.fixture
def small_video_chunks(monkeypatch):
    """``frames.iter_video`` reads 17 frames of 160×120 at a time (a state carried across chunks is then
    exercised on a short video)."""
    from selfimitate_jax import frames as fr

    real_iter = fr.iter_video
    monkeypatch.setattr(fr, "iter_video", lambda p, m=None, stats=None: real_iter(
        p, m, chunk_bytes=17 * 4 * 120 * 160, stats=stats))
