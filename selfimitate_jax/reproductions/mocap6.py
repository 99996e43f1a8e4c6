"""Real human motion: online segmentation and the unsupervised action library on CMU mocap6.

For every sequence of ``shared/data/mocap6`` (12 joint angles at 10 fps, per-frame labels of 12
exercises):

- **ours**: Inc-KSFA on the joint-angle stream (:func:`selfimitate_jax.streams.segment_stream`, defaults
  :class:`~selfimitate_jax.streams.StreamSegmentOptions`), then the action library
  (:func:`selfimitate_jax.library.learn_segments`) learns the segments of all sequences in order, one
  shared library; a frame's label is the model of its segment. Two readouts of the segments:
  *hold* (an action lasts until the next detected start: every frame labelled) and *actions only*
  (frames outside a detected action are one extra "no action" label).
- **peers** on the same streams (each channel standardised over all sequences): Gaussian HMMs fitted
  jointly to all sequences with hmmlearn, K = 12 and K chosen by BIC; ruptures KernelCPD per sequence,
  with a BIC-like penalty ``log T`` and, as an oracle reference, with the true number of change points.

Scores: normalised Hamming distance after the best one-to-one label matching (per sequence, and over
all sequences with one matching — the published form), boundary F1 within ±1 frame, labels used.
Writes results/mocap6.csv, results/mocap6.md and results/mocap6_labels.png.
"""

from __future__ import annotations

import csv
import dataclasses
import logging
import math
import time
from pathlib import Path

import numpy as np

from selfimitate_jax.io import atomic_path, progress

NAME = "mocap6"
HELP = "online segmentation + action library on CMU mocap6 (real human motion) vs HMM / KernelCPD peers"

LIBRARY_NUM_MODELS = 32
LIBRARY_CAPACITY = 64
LIBRARY_RHO = 0.85  # the seed's vigilance
LIBRARY_GAMMA_REL = 1.0  # γ = (1.0 × the streams' RMS amplitude in SI units)²
GAMMA_SENSITIVITY = (0.25, 0.5)  # other γ multiples run beside the default (hold readout), reported
HMM_K = 12
HMM_BIC_KS = (4, 8, 12, 16, 20)
HMM_RESTARTS = 3
HMM_BIC_RESTARTS = 2
SEED = 0
MARGIN = 1  # frames (0.1 s at 10 fps)
WIDE_MARGIN = 5  # frames (0.5 s): a second, looser tolerance reported beside the ±1 frame one

METHODS = {
    "ours_hold": "ours: Inc-KSFA + library (hold until next start)",
    "ours_actions": "ours: Inc-KSFA + library (actions only)",
    "ours_smooth": "ours: Inc-KSFA + library (hold), boundary rule on the mean ζ over 1 s",
    "hmm_k12": "hmmlearn GaussianHMM, K = 12",
    "hmm_bic": "hmmlearn GaussianHMM, K by BIC",
    "kcpd_pen": "ruptures KernelCPD, penalty log T",
    "kcpd_oracle": "ruptures KernelCPD, true number of change points (oracle)",
}
SHARED_LABELS = {"ours_hold", "ours_actions", "ours_smooth", "hmm_k12", "hmm_bic"}
SMOOTH_S = 1.0  # one exercise repetition (a jumping jack, a knee raise) lasts about a second

# The BP-AR-HMM papers report their Hamming distances on this data in figures; the stored copies of
# the papers available when this was written gave no numbers (see results/mocap6.md).
PUBLISHED: list[dict] = []


