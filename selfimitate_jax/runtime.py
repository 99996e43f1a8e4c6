"""Process-level settings shared by the CLI, the tests and the benchmarks (nothing runs at import).

- :func:`cache_dir` is where simulated episodes and JAX's persistent compilation cache live
  (``$SELFIMITATE_CACHE``, else ``~/.cache/selfimitate_jax``).
- :func:`enable_compilation_cache` turns on JAX's persistent compilation cache there, so the ~20 s first
  ``jit`` of ``mjx.step`` on a CPU is paid once per machine, not once per process.
- :func:`mjx_scope` is where the package runs MJX: in 32 bits, also in a process that enabled
  ``jax_enable_x64``.
"""

from __future__ import annotations

import os
from pathlib import Path

_PROJECT_ROOT = Path(__file__).resolve().parents[1]
_PACKAGE = Path(__file__).parent


def project_root() -> Path:
    """The checkout that holds ``assets/``, ``sweeps/`` and ``results/``."""
    return _PROJECT_ROOT


def package_file(*parts: str) -> Path:
    """A data file the package ships: ``assets/…`` (the MJCF) or ``sweeps/…`` (the sweep configs).

    In the checkout ``selfimitate_jax/assets`` and ``selfimitate_jax/sweeps`` are links to the top-level
    folders; a wheel holds copies of their files. Either way the path is beside this module, so an
    installed package simulates and reproduces Fig. 10 without the checkout.
    """
    return _PACKAGE.joinpath(*parts)


def default_results_dir() -> Path:
    """Where ``reproduce`` writes without ``--out``: the checkout's ``results/``, or ``./results`` for an
    installed package (no checkout around it)."""
    if (_PROJECT_ROOT / "pyproject.toml").is_file() and (_PROJECT_ROOT / "results").is_dir():
        return _PROJECT_ROOT / "results"
    return Path("results")


def physical_memory_bytes() -> int | None:
    """This machine's memory in bytes (None where the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def cache_dir(*parts: str) -> Path:
    """A folder under the project's cache, created on first use."""
    root = Path(os.environ.get("SELFIMITATE_CACHE", Path.home() / ".cache" / "selfimitate_jax"))
    path = root.joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def enable_compilation_cache() -> None:
    """Persist compiled XLA programs across processes (idempotent)."""
    import jax

    jax.config.update("jax_compilation_cache_dir", str(cache_dir("jax")))
    # Cache everything that took a noticeable time to compile; tiny programs are cheaper to rebuild.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def mjx_scope():
    """A context in which MJX programs are traced and run with ``jax_enable_x64`` off.

    MJX 4.1 does not run under ``jax_enable_x64``: ``mjx.put_data`` gives the contacts' geom indices as
    int32 and ``mjx.step`` returns them as int64, so a ``lax.scan`` over steps fails on its carry (a
    TypeError from inside MuJoCo's code; google-deepmind/mujoco #2565, #3334, #3409). The package's MJX
    programs are float32 throughout, so a user who turned 64-bit mode on for their own work (the Inc-KSFA
    references are checked in float64) gets the same episodes, rollouts and frames as in a 32-bit process.
    """
    import jax

    if hasattr(jax, "enable_x64"):
        return jax.enable_x64(False)
    from jax.experimental import disable_x64  # JAX releases before the top-level context manager

    return disable_x64()


def import_mjx_quietly():
    """Import ``mujoco.mjx`` without its start-up notice about the optional Warp backend.

    MJX prints "Failed to import warp ..." to stdout when warp-lang is not installed; we never use that
    backend, and the notice would otherwise land in the output of every command that simulates.
    Any other output of the import is passed through.
    """
    import contextlib
    import io
    import sys

    if "mujoco.mjx" in sys.modules:
        return sys.modules["mujoco.mjx"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        from mujoco import mjx
    rest = [line for line in buf.getvalue().splitlines()
            if not (line.startswith("Failed to import warp") or line.startswith("Failed to import mujoco_warp"))]
    if rest:
        print("\n".join(rest))
    return mjx
