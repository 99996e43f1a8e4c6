"""Episode physics: MJX under ``lax.scan`` (vmapped over episodes) and the C engine as a cross-check.

Both paths start from :func:`selfimitate_jax.sim.model.settled_state` and consume the same control rows
from :func:`selfimitate_jax.sim.actions.control_targets`; both return qpos at the 30 Hz frame times.
"""

from __future__ import annotations

import functools

import numpy as np

from selfimitate_jax.sim.model import STEPS_PER_FRAME


def rollout_chunk(mjx_model, data, ctrl_seq, valid):
    """Advance one episode by ``len(ctrl_seq)`` frames; returns ``(data, qpos per frame)``.

    Args:
      mjx_model: ``mjx.put_model(load_model())``.
      data: ``mjx.Data`` at the current frame.
      ctrl_seq: ``(F, STEPS_PER_FRAME, nu)`` servo targets; ``ctrl_seq[k]`` drives frame k → k + 1.
      valid: ``(F,)`` bool; where False (padding) the state is held, not stepped.

    Returns:
      ``(data after F frames, (F, nq) qpos after each frame)``.
    """
    import jax
    import jax.numpy as jnp
    from selfimitate_jax.runtime import import_mjx_quietly

    mjx = import_mjx_quietly()

    def physics_step(d, ctrl):
        return mjx.step(mjx_model, d.replace(ctrl=ctrl)), None

    def frame(d, inputs):
        ctrl, ok = inputs
        new, _ = jax.lax.scan(physics_step, d, ctrl)
        new = jax.tree.map(lambda n, o: jnp.where(ok, n, o), new, d)
        return new, new.qpos

    return jax.lax.scan(frame, data, (ctrl_seq, valid))


def rollout(mjx_model, mjx_data0, ctrl_seq, valid=None):
    """Simulate one episode in MJX (pure; jit/vmap it) and return qpos at the 30 Hz frame times.

    Args:
      mjx_model: ``mjx.put_model(load_model())``.
      mjx_data0: ``mjx.Data`` of the settled start state (frame 0).
      ctrl_seq: ``(T - 1, STEPS_PER_FRAME, nu)`` servo targets; ``ctrl_seq[k]`` drives frame k → k + 1.
      valid: optional ``(T - 1,)`` bool; where False (padding) the state is held.

    Returns:
      ``(T, nq)`` qpos: row 0 is the start state, row k the state after k frames.
    """
    import jax.numpy as jnp

    if valid is None:
        valid = jnp.ones(ctrl_seq.shape[0], dtype=bool)
    _, qpos = rollout_chunk(mjx_model, mjx_data0, ctrl_seq, valid)
    return jnp.concatenate([mjx_data0.qpos[None], qpos], axis=0)


#: Frames per compiled MJX call: episodes of any length reuse one compiled program per batch size.
CHUNK_FRAMES = 32


@functools.lru_cache(maxsize=8)
def _compiled_chunk(batched: bool):
    import jax

    fn = jax.vmap(rollout_chunk, in_axes=(None, 0, 0, 0)) if batched else rollout_chunk
    return jax.jit(fn)


def mjx_pieces(model, qpos0: np.ndarray, qvel0: np.ndarray):
    """``(mjx_model, mjx_data0)`` on the default device for a start state."""
    import mujoco
    from selfimitate_jax.runtime import import_mjx_quietly

    mjx = import_mjx_quietly()

    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    data.qvel[:] = qvel0
    mujoco.mj_forward(model, data)
    return mjx.put_model(model), mjx.put_data(model, data)


def rollout_batch_mjx(model, qpos0, qvel0, ctrl_batch: np.ndarray, valid: np.ndarray, *,
                      progress: bool = False) -> np.ndarray:
    """A padded batch of episodes in MJX: one vmapped program, run :data:`CHUNK_FRAMES` at a time.

    Args:
      model: the compiled mirror scene.
      qpos0, qvel0: the start state shared by every episode.
      ctrl_batch: ``(B, T - 1, STEPS_PER_FRAME, nu)`` float.
      valid: ``(B, T - 1)`` bool (False on padding).
      progress: show a progress bar over chunks.

    Returns:
      ``(B, T, nq)`` float64 qpos (padded frames repeat the last valid state).
    """
    import jax
    import jax.numpy as jnp

    from selfimitate_jax.io import progress as bar
    from selfimitate_jax.runtime import mjx_scope

    batch, num_steps = ctrl_batch.shape[:2]
    pad = (-num_steps) % CHUNK_FRAMES
    ctrl_batch = np.concatenate([ctrl_batch, np.repeat(ctrl_batch[:, -1:], pad, axis=1)], axis=1)
    valid = np.concatenate([valid, np.zeros((batch, pad), dtype=bool)], axis=1)
    out = [np.repeat(np.asarray(qpos0, dtype=np.float64)[None, None], batch, 0)]
    chunks = range(0, ctrl_batch.shape[1], CHUNK_FRAMES)
    quiet = {} if progress else {"disable": True}   # else the SELFIMITATE_NO_PROGRESS default
    with mjx_scope():
        mjx_model, data = mjx_pieces(model, qpos0, qvel0)
        data = jax.tree.map(lambda x: jnp.broadcast_to(x, (batch,) + x.shape), data)
        step = _compiled_chunk(True)
        for start in bar(chunks, desc=f"mjx x{batch}", unit="chunk", **quiet):
            sl = slice(start, start + CHUNK_FRAMES)
            data, qpos = step(mjx_model, data, jnp.asarray(ctrl_batch[:, sl], dtype=jnp.float32),
                              jnp.asarray(valid[:, sl]))
            out.append(np.asarray(qpos, dtype=np.float64))
    return np.concatenate(out, axis=1)[:, : num_steps + 1]


def rollout_c(model, qpos0, qvel0, ctrl: np.ndarray, *, nthread: int | None = None,
              steps_per_frame: int = STEPS_PER_FRAME) -> np.ndarray:
    """The same rollout on MuJoCo's C engine (``mujoco.rollout``), for checks, benchmarks and cameras
    at other rates (:func:`selfimitate_jax.sim.simulate_at_rate`).

    Args:
      ctrl: ``(N, nu)`` servo targets at the physics rate (``N`` a multiple of ``steps_per_frame``) or a
        batch ``(B, N, nu)``.
      nthread: threads for a batch (``mujoco.rollout`` runs one MjData per thread); default 1.
      steps_per_frame: physics steps between two returned states (default: the 30 Hz camera's).

    Returns:
      ``(T, nq)`` (or ``(B, T, nq)``) qpos at the frame times, row 0 the start state.
    """
    import mujoco
    from mujoco import rollout as mj_rollout

    ctrl = np.asarray(ctrl, dtype=np.float64)
    single = ctrl.ndim == 2
    if single:
        ctrl = ctrl[None]
    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    data.qvel[:] = qvel0
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)
    batch, num_steps = ctrl.shape[:2]
    datas = [data] + [mujoco.MjData(model) for _ in range(max(1, nthread or 1) - 1)]
    state, _ = mj_rollout.rollout(model, datas if len(datas) > 1 else data,
                                  np.repeat(state0[None], batch, 0), ctrl, nstep=num_steps)
    qadr = 1 + np.arange(model.nq)  # FULLPHYSICS layout: time, qpos, qvel, act, ...
    qpos = state[:, steps_per_frame - 1::steps_per_frame][..., qadr]
    out = np.concatenate([np.repeat(np.asarray(qpos0)[None, None], batch, 0), qpos], axis=1)
    return out[0] if single else out