def _library_labels(seqs, parts_per_seq, gamma):
    """Learn every segment of every sequence (in order) into one library; per-frame model labels."""
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library, mocap

    si = [mocap.to_si(s.stream).data for s in seqs]
    segs, owner = [], []
    for i, (x, parts) in enumerate(zip(si, parts_per_seq)):
        for a, b in parts:
            segs.append(x[a:b + 1])
            owner.append(i)
    length = max(len(a) for a in segs)
    dim = si[0].shape[1]
    xs = np.zeros((len(segs), length, dim), np.float32)
    valid = np.zeros((len(segs), length), bool)
    for k, a in enumerate(segs):
        xs[k, :len(a)] = a
        valid[k, :len(a)] = True
    cfg = library.default_config(dim=dim, num_models=LIBRARY_NUM_MODELS, capacity=LIBRARY_CAPACITY)
    params = library.make_params(rho=LIBRARY_RHO, gamma=gamma)
    learn = jax.jit(library.learn_segments, static_argnums=0)
    state, info = learn(cfg, params, jnp.asarray(xs), jnp.asarray(valid))
    models = np.asarray(info.model)
    labels, k = [], 0
    for i, s in enumerate(seqs):
        parts = parts_per_seq[i]
        labels.append(mocap.segments_to_labels(s.stream.num_frames, parts, models[k:k + len(parts)], fill=-1))
        k += len(parts)
    stats = {
        "num_models": int(state.num_models), "num_segments": len(segs),
        "node_overflow_frames": int(np.asarray(info.node_overflow).sum()),
        "model_overflow_segments": int(np.asarray(info.overflow).sum()),
        "threshold": float(library.threshold(cfg, params)),
        "segments_founding": int(np.asarray(info.founded).sum()),
    }
    return labels, stats


def _start_check(seqs, segs, opts):
    """Starts as reported by boundaries.detect against their rising crossings (confirmation frame
    minus min_duration − 1: a start is confirmed after exactly min_duration frames above the low level),
    and the start-point F1 (±MARGIN) of both against the true label changes."""
    from selfimitate_jax import metrics, mocap

    out = {"num_starts": 0, "num_mislocated": 0, "hits_reported": 0, "hits_rising": 0, "num_true": 0}
    for s, g in zip(seqs, segs):
        m = s.stream.frames(opts.min_duration_s)
        reported = np.asarray([a for a, _ in g.segments], np.int64)
        rising = np.asarray([d - (m - 1) for d, _ in g.decided], np.int64)
        cps = mocap.label_change_points(s.labels)
        out["num_starts"] += len(reported)
        out["num_mislocated"] += int(np.sum(reported != rising))
        out["hits_reported"] += metrics.match_points(reported, cps, MARGIN)
        out["hits_rising"] += metrics.match_points(rising, cps, MARGIN)
        out["num_true"] += len(cps)
    n, t = out["num_starts"], out["num_true"]
    out["f1_reported"] = 2 * out["hits_reported"] / (n + t) if n + t else 0.0
    out["f1_rising"] = 2 * out["hits_rising"] / (n + t) if n + t else 0.0
    return out


def _score(seqs, labels_per_seq, shared: bool):
    from selfimitate_jax import mocap

    rows = []
    hits = npred = ntrue = hits_w = 0
    for s, lab in zip(seqs, labels_per_seq):
        h = mocap.hamming(s.labels, lab)
        b = mocap.boundary_f1(s.labels, lab, MARGIN)
        bw = mocap.boundary_f1(s.labels, lab, WIDE_MARGIN)
        hits, npred, ntrue = hits + b.hits, npred + b.num_pred, ntrue + b.num_true
        hits_w = hits_w + bw.hits
        rows.append({"sequence": s.name, "frames": s.stream.num_frames, "hamming": h.distance,
                     "hamming_errors": h.errors, "boundary_f1": b.f1, "boundary_precision": b.precision,
                     "boundary_recall": b.recall, "boundary_f1_wide": bw.f1, "num_true_changes": b.num_true,
                     "num_pred_changes": b.num_pred, "num_labels": h.num_pred_labels,
                     "num_true_labels": h.num_true_labels, "mapping": h.mapping})
    true_all = np.concatenate([s.labels for s in seqs])
    if shared:
        pred_all = np.concatenate(labels_per_seq)
    else:  # labels are per sequence: make them distinct across sequences
        pred_all = np.concatenate([lab + 1000 * i for i, lab in enumerate(labels_per_seq)])
    h = mocap.hamming(true_all, pred_all)
    p = hits / npred if npred else 0.0
    r = hits / ntrue if ntrue else 1.0
    rows.append({"sequence": "all", "frames": len(true_all),
                 "hamming": h.distance if shared else float("nan"),
                 "hamming_errors": h.errors if shared else -1,
                 "boundary_f1": 2 * p * r / (p + r) if p + r > 0 else 0.0, "boundary_precision": p,
                 "boundary_recall": r, "num_true_changes": ntrue, "num_pred_changes": npred,
                 "boundary_f1_wide": 2 * hits_w / (npred + ntrue) if npred + ntrue else 0.0,
                 "num_labels": h.num_pred_labels, "num_true_labels": h.num_true_labels,
                 "mapping": h.mapping if shared else {}})
    return rows


