"""Tables and figures of the baseline comparison: the paper's Table 4, its Fig. 9, a robustness table.

All numbers come from :func:`selfimitate_jax.baselines.evaluate.evaluate` (one metric function for every
method) on the standard simulated episodes; the paper's own numbers are printed beside ours, never mixed
into them.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from selfimitate_jax.io import atomic_path, write_text

# Paper Table 4: label -> (OF start, OF end, Inc-KSFA start, Inc-KSFA end), %.
PAPER_TABLE4 = {
    "LAL180": (98.708, 100, 99.510, 98.956), "LAR180": (69.298, 100, 90.161, 98.372),
    "BAL90": (91.250, 95.152, 99.871, 100), "BAR90": (86.103, 94.215, 100, 99.711),
    "RAL90": (95.647, 88.051, 99.901, 100), "RAR90": (82.558, 94.421, 99.595, 99.454),
    "BAL180": (98.569, 82.868, 99.888, 98.837), "BAR180": (79.202, 99.843, 99.715, 99.832),
    "LKE": (62.638, 77.081, 99.549, 98.281), "RKE": (98.089, 35.661, 99.440, 97.524),
    "LAL90": (99.956, 98.765, 99.515, 99.905), "LAR90": (70.080, 97.198, 99.798, 98.508),
    "BOU": (100, 48.671, 97.842, 99.990), "BOD": (68.266, 100, 99.520, 98.374),
    "RAL180": (95.672, 80.842, 99.671, 99.356), "RAR180": (80.442, 85.035, 99.472, 99.671),
}

ALL_METHODS = ("inc_ksfa", "optical_flow", "joints", "kernelcpd", "kernelcpd_pen", "clasp",
               "clasp_stream")
METHOD_TITLES = {
    "inc_ksfa": "Inc-KSFA (ours, defaults)", "optical_flow": "Optical flow [12]",
    "joints": "Joint velocities (Fig. 9)", "kernelcpd": "KernelCPD rbf, oracle #CP",
    "kernelcpd_pen": "KernelCPD rbf, pen = 3 log T", "clasp": "ClaSP (offline)",
    "clasp_stream": "ClaSP (streaming)",
}


def _f(x, nd=1):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{nd}f}"


def _write_csv(path: Path, header, rows) -> Path:
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            for r in rows:
                w.writerow(["" if isinstance(v, float) and math.isnan(v) else
                            (f"{v:.3f}" if isinstance(v, float) else v) for v in r])
    return path


def settings_block(methods) -> str:
    from selfimitate_jax.baselines import make

    lines = []
    for m in methods:
        seg = make(m)
        s = seg.describe() if hasattr(seg, "describe") else seg.settings
        lines.append(f"- **{METHOD_TITLES.get(m, m)}** (`{m}`): " +
                     ", ".join(f"{k}={v}" for k, v in s.items()))
    return "\n".join(lines)


def _action_facts(runs, label):
    """Per episode: (speed, L, signed start error, signed end error, pieces) for ``label``; None if
    missed. Signed error = detected − true (frames): > 0 is late, < 0 early."""
    out = []
    for ep, rec, sc in runs:
        idx = [i for i, lab in enumerate(ep.labels) if str(lab) == label]
        if not idx:
            continue
        i = idx[0]
        s, e = int(ep.starts[i]), int(ep.ends[i])
        segs = np.asarray(rec["segments"], dtype=np.int64).reshape(-1, 2)
        pieces = int(np.sum((segs[:, 0] <= e) & (segs[:, 1] >= s))) if len(segs) else 0
        j = int(sc.matched[i])
        if j < 0:
            out.append((ep.spec.speed, e - s + 1, None, None, pieces))
        else:
            out.append((ep.spec.speed, e - s + 1, int(segs[j, 0]) - s, int(segs[j, 1]) - e, pieces))
    return out


def _diagnose(runs, label) -> str:
    """Per speed: how the method fared on ``label`` (signed errors in frames, fragments, misses)."""
    parts = []
    for speed, length, es, ee, pieces in _action_facts(runs, label):
        if es is None:
            parts.append(f"{speed:g}: missed")
        else:
            parts.append(f"{speed:g}: {es:+d}/{ee:+d} (L={length}"
                         + (f", {pieces} pieces" if pieces > 1 else "") + ")")
    return "; ".join(parts)


def _cause(runs, label, which: int) -> str:
    """Why a boundary (0 start, 1 end) scores low: the speed that costs most, and what happened there."""
    worst = None
    for speed, length, es, ee, pieces in _action_facts(runs, label):
        err = None if es is None else (es, ee)[which]
        loss = 100.0 if err is None else 100.0 * min(1.0, abs(err) / length)
        if worst is None or loss > worst[0]:
            worst = (loss, speed, err, pieces)
    loss, speed, err, pieces = worst
    word = ("start", "end")[which]
    if err is None:
        return f"missed at {speed:g} rad/s"
    if abs(err) <= 3:
        return "within ±3 frames at every speed (OF closer by a frame or two)"
    if pieces > 1:
        side = ("starts late" if err > 0 else "starts early") if which == 0 else \
            ("ends late" if err > 0 else "ends early")
        return (f"split into {pieces} pieces at {speed:g} rad/s; the piece matched to the action "
                f"{side} by {abs(err)} frames")
    return f"{word} {'late' if err > 0 else 'early'} by {abs(err)} frames at {speed:g} rad/s"


def table4(results, out: Path, methods) -> list[Path]:
    """results/table4.csv and .md (paper Table 4, beside ours; F1 and latency of every method)."""
    from selfimitate_jax.baselines.evaluate import per_action, summarize

    of, ks = per_action(results[("optical_flow", "clean")]), per_action(results[("inc_ksfa", "clean")])
    rows, md_rows, worse = [], [], []
    for label, paper in PAPER_TABLE4.items():
        o, k = of[label], ks[label]
        ge = k[0] >= o[0] and k[1] >= o[1]
        rows.append([label, o[0], o[1], k[0], k[1], *map(float, paper), int(ge)])
        md_rows.append(f"| {label} | {_f(o[0])} | {_f(o[1])} | {_f(k[0])} | {_f(k[1])} | "
                       f"{paper[0]:.3f} | {paper[1]:.3f} | {paper[2]:.3f} | {paper[3]:.3f} | "
                       f"{'yes' if ge else '**no**'} |")
        for which, name in ((0, "start"), (1, "end")):
            if k[which] < o[which]:
                worse.append(f"| {label} | {name} | {_f(k[which])} < {_f(o[which])} | "
                             f"{_cause(results[('inc_ksfa', 'clean')], label, which)} | "
                             f"{_diagnose(results[('inc_ksfa', 'clean')], label)} | "
                             f"{_diagnose(results[('optical_flow', 'clean')], label)} |")
    header = ["label", "of_start", "of_end", "ksfa_start", "ksfa_end", "paper_of_start",
              "paper_of_end", "paper_ksfa_start", "paper_ksfa_end", "ksfa_ge_of"]
    csv_path = _write_csv(out / "table4.csv", header, rows)

    mean = lambda d, j: float(np.mean([d[lab][j] for lab in PAPER_TABLE4]))  # noqa: E731
    paper_mean = [float(np.mean([v[j] for v in PAPER_TABLE4.values()])) for j in range(4)]
    summary = []
    for m in methods:
        s = summarize(results[(m, "clean")])
        summary.append(f"| {METHOD_TITLES.get(m, m)} | {_f(s['acc_start'])} | {_f(s['acc_end'])} | "
                       f"{_f(s['err_start'])} | {_f(s['err_end'])} | {_f(s['f1'], 3)} | "
                       f"{_f(s['precision'], 3)} | {_f(s['recall'], 3)} | {_f(s['latency'])} | "
                       f"{s['num_pred']}/{s['num_true']} | {_f(s['seconds'])} |")
    num_ge = sum(r[-1] for r in rows)
    num_ge_start = sum(r[3] >= r[1] for r in rows)
    num_ge_end = sum(r[4] >= r[2] for r in rows)
    md = f"""# Table 4: optical flow [12] vs Inc-KSFA, per action (segmentation accuracy, %)

