"""Stage 4 of the segmentation calibration: the bridge across a gap the picture moves through (opt-in).

Table 3's largest shortfall is the kicks (RKE, LKE: results/table3.md, "Where and why it falls
short"). Between the weight shift and the settle the leg lifts, extends, retracts and lowers toward
the camera, and ζ stays near the noise there (the kick's features live on the few atoms admitted during
it), so the rule ends the action after the shift and starts another at the settle, and the matched
piece is one of them. The picture does keep changing: over :data:`boundaries.BRIDGE_LAG` (8) frames a
leg that moves 1–3× the noise per frame adds up, while the sensor noise does not (each frame's is
independent). On Table 3's six episodes the RMS change over 8 frames (``boundaries.motion_energy``;
measured with the plain difference, before it took the brightness ratio, which under steady light is
≈ 1) in those gaps has its 20th percentile at 2.2–5.0× the still frames' median, in the pauses of the
fixed group at most 1.11×. The bridge (``BoundaryParams.bridge``, ``bridge_rest``; the
``boundaries`` module docstring) lets a start confirmed after a gap longer than the join gap continue
the action before it when the picture never rested in the gap: the motion energy stayed above
``bridge`` × its still reference on all but fewer than ``bridge_rest`` frames in a row.

Calibration series: stage 3's (``reversal_calibration``: stage 1's six at 2.5 rad/s and its five
episodes of mixed paces), ζ with the package's Inc-KSFA setting, the frames' motion cue and motion
energy; the package's decision rule (stages 1–3) with each point of :data:`GRID`, scored as stages
1–3, mean (start % + end %)/200 + F1@±3. The best point is the first of the highest score in the grid's
order (the lower factor, then the shorter rest). Held out (never used to choose): stage 1's four sets
and stage 3's four fresh episodes.

Not the default in this release: every report that segments frames (Table 3, Figs. 8–11, the held-out
reports, the imitation runs, the vigilance sweep) was made without it and would have to be
regenerated with it. ``selfimitate segment --bridge F --bridge-rest N`` turns it on.

Writes results/bridge_calibration.csv and results/bridge_calibration.md. About 5 minutes on 2 CPU
cores once the episodes are cached (simulating stage 3's nine of their own takes about 6 more).
"""

from __future__ import annotations

import csv
import itertools
from pathlib import Path

import numpy as np

NAME = "bridge_calibration"
HELP = "the bridge across a gap the picture moves through (stage 4 of the decision rule; opt-in)"

#: The points scored besides the bridge off: factor over the still reference × still frames in a row.
GRID = dict(bridge=(1.25, 1.5, 2.0, 3.0), bridge_rest=(1, 2, 3, 5, 8))
KICKS = ("RKE", "LKE")
#: The grid's best point (results/bridge_calibration.csv, tested), opt-in: what table3 shows beside the defaults.
CHOSEN = dict(bridge=1.25, bridge_rest=3)


def points(grid=GRID) -> list[dict]:
    """The package's decision rule with the bridge off first, then each point of ``grid``."""
    from selfimitate_jax import boundaries

    base = boundaries.to_python(boundaries.default_params())
    off = {**base, "bridge": 0.0}
    return [off] + [{**base, "bridge": float(b), "bridge_rest": int(r)} for b, r in itertools.product(*grid.values())]


def counts(series, labels, point) -> dict:
    """:func:`segmentation_calibration.match_counts` at one point, with the kicks' mean accuracy."""
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    return cal.match_counts(series, point, labels, KICKS)


def run(args) -> list[Path]:
    from selfimitate_jax.reproductions import reversal_calibration as rc
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    quick = bool(getattr(args, "quick", False))
    ks = cal.package_defaults()["ksfa"]
    specs = cal.calibration_specs(quick) + ([] if quick else rc.pace_specs())
    series = cal.zeta_series(specs, **ks, energy=True)
    grid = {k: v[1:3] for k, v in GRID.items()} if quick else GRID
    pts = points(grid)
    scores = cal.score_grid(series, cal.batched_params(pts), len(pts))
    held, labels = {}, {"calibration series": rc.labels_of(specs)}
    if not quick:
        sets = {**cal.heldout_sets(), "fresh: 4 episodes of their own paces (seeds 11–13)": rc.fresh_specs()}
        held = {name: cal.zeta_series(s, **ks, energy=True) for name, s in sets.items()}
        labels.update({name: rc.labels_of(s) for name, s in sets.items()})
    return report(pts, scores, series, held, labels, Path(args.out), quick=quick)