def run(args) -> list[Path]:
    from selfimitate_jax import mocap, streams

    logging.getLogger("hmmlearn").setLevel(logging.ERROR)
    quick = bool(getattr(args, "quick", False))
    folder = mocap.data_dir(getattr(args, "data", None))
    names = mocap.sequence_names(folder)
    seqs = [mocap.load_sequence(folder, n) for n in names]
    opts = streams.StreamSegmentOptions()
    out: Path = args.out
    timings: dict[str, float] = {}
    labels: dict[str, list[np.ndarray]] = {}
    extra: dict[str, dict] = {}
    bar = progress(total=6, desc="mocap6", unit="stage")

    # --- ours: Inc-KSFA per sequence (online), then one library over all sequences in order
    t0 = time.perf_counter()
    segs = [streams.segment_stream(s.stream, opts) for s in seqs]
    timings["Inc-KSFA (all sequences)"] = time.perf_counter() - t0
    extra["starts"] = _start_check(seqs, segs, opts)
    bar.update()
    si_all = np.concatenate([mocap.to_si(s.stream).data for s in seqs]).astype(np.float64)
    rms_si = float(np.sqrt(np.mean(np.var(si_all, axis=0))))
    gamma = (LIBRARY_GAMMA_REL * rms_si) ** 2
    t0 = time.perf_counter()
    hold = [streams.hold_partition(s.stream.num_frames, g.starts) for s, g in zip(seqs, segs)]
    labels["ours_hold"], extra["ours_hold"] = _library_labels(seqs, hold, gamma)
    timings["library, hold readout"] = time.perf_counter() - t0
    bar.update()
    t0 = time.perf_counter()
    acts = [g.segments for g in segs]
    if any(len(a) for a in acts):
        lab, extra["ours_actions"] = _library_labels(seqs, acts, gamma)
        labels["ours_actions"] = lab
    timings["library, actions-only readout"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    opts_smooth = dataclasses.replace(opts, smooth_s=SMOOTH_S)
    segs_smooth = [streams.segment_stream(s.stream, opts_smooth) for s in seqs]
    hold_smooth = [streams.hold_partition(s.stream.num_frames, g.starts) for s, g in zip(seqs, segs_smooth)]
    labels["ours_smooth"], extra["ours_smooth"] = _library_labels(seqs, hold_smooth, gamma)
    extra["starts_smooth"] = _start_check(seqs, segs_smooth, opts_smooth)
    timings["Inc-KSFA + library, 1-s mean ζ variant"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sens = {}
    for rel in ([] if quick else GAMMA_SENSITIVITY):
        lab, info = _library_labels(seqs, hold, (rel * rms_si) ** 2)
        sc = _score(seqs, lab, True)
        sens[rel] = {"joint_h": sc[-1]["hamming"], "mean_seq_h": float(np.mean([r["hamming"] for r in sc[:-1]])),
                     "num_models": info["num_models"]}
    if sens:
        sc = _score(seqs, labels["ours_hold"], True)
        sens[LIBRARY_GAMMA_REL] = {"joint_h": sc[-1]["hamming"],
                                   "mean_seq_h": float(np.mean([r["hamming"] for r in sc[:-1]])),
                                   "num_models": extra["ours_hold"]["num_models"]}
    extra["gamma_sensitivity"] = dict(sorted(sens.items()))
    timings["library, γ sensitivity"] = time.perf_counter() - t0
    bar.update()

    # --- peers
    xs_all = np.concatenate([s.stream.data for s in seqs]).astype(np.float64)
    mean, sd = xs_all.mean(axis=0), xs_all.std(axis=0)
    zs = [(s.stream.data - mean) / np.where(sd > 0, sd, 1.0) for s in seqs]
    restarts = 1 if quick else HMM_RESTARTS
    t0 = time.perf_counter()
    labels["hmm_k12"], extra["hmm_k12"] = mocap.hmm_labels(zs, HMM_K, seed=SEED, restarts=restarts)
    timings["HMM K=12"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ks = HMM_BIC_KS[::2] if quick else HMM_BIC_KS
    labels["hmm_bic"], extra["hmm_bic"] = mocap.bic_hmm_labels(zs, ks, seed=SEED,
                                                               restarts=min(restarts, HMM_BIC_RESTARTS))
    timings["HMM K by BIC"] = time.perf_counter() - t0
    bar.update()
    t0 = time.perf_counter()
    labels["kcpd_pen"], labels["kcpd_oracle"] = [], []
    for s, z in zip(seqs, zs):
        labels["kcpd_pen"].append(mocap.kernel_cpd_labels(z, penalty=mocap.bic_penalty(len(z)))[0])
        n_cp = len(mocap.label_change_points(s.labels))
        labels["kcpd_oracle"].append(mocap.kernel_cpd_labels(z, n_bkps=n_cp)[0])
    timings["KernelCPD (both)"] = time.perf_counter() - t0
    bar.update()
    bar.close()

    scores = {m: _score(seqs, labels[m], m in SHARED_LABELS) for m in METHODS if m in labels}
    csv_path = _write_csv(out / "mocap6.csv", scores)
    png = _plot(out / "mocap6_labels.png", seqs, labels, scores)
    md = _write_md(out / "mocap6.md", seqs, scores, extra, segs, opts, gamma, rms_si, timings, quick)
    for name, sec in timings.items():
        print(f"mocap6: {name}: {sec:.1f} s")
    return [csv_path, md, png]


# ----------------------------------------------------------------------------------------- outputs
_CSV_FIELDS = ["method", "sequence", "frames", "hamming", "hamming_errors", "boundary_f1",
               "boundary_precision", "boundary_recall", "boundary_f1_wide", "num_true_changes", "num_pred_changes",
               "num_labels", "num_true_labels"]


def _write_csv(path: Path, scores) -> Path:
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=_CSV_FIELDS, extrasaction="ignore")
            w.writeheader()
            for method, rows in scores.items():
                for row in rows:
                    w.writerow({**{k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in row.items()},
                                "method": method})
    return path


def _colours(num):
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    return [cmap(i % 20) for i in range(num)]


def _plot(path: Path, seqs, labels, scores) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    methods = [m for m in METHODS if m in labels]
    names = seqs[0].behavior_names
    cols = _colours(len(names))
    grey = (0.85, 0.85, 0.85, 1.0)
    black = (0.2, 0.2, 0.2, 1.0)
    fig, axes = plt.subplots(len(seqs), 1, figsize=(12, 1.0 + 0.42 * (len(methods) + 1) * len(seqs)),
                             squeeze=False)
    for i, (s, ax) in enumerate(zip(seqs, axes[:, 0])):
        strips = [np.asarray([cols[v] for v in s.labels])]
        ylabels = ["truth"]
        for m in methods:
            row = scores[m][i]
            mapping = row["mapping"]  # this sequence's own matching: the one its H uses
            pred = labels[m][i]
            strip = []
            for v in pred:
                t = mapping.get(int(v))
                strip.append(black if v == -1 else (cols[t] if t is not None else grey))
            strips.append(np.asarray(strip))
            ylabels.append(f"{m}  H={row['hamming']:.2f} F1={row['boundary_f1']:.2f}")
        img = np.stack(strips)
        ax.imshow(img, aspect="auto", interpolation="nearest",
                  extent=(0, s.stream.duration_s, len(strips) - 0.5, -0.5))
        ax.set_yticks(range(len(strips)))
        ax.set_yticklabels(ylabels, fontsize=7)
        ax.set_title(f"{s.name}  ({s.stream.num_frames} frames, {s.stream.duration_s:.1f} s)", fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
    axes[-1, 0].set_xlabel("time (s)")
    handles = [Patch(color=cols[k], label=n) for k, n in enumerate(names)]
    handles += [Patch(color=grey, label="unmatched label"), Patch(color=black, label="no action")]
    fig.legend(handles=handles, loc="lower center", ncol=7, fontsize=7, frameon=False)
    fig.suptitle("mocap6: true vs inferred labels (inferred coloured by their per-sequence Hungarian match)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def _summary(scores, seqs) -> list[str]:
    """One line per peer: on how many sequences our hold readout has the lower H / higher F1."""
    ours = scores.get("ours_hold")
    if ours is None:
        return []
    out = []
    n = len(seqs)
    for m, rows in scores.items():
        if m == "ours_hold":
            continue
        better_h = sum(ours[i]["hamming"] < rows[i]["hamming"] for i in range(n))
        better_f = sum(ours[i]["boundary_f1"] > rows[i]["boundary_f1"] for i in range(n))
        joint = ("" if math.isnan(rows[-1]["hamming"]) else
                 f"; joint H {ours[-1]['hamming']:.3f} vs {rows[-1]['hamming']:.3f}")
        out.append(f"- vs `{m}`: lower H on {better_h} of {n} sequences, higher boundary F1 on "
                   f"{better_f} of {n}{joint}; pooled F1 {ours[-1]['boundary_f1']:.3f} vs "
                   f"{rows[-1]['boundary_f1']:.3f}.")
    return out


def _provenance() -> str:
    """The commit this ran from, and whether the stages it uses had uncommitted edits."""
    import subprocess

    from selfimitate_jax.runtime import project_root

    files = ["selfimitate_jax/ksfa.py", "selfimitate_jax/boundaries.py", "selfimitate_jax/library.py",
             "selfimitate_jax/tgarm.py", "selfimitate_jax/hmm.py", "selfimitate_jax/streams.py",
             "selfimitate_jax/mocap.py", "selfimitate_jax/reproductions/mocap6.py"]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=project_root(),
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", *files], cwd=project_root(),
                               capture_output=True, text=True, check=True).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError):
        return "not a git checkout (commit unknown)"
    dirty = [d[3:] for d in dirty if d.strip()]
    return f"commit {head}" + (f", with uncommitted changes in {', '.join(dirty)}" if dirty else
                               ", no uncommitted changes in the stages used")


def _fmt(v, digits=3):
    if isinstance(v, float):
        return "–" if math.isnan(v) else f"{v:.{digits}f}"
    return str(v)


def _write_md(path, seqs, scores, extra, segs, opts, gamma, rms_si, timings, quick) -> Path:
    from selfimitate_jax import boundaries, mocap

    _vb = boundaries.default_params()  # the video defaults, quoted beside the streams' own

    present = sorted({int(v) for s in seqs for v in s.labels})
    names = seqs[0].behavior_names
    lines = [
        "# mocap6: online segmentation of real human motion (CMU exercise routines)",
        "",
        "Produced by `selfimitate reproduce mocap6`" + (" --quick (NOT the committed result)" if quick else "")
        + f"; data: {len(seqs)} sequences of `shared/data/mocap6` "
        f"({', '.join(f'{s.name} ({s.stream.num_frames} frames)' for s in seqs)}), 12 channels at "
        f"{mocap.FPS:g} fps (`{', '.join(mocap.CHANNELS)}`; degrees, root.ty in CMU length units).",
        f"{len(present)} of the {mocap.NUM_BEHAVIORS} behaviours occur in these sequences "
        f"({', '.join(names[k] for k in present)}); the published experiments used six sequences "
        "(13_29, 13_30, 13_31, 14_06, 14_14, 14_20), of which four are here.",
        "",
        "Scores: **H** = normalised Hamming distance after the best one-to-one matching of inferred to true "
        "labels (Hungarian; unmatched frames are errors), per sequence with its own matching, and over all "
        "sequences with one matching (the published form; only for methods whose labels are shared across "
        f"sequences). **F1** = boundary F1 of the label changes within ±{MARGIN} frame "
        f"({MARGIN / mocap.FPS:g} s). **labels** = distinct labels used (true: per sequence 5–8).",
        "",
        "## Results",
        "",
    ]
    methods = list(scores)
    header = "| sequence | " + " | ".join(f"{m} H | {m} F1" for m in methods) + " |"
    lines.append(header)
    lines.append("|" + "---|" * (1 + 2 * len(methods)))
    for i in range(len(seqs) + 1):
        name = scores[methods[0]][i]["sequence"]
        cells = []
        for m in methods:
            r = scores[m][i]
            cells += [_fmt(r["hamming"]), _fmt(r["boundary_f1"])]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", f"Boundary F1 with a looser tolerance, ±{WIDE_MARGIN} frames ({WIDE_MARGIN / mocap.FPS:g} s), "
              "for reading the ±1 frame numbers (not the issue's criterion):", "",
              "| sequence | " + " | ".join(methods) + " |", "|" + "---|" * (1 + len(methods))]
    for i in range(len(seqs) + 1):
        lines.append(f"| {scores[methods[0]][i]['sequence']} | "
                     + " | ".join(_fmt(scores[m][i]["boundary_f1_wide"]) for m in methods) + " |")
    lines += ["", "Labels used (per sequence; `all`: over all sequences) against the true number:", "",
              "| sequence | true | " + " | ".join(methods) + " |",
              "|" + "---|" * (2 + len(methods))]
    for i in range(len(seqs) + 1):
        r0 = scores[methods[0]][i]
        lines.append(f"| {r0['sequence']} | {r0['num_true_labels']} | "
                     + " | ".join(str(scores[m][i]["num_labels"]) for m in methods) + " |")
    lines += ["", "Methods:", ""]
    lines += [f"- `{m}`: {METHODS[m]}" for m in methods]
    lib = extra.get("ours_hold", {})
    lines += [
        "",
        "Primitives found by our library (hold readout): "
        f"**{lib.get('num_models')}** models from {lib.get('num_segments')} segments, against the 12 "
        f"behaviours of the data set ({len(present)} present here); "
        f"{lib.get('node_overflow_frames')} frames not learned because a model's 64-node map was full, "
        f"{lib.get('model_overflow_segments')} segments lost to a full bank.",
    ]
    if "ours_actions" in extra:
        la = extra["ours_actions"]
        lines.append(f"Actions-only readout: {la['num_models']} models from {la['num_segments']} segments.")
    st = extra.get("starts", {})
    if st:
        lines += ["", f"Detected starts: {st['num_starts']} over all sequences (true label changes: "
                  f"{st['num_true']}); start-point F1 at ±{MARGIN} frame {st['f1_reported']:.3f}. "
                  f"{st['num_mislocated']} of them are reported by `boundaries.detect` at a frame other than "
                  f"their rising crossing (confirmation frame − (min duration − 1)): its onset rule traces a "
                  f"start back over the preceding frames whose ζ stays above a multiple of the stillness "
                  f"noise ν, and a stream that never stands still has no stillness to calibrate ν, so starts "
                  f"walk back towards the previous action's end. At the rising crossings the start-point F1 "
                  f"would be {st['f1_rising']:.3f}. The table uses the starts as `boundaries.detect` reports "
                  f"them (its defaults, not changed for this data)."]
    if "ours_smooth" in extra:
        sm, st2 = extra["ours_smooth"], extra.get("starts_smooth", {})
        lines += ["", f"Variant `ours_smooth` (one of the remedies below, tried once, with the window set "
                  f"to one repetition, {SMOOTH_S:g} s, before it was scored): {sm['num_models']} models from "
                  f"{sm['num_segments']} segments; {st2.get('num_starts')} starts, start-point F1 at "
                  f"±{MARGIN} frame {st2.get('f1_reported', float('nan')):.3f} as reported, "
                  f"{st2.get('f1_rising', float('nan')):.3f} at the rising crossings."]
    bic = extra.get("hmm_bic", {})
    bic_by_k = bic.get("bic_by_k", {})
    lines += [f"HMM by BIC chose K = {bic.get('k')} (BIC by K: "
              + ", ".join(f"{k}: {v:.0f}" for k, v in bic_by_k.items()) + ")"
              + ("; BIC was still falling at the largest K tried" if bic_by_k and bic.get("k") == max(bic_by_k)
                 else "") + ". Failed EM runs by K: "
              + ", ".join(f"{k}: {v}" for k, v in bic.get("failed_restarts_by_k", {}).items()) + ".", ""]

    lines += [
        "## Published figures",
        "",
        "The BP-AR-HMM papers on this data (Fox, Sudderth, Jordan & Willsky, NIPS 2009, \"Sharing features "
        "among dynamical systems with beta processes\"; Hughes, Fox & Sudderth, NIPS 2012, \"Effective "
        "split-merge Monte Carlo methods for nonparametric models of sequential data\"; Fox, Hughes, Sudderth "
        "& Jordan, Ann. Appl. Stat. 8(3):1281–1313, 2014) score segmentations by exactly this normalised "
        "Hamming distance, jointly over the six sequences. Their values are drawn in figures (Hamming "
        "distance against sampler iterations / run time); the stored copies of these papers that could be "
        "searched while writing this (papers.nips.cc metadata, arXiv 1111.4226 and 1308.4747 mirrors, the "
        "michaelchughes/NPBayesHMM repository and its README) gave no numeric value we could quote, so "
        "**no published number is entered in the table**. The authors' own plotting scripts in that "
        "repository confirm that the values exist only as curves: "
        "`code/experiments/Mocap6/MakePlot_HamDistVsK_CompareModels.m` draws Gaussian-mixture and HMM "
        "baselines (25 trials each, K = 2…20 states, raw and first-differenced data) against the BP-HMM's "
        "best-log-probability sample as a flat line, on a Hamming-distance axis from 0.15 to 0.75 with a "
        "marker at K = 12; `MakePlots_Mocap6_Anneal_Final.m` draws Hamming distance against CPU time "
        "(hours) for 25 chains of each split-merge sampler on an axis from 0.1 to 0.6. Axis ranges are not "
        "results, so they are not entered either. The papers are also on six sequences, not these four, "
        "so even a quoted value would not be a like-for-like comparison; reading the values off the "
        "published figures (the papers' PDFs are not stored as text here) is what would close this.",
        "",
        "## Defaults (chosen once for all sequences; no per-sequence tuning)",
        "",
        f"- Inc-KSFA input: each sequence divided by its RMS amplitude (one scalar; channels keep their "
        f"relative sizes), then {opts.lags} frames {opts.lag_step_s:g} s apart stacked (causal time-delay "
        f"embedding, {12 * opts.lags}-D vectors). RBF width σ = {opts.sigma:g} (× the RMS amplitude), "
        f"admission coherence {opts.admit:g}, dictionary {opts.capacity} atoms, whitening rank {opts.rank}, "
        f"{opts.num_slow} slow features, no forgetting (λ = {opts.forget:g}, the seed's equal weighting).",
        f"- Boundary rule (`boundaries.detect`): τ = {opts.tau:g}, hysteresis {opts.hysteresis:g}, noise gate "
        f"{opts.noise_gate:g}, onset gate {opts.onset_gate:g} (pinned in `streams.StreamSegmentOptions`, "
        f"not taken from the video defaults, which are calibrated on rendered frames); minimum duration "
        f"{opts.min_duration_s:g} s and minimum gap {opts.min_gap_s:g} s, "
        f"converted at 10 fps to {seqs[0].stream.frames(opts.min_duration_s)} and "
        f"{seqs[0].stream.frames(opts.min_gap_s)} frames (exercises last seconds; the video defaults are "
        f"{int(_vb.min_duration)} and {int(_vb.min_gap)} frames at 30 fps).",
        f"- Library: joint angles in radians and root.ty in metres (`mocap.to_si`); ρ = {LIBRARY_RHO:g} (the "
        f"seed's), γ = (RMS amplitude)² = ({rms_si:.3f})² = {gamma:.4f} (rad²), {LIBRARY_NUM_MODELS} model "
        f"slots of {LIBRARY_CAPACITY} nodes, segments of all sequences learned in the order "
        f"{', '.join(s.name for s in seqs)}, one shared library.",
        f"- Peers: channels standardised over all sequences. HMMs: diagonal Gaussians, {HMM_RESTARTS} EM "
        f"restarts for K = 12 and {HMM_BIC_RESTARTS} for each K of the BIC search (seeds {SEED}…), best "
        f"likelihood kept; fitted jointly to all sequences (shared states, as our shared library); BIC over "
        f"K ∈ {{{', '.join(map(str, HMM_BIC_KS))}}}. KernelCPD: RBF kernel "
        "(median-heuristic width), minimum segment 2 frames, penalty log T per change point; the oracle "
        "variant is given the true number of change points, which no unsupervised method knows.",
        "",
        "How these were picked (stated so the numbers can be judged): σ, the embedding, the durations and the "
        "library's γ were set from the stream's scale and the exercise time scale before scoring; γ was then "
        "compared at 0.25, 0.5 and 1.0 × the RMS amplitude on these same four sequences (this run repeats "
        "that comparison: table below) and 1.0 kept. A look at the ζ detector alone "
        "over 36 settings (lags 1/3, σ 0.5/1, λ 1/0.98/0.95, τ 2/4/8; an earlier version of the boundary "
        "rule, without onset trace-back, so starts at their rising crossings) gave start-point F1 at ±1 "
        "frame of 0.00–0.21 over all sequences; the committed setting (0.14) is not the best of them. There is no "
        "held-out set: all four sequences are both development and test data.",
        "",
    ]
    gs = extra.get("gamma_sensitivity", {})
    if gs:
        lines += ["| γ / (RMS amplitude)² | joint H | mean per-sequence H | models |", "|---|---|---|---|"]
        lines += [f"| {rel:g}² | {v['joint_h']:.3f} | {v['mean_seq_h']:.3f} | {v['num_models']} |"
                  for rel, v in gs.items()]
        lines.append("")
    lines += [
        "## Where ours stands",
        "",
    ]
    lines += _summary(scores, seqs)
    lines += [
        "",
        "## Why ours is worse, and what would close it",
        "",
        "- **ζ marks motion onsets, not changes of exercise.** Inc-KSFA's ratio ζ = δ/μ is large when the "
        "slow features change fast relative to their past average: in the seed's setting an action starts "
        "after stillness. An exercise routine never stops moving; within a jumping jack or a jog ζ spikes "
        "every repetition (its 90th percentile is several times τ), and a change from one exercise to the "
        "next is not a larger change per frame than a repetition. So detected starts are scattered "
        "(boundary F1 at ±1 frame is near the level of randomly placed changes) and the hold readout's "
        "per-sequence H is mostly the error of a coarse partition: with no repeated exercise inside a "
        "sequence, any partition into long pieces scores a moderate per-sequence H. The boundary rule's "
        "noise reference and onset trace-back assume stillness between actions too (see the detected-starts "
        "note above).",
        "- **The library does not recognise an exercise across performances.** A segment joins a model only "
        "if its per-frame likelihood clears the (ρ, γ) threshold; models learned from one segment of one "
        "person rarely explain another segment of the same exercise, so nearly every segment founds a new "
        "model (see the count above): many more primitives than behaviours, and the joint H (one matching "
        "over all sequences) is far above the per-sequence H.",
        "- **What would close it:** (1) a change statistic on the *distribution* of the slow features "
        "rather than on one frame's change: ζ averaged over one repetition is the `ours_smooth` row "
        "(a first step: see its F1 and joint H against `ours_hold`); a kernel two-sample statistic "
        "between the last and the previous few seconds of the same features is the fuller form, and is "
        "what KernelCPD exploits offline; (2) frame-level decoding with the learned library (the per-frame most likely "
        "model over a short window, an online HMM over models) instead of one label per ζ-segment; "
        "(3) a library threshold learned from the spread of within-model scores rather than the fresh-node "
        "vigilance boundary; (4) autoregressive emissions, as in BP-AR-HMM, which model the repetitive "
        "dynamics that Gaussian nodes over poses only tile.",
        "",
        "## Run time (this run, CPU)",
        "",
    ]
    lines += [f"- {k}: {v:.1f} s" for k, v in timings.items()]
    lines += ["", f"Code: {_provenance()}."]
    lines += ["", "Figure: `mocap6_labels.png` (true and inferred labels of every sequence; inferred labels "
              "take the colour of the true label they were matched to in that sequence's own matching, grey "
              "when unmatched, dark for \"no action\" frames of the actions-only readout).", ""]
    with atomic_path(path) as tmp:
        Path(tmp).write_text("\n".join(lines))
    return path
