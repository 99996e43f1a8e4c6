"""Stage 2 of the segmentation calibration: where a start is reported, chosen with the rest of the rule.

Stage 1 (``segmentation_calibration``) chose Inc-KSFA's setting and a decision point with every start
where its trace-back ends. On Table 3's episodes those starts were late: after a pause the signed start
error (detected − true) was +1 or +2 frames for 59 of the 90 fixed-group actions and ≤ 0 for 10. The
ground truth is the first frame of *commanded* motion, on a 0.25 s raised-cosine ramp: at that frame
the command has moved ≈ 10⁻⁴ rad, and only 10–20 % of the starts change the picture more than the
servo sway of the pause (results/table3.md, "The first frames of motion"), so the frames that show the
motion begin one to three frames later, and the trace-back, which follows ζ down to the onset level
``onset_gate · ν``, cannot go below the noise. ``BoundaryParams.start_lead`` reports a start after a
pause that many frames before the traced-back one (a shared boundary between fluid actions stays at
its frame of least ζ): a prior on how long the opening of a ramp stays hidden, which the calibration
chooses together with how far the trace-back goes (the onset gate) and the rest of the rule.

For stage 1's Inc-KSFA setting (the package's), ζ of the calibration series (stage 1's six: 2.5 rad/s,
both groups, noise seeds 0, 3, 4) once; every point of :data:`GRID` (stage 1's decision grid with the
onset gate widened to 1–3 and the start lead 0–5) scored as stage 1 scores, (start % + end %)/200 +
F1@±3. The choice follows stage 1's rule: the package defaults stay unless a point beats them on the
calibration series by more than ``segmentation_calibration.REOPEN_MARGIN``, and, since stage 3 added the
reversal cue to the package's rule, by more than that with the cue too
(``segmentation_calibration.reopens``, which stage 1's re-runs ask too). Like stage 1, this stage
decides with the reversal cue off (``segmentation_calibration.BEFORE_CUE``): stage 3
(``reversal_calibration``) chose its threshold on this stage's choice. Held out (never used to
choose): stage 1's four sets, the choice against stage 1's decision point.

What the choice gains is mostly F1 and ends: more starts fall within a frame of the truth, but its min
gap 2 bridges a one-frame dip of ζ, which between two fast fluid actions is their boundary, so a few of
them merge and the later one is missed; on three of the held-out sets that lowers the mean start
accuracy (results/table3.md, "How the one setting was chosen", has the counts).

Re-run after ``segmentation_calibration`` (whose rows keep every start at its trace-back, start lead 0).
Writes results/start_calibration.csv (the best point for each onset gate × start lead) and
results/start_calibration.md. About 15 minutes on 2 CPU cores (the episodes are cached).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

NAME = "start_calibration"
HELP = "how the start rule (onset gate, start lead) was chosen with the decision rule (stage 2)"

#: The decision grid: stage 1's with the onset gate widened and the start lead as an axis. The choice
#: (start lead 3, onset gate 3, hysteresis 0.7) sits inside the lead axis and on the upper edges of the
#: onset gate and the hysteresis; beyond them (hysteresis 0.5 / 0.7 / 0.85 × onset gate 3 / 4 / 6 ×
#: start lead 2 / 3 / 4 × stage 1's other axes, 11,664 points, on the AVX-512 host) the best point
#: stayed this one, 1.8924, against 1.8919 (hysteresis 0.85: 1.8918), 1.8902 (onset gate 4), 1.8848 (6),
#: 1.8886 (lead 4). On Table 3's host the same points, without the cue: the best stays inside the grid
#: (its neighbour τ 0.2, hysteresis 0.5, join gap 16, 1.8972, the "Chosen" line), beyond it hysteresis
#: 0.85 1.8861, onset gate 4 1.8944, 6 1.8843, lead 4 1.8934; with the cue the defaults score 1.8971,
#: the best 1.8972, and beyond the edges 1.8968 (hysteresis 0.85), 1.8948 / 1.8884 (onset gate 4 / 6),
#: 1.8936 (lead 4).
LEAD_AXES = dict(onset_gate=(1.0, 1.5, 2.0, 3.0), start_lead=(0, 1, 2, 3, 4, 5))


def grid() -> dict:
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    return {**cal.DECISION_GRID, **LEAD_AXES}


def signed_start_errors(segments, starts, ends) -> np.ndarray:
    """Detected − true start (frames) of the matched actions that follow a pause of the demonstrator
    (or open the stream); the fluid group's shared boundaries are left out."""
    from selfimitate_jax.metrics import match_segments

    pred = np.asarray(segments, np.int64).reshape(-1, 2)
    true = np.stack([np.asarray(starts), np.asarray(ends)], axis=-1)
    m = match_segments(pred, true)
    after_pause = np.concatenate([[True], true[1:, 0] - true[:-1, 1] > 1])
    ok = (m >= 0) & after_pause
    return pred[m[ok], 0] - true[ok, 0]