def report(pts, scores, series, held: dict, labels: dict, out: Path, *, quick: bool) -> list[Path]:
    from selfimitate_jax.io import atomic_path, write_text
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    obj = cal.objective(scores)
    b = int(np.argmax(obj))
    c = [counts(series, labels["calibration series"], p) for p in pts]
    csv_path, md_path = out / f"{NAME}.csv", out / f"{NAME}.md"
    with atomic_path(csv_path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["bridge", "bridge_rest", "acc_start", "acc_end", "f1", "objective", "missed", "segments",
                        "kick_start", "kick_end", "best"])
            for i, p in enumerate(pts):
                w.writerow([f"{p['bridge']:g}", p["bridge_rest"], f"{scores[i, 0]:.4f}", f"{scores[i, 1]:.4f}",
                            f"{scores[i, 2]:.4f}", f"{obj[i]:.4f}", c[i]["missed"], c[i]["segments"],
                            _num(c[i]["kick_start"], ".2f"), _num(c[i]["kick_end"], ".2f"), int(i == b)])
    command = f"selfimitate reproduce {NAME}" + (" --quick" if quick else "")
    lines = ["# Bridge calibration — a gap the picture moves through (stage 4, opt-in)", "",
             f"Command: `{command}`", "",
             ("Calibration series: " + ("the quick run's one two-action episode" if quick else
                                        f"stage 3's {len(series)} (stage 1's six at 2.5 rad/s and "
                                        f"{len(series) - 6} of mixed paces)")
              + ", ζ with the package's Inc-KSFA setting; the package's decision rule (stages 1–3) with the "
              "bridge off (0) and each point below (factor over the still reference of the motion energy "
              f"over {_lag()} frames × still frames in a row that make a rest). Score = (start % + end %)/200 "
              f"+ F1@±3, mean over the series; missed: actions no segment is matched to, of {c[0]['actions']}; "
              "kicks: RKE and LKE's mean start / end accuracy."), "",
             "| bridge | rest | start % | end % | F1@±3 | score | missed | segments | kicks start / end % |",
             "|---|---|---|---|---|---|---|---|---|"]
    for i, p in enumerate(pts):
        mark = " (best)" if i == b else " (off)" if i == 0 else ""
        lines.append(f"| {p['bridge']:g}{mark} | {p['bridge_rest']} | {scores[i, 0]:.2f} | {scores[i, 1]:.2f} | "
                     f"{scores[i, 2]:.3f} | {obj[i]:.4f} | {c[i]['missed']} | {c[i]['segments']} | "
                     f"{_num(c[i]['kick_start'], '.1f', '–')} / {_num(c[i]['kick_end'], '.1f', '–')} |")
    lines += ["", f"Best: bridge {pts[b]['bridge']:g}, rest {pts[b]['bridge_rest']}, {float(obj[b] - obj[0]):+.4f} "
              f"over the bridge off (re-run margin {cal.REOPEN_MARGIN:g}). Not the package default in this "
              "release (notes)."]
    if held:
        lines += ["", "## Held out: the bridge off against the best point", "",
                  "| episodes | bridge | start % | end % | F1@±3 | score | missed | segments (true) "
                  "| kicks start / end % |",
                  "|---|---|---|---|---|---|---|---|---|"]
        two = [pts[0], pts[b]]
        for name, ser in held.items():
            sc = cal.score_grid(ser, cal.batched_params(two), 2)
            for p, s in zip(two, sc):
                k = counts(ser, labels[name], p)
                lines.append(f"| {name} | {p['bridge']:g} | {s[0]:.2f} | {s[1]:.2f} | {s[2]:.3f} | "
                             f"{float(cal.objective(s)):.4f} | {k['missed']} | {k['segments']} ({k['actions']}) | "
                             f"{_num(k['kick_start'], '.1f', '–')} / {_num(k['kick_end'], '.1f', '–')} |")
    lines += ["", NOTES.strip()]
    write_text(md_path, "\n".join(lines) + "\n")
    return [csv_path, md_path]


