"""The small SVD inside Inc-KSFA's update (Ψ of eqs. 12–14, (r+1)×(r+1)) on CPU, with the cores idle and
with them busy: JAX's default algorithm beside the QR algorithm that ``ksfa._small_svd`` uses on CPU.
Medians of repeated calls of one jitted SVD; the ratio is default / QR, measured in the same run.

    python benchmarks/svd_load.py [--sizes 33 49 65] [--busy N] [--repeats 200]

``--busy N`` (default: the number of cores) starts N spinning processes for the second half, the way
another job on the machine would load it.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

import numpy as np
from gpu_pipeline import median_time  # benchmarks/ is the script's directory, hence on sys.path


def _spin(stop):
    while not stop.is_set():
        pass


def _table(sizes, repeats):
    import jax
    import jax.numpy as jnp
    from jax import lax

    default = jax.jit(lambda a: jnp.linalg.svd(a, full_matrices=False))
    qr = jax.jit(lambda a: lax.linalg.svd(a, full_matrices=False, algorithm=lax.linalg.SvdAlgorithm.QR))
    rows = []
    for n in sizes:
        x = jnp.asarray(np.random.default_rng(n).standard_normal((n, n)), jnp.float32)
        rows.append((n, *(1e3 * median_time(f, x, repeats=repeats)[0] for f in (default, qr))))
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[33, 49, 65], help="matrix sizes (rank + 1)")
    ap.add_argument("--busy", type=int, default=os.cpu_count() or 2, help="spinning processes, second half")
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    import jax

    print(f"jax {jax.__version__}, {jax.default_backend()}, {os.cpu_count()} cores; float32, medians of "
          f"{args.repeats} calls")
    for label, busy in (("idle", 0), (f"{args.busy} busy processes", args.busy)):
        ctx = mp.get_context("spawn")  # not fork: JAX is multithreaded
        stop = ctx.Event()
        procs = [ctx.Process(target=_spin, args=(stop,), daemon=True) for _ in range(busy)]
        for p in procs:
            p.start()
        try:
            time.sleep(0.5 if busy else 0.0)
            for n, d, q in _table(args.sizes, args.repeats):
                print(f"{label:>18}: {n}x{n}  default {d:8.3f} ms | QR {q:7.3f} ms | default / QR {d / q:6.1f}x")
        finally:
            stop.set()
            for p in procs:
                p.join()


if __name__ == "__main__":
    main()