`selfimitate reproduce table4`. Ours: the three clean fixed-interval episodes of all 30 actions (seed 0,
1.0 / 2.5 / 4.0 rad/s), each action's accuracy averaged over the three speeds; the paper's numbers
(its Table 4, measured on other data) beside them. Accuracy of a boundary = 100·max(0, 1 − |b̂ − b|/L)
with L the action's length in frames, 0 when no detected segment overlaps the action
(`selfimitate_jax.metrics.score_segments`, the same code for every method).

| action | OF start | OF end | Inc-KSFA start | Inc-KSFA end | paper OF start | paper OF end | paper Inc-KSFA start | paper Inc-KSFA end | Inc-KSFA ≥ OF |
|---|---|---|---|---|---|---|---|---|---|
{chr(10).join(md_rows)}
| **mean of the 16** | {_f(mean(of, 0))} | {_f(mean(of, 1))} | {_f(mean(ks, 0))} | {_f(mean(ks, 1))} | {paper_mean[0]:.3f} | {paper_mean[1]:.3f} | {paper_mean[2]:.3f} | {paper_mean[3]:.3f} | {num_ge}/16 |

Inc-KSFA ≥ optical flow on both boundaries for {num_ge} of the 16 actions; on the start for
{num_ge_start}/16, on the end for {num_ge_end}/16.