def _num(v, fmt: str, none: str = "") -> str:
    return none if not np.isfinite(v) else format(float(v), fmt)


def _lag() -> int:
    from selfimitate_jax import boundaries

    return boundaries.BRIDGE_LAG


def read_best(path) -> dict:
    """The best point of a written ``bridge_calibration.csv``: ``bridge`` and ``bridge_rest``."""
    with open(path, newline="") as f:
        row = next(r for r in csv.DictReader(f) if r["best"] == "1")
    return {"bridge": float(row["bridge"]), "bridge_rest": int(row["bridge_rest"])}


NOTES = """
## Notes

- **What the bridge sees.** On Table 3's six episodes (ζ and frames as Table 3's; measured by hand
  before the rule was written, between the package's segments, against the median over the still frames
  that open each stream), in the gaps between the pieces of a kick the motion energy over 8 frames has
  its 20th percentile at 2.2–5.0× the still frames' (median 2.9–6.9×), in the 30-frame pauses of the
  fixed group at most 1.11× (medians ≤ 1.3×, 2.5× in two pauses at 4.0 rad/s). Over 2 or 4 frames the
  kicks' gaps stand out less (medians 1.5–3.3× and 2.0–4.7×). With the chosen point, in 7 of Table 3's
  12 kicks one segment runs from the weight shift to the settle (start and end within 3 frames; RKE,
  fixed 2.5 rad/s: [1727, 1837] for the true [1728, 1835]); in 3 at 4.0 rad/s it stops before the
  settle (28 frames early); in the fluid 1.0 rad/s episode RKE's settle goes with LKE.
- **The choice.** Bridge 1.25, rest 3 scores 1.9152 against 1.8499 with the bridge off (the off row is
  stage 3's chosen rule, the same score as results/reversal_calibration.md), well past the re-run
  margin: the kicks' start / end 58.0 / 58.0 → 89.9 / 95.0 %, F1 0.906 → 0.952, at the cost of 1 of 330
  actions merged into a neighbour (0 off). The next points are close (1.5 / 5: 1.9137, none merged;
  1.25 / 5 and 8: 1.9132; 1.25 / 2: 1.9127); a factor of 2 bridges less (at most 1.8810), 3 nothing.
  Only a gap longer than the join gap is bridged: a first version also bridged a start traced back to
  the frame right after the last end (no gap frames, not a join), and merged the fluid BAR180 + BAL180
  at 4.0 rad/s that the reversal cue splits.
- **Held out,** the score rises on all five sets, but by +0.002 … +0.073 (+0.052, +0.073 on the two
  sets of Table 3's paces, +0.002 on the shuffled 1.5 / 2.0 / 3.0 rad/s), and F1 on all five (+0.009 …
  +0.055); the kicks' starts rise on all five sets, their ends on three; mean start accuracy rises on
  three sets (by 0.4–4.8 points) and falls on two (1.8, 2.7), end accuracy falls on all five (by
  0.03–3.3), because actions merged into a neighbour score 0 on both boundaries: 8 → 20 of 720 (21
  with the plain difference the energy was before it took the brightness ratio, below). Every
  newly merged action is in the fluid group, where ζ dips for longer than the join gap between two
  actions while the picture keeps changing across the boundary, most at mixed or slow paces: RKE + LKE
  at 1.0 rad/s, RAL180 + LAR180 at 4.0, RAR180 + RAL180 (with a neighbour) at 1.5–4.5 rad/s, LAL180 +
  BOD + BOU (+ RLAF90), LLAF90 + RLAF + LLAF. On Table 3's six (by hand, the same ζ): start / end / F1
  92.20 / 95.08 / 0.890 → 95.90 / 95.66 / 0.928 (score 1.8267 → 1.8860); RKE 50.7 / 69.8 → 99.6 / 78.2
  %, LKE 35.6 / 79.5 → 97.8 / 88.7 %; no action merged.
- **Where the bridges fall** (by hand, the chosen point, on stage 1's calibration six, Table 3's 1.0 and
  4.0 rad/s episodes and three of the held-out sets, 26 episodes; not used to choose): 43 bridges inside
  one action, 41 of them in a kick (gaps of 12–158 frames; 82–84 at 2.5 rad/s), 2 inside RAR180 at 1.0
  rad/s (14 frames); 8 across two fluid actions, over gaps of 13–40 frames (median 16). On the five
  calibration episodes of mixed paces: 11 bridges inside a kick (gaps of 16–112 frames) and 1 across
  RAR180 → RAL180 (fluid, 1.0–2.0 rad/s, 23 frames). A minimum gap length would drop most of the wrong
  ones, but a kick's own gaps go down to 12–17 frames: gap length alone does not tell them apart.
- **Tried and dropped: no bridge across a reversal.** Refusing the bridge where the motion cue turns back
  in the gap (cosine below −0.5 or −0.8; a NumPy variant of the reference rule, not in the package) would
  keep fluid pairs apart, but the kick's leg extends and then retracts in its gap too: with bridge 1.25,
  rest 3, the calibration's six at 2.5 rad/s score 1.8971 either way (no gain, against 1.9716 without
  the block), Table 3's six 1.8267 / 1.8467 against 1.8860, the shuffled 1.5 / 2.0 / 3.0 rad/s 1.7088 /
  1.7016 against 1.7237.
- **Why it is not the default.** Every report that segments frames was made without it and would have
  to be made again with it (Table 3, Figs. 8–11, the held-out reports, the imitation runs, the vigilance
  sweep's main job), and its held-out cost, merged fluid pairs at mixed paces, is the one stage 2's
  min gap had and stage 3 mended; what it gains held out outside Table 3's paces is small. Adopting
  it means: `make_params`' default bridge and rest set to this table's best;
  `segmentation_calibration.BEFORE_CUE` given bridge 0, so that stages 1–3 keep scoring as they chose;
  then the reports regenerated. The sweep and the imitation runs already ask for the motion energy
  whenever the rule in force has a bridge (`sweep.zeta_for_rule`; `detect_segments` refuses a bridge
  without it). Until then `selfimitate segment --bridge 1.25 --bridge-rest 3` turns it on, and so does a
  sweep config's `[segmentation]` table. The energy's lag, 8 frames at 30 fps, is scaled with the other
  counts at another frame rate (`rate.match_energy_lag`: 4 at 15 fps; as stated with `--native-rate`).
  On frame_rates' episodes (Table 3's six from the C engine, matched; by hand) the bridge 1.25 / 3 scores
  1.6677 → 1.7026 with 8 frames, 1.7151 scaled at 15 fps; 1.7221 → 1.7698 / 1.7741 (lag 5) at 20 fps;
  1.7948 → 1.8515 at 50 fps (seen at 25; lag 7 and 8 the same).
- **What adopting it would change, measured** (by hand: a scratch checkout with `make_params`' default
  bridge 1.25 / rest 3, the reports made again on the same episode cache, not committed; the score as
  above, means over each report's episodes). Better: mixed_speeds (each action its own speed) 1.8245 →
  1.8839, F1 0.884 → 0.935; repeats' second pass 1.8212 → 1.8707; frame_rates, matched, +0.047 … +0.061
  at all six rates (frame by frame it loses at 15 and 20 fps, 1.3621 → 1.3439 and 1.7569 → 1.7527);
  pauses, the package rule, +0.027 (0.25 s) … +0.066 (3.0 s), irregular 1.7758 → 1.8285, fluid 1.8111
  → 1.8760; camera_placement +0.023 … +0.068 nearer, farther, stepped aside and cropped; flicker with
  `--deflicker` +0.028 … +0.075 in every condition. Worse: **from the side**, 60° and 90° round,
  1.6564 → 1.5660 and 1.4674 → 1.3683 (ends 86.4 → 73.9 and 75.7 → 67.0 %: fluid neighbours merge;
  30° +0.003); **under flicker without `--deflicker`**, 2 % gain noise 1.3792 → 1.3042 and the 10 Hz
  beats 1.5945 → 0.9145 (1 %) and 0.7356 → 0.4844 (3 %; mp4v the same), because to the plain
  difference the flicker is motion and the picture never rests (187 → 113 segments for 180 actions;
  mended since: the energy's brightness ratio, next note); and pauses' comparison
  rule with **join gap 0**, which merges a fluid stream (1.5421 → 0.3222, 16 segments for 90) and loses
  at 0.25 s pauses (1.8142 → 1.7657): a gap shorter than the energy's lag + rest frames cannot show a
  rest unless the picture was still before it (`selfimitate segment` now says so in one line where the
  join gap is below lag + rest − 1; the default 12 is not). Not measured: camera_shake, robustness,
  table4 / fig9, the imitation runs, fig10. These figures are the plain difference's; under steady
  light the brightness ratio is ≈ 1 and changes little (this table, Table 3's six: the same 194
  segments). As a default it would hold on most held-out data and fail on side views, so it stays
  opt-in.
- **The energy is blind to the brightness.** It compares frame t with r·frame t−8, r the ratio of the
  two frames' mean pixel values (`boundaries.motion_energy`), so a gain on every pixel (a flickering
  light, auto-exposure) is no motion. With the plain difference x_t − x_{t−8} that it was first written
  with, the bridge lost to the bridge off under flicker without `--deflicker` (above). Remade with the
  ratio, this table's grid and best point are unchanged but for one row (2 / 3: 1.8697 → 1.8735) and
  the held-out "all six" (1.8796 → 1.8811, missed 2 → 1), and Table 3's six keep their 194 segments.
  On the flicker report's raw episodes (Table 3's six, no `--deflicker`; by hand, the package's ζ and
  cue; the bridge off / 1.25 / 3 with the plain difference where measured / 1.25 / 3 as built) the
  bridge now gains in all 12 conditions: steady 1.8267 / 1.8860; gain noise 0.1 % 1.8117 / 1.8805,
  0.2 % 1.8169 / 1.8759, 0.5 % 1.7163 / 1.7675, 2 % 1.3792 / 1.3042 / 1.3981; the 10 Hz beats 1 %
  1.5945 / 0.9145 / 1.6213 and 3 % 0.7356 / 0.4844 / 0.7389; drift 3 % 1.7943 / 1.8563, 10 % 1.6626 /
  1.6851 / 1.6973; steps ×1.05 1.8039 / 1.8767, ×1.2 1.7231 / 1.7750 / 1.7750, ×1.2 + 12 1.7336 /
  1.7876. The ratio is taken only where the earlier frame's mean exceeds `boundaries.ENERGY_DARK`
  (1e-3; a black frame is compared as it is). An offset added to every pixel is not divided out
  (×1.2 + 12 still gains). The side views are not mended by it.
- **Why the side views lose** (by hand: Table 3's six re-rendered 0° / 30° / 60° / 90° round as camera_placement
  renders them, the energy as built, bridge 1.25 / 3 against off). The means are -0.090 at 60° and -0.099 at 90°, as
  with the plain difference. The fixed group loses most: at 60° 1.0 / 2.5 / 4.0 rad/s -0.033 / -0.172 / -0.248 against
  the fluid's +0.042 / -0.135 / +0.003; at 90° +0.020 / -0.201 / -0.260 against -0.103 / -0.008 / -0.042. Of the 38
  bridges across two actions at 30°–90° (one more at 0°: fluid 1.0 rad/s, RKE into LKE), some 25 (counted by eye from
  the listing) are across the fixed group's 1.0 s pauses, after BAR180, RBAF, RRAF, BOU or a kick. In such a pause the
  energy's least value is at the still level (0.97–1.12× the opening's median), but its median is at 1.9–4.8×, so it
  never shows 3 still frames in a row. The cause is the demonstrator: after these actions it sways through the whole
  pause. In the 2.5 rad/s fixed episode the largest change of the root's pose (position and quaternion) over 8 frames
  has a median of 0.7–2.4e-3 in those pauses (on both hosts), against 1.3e-5 in the opening and 1.0–1.3e-5 after the
  90° arm raises. The sway is a lightly damped rocking, mostly of the orientation: about 2.8 Hz (2.6–3.8 over 22
  pauses), its peak-to-peak 2.2–3.0× smaller in the pause's second half than in its first (5.2× after BOD), a time
  constant of about 0.5 s (damping ratio about 0.1), so it lasts the whole 1.0 s pause. It is the model's (position
  servos kp 60, joint damping 0.3, box feet in `assets/darwin_op.xml`); how long the real robot rocks is not known
  here, and damping it would change every committed episode. Nor is it the servos' damping: raised from 0.3 to 0.5 (by
  hand, the same episode) that change's median over the episode's 29 pauses falls only from 3.4e-4 to 2.4e-4 (21
  pauses above 1e-4 against 22), and at 1.0 the demonstrator falls over. From the front the sway hardly shows (no
  bridge across a pause at 0°); from the side it is motion of the picture, though ζ reads it as still. A veto on the
  gap's energy against the energy of the pieces it joins was looked at: the 10th percentile of the gap over the
  pieces' median is 0.07–0.15 over the fixed pauses (0.25 after a kick), 0.15–0.84 for the 43 bridges inside a kick.
  That is too little margin to build on: a front-view kick at 1.0 rad/s is at 0.15. Nor can a cap on the bridged gap's
  length: from the front (Table 3's six, no bridge, seed 0, on the AVX-512 host) the 12 gaps inside a kick are 25–156
  frames long (median 79), the 87 across the fixed group's pauses 17–53 (median 30).
- **Looked at, not built: where the picture moves.** A fluid pair often moves another limb than the
  action before it, a kick's pieces the same leg. So at each bridge of the chosen point I compared the
  per-pixel motion maps (mean |x_t − x_{t−8}|) of the 40 frames before the withdrawn end and of the frames
  from that end to the confirming one (by hand; the mixed-pace calibration episodes, Table 3's six and
  four held-out sets, 31 episodes). Their cosine is 0.26–0.96 (median 0.61) for the 53 bridges inside one
  action and 0.20–0.81 (median 0.34) for the 9 across two; RAR180 → RAL180 lowers the arm it raised and
  scores 0.20–0.34. A veto below 0.3 would keep 4 of the 9 apart and lose 2 of the 53 (RAR180's own gap
  at 1.0 rad/s): too little to build a stage on, and the calibration set has one pair across two
  actions to choose a threshold with.
- **Looked at, not built: the picture averaged over the sway's period.** The sway rocks at 2.6–3.8 Hz,
  8–11.5 frames a period, so a mean of the picture over a box of about that many frames nearly cancels
  it while a slow motion passes. By hand (Table 3's six at 0°, 60° and 90° round, noise seed 0, on the
  AVX-512 host; the score's mean over the six) the energy of the box-averaged picture (box W frames, the
  change over L: W 8, 11, 16 × L 8, 11, 16; W/L and L/W are the same filter) with the bridge 1.25 / 3
  scores below the plain energy in every view: 0° 1.8447 at best against 1.8839, 60° 1.5404 against
  1.5952, 90° 1.3921 against 1.4052 (bridge off 1.8246 / 1.6638 / 1.4682). The mean lowers the sensor
  noise, hence the still reference, more than the sway. With the factor raised to match (1.5–4; boxes
  of 8 and 12, L 4–8) every point lies on the plain energy's trade between the views: box 8 / L 4 at 1.5
  scores 1.8840 / 1.5841 / 1.4012 against the plain energy's 1.8839 / 1.5952 / 1.4052 at 1.25, at 2.0
  1.8732 / 1.6432 / 1.4123 against 1.8732 / 1.6413 / 1.4265 at 1.5.
- Made on Table 3's host (the EPYC without AVX-512 of README's "Across machines"), on the episode cache
  of its other reports.
"""
