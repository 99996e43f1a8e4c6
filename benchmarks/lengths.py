"""Segmenting many streams of different lengths in one process: the cost of a new length.

``streams.segment_stream`` runs Inc-KSFA in padded chunks and decides ζ padded to a multiple of frames
(``boundaries.detect_whole``), so a stream of a length not seen before reuses the compiled programs.
The baseline, measured in the same run, is the unchunked way it was written before: one ``ksfa.run``
and one ``boundaries.detect`` over the whole stream, which compiles both again for every new length.
Both get the same streams (lengths 300, 307, 314, …: each new) and give the same ζ, which is checked.
Medians of the per-stream wall time after the first stream (its compilation excluded), and the growth
of the process's peak memory over the streams.

    python benchmarks/lengths.py [--streams 12]
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def whole(s, opts):
    """The baseline: one unpadded ksfa.run and detect over the whole stream."""
    import jax.numpy as jnp

    from selfimitate_jax import boundaries, ksfa, streams

    x = streams.prepare(s, opts)
    cfg, params = streams.ksfa_settings(opts, x.shape[1])
    valid = jnp.ones((x.shape[0],), bool)
    _, info = ksfa.run(cfg, params, jnp.asarray(x, jnp.float32), valid)
    binfo = boundaries.detect(info.zeta, valid, streams.boundaries_params(s, opts))
    return np.asarray(info.zeta), boundaries.segments_from_info(binfo)[0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--streams", type=int, default=12)
    args = ap.parse_args()
    from selfimitate_jax import streams

    rng = np.random.default_rng(0)
    opts = streams.StreamSegmentOptions()
    data = [np.cumsum(rng.standard_normal((300 + 7 * i, 4)), 0) for i in range(args.streams)]
    made = [streams.Stream(data=d, fps=30.0, channel_names=tuple("abcd"), units=("?",) * 4) for d in data]
    rows = {}
    for name, fn in (("chunked (segment_stream)", lambda s: streams.segment_stream(s, opts)),
                     ("whole (baseline)", lambda s: whole(s, opts))):
        times, out = [], []
        rss0 = None
        for i, s in enumerate(made):
            t = time.perf_counter()
            out.append(fn(s))
            times.append(time.perf_counter() - t)
            if i == 0:
                rss0 = _rss_mb()
        rows[name] = (float(np.median(times[1:])), _rss_mb() - rss0, out)
    (c_t, c_mb, c_out), (w_t, w_mb, w_out) = rows.values()
    for a, b in zip(c_out, w_out):
        np.testing.assert_array_equal(a.zeta, b[0])
        assert a.segments == b[1]
    print(f"{args.streams} streams of new lengths (300 … {300 + 7 * (args.streams - 1)} frames, 4 channels); "
          "median s a stream after the first; peak memory growth after the first (the baseline runs second, "
          "so its growth is over the chunked run's peak)")
    print(f"{'':28s}{'s/stream':>10s}{'MB':>8s}")
    print(f"{'chunked (segment_stream)':28s}{c_t:10.3f}{c_mb:8.0f}")
    print(f"{'whole (baseline)':28s}{w_t:10.3f}{w_mb:8.0f}")
    print(f"ratio (baseline / chunked): {w_t / c_t:.1f}x; the same ζ and segments (checked above)")


if __name__ == "__main__":
    main()