## Where Inc-KSFA is below optical flow, and why

Per speed (rad/s): signed start/end error of the matched segment in frames (detected − true: + late,
− early), L the action's length, "pieces" when several detected segments overlap the action
(fragmentation: the action is scored on the piece that overlaps it most), "missed" when none does.
"Cause" names the speed that costs the most accuracy and what happened there.

| action | boundary | Inc-KSFA vs OF (%) | cause (Inc-KSFA) | Inc-KSFA per speed | optical flow per speed |
|---|---|---|---|---|---|
{chr(10).join(worse) if worse else '| — | — | — | — | — | — |'}

## Every method on the same episodes (all 30 actions, clean, fixed interval, 3 speeds)

Accuracy as above (mean over actions and episodes); |err| = mean |b̂ − b| over matched actions (frames);
F1 / precision / recall of change points within ±3 frames; latency = mean frames from a true start to
the frame at which the online method declared the matched start (— for offline methods); s = wall time
of the three runs on a 2-core CPU shared with other jobs (indicative only: the same run took 2–40× longer under load).

| method | start acc | end acc | start |err| | end |err| | F1@±3 | precision | recall | latency | detected/true | s |
|---|---|---|---|---|---|---|---|---|---|---|
{chr(10).join(summary)}

## Settings (fixed once)

The baselines' and peers' settings were chosen on the synthetic moving square and a two-action
development episode, never on these episodes; Inc-KSFA's defaults are its owner's, calibrated on the
2.5 rad/s episodes with noise (results/segmentation_calibration.md), and used here unchanged. Negative latency (streaming
ClaSP) means the matched segment was declared before the action began: it started much earlier and
spans several actions.

{settings_block(methods)}
"""
    md_path = write_text(out / "table4.md", md)
    return [csv_path, md_path]


def robustness(results, out: Path, methods, conditions) -> list[Path]:
    """results/robustness.csv and .md: every method under every condition."""
    from selfimitate_jax.baselines.evaluate import NOISE_STD, LIGHT_GAIN, LIGHT_OFFSET, summarize

    header = ["condition", "method", "acc_start", "acc_end", "err_start", "err_end", "f1", "precision",
              "recall", "latency", "num_pred", "num_true", "seconds"]
    rows, md_rows = [], []
    pivot = {}
    for c in conditions:
        for m in methods:
            if (m, c) not in results:
                continue
            s = summarize(results[(m, c)])
            pivot[(m, c)] = s
            rows.append([c, m, s["acc_start"], s["acc_end"], s["err_start"], s["err_end"], s["f1"],
                         s["precision"], s["recall"], s["latency"], s["num_pred"], s["num_true"],
                         s["seconds"]])
            md_rows.append(f"| {c} | {METHOD_TITLES.get(m, m)} | {_f(s['acc_start'])} | "
                           f"{_f(s['acc_end'])} | {_f(s['err_start'])} | {_f(s['err_end'])} | "
                           f"{_f(s['f1'], 3)} | {_f(s['latency'])} | {s['num_pred']}/{s['num_true']} |")
    csv_path = _write_csv(out / "robustness.csv", header, rows)

    def grid(key, nd):
        head = "| method | " + " | ".join(conditions) + " |\n|---|" + "---|" * len(conditions)
        body = []
        for m in methods:
            cells = []
            for c in conditions:
                s = pivot.get((m, c))
                v = None if s is None else (0.5 * (s["acc_start"] + s["acc_end"]) if key == "acc"
                                            else s[key])
                cells.append(_f(v, nd))
            body.append(f"| {METHOD_TITLES.get(m, m)} | " + " | ".join(cells) + " |")
        return head + "\n" + "\n".join(body)

    md = f"""# Robustness: every segmenter under every condition