def _score(series, points: list[dict]) -> np.ndarray:
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    return cal.score_grid(series, cal.batched_params(points), len(points))


def _same(a: dict, b: dict) -> bool:
    """Whether two decision points are one (``segmentation_calibration.same_setting`` on the rule)."""
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    return cal.same_setting(dict(ksfa={}, decision=a), dict(ksfa={}, decision=b))


def run(args) -> list[Path]:
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    out = Path(args.out)
    quick = bool(getattr(args, "quick", False))
    g = grid()
    if quick:
        g = {k: v[:2] for k, v in g.items()}
    points, params = cal.decision_points(g)
    defaults = cal.package_defaults()
    series = cal.zeta_series(cal.calibration_specs(quick), **defaults["ksfa"], turn=True)
    scores = cal.score_grid(series, params, len(points))
    return report(points, scores, series, out, quick=quick)


def report(points, scores, series, out: Path, *, quick: bool) -> list[Path]:
    """Write the CSV and md; ``series`` are :func:`segmentation_calibration.zeta_series` rows with the
    motion cue (``turn=True``), which the reopening test (``segmentation_calibration.reopens``) decides
    with."""
    from selfimitate_jax import boundaries
    from selfimitate_jax.io import atomic_path, write_text
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    obj = cal.objective(scores)
    defaults = cal.package_defaults()
    stage1 = dict(cal.STAGE1_DECISION)
    b = int(np.argmax(obj))
    best = points[b]
    # the package decides with stage 3's reversal cue: the grid's best reopens the choice only if it also
    # leads with the cue (the series carry the frames' motion cue for it); one pass over the series
    d_scores, s1_scores, *cued = _score(series, [defaults["decision"], stage1, cal.with_cue(best),
                                                 cal.with_cue(defaults["decision"])])
    d_obj = float(cal.objective(d_scores))
    best_cue, d_cue = (float(v) for v in cal.objective(np.asarray(cued)))
    kept = not cal.reopens(float(obj[b]) - d_obj, best_cue - d_cue)
    chosen = defaults["decision"] if kept else best

    # the best point for each onset gate × start lead
    pairs = {}
    for i, p in enumerate(points):
        key = (p["onset_gate"], p["start_lead"])
        if key not in pairs or obj[i] > obj[pairs[key]]:
            pairs[key] = i
    names = list(points[0])
    rows = [(points[i], scores[i], obj[i]) for _, i in sorted(pairs.items())]
    if not any(_same(p, chosen) for p, _, _ in rows):
        rows.append((chosen, d_scores, d_obj))
    csv_path, md_path = out / "start_calibration.csv", out / "start_calibration.md"
    with atomic_path(csv_path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow([*names, "acc_start", "acc_end", "f1", "objective", "chosen"])
            for p, sc, ob in rows:
                mine = _same(p, chosen)
                w.writerow([int(p[c]) if isinstance(p[c], (bool, np.bool_)) else f"{p[c]:g}" for c in names]
                           + [f"{sc[0]:.4f}", f"{sc[1]:.4f}", f"{sc[2]:.4f}", f"{ob:.4f}", int(mine)])

    def describe(p):
        return ", ".join(f"{k} {v:g}" for k, v in p.items() if k != "join_at_min")

    command = f"selfimitate reproduce {NAME}" + (" --quick" if quick else "")
    lines = ["# Start calibration — where a start is reported (stage 2 of the segmentation calibration)", "",
             f"Command: `{command}`", "",
             ("Calibration series: stage 1's (`segmentation_calibration.md`), ζ with the package's Inc-KSFA "
              f"setting ({', '.join(f'{k} {v:g}' for k, v in defaults['ksfa'].items())}); "
              f"{len(points)} decision points: stage 1's grid with the onset gate "
              f"{'/'.join(f'{v:g}' for v in g_of(points, 'onset_gate'))} and the start lead "
              f"{'/'.join(str(int(v)) for v in g_of(points, 'start_lead'))} frames. Score = (start % + end %)"
              "/200 + F1@±3, mean over the series. The best decision point for each onset gate × start "
              "lead:"), "",
             "| onset gate | start lead | τ | hyst. | noise gate | min dur. | min gap | smooth | join | start % "
             "| end % | F1 | score |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (og, lead), i in sorted(pairs.items()):
        p = points[i]
        lines.append(f"| {og:g} | {int(lead)} | {p['tau']:g} | {p['hysteresis']:g} | {p['noise_gate']:g} | "
                     f"{int(p['min_duration'])} | {int(p['min_gap'])} | {int(p['smooth'])} | "
                     f"{int(p['join_gap'])} | {scores[i, 0]:.2f} | {scores[i, 1]:.2f} | {scores[i, 2]:.3f} | "
                     f"{obj[i]:.4f} |")
    cue = f"with the package's reversal cue ({boundaries.REVERSAL_THRESHOLD:g})"
    if kept and _same(best, defaults["decision"]):
        why = (f" (the package defaults, score {d_obj:.4f} without the reversal cue, are this grid's best; "
               f"{d_cue:.4f} {cue}).")
    elif kept and float(obj[b]) - d_obj <= cal.REOPEN_MARGIN:
        why = (f" — the package defaults, kept: they score {d_obj:.4f} without the reversal cue, the grid's best "
               f"({describe(best)}) {float(obj[b]):.4f}, within the re-run margin {cal.REOPEN_MARGIN:g} "
               f"({d_cue:.4f} and {best_cue:.4f} {cue}).")
    elif kept:
        why = (f" — the package defaults, kept: without the reversal cue the grid's best ({describe(best)}) "
               f"scores {float(obj[b]):.4f}, {float(obj[b]) - d_obj:.4f} above their {d_obj:.4f}, but {cue} "
               f"it scores {best_cue:.4f} against their {d_cue:.4f}, within the re-run margin "
               f"{cal.REOPEN_MARGIN:g}: its lead is in what the cue already mends (notes).")
    else:
        why = (f" — the grid's best, {float(obj[b]) - d_obj:.4f} above the package defaults' {d_obj:.4f} "
               f"without the reversal cue and {best_cue - d_cue:.4f} above them {cue} (more than the re-run "
               f"margin {cal.REOPEN_MARGIN:g} both ways): the package defaults must become this; "
               "`tests/test_segmentation_calibration.py` fails until they do.")
    lines += ["", "Chosen: " + describe(chosen) + why,
              f"Stage 1's decision point ({describe(stage1)}) scores {float(cal.objective(s1_scores)):.4f} "
              "here."]

    sets = {"calibration series": series}
    if not quick:
        for name, specs in cal.heldout_sets().items():
            sets[name] = cal.zeta_series(specs, **defaults["ksfa"])
    lines += ["", "## The choice against stage 1's decision point; held out: all but the first set", "",
              "| episodes | setting | start % | end % | F1@±3 | score | start error after a pause (fr): "
              "median, share in [−1, +1] |", "|---|---|---|---|---|---|---|"]
    for name, ser in sets.items():
        both = _score(ser, [chosen, stage1])
        for label, point, s in (("chosen", chosen, both[0]), ("stage 1", stage1, both[1])):
            err = np.concatenate([signed_start_errors(segs, st, en)
                                  for segs, (_, st, en, *_) in zip(cal.segments(ser, point), ser)])
            lines.append(f"| {name} | {label} | {s[0]:.2f} | {s[1]:.2f} | {s[2]:.3f} | "
                         f"{float(cal.objective(s)):.4f} | {np.median(err):+g}, "
                         f"{np.mean(np.abs(err) <= 1):.2f} |")
    lines += ["", NOTES.strip()]
    write_text(md_path, "\n".join(lines) + "\n")
    return [csv_path, md_path]


def g_of(points, key) -> list:
    return sorted({p[key] for p in points})


def read_chosen(path) -> dict:
    """The decision point a written ``start_calibration.csv`` chose, as ``boundaries.make_params`` values."""
    from selfimitate_jax import boundaries

    with open(path, newline="") as f:
        row = next(r for r in csv.DictReader(f) if r["chosen"] == "1")
    names = [*grid()]
    return {k: (bool(int(row[k])) if k in boundaries.BOOL_FIELDS else int(row[k]) if k in boundaries.INT_FIELDS
                else float(row[k])) for k in names}


NOTES = """
## Notes

- The lead moves only starts that follow a pause (or open the stream), and never closer than one still
  frame to the last end; where two fluid actions share a boundary it stays at the frame of least ζ, as
  stage 1 chose. Decisions are made at the same frames as without it: the latency is unchanged.
- A lead is a frame count: `selfimitate segment` scales it with the other counts to a camera's rate
  (`selfimitate_jax.rate`). Feature streams (joint angles, mocap) keep their own pinned rule, lead 0.
- Every score in the tables is with the reversal cue off: this stage came before it (the cue enters
  only the reopening test, the "Chosen" line above). Stage 3
  (`reversal_calibration.md`) chose its threshold, −0.5, on this stage's choice, and the package's rule
  is this choice with it (Table 3 with it: `table3.md`).
- **Why a re-run also asks with the cue (`segmentation_calibration.reopens`).** This CSV and the tables
  above are from the EPYC without AVX-512 (Table 3's host, empty episode cache); until this release they
  were the AVX-512 host's of README's "Across machines", where the package defaults were the grid's best
  (1.8924). Here the same code ranks the grid otherwise with the cue off: the package defaults score 1.8757 on
  the calibration series and the best point is τ 0.2, hysteresis
  0.5, onset gate 3, min gap 2, join gap 16, lead 3, 1.8972, 0.0214 above them, beyond the margin.
  0.0210 of it is one pair: in the fluid series of noise seeds 3 and 4 the squat's SQD + SQU (it
  turns at the bottom with no pause) merged under the defaults, SQD 0 % on both boundaries, 0.063 off
  each series' score, and not under that point, whose low level (τ × hysteresis 0.10 against 0.07)
  sits above the dip (on the AVX-512 host's ζ, not re-checked there, the defaults' 1.8924 is near
  their 1.8971 with the cue here: the pair did not merge, or not in both). Stage
  3's reversal cue splits the pair: with it the defaults score 1.8971 and that point 1.8972. The
  package decides with the cue, so since then a point reopens the choice only if it leads by more than
  the margin both without the cue (as this stage chose) and with it; the defaults are this table's
  choice on both hosts. On the first re-run, under the margin rule alone, they were kept by hand.
  Stage 1's re-runs ask the same (`segmentation_calibration.choose`): on this host its grid's best
  is the defaults, so its lead with the cue is not asked.
- **That point held out, on the EPYC without AVX-512** (by hand, not in the table; ζ of the package's
  Inc-KSFA setting, start / end / F1 as above). With the cue, the package defaults against it: stage 1's
  four held-out sets 1.7913 / 1.8085 / 1.7215 / 1.8108 against 1.7813 / 1.8074 / 1.7155 / 1.7932 (the
  defaults ahead on all four; without the cue 1.7748 / 1.7850 / 1.7263 / 1.7953 against 1.7573 / 1.7910 /
  1.7253 / 1.7891); ten more noise draws of the calibration episodes (2.5 rad/s, seeds 5–14, both
  groups) 1.8752 against 1.8748 (without the cue 1.8587 against 1.8748: SQD + SQU merged, one of them
  unmatched, in 5 of the 10 fluid series under the defaults, in none under that point); 1.0 and 4.0
  rad/s, seeds 5–9, both groups (20 series) 1.7857 against 1.7779 (without the cue 1.7554 against
  1.7520). A decision point that merges a fluid pair on some noise draws and not on others moves the
  mean by ≈ 0.02 over six series: that is how far two hosts' ζ can move this grid's ranking without the
  cue.
"""
