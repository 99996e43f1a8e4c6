"""Fig. 8: the significance ratio ζ of Inc-KSFA against frames, the threshold τ and the ground truth.

One simulated episode (the 30 actions at 2.5 rad/s, fixed interval, sensor noise σ = 0.01, seed 0),
segmented with the defaults. ζ (log scale), the τ line, the noise-referenced level actually used, the
detected actions shaded, the ground-truth starts/ends dotted — as the paper's Fig. 8.

Writes results/fig8_significance_ratio.png.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "fig8"
HELP = "significance ratio ζ vs frames with τ and the ground truth (paper Fig. 8)"


def run(args) -> list[Path]:
    import jax.numpy as jnp
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from selfimitate_jax import boundaries
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import atomic_path
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    quick = bool(getattr(args, "quick", False))
    ep = simulate(EpisodeSpec(ACTION_LABELS, 2.5, "fixed", noise=0.01, seed=0))
    frames = ep.frames[:400] if quick else ep.frames  # --quick: the first actions only
    res = segment_frames(frames)
    zeta = np.asarray(res["zeta"])
    bp = boundaries.default_params()
    binfo = boundaries.detect(jnp.asarray(zeta), jnp.ones(len(zeta), bool), bp, jnp.asarray(res["turn"]),
                           jnp.asarray(res["energy"]))
    level = np.asarray(binfo.level)

    rows = 3 if not quick else 1
    num = len(zeta)
    fig, axes = plt.subplots(rows, 1, figsize=(16, 3.2 * rows), squeeze=False)
    floor = 1e-4
    for k, ax in enumerate(axes[:, 0]):
        a, b = k * num // rows, (k + 1) * num // rows
        t = np.arange(a, b)
        ax.semilogy(t, np.maximum(zeta[a:b], floor), lw=0.8, color="C0", label="ζ (Eq. 18)")
        ax.axhline(float(bp.tau), color="C3", lw=1.0, label=f"τ = {float(bp.tau):g}")
        ax.semilogy(t, np.maximum(level[a:b], floor), lw=0.8, color="C3", ls="--",
                    label="level max(τ, gate·ν)")
        for s, e in res["segments"]:
            if e >= a and s < b:
                ax.axvspan(max(s, a), min(e, b - 1), color="C1", alpha=0.25, lw=0)
        for s, e, lab in zip(ep.starts, ep.ends, ep.labels):
            if a <= s < b:
                ax.axvline(s, color="k", ls=":", lw=0.9)
                ax.text(s, 3e3, str(lab), fontsize=7, rotation=90, va="top")
            if a <= e < b:
                ax.axvline(e, color="k", ls=":", lw=0.9)
        ax.set_xlim(a, b)
        ax.set_ylim(floor, 1e4)
        ax.set_ylabel("significance ratio ζ")
    # above the first panel, clear of the actions' labels in it
    axes[0, 0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, ncol=3, frameon=False)
    axes[-1, 0].set_xlabel("frame (30 fps)")
    fig.suptitle("Inc-KSFA significance ratio — shaded: detected actions; dotted: ground truth "
                 "(2.5 rad/s, fixed interval, noise σ = 0.01)")
    fig.tight_layout()
    path = Path(args.out) / "fig8_significance_ratio.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return [path]