`selfimitate reproduce robustness`. Episodes: the standard simulated episodes (all 30 actions of
Table 3, seed 0). Conditions (on the frames; joint angles are always the recorded ones):

- **clean**: the fixed-interval episodes at 1.0, 2.5 and 4.0 rad/s;
- **noise**: the same with Gaussian sensor noise σ = {NOISE_STD} (`sim.add_sensor_noise`, seed 0);
- **lighting**: the same with a global lighting change — the simulator has no lighting control, so
  from the middle of the pause nearest the episode's middle on, each frame is clip({LIGHT_GAIN}·f + {LIGHT_OFFSET:g})
  (a gain and offset step during stillness, never at a boundary);
- **speed_1.0 / speed_2.5 / speed_4.0**: each clean fixed-interval episode alone;
- **fluid**: the fluid-group episodes (no pause between actions) at the three speeds, clean.

Scores from `selfimitate_jax.metrics.score_segments` for every method (means over episodes). The
joint-velocity segmenter reads the recorded joint angles, not the frames: noise and lighting do not
reach it, so its clean, noise and lighting columns are the same runs' scores. The baselines' and peers'
settings were fixed on the synthetic moving square and a two-action development episode; Inc-KSFA's
defaults are its owner's, calibrated on the 2.5 rad/s episodes with noise (results/segmentation_calibration.md). A
negative latency (streaming ClaSP) means the matched segment was declared before the action began: it
started much earlier and spans several actions.

## Mean segmentation accuracy, (start + end) / 2, %

{grid("acc", 1)}

## Boundary F1 within ±3 frames

{grid("f1", 3)}

## Detection latency (frames from the true start to the online decision; — for offline methods)

{grid("latency", 1)}

## All numbers

| condition | method | start acc | end acc | start |err| | end |err| | F1@±3 | latency | detected/true |
|---|---|---|---|---|---|---|---|---|
{chr(10).join(md_rows)}

## Settings

{settings_block(methods)}
"""
    md_path = write_text(out / "robustness.md", md)
    return [csv_path, md_path]


def fig9(results, out: Path) -> list[Path]:
    """results/fig9_segmentation_accuracy.png (+ .csv): joints vs Inc-KSFA per action, as Fig. 9."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from selfimitate_jax.baselines.evaluate import per_action

    jo, ks = per_action(results[("joints", "clean")]), per_action(results[("inc_ksfa", "clean")])
    ep0 = results[("inc_ksfa", "clean")][0][0]
    labels = [str(lab) for lab in ep0.labels]
    j = np.array([0.5 * (jo[lab][0] + jo[lab][1]) for lab in labels])
    k = np.array([0.5 * (ks[lab][0] + ks[lab][1]) for lab in labels])
    csv_path = _write_csv(out / "fig9_segmentation_accuracy.csv",
                          ["label", "joints_acc", "ksfa_acc", "joints_start", "joints_end", "ksfa_start",
                           "ksfa_end"],
                          [[lab, float(a), float(b), *map(float, jo[lab]), *map(float, ks[lab])]
                           for lab, a, b in zip(labels, j, k)])
    fig, ax = plt.subplots(figsize=(13, 4.6))
    x = np.arange(len(labels))
    ax.bar(x - 0.2, j, 0.4, label=f"joint velocities (mean {j.mean():.1f}%)", color="#888888")
    ax.bar(x + 0.2, k, 0.4, label=f"Inc-KSFA (mean {k.mean():.1f}%)", color="#1f77b4")
    ax.set_xticks(x, labels, rotation=70, fontsize=8)
    ax.set_ylabel("segmentation accuracy, (start + end) / 2  [%]")
    ax.set_ylim(0, 105)
    ax.set_xlim(-0.7, len(labels) - 0.3)
    ax.set_title("Fig. 9: joints-based segmentation vs Inc-KSFA (clean fixed-interval episodes, "
                 "mean over 1.0 / 2.5 / 4.0 rad/s)", fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.28), ncol=2, fontsize=8, frameon=False)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    png = out / "fig9_segmentation_accuracy.png"
    with atomic_path(png) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return [png, csv_path]
