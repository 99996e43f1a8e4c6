"""Inc-KSFA speed: per-frame update latency of one stream and frames/s of a vmapped batch, each beside
the NumPy reference (selfimitate_jax.reference.ksfa) measured in the same run; and the online
segmenter's per-frame call (selfimitate_jax.segmenter: the update plus the start/end decision) beside
the update's. Medians.

    python benchmarks/ksfa.py [--frames 300] [--batch 8] [--rank R --num-slow J]

Goal: ≤ 1 ms per frame at 40×30, dictionary 256, rank 32 on this CPU (``--rank 32 --num-slow 16``);
without them the package defaults (rank 48, J 32) are timed.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import time

import numpy as np


def stream(num, size=(40, 30), seed=0):
    """A moving bright bar over a noisy background: novel frames keep the dictionary busy."""
    rng = np.random.default_rng(seed)
    w, h = size
    xx = np.arange(w)[None, :]
    out = np.empty((num, h * w), np.float32)
    for t in range(num):
        c = (w / 2) + (w / 3) * np.sin(2 * np.pi * t / 90.0)
        img = 0.3 + 0.5 * np.exp(-((xx - c) ** 2) / 8.0) * np.ones((h, 1))
        out[t] = np.clip(img + rng.normal(0, 0.0025, img.shape), 0, 1).ravel()
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--ref-frames", type=int, default=60)
    ap.add_argument("--rank", type=int, default=None, help="whitening rank r (default: the package's)")
    ap.add_argument("--num-slow", type=int, default=None, help="slow features J (default: the package's)")
    args = ap.parse_args()

    import jax
    import jax.numpy as jnp

    from selfimitate_jax import ksfa
    from selfimitate_jax.reference.ksfa import IncrementalKSFA
    from selfimitate_jax.runtime import enable_compilation_cache

    enable_compilation_cache()
    cfg = ksfa.default_config()  # 40×30 frames, dictionary 256, rank 48, J 32
    cfg = dataclasses.replace(cfg, rank=args.rank or cfg.rank, num_slow=args.num_slow or cfg.num_slow)
    params = ksfa.default_params()
    xs = stream(args.frames)
    print(f"config: frames {cfg.frame_size}, dictionary {cfg.capacity}, rank {cfg.rank}, "
          f"J {cfg.num_slow}; {jax.devices()[0].platform}, {args.frames} frames")

    def per_call_ms(step, state):
        """Median ms of one jitted ``step(state, x) -> (state, info)`` call per frame (the first frame
        compiles and is not timed), its whole output waited for."""
        state, _ = step(state, jnp.asarray(xs[0]))
        jax.block_until_ready(state)
        times = []
        for x in xs[1:]:
            xj = jnp.asarray(x)
            t0 = time.perf_counter()
            state, info = step(state, xj)
            jax.block_until_ready(info)
            times.append(time.perf_counter() - t0)
        return 1e3 * float(np.median(times))

    # --- one stream, one jitted update per frame (what an online caller pays, dispatch included)
    upd = jax.jit(functools.partial(ksfa.update, cfg))
    jax_update_ms = per_call_ms(lambda st, x: upd(params, st, x), ksfa.init(cfg, params))

    # --- the online segmenter: the same update plus the start/end decision, a jitted call per frame
    from selfimitate_jax import boundaries, segmenter

    bparams = boundaries.default_params()
    seg_step = jax.jit(functools.partial(segmenter.update, cfg))
    seg_update_ms = per_call_ms(lambda st, x: seg_step(params, bparams, st, x),
                                segmenter.init(cfg, params, bparams))

    # --- one stream through lax.scan (amortised per frame)
    run = jax.jit(functools.partial(ksfa.run, cfg))
    valid = jnp.ones(len(xs), bool)
    jax.block_until_ready(run(params, jnp.asarray(xs), valid))
    reps = []
    for _ in range(3):
        t0 = time.perf_counter()
        jax.block_until_ready(run(params, jnp.asarray(xs), valid))
        reps.append(time.perf_counter() - t0)
    jax_scan_ms = 1e3 * float(np.median(reps)) / len(xs)

    # --- NumPy reference, one stream
    ref = IncrementalKSFA(cfg.input_dim, capacity=cfg.capacity, rank=cfg.rank, num_slow=cfg.num_slow,
                          sigma=float(params.sigma), admit=float(params.admit),
                          noise_floor=float(params.noise_floor))
    rt = []
    for x in xs[:args.ref_frames]:
        t0 = time.perf_counter()
        ref.update(x)
        rt.append(time.perf_counter() - t0)
    ref_ms = 1e3 * float(np.median(rt[1:]))

    print(f"per-frame update, one stream: JAX jit(update) {jax_update_ms:.3f} ms | JAX scan "
          f"{jax_scan_ms:.3f} ms | NumPy reference {ref_ms:.3f} ms  "
          f"(reference / scan = {ref_ms / jax_scan_ms:.1f}x; goal ≤ 1 ms)")
    print(f"online segmenter (Inc-KSFA + start/end decision), a jitted call per frame: "
          f"{seg_update_ms:.3f} ms ({seg_update_ms / jax_update_ms:.2f}x jit(update) alone)")

    # --- a vmapped batch of streams (different seeds and σ)
    b = args.batch
    xb = np.stack([stream(args.frames, seed=i) for i in range(b)])
    pb = ksfa.make_params(sigma=np.linspace(0.02, 0.05, b), admit=np.full(b, float(params.admit)),
                          noise_floor=np.full(b, float(params.noise_floor)), forget=np.ones(b))
    vrun = jax.jit(jax.vmap(functools.partial(ksfa.run, cfg)))
    vb = jnp.ones((b, args.frames), bool)
    jax.block_until_ready(vrun(pb, jnp.asarray(xb), vb))
    reps = []
    for _ in range(3):
        t0 = time.perf_counter()
        jax.block_until_ready(vrun(pb, jnp.asarray(xb), vb))
        reps.append(time.perf_counter() - t0)
    batch_fps = b * args.frames / float(np.median(reps))
    ref_fps = 1e3 / ref_ms  # the reference processes one frame of one stream at a time
    print(f"vmapped batch of {b} streams: JAX {batch_fps:.0f} frames/s | NumPy reference "
          f"{ref_fps:.0f} frames/s (loop over streams) | ratio {batch_fps / ref_fps:.1f}x")


if __name__ == "__main__":
    main()
