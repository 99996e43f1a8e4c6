"""Table 3: per-action start/end segmentation accuracy of Inc-KSFA, beside the paper's numbers.

The 30 actions × speeds 1.0/2.5/4.0 rad/s × groups fixed/fluid (6 simulated episodes), sensor noise
σ = 0.01 (seed 0) on the 160×120 frames, one setting for all (``ksfa.default_config/default_params``,
``boundaries.default_params``). Accuracy, |error| and F1 follow DESIGN.md (selfimitate_jax.metrics).
Per action: start/end accuracy averaged over the 6 episodes, mean |error| in frames, and the fraction
of its boundaries found within ±3 frames; per episode: F1@±3, precision, recall, latency.

Writes results/table3.csv (per action) and results/table3.md (both tables and the means).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

NAME = "table3"
HELP = "Inc-KSFA per-action start/end accuracy (paper Table 3) with F1 and frame errors"

SPEEDS = (1.0, 2.5, 4.0)
GROUPS = ("fixed", "fluid")
NOISE, SEED, MARGIN = 0.01, 0, 3
#: Sensor noise levels beside the table's (held out: the defaults were calibrated at 0.01 only).
OTHER_NOISE = (0.0, 0.015, 0.02, 0.03)
#: Peak joint speeds outside every set the defaults were chosen or held out on (1.0-4.0 rad/s).
OTHER_SPEEDS = (0.5, 5.0)

# The seed paper's Table 3 (start %, end %).
PAPER = {
    "RAR180": (99.199, 98.281), "RAL180": (99.316, 97.642), "LAR180": (99.419, 98.835),
    "LAL180": (89.611, 97.721), "BAR180": (99.601, 88.872), "BAL180": (99.633, 98.961),
    "LAR90": (99.623, 98.843), "LAL90": (99.376, 99.125), "RAR90": (99.688, 96.341),
    "RAL90": (99.809, 99.918), "BAR90": (99.765, 99.496), "BAL90": (99.791, 99.576),
    "RBAF": (99.814, 99.829), "LBAF": (99.791, 99.363), "RLAF90": (99.874, 99.051),
    "LLAF90": (89.909, 99.263), "RRAF": (99.883, 99.524), "LRAF": (99.832, 99.437),
    "RRAF90": (99.886, 99.739), "LRAF90": (99.891, 89.444), "RLAF": (99.892, 99.841),
    "LLAF": (99.924, 99.479), "RBAF90": (99.995, 99.601), "LBAF90": (99.995, 99.476),
    "BOD": (99.875, 99.877), "BOU": (99.939, 99.880), "SQD": (99.767, 99.942),
    "SQU": (100.0, 99.850), "RKE": (99.775, 99.889), "LKE": (99.834, 99.089),
}


NOTES = """
## How the one setting was chosen

Three stages. Stage 1 (`selfimitate reproduce segmentation_calibration`, results/segmentation_calibration.md)
chose Inc-KSFA's setting and a decision point with every start where its trace-back ends; stage 2
(`selfimitate reproduce start_calibration`, results/start_calibration.md) chose the decision rule from
there with a start lead; stage 3 (`selfimitate reproduce reversal_calibration`,
results/reversal_calibration.md) added the reversal cue to stage 2's rule. The bullets after the first
three are stage 1's and quote stage 1's numbers,
measured with its decision point (τ 0.1, hysteresis 0.3, onset gate 1, min gap 1, no lead) and, unless
they say otherwise, on the host without AVX-512 of README's "Across machines"; the tables above are this
release's, from that host too (regenerated on an empty episode cache), where stage 1's point scored
Table 3 at 90.71 / 92.83 / 0.837 (1.754; on the AVX-512 host 91.03 / 92.84 / 0.839, 1.7586).

- Stage 2, where a start is reported (`BoundaryParams.start_lead`, `onset_gate`). With stage 1's point,
  starts after a pause were late: in the fixed group the signed start error was +1 or +2 frames for 59
  of the 90 actions and ≤ 0 for 10. The ground truth is the first frame of commanded motion on a
  raised-cosine ramp, and the picture shows the motion only one to three frames later (the "first frames
  of motion" table above; a noise-free frame-difference oracle lags by 1.2–1.9 frames), while the
  trace-back stops where ζ sinks into the noise. The start lead reports a start after a pause that many
  frames before the traced-back one (never within a frame of the last end; a shared fluid boundary
  stays at its least ζ), the same latency. Stage 2 scored stage 1's decision grid with the onset gate
  1–3 and the lead 0–5 (31,104 points) on stage 1's six calibration series, ζ from the chosen Inc-KSFA
  setting: best τ 0.1, hysteresis 0.7, noise gate 1.5, onset gate 3, min duration 6, min gap 2, no
  smoothing, join gap 12, start lead 3, chosen on the AVX-512 host, where it scored 1.8924 (start
  94.6 %, end 94.2 %, F1 0.950) against stage 1's 1.8396 (95.3 / 92.4 / 0.901), beyond the re-run
  margin; on the host of the tables above (results/start_calibration.md, re-run there) 1.8757 (92.8 /
  92.7 / 0.948) against 1.8453 (94.9 / 92.4 / 0.909). Beyond the grid's edges (onset gate 4 and 6,
  hysteresis 0.85, lead 4) no point scored higher than inside the grid (on the AVX-512 host the
  choice stayed the best; here, with the cue, 1.8968 at most against the defaults' 1.8971), and a lead
  alone, with stage 1's other values, gained less (lead 2: 1.8683; 3: 1.8723; on the AVX-512 host
  1.8636 / 1.8687): a trace-back that stops early (onset gate 3) and a fixed lead place starts better
  than a trace-back through the noise. Held out, chosen against
  stage 1's point (the host of the tables above): 1.0 and 4.0 rad/s (seed 0) 1.7748 against 1.7147,
  all six with noise seed 1 1.7850 / 1.7685, shuffled 1.5 / 2.0 / 3.0 rad/s 1.7263 / 1.7110, shuffled
  1.75 / 3.25 rad/s at σ 0.015 1.7953 / 1.7495; Table 3's six 1.8161 against 1.754 (91.53 / 93.93 /
  0.888 against 90.71 / 92.83 / 0.837; on the AVX-512 host 1.8140 against 1.7586). On the host of the
  tables above the grid without the cue ranks a neighbour first (τ 0.2, hysteresis 0.5, join gap 16: 1.8972 against the
  defaults' 1.8757): under the defaults the fluid SQD + SQU merge in two of the three noise draws, under
  that point not; with the package's reversal cue (stage 3, below) the two are level (1.8972 / 1.8971)
  and the defaults lead on all four held-out sets, so a re-run reopens the choice only if a point leads
  by the margin with the cue too (results/start_calibration.md, last two notes).
  The gain is in F1 and ends more than in start accuracy: the share of starts after a pause within ±1
  frame rises from 0.27–0.39 to 0.58–0.74 on every set (median signed error +2 → −1 … 0), but
  mean start accuracy falls on three held-out sets (by 1.1–2.3 points; up 1.1 on the fourth), because a
  few actions are lost whole. The cost is min gap 2, which bridges a one-frame dip of ζ, and between
  two fast fluid actions that dip is their boundary: held out, actions no segment is matched to go from
  8 to 14 of 600 (on both hosts; on the AVX-512 host most in the fluid 3.0–4.0 rad/s episodes: BAR180 +
  BAL180, SQD + SQU), each one 0 % on both boundaries; RAR90 + RAL90 at 4.0 rad/s alone in a clip (true
  [46, 64] and [65, 83]) is one segment, [46, 82]. Segments come closer to the actions (held out 724 →
  666 for 600; 726 → 668 on the AVX-512 host). Chosen on the
  scene's view only, the gain does not carry to other camera placements (results/camera_placement.md:
  −0.08 … +0.06 against stage 1's rule, about 0 on average).
- Stage 3, the reversal cue (`BoundaryParams.reversal`, `boundaries.motion_turn`). Stage 2's min gap 2
  cannot tell the one-frame dip of ζ at the top of a fast fluid pair from a dip inside a slow motion;
  the picture can: at a reversal the frames' lag-2 difference turns straight back (cosine with the one
  before it near −1), inside a slow motion it keeps its direction. A dip shorter than the min gap ends
  the action where that cosine falls below the threshold. Scored on stage 1's six series (where every
  threshold from −0.9 to −0.4 scores the same: on the host of the tables above it splits the fluid SQD +
  SQU of two noise draws, on the AVX-512 host no pair merged there) and five episodes of mixed paces
  (results/reversal_calibration.md), the threshold −0.5 scored 1.8499 against 1.8116 with the cue off
  (7 → 0 actions unmatched of 330); held out +0.017 / +0.024 / −0.005 / +0.016 / +0.056 on five sets
  (18 → 8 of 720 unmatched). On Table 3's six it takes 91.53 / 93.93 / 0.888 to 92.20 / 95.08 / 0.890
  (the line under the headline): the fluid 4.0 rad/s BAR180 + BAL180 split (below), and the fixed 4.0
  rad/s episode's ends move closer (95.3 → 96.6 %). What it costs is the kick: its leg extends and
  retracts, a reversal inside one label, and LKE's end falls 84.4 → 79.5 %.
- Frames 40×30 (INTER_AREA, which also averages the σ = 0.01 sensor noise down by 4×4): measured
  against 20×15, 80×60 and 160×120 with the noise-free frame-difference energy relative to the noise's
  (the fraction of each action's frames where the motion is > 3× the noise): 40×30 and 20×15 are best
  (median 0.58 at 2.5 rad/s), 80×60 worse (0.46), 160×120 far worse (0.21, several arm actions never
  visible); Inc-KSFA at 80×60 scored no better than at 40×30.
- Inc-KSFA's RBF width σ, admission threshold, number of slow features J, the whitening's rank r and
  the lag k of the temporal difference, and the decision rule (τ, hysteresis, noise gate, onset gate,
  min duration, min gap, ζ smoothing, join gap), were chosen together by `selfimitate reproduce
  segmentation_calibration` (results/segmentation_calibration.md): 32 Inc-KSFA settings × 2,592
  decision points, on the 2.5 rad/s episodes of both groups with three draws of the sensor noise
  (seeds 0, 3, 4) only, maximising (start % + end %)/200 + F1@±3. Chosen: σ 0.025, admit 0.9, J 32,
  rank 48, lag 2; τ 0.1, hysteresis 0.3, noise gate 1.5, onset gate 1, min duration 6, min gap 1, no ζ
  smoothing, join gap 12 with the joined boundary at the least ζ — on the six calibration series start
  94.9 %, end 92.4 %, F1 0.909 (score 1.8453), against 89.1 %, 97.5 %, 0.891 (1.8238) for the release
  before (J 16, rank 32, join gap 16), more than the re-run margin (`REOPEN_MARGIN` 0.01) the rule
  asks before the defaults move. Rank and J had been fixed at 32 and 8–16 until then; the kicks made
  them an axis (below). A narrow kernel and a high admission threshold make many poses novel (209–255
  atoms per episode; the 256-atom dictionary does not overflow here, its LRU replacement is exercised
  by the long-stream test), and more slow features keep weak motions in δ (the sagittal arm actions
  seen from the front, the reversal overhead). With σ = 0.1 the robot (≈ 8×19 px of 40×30) moves too
  few pixels for any frame to be novel (4 atoms).
- What rank 48 / J 32 changed on the six Table 3 episodes (start / end / F1 88.3 / 94.0 / 0.827 with
  J 16, rank 32 → 90.7 / 92.8 / 0.837): the kicks are matched by their first piece, now the longer
  (starts 19–26 % → 48–50 %, ends 87–98 % → 65 %); in the fluid 4.0 rad/s episode the reversal
  between LAR180 and LAL180 now falls below the low level and the pair splits (LAR180 start 76 → 90 %,
  LAL180 82 → 95 %); RAR90 no longer splits at 1.0 rad/s (86 → 96 %). Costs: ends fall on several arm
  actions by 1–10 points (LLAF90 97 → 86 %, LAL180 97 → 91 %) and the 1.0 rad/s episodes fragment more
  (41 and 40 segments for 30 actions, against 37 and 37; SQU splits in three, start 97 → 81 %). Held
  out against the release before (results/segmentation_calibration.md), starts rise on all four sets
  and score on two: see the held-out bullet below.
- A calibration over speeds, tried and not adopted. The calibration's seven best Inc-KSFA settings
  (σ 0.025 and 0.03; J / rank 32 / 48, 48 / 48, 32 / 32, 16 / 32, lags 2 and 3) × its 2,592 decision
  points, on 1.0, 2.5 and 4.0 rad/s (σ 0.01; noise seeds 3 and 4 at 1.0 and 4.0, the calibration's 0, 3
  and 4 at 2.5; both groups), scored by the mean over the three speeds. The defaults score 1.7441 there
  (1.634 / 1.845 / 1.753 at 1.0 / 2.5 / 4.0 rad/s). The best point is J 32, rank 32 (σ 0.025, lag 2)
  with τ 0.1, ζ smoothing 2 and join gap 16: 1.7605 (1.674 / 1.810 / 1.798), beyond the margin. Held
  out it does not hold: noise seed 1 1.7685 → 1.7610, shuffled 1.5 / 2.0 / 3.0 rad/s 1.7044 → 1.6922,
  1.0 + 4.0 rad/s seed 0 1.7147 → 1.7178, shuffled σ 0.015 1.7495 → 1.7494, and Table 3's six at σ 0.01
  (their 2.5 rad/s pair among the calibration's) 1.7544 → 1.7468; at σ 0.02 / 0.03 1.606 → 1.662 /
  1.188 → 1.343 on those six, less than the noisy-camera rule. With the defaults' Inc-KSFA setting
  the best decision point over speeds is the noisy-camera rule (τ 0.2, noise gate 4, smoothing 2,
  join gap 16), +0.010. Between settings the per-speed scores move by 0.03–0.05, at 2.5 rad/s against
  1.0 and 4.0, as much as the gain; the defaults stay.
- The temporal difference over two frames (`KSFAConfig.lag = 2`: the derivative covariance of eq. 15 and
  δ of eq. 16 use z_t − z_{t−2}): for a steady motion the change over two frames is twice the change
  over one, so δ of a motion grows ≈ 4× while that of the sensor noise does not (independent draws), and
  slow actions dip below the low level less often. With J 16, rank 32, in the fixed 1.0 rad/s episode
  start / end / F1 were 89.7 / 95.0 / 0.822 against 84.9 / 94.6 / 0.788 with the lag-1 release's setting
  (on the machine and simulator before this one: 90.4 / 93.8 / 0.815 against 86.5 / 91.0 / 0.737, when
  LAR90 and SQU stopped splitting). The cost is at brief reversals: in the noisy fluid 4.0 rad/s episode
  (J 16, rank 32) the arm stops overhead for about a frame between LAR180 and LAL180, and between BAR180
  and BAL180; ζ there falls to 0.0300 and 0.042 (0.04–35 in the frames around), not below the low level
  (0.3 · 0.1), so each pair was one segment (fluid 4.0: 82.9 / 85.4 / 0.806 against 86.2 / 93.7 / 0.812
  with lag 1; on clean frames 92.9 / 95.8 / 0.857); with J 32, rank 48 the first pair splits again
  (above). A lag k keeps δ high k − 1 frames past the last moving frame, but the velocity ramp down
  takes the motion below the low level first: end errors have median 0 with lag 1 and with lag 2
  (calibration series), so no end correction is applied. Lag 3 ranked second there (0.0016 below; first
  by 0.0034 in the re-run above). The confirmation delay is longer (min duration 6): latency rises by
  about 1–2 frames (Table 3, per episode).
- The joined boundary (`boundaries`, `join_at_min`): two fluid actions meet where the demonstrator
  moves slowest, but the next action's rising crossing lags that instant by its velocity ramp, so an
  earlier release, which put the shared boundary at the traced-back start, was 1–3 frames late on
  both sides of most fluid boundaries. Now the boundary is the frame of least ζ in the gap; at 2.5
  and 4.0 rad/s most fluid starts and ends are exact or one frame off, and a longer join gap (16 frames,
  below the fixed group's 30-frame pauses) joins more fluid neighbours.
- A calibration on one noise draw (seed 0) over a 7,776-point decision grid overfitted it: its choice
  (τ 0.3, noise gate 4, min gap 2, smoothing 2, join 12) scored below the previous release on all three
  held-out sets, and on two other draws of the same episodes it lost 0.03–0.10 of score to the
  runner-up. Three draws, and a grid trimmed of the values only the 9th-ranked setting had used, fixed
  it (below).
- Earlier fixes kept: the whitening's noise floor is 10⁻⁶ (`ksfa.default_params` says why, from the
  sensor; at 10⁻⁷ ζ of pure noise made spurious segments before the first action: re-checked with this
  release's setting, 10⁻⁷ and 10⁻⁸ open the first segment 18–32 frames before the first action in 16 and
  26 of the 26 streams (Table 3's and the held-out sets), and Table 3's six score 1.767 and 1.736
  against 1.754, the held-out sets lower on three of four and four of four. The price of 10⁻⁶ is that ζ
  stays exactly 0 until the second atom, so each stream's first action starts 4–7 frames late, RAR180's
  5.7 here); the noise reference ν ignores frames whose ζ is undefined (exactly 0: one atom, no slow
  feature) and starts as a plain mean of the first informative still frames (before, those zero frames
  pulled ν to ~10⁻¹¹ and a start after the first action was traced back into the pause).
- The whitening's small SVDs (Ψ of eqs. 12–14) run with the QR algorithm on CPU since this release
  (`ksfa._small_svd`): JAX's default took 48 ms a call at rank 48 (92 ms at 64) while other work kept
  the cores busy (`benchmarks/svd_load.py`). ζ changed at the rounding level (median relative change
  2·10⁻⁵ … 10⁻³ per episode, 99th percentile ≤ 0.14) and one boundary moved: LKE's first piece in the
  fixed 4.0 rad/s episode (LKE start 49.3 → 47.8 %; means 90.76 / 92.83 / 0.838 → 90.71 / 92.83 /
  0.837). In float64 (`KSFAConfig(dtype="float64")`) the six episodes score exactly as here (same
  start / end / F1 and segment counts per episode), so that piece was the one boundary that float32
  rounding had moved. The calibration grid (results/segmentation_calibration.csv) ran with the default
  algorithm; its report's held-out scores below were recomputed with this one.
- Held out (never used to choose), start / end / F1, this setting against the release before (J 16,
  rank 32, join gap 16), as results/segmentation_calibration.md lists them: 1.0 and 4.0 rad/s (seed 0)
  88.4 / 93.3 / 0.806 against 87.9 / 92.6 / 0.795; all six with noise seed 1 91.5 / 93.6 / 0.843
  against 88.9 / 95.1 / 0.851; six shuffled episodes at 1.5, 2.0, 3.0 rad/s (seed 1) 90.9 / 87.5 /
  0.813 against 89.2 / 90.9 / 0.842; four shuffled episodes at 1.75 and 3.25 rad/s, seed 2, with more
  noise (σ = 0.015) 91.1 / 92.2 / 0.833 against 90.5 / 91.3 / 0.812; and clean frames (no noise, the
  six seed-0 episodes) 93.0 / 93.1 / 0.834 against 89.5 / 95.2 / 0.853. Starts rise on every set (+0.6
  … +3.5 points); ends fall on three (−1.5 … −3.4) and F1 on three (−0.008 … −0.029); by the
  calibration's score the choice is ahead on two held-out sets (+0.018, +0.029), level on one
  (−0.002) and behind on one (−0.038, the shuffled 1.5/2.0/3.0 rad/s set). On the six Table 3
  episodes: 90.7 / 92.8 / 0.837 against 88.3 / 94.0 / 0.827.

## Where and why it falls short of the paper's 99 %

- **Detectability of the first frames of motion (every action).** The ground truth is the first
  frame of *commanded* motion; the velocity rises on a 0.25 s raised-cosine ramp and the joints trail
  the command, so the image barely changes at first. The section above measures it on clean frames:
  at the ground-truth frame the command has moved at most 4·10⁻⁴ rad, and only 10–20 % of the starts
  change the image more than the servo sway of the pause before them; a noise-free frame-difference
  oracle that does not fire in the pauses scores 92–98 % on starts (94 % at 2.5 rad/s), below the
  paper's 99 % before any noise is added. With noise the frame difference stays below 3× the noise's
  until a median 4–5 frames (2.5 and 4.0 rad/s) and 6–11 frames (1.0 rad/s) after the start; 99 % on
  a 26-frame action needs |error| ≤ 0.26 frames. With stage 1's decision point starts after a pause
  were 1–2 frames late for most actions (traced back to the onset level, but noise bounds how far);
  the start lead (3 frames, stage 2) puts them within a frame for most (fixed 2.5 rad/s: 1.2 frames'
  mean start error, 96.2 %), a prior that is one to two frames early where the picture changes at once
  (median signed error −1 on the calibration series). In the fluid group the joined boundary sits at
  the slowest frame and is within a frame.
- **Kicks (RKE, LKE): split.** A kick is a chain of six segments whose velocity passes through zero
  between them (weight shift, lift, extend, retract, lower, settle), and its leg moves toward the
  camera: in the lift-to-lower phases the noise-free frame-difference RMS is 2–9·10⁻³ against 15–23·10⁻³
  in the weight shift and the settle, beside the noise's 3.5·10⁻³ (40×30, 2.5 rad/s). Only the shift and
  the settle are found, with short pieces between them at 4.0 rad/s; the matched piece is the one
  that overlaps the kick most: the settle at 1.0 rad/s, the weight shift at 2.5 (LKE's settle in the
  fluid group), a middle piece at 4.0 (starts 41–64 frames late), so RKE scores 50.7 / 69.8 % and LKE
  35.6 / 79.5 % (with stage 1's point the shift: starts 48–50 %, ends 65 %; with J 16, rank 32 the
  settle: 19–26 %, 87–98 %), 3.5 points of the start mean and 1.5 of the end's. In ζ the middle
  phases are hardly louder than the pauses (at 2.5 rad/s their δ is 0.2–8× the still frames', ≈ 2.5× on
  average; at 1.0 rad/s their ζ stays below the pauses'), so no hysteresis or sustain rule on ζ bridges
  them, nor does a temporal difference over 2 or 3 frames. Why they are quiet in ζ: after the weight
  shift every frame is far from all earlier atoms (the whole robot has moved: kernel values ≈ 10⁻²), so
  the kick's features live on the few atoms admitted during it, whose directions carry little of the
  stream's variance and fall outside the whitening's rank-r truncation (r 32 or 48: the same at both).
  Keeping more of them (rank 128, J 64; fixed 2.5 rad/s, seed 0) makes the middle phases as loud as the
  arm actions (median ζ 1.08 against 0.015 with J 16, rank 32; 94 % of those frames above the low level
  against 43 %), but the kick then splits at its four inner stops into five pieces (that episode 92.7 /
  95.9 / 0.882 against 87.2 / 96.8 / 0.903 with J 16, rank 32, the decision rule of that release) at ≈
  30× the time per frame; forgetting (λ 0.995), which lets new directions into the rank-32 subspace
  sooner, does the same (79 % above, five pieces, 91.2 / 95.7 / 0.862). The stops inside a kick are
  kinematically the boundaries between two fluid actions: a detector that finds those cannot keep a kick
  whole. The picture can: over 8 frames the leg's motion adds up above the noise, and the opt-in bridge
  (`--bridge`, stage 4: results/bridge_calibration.md) lets an action go on across a gap of ζ that the
  picture moves through. With its calibrated point the same ζ score 95.90 / 95.66 / 0.928 here (the
  line under the headline: RKE 99.6 / 78.2 %, LKE 97.8 / 88.7 %; 7 of the 12 kicks one segment, by
  hand), but held out it merges fluid pairs whose ζ dips longer than the join gap at mixed or slow
  paces (8 → 20 of 720 actions), and it is not the default (that report's notes).
- **1.0 rad/s (both groups): fragmented.** Per-frame changes scale with speed²: at 1 rad/s the median
  action has only 29 % of its frames visibly above the noise (40×30, noise-free oracle), so ζ drops out
  inside actions. The lag-2 difference (above) halves the splits, and stage 2's min gap 2 bridges
  one-frame dips (37 and 35 segments for 30 against 41 and 40 with stage 1's point), but in the fixed
  1.0 rad/s episode RAR180, RLAF90, LLAF90, BOD and SQD still split in two (fluid: the same five); the
  matched piece's inner boundary is 13–20 frames off (RAR180's end 20 frames early: the arm passes
  overhead toward the camera's line of sight, where little of it moves in the image). A lag-3
  difference, tried alone with an earlier release's rule, merged adjacent fluid actions (fluid 4.0:
  start/end 73/79 % → 42/48 %); calibrated with its own rule it ranks just below lag 2. A lag of 8
  frames keeps the slow motions whole (fixed 1.0 rad/s: 33 segments for 30, against 41) but bridges
  the fluid boundaries too (fluid 2.5 and 4.0 rad/s: 21 and 18 segments for 30; Table 3's six 71.5 /
  65.5 / 0.367 with the default rule); used only to join the lag-2 pieces whose dip its ζ does not
  share (ζ₈ above 0.03–1.0 within 0–7 frames of the dip), it lowered every set, Table 3's six at best
  to 89.0 / 91.3 / 0.841 (score 1.742 against 1.754; the held-out sets by 0.005–0.039).
- **Fluid 4.0 rad/s: brief reversals.** Where a fast raise meets its lower with no pause, ζ dips for a
  single frame at the top and stage 2's min gap 2 bridges it: without the reversal cue BAR180 + BAL180
  are one segment and BAL180 is missed (0 % on both boundaries; the line under the headline: 1 action
  unmatched). The cue (stage 3) ends the action there, where the picture's motion turns back: BAR180
  97.9 / 97.5 %, BAL180 98.0 / 98.8 %, and the episode 92.8 / 95.7 / 0.899 against 88.8 / 90.1 / 0.896.
  LAR180 + LAL180, merged with J 16, rank 32, split with J 32, rank 48.
- **Fluid group: precision.** A dip of ζ longer than the join gap leaves the end and the next start
  as two change points, one of them unmatched (fluid precision 0.68–0.89, recall 0.90–1.00).
- **Bow and squat (BOD 82 / 97 %, SQD 89 / 94 %).** At 1.0 rad/s the bow and the squat-down split into
  adjacent pieces; the later of the bow's is matched (its start 17 frames late in both groups), and
  in the fixed group the first of the squat's (its end 13 frames early). With stage 1's point the
  bow's last ≈ 9 frames at 2.5 rad/s stayed below the low level (the trunk's end of travel is mostly
  toward the camera); with stage 2's rule its end is exact at 2.5 rad/s and within a frame at 4.0
  (BOD's end 84 → 97 %).
- **Clean frames.** Without noise ζ is exactly 0 in true stillness, so ν is set by the few still frames
  with ζ > 0 — single-pixel flicker while the robot settles after a fast arm raise — and a short
  spurious segment can appear in a pause (`tests/test_ray_render.py` saw one at 4.0 rad/s under an
  earlier release's defaults, τ 0.1 with lag 1). With lag 2 a pixel that flips and stays shows in two
  frames of ζ, so neighbouring flips chain and a start can be traced back over them into the pause:
  there the two renderers' clean frames, which differ only at silhouette-edge pixels, give starts 4
  frames apart (the test records it as an expected failure).
- **Sensor noise above σ ≈ 0.015 (held out, table above).** The whitening's noise floor 10⁻⁶ is an
  absolute variance, set from the sensor at σ 0.01–0.015 (`ksfa.default_params`): with one atom, in
  the opening pause, κ(x_t, d_0) varies only with the noise, by ≈ 1.6·10⁻⁷ (σ 0.01) and 3.6·10⁻⁷ (0.015)
  and, as σ², ≈ 6.4·10⁻⁷ at 0.02 and 1.4·10⁻⁶ at 0.03. From σ ≈ 0.02 the running estimate of that
  variance crosses the floor before anything moves, the pure-noise direction is whitened to unit
  variance (its whitened derivative variance h is 2.2–2.5; white noise's is 2) and ζ is O(1) while
  the noise reference ν is still being learnt: every episode opens with a spurious segment 35 frames
  before the first action (15 and 25 spurious segments in all at σ 0.02 and 0.03; 13 and 14 without the
  reversal cue, which splits some noise pieces further: for noise alone its cosine sits near −0.5, its
  threshold; with stage 1's point 27 and 27). The rest of this bullet was measured with stage 1's
  decision point (its scores at σ 0 / 0.01 / 0.015 / 0.02 / 0.03: 1.765 / 1.754 / 1.713 / 1.606 / 1.188,
  on the host without AVX-512; the defaults now score 1.815 / 1.826 / 1.782 / 1.666 / 1.525 here, and
  without the reversal cue 1.802 / 1.815 / 1.758 / 1.633 / 1.400). Tried and dropped (Table 3's six
  episodes at each σ; score = (start + end)/200 + F1): (a) using only slow directions with h < 2, "no
  faster than white noise", a rule free of the noise's scale: at σ 0.02 spurious segments 27 → 4 and
  no opening segment, score 1.606 → 1.619, at 0.03 1.188 → 1.327, but lower where the defaults were
  chosen: 1.765 → 1.759 without noise, 1.754 → 1.744 at 0.01, 1.713 → 1.688 at 0.015 (early in a
  stream, while fewer than J slow directions exist, it drops directions with h up to 3–4 that carry
  motion too); with h < 1 it is 1.742 at 0.01; (b) 20×15 frames, which average the noise over twice
  the pixels: 1.474 at 0.02, 1.728 at 0.01. What does hold is the decision rule's noise gate (ζ must
  exceed gate · ν, ν its running level in stillness): at σ 0.01 ν is ≈ 0.003, so gate · ν stays below
  τ = 0.1 for any gate up to ≈ 30 and the calibration (σ 0.01 only) barely sees it, while from 0.02 ν
  rises and the gate decides. Gate 5 instead of 1.5: σ 0.02 1.606 → 1.676 (start / end / F1 89.6 /
  92.4 / 0.766, spurious segments 27 → 9), σ 0.03 1.188 → 1.583 (84.3 / 88.9 / 0.717); without noise
  1.765 → 1.759, σ 0.01 1.754 → 1.747, 0.015 1.713 → 1.709; the four held-out sets of the calibration
  −0.007 … +0.007; but on the calibration's own six series 1.8453 → 1.8265, more than the margin
  (0.01) the defaults move by, so 1.5 stays (gate 3: 1.8450 there, no help at 0.02; 4: 1.8270, 0.02
  1.664; 6–7: 1.794 there). For a noisier camera pass `selfimitate segment --noise-gate 5` (or
  `boundaries.make_params(noise_gate=5)`). A calibration over several noise levels alone would not
  change this: the calibration's own 2.5 rad/s episodes at σ 0.02 (seeds 0, 3, 4) score 1.8025 with the
  defaults, only 0.043 below σ 0.01, and over both levels the decision grid's best point (join gap 16)
  is +0.0017; on Table 3's six at σ 0.02 the losses are at 1.0 and 4.0 rad/s (per-episode score 1.40–1.62
  against 1.74–1.79 at 2.5). The decision grid over speeds 1.0, 2.5 and 4.0 × σ 0.01 and 0.02 × noise
  seeds 3, 4 (24 series, Inc-KSFA defaults fixed) scores the defaults 1.6852, and its best point (τ 0.2,
  hysteresis 0.7, min gap 2, smoothing 2, join gap 16) 1.7271, but that point is below the defaults on
  every held-out set at σ ≤ 0.015 (−0.001 … −0.038; Table 3 at σ 0.01 89.3 / 91.8 / 0.829). Over the
  three speeds at σ 0.01 alone, the best (τ 0.2, hysteresis 0.3, noise gate 4, smoothing 2, join gap
  16) is +0.009 there, inside the margin; held out it is +0.016 on Table 3 at σ 0.01 (90.5 / 93.4 /
  0.851), σ 0.015 +0.016, σ 0.02 1.606 → 1.701, σ 0.03 1.188 → 1.635, 0.5 + 5.0 rad/s +0.026, but
  −0.003 without noise and −0.003, −0.029, −0.006 on the calibration report's other held-out sets.
  The defaults stayed; that point, stated whole (`boundaries.noisy_camera_params()`, `segment --tau 0.2
  --hysteresis 0.3 --noise-gate 4 --onset-gate 1 --min-gap 1 --smooth 2 --join-gap 16 --start-lead 0`;
  last column of the tables above), is the rule for a noisy camera. A
  calibration over several speeds, tried since ("How the one setting was chosen"), does not move the
  defaults either. Also tried: the wider gate only before the
  first confirmed action (when ν has seen still frames with ζ > 0, so streams whose opening pause has
  ζ = 0, as at σ ≤ 0.015, are unchanged to the frame): gate 10 there takes σ 0.02 to 1.664 (spurious
  27 → 7) but σ 0.03 only to 1.303, against 1.676 / 1.583 for gate 5 throughout: from σ 0.02 the
  pauses after the first action need the wider gate too.
- **Slow motion (0.5 rad/s, held out, table above): fragmented.** The median action is 102 frames,
  and in its median frame the lag-2 difference of the noise-free 40×30 frames has RMS 4.2·10⁻³ against
  the noise's 3.6·10⁻³ (7 % of action frames above 3× the noise; 31 % at 1.0 rad/s, 53 % at 2.5; fixed
  group, seed 0). ζ there is carried by the atoms admitted as the pose drifts into novel territory
  (median ζ 1.5 within two frames of an admission, 0.6 elsewhere) and dips below the low level between
  them; the velocity ramps take the same 0.25 s at every speed, so the extra dips are inside the
  actions. Pieces that follow within the join gap share a boundary, so a slow action counts as two to
  five segments (45 and 45 for 30): F1 falls to 0.70 / 0.60, while start and end accuracy, which score
  the matched piece, stay 89–91 %. At 5.0 rad/s (17-frame actions) both groups score below 4.0 rad/s:
  fixed 89.1 / 93.9 / 0.912 against 91.0 / 96.6 / 0.952, fluid 84.8 / 92.8 / 0.866 against 92.8 / 95.7 /
  0.899 (33 and 32 segments for 30; the cause not measured). Without the reversal cue the fluid 5.0
  rad/s episode scores 78.8 / 89.5 / 0.848 (31 segments), the fixed one the same as with it.
  The calibration (2.5 rad/s) sees none of this; the 1.0 rad/s bullet above is the same effect, milder.
- **Other frame rates (held out, results/frame_rates.md).** A 60 fps camera segmented frame by frame
  halves every per-frame change as 0.5 rad/s does here, and fragments the same way (58 and 61 segments
  for 30 at 1.0 rad/s); at 15 fps fluid actions merge. `selfimitate segment` therefore matches a frame
  input to 30 fps (`selfimitate_jax.rate`: frames averaged in groups of round(fps / 30), the frame
  counts scaled to the rate seen): score 1.630 → 1.809 at 60 fps and 1.362 → 1.668 at 15, against
  1.827 here. Every result in this file is at 30 fps, where matching changes nothing.
- **Other camera placements (held out, results/camera_placement.md).** The same motion re-rendered
  with the observer elsewhere (scores there): near the scene's view (0.8 and 1.3 m, 30° round, 0.15 m
  to either side) the score holds within 0.05 (0.14 at 1.3 m); at 1.7 m, where the demonstrator
  stands 4×10 pixels of the 40×30, it falls, and `segment --crop` round where it moves gives most of
  it back; from the side (90°) the
  lateral arm raises move along the line of sight (with stage 1's rule RAR90, RAL90 and LAR90 were never
  found).
- **A camera's pixels (held out, results/codecs.md).** The renderer samples each pixel at its centre (an
  edge jumps a whole pixel at once); a camera's pixel gathers the light over its area. Rendered with 4×4
  samples per pixel and the same noise, the six score 1.8003 against 1.8246 (AVX-512 host), below the
  centre-sampled frames on each of noise draws 0–4, by 0.022–0.049 (means 1.7836 against 1.8155); as a
  640×480 camera films them (σ 0.01 a pixel, resized to 40×30) 1.7859. The loss is in 2–3 of 180 actions
  left unmatched, not in the boundaries' precision (starts within a frame 0.69–0.75 of them, against
  0.71). Every calibration stage chose the defaults on the centre-sampled frames. The draws share these
  poses: on 43 episodes (results/area_sampling.md) most of the loss is BOD at 2.5 rad/s, dropped as a
  pending start at a one-frame dip, and other episodes go both ways. Onset gate 2 gives part of it back
  on every held-out set, by less than the margin; the defaults stay for now.
- **Other draws of the sensor noise (held out; by hand, on the AVX-512 host, where the table above is
  91.81 / 95.40 / 0.889).** The same six episodes and settings with noise seeds 0–4 (`evaluate(seed=s,
  bridge=_bridged())` in this module): start 91.55 ± 0.60 %, end 94.93 ± 0.36 %, F1@±3 0.883 ± 0.004
  (mean ± sd over the five draws). Seed 0 scores highest of the five (1.8246); seeds 1 and 2, in no
  calibration, score 1.8131 and 1.8124, seeds 3 and 4 (whose 2.5 rad/s episodes the calibrations also
  used) 1.8118 and 1.8154. So the table sits about 0.01 of score above another draw, mostly in F1 (0.889
  against 0.877–0.885). The opt-in bridge scores 95.42 ± 0.41 / 95.13 ± 0.56 / 0.928 ± 0.006, a gain
  of +0.059 to +0.073 on every draw, with 0–2 actions unmatched per draw (0–1 without it).
"""


def boundary_hits(pred, starts, ends, margin):
    """Per true action: number of its two boundaries (start, end+1) within ±margin of a detected one."""
    pred = np.asarray(pred, np.int64).reshape(-1, 2)
    cps = np.concatenate([pred[:, 0], pred[:, 1] + 1]) if len(pred) else np.zeros(0, np.int64)
    hits = []
    for s, e in zip(starts, ends):
        h = 0
        for b in (s, e + 1):
            h += int(len(cps) > 0 and np.min(np.abs(cps - b)) <= margin)
        hits.append(h)
    return np.asarray(hits)


def evaluate(speeds=SPEEDS, groups=GROUPS, noise=NOISE, seed=SEED, progress=True, alt=None, reversal=None,
             bridge=None):
    """Segment each episode with the defaults; per-episode scores and per-action arrays. With ``alt``
    (``BoundaryParams``) each episode also holds ``alt``: the same ζ decided by that rule (its
    ``result`` (segments) and ``scores``); with ``reversal`` (a threshold) ``reversal``: the same ζ
    decided by the defaults with that reversal threshold (−1: without the cue) and the frames' motion
    cue, as ``alt``; with ``bridge`` (``BoundaryParams`` with a bridge) ``bridge``: the same ζ, motion
    cue and motion energy decided by that rule, as ``reversal``."""
    import jax.numpy as jnp

    from selfimitate_jax import boundaries
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    episodes = []
    for group in groups:
        for speed in speeds:
            ep = simulate(EpisodeSpec(ACTION_LABELS, speed, group, noise=noise, seed=seed))
            res = segment_frames(ep.frames, progress=progress)
            sc = score_segments(res["segments"], ep.starts, ep.ends, margin=MARGIN,
                                decided_at=[d[0] for d in res["decided"]])
            episodes.append(dict(group=group, speed=speed, labels=[str(x) for x in ep.labels],
                                 scores=sc, result=res, starts=np.asarray(ep.starts),
                                 ends=np.asarray(ep.ends),
                                 hits=boundary_hits(res["segments"], ep.starts, ep.ends, MARGIN)))
            zeta, turn, energy = (jnp.asarray(res[k]) for k in ("zeta", "turn", "energy"))

            def again(rule):  # the same ζ, motion cue and motion energy decided by another rule
                return boundaries.segment_series(zeta, rule, turn, energy)[0]

            if alt is not None:
                segs = again(alt)
                episodes[-1]["alt"] = dict(result={"segments": [list(x) for x in segs]},
                                           scores=score_segments(segs, ep.starts, ep.ends, margin=MARGIN))
            def decided(segs):  # another rule's segments, scored as the defaults'
                return dict(result={"segments": [list(x) for x in segs]},
                            hits=boundary_hits(segs, ep.starts, ep.ends, MARGIN),
                            scores=score_segments(segs, ep.starts, ep.ends, margin=MARGIN))

            if reversal is not None:
                episodes[-1]["reversal"] = decided(
                    again(boundaries.replace_params(boundaries.default_params(), reversal=reversal)))
            if bridge is not None:
                episodes[-1]["bridge"] = decided(again(bridge))
    return episodes


def start_visibility(frames, commanded, starts, ends, pre=10, ahead=3):
    """How visible the first frames of each action are in clean frames (no sensor noise).

    For each action starting at ``s`` (after a pause: the fixed group): the first ``k ≥ 0`` for which
    the RMS change of frame ``s + k`` from ``s + k − 1`` exceeds the largest change over the ``pre``
    still frames before ``s`` (the demonstrator's servo sway), capped at the action's length; and the
    commanded joint displacement (max over joints, rad) at ``s``. A detector that sees only the
    frames cannot place the start before ``s + k`` without also firing in the pause.

    Returns ``(k (A,), commanded move at s (A,), visible_within (ahead,) fractions of starts with
    k ≤ 0, 1, …)``.
    """
    x = np.asarray(frames, np.float64) / 255.0
    d = np.concatenate([[0.0], np.sqrt(np.mean(np.diff(x, axis=0) ** 2, axis=(1, 2)))])
    q = np.asarray(commanded, np.float64)
    ks, moves = [], []
    for s, e in zip(starts, ends):
        if s - pre < 1:
            raise ValueError(f"action starting at frame {s} has fewer than {pre} frames before it")
        still = d[s - pre:s].max()
        above = np.nonzero(d[s:e + 1] > still)[0]
        ks.append(int(above[0]) if len(above) else int(e - s + 1))
        moves.append(float(np.abs(q[s] - q[s - 1]).max()))
    ks = np.asarray(ks)
    return ks, np.asarray(moves), np.array([np.mean(ks <= k) for k in range(ahead)])


def visibility(speeds=SPEEDS, seed=SEED):
    """:func:`start_visibility` on the clean fixed-group episode of each speed (one row per speed)."""
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    rows = []
    for speed in speeds:
        ep = simulate(EpisodeSpec(ACTION_LABELS, speed, "fixed", noise=0.0, seed=seed), progress=False)
        k, moves, within = start_visibility(ep.frames, ep.commanded, ep.starts, ep.ends)
        lengths = np.asarray(ep.ends) - np.asarray(ep.starts) + 1
        rows.append(dict(speed=speed, length=float(np.median(lengths)), move=float(np.median(moves)),
                         within=within, lag=float(np.mean(k)),
                         acc=float(np.mean(100.0 * np.maximum(0.0, 1.0 - k / lengths)))))
    return rows


def summary(noise, episodes) -> dict:
    """Mean scores of ``episodes`` (from :func:`evaluate`), their segments, spurious segments (those
    overlapping no action) and where each episode's first segment starts against its first action."""
    from selfimitate_jax.commands.learn import label_segments

    spurious, offsets = 0, []
    for e in episodes:
        segs = e["result"]["segments"]
        spurious += label_segments(segs, e["starts"], e["ends"], e["labels"]).count("none")
        if len(segs):
            offsets.append(int(segs[0][0] - e["starts"][0]))
    sc = [e["scores"] for e in episodes]
    return dict(noise=noise, acc_start=float(np.mean([x.acc_start for x in sc])),
                acc_end=float(np.mean([x.acc_end for x in sc])), f1=float(np.mean([x.f1 for x in sc])),
                segments=int(sum(x.num_pred for x in sc)), true=int(sum(len(e["starts"]) for e in episodes)),
                spurious=spurious, first=offsets)


def with_alt(noise, episodes) -> dict:
    """:func:`summary` of ``episodes``, with ``alt``: the summary of their ``alt`` decisions, if they have one."""
    row = summary(noise, episodes)
    if all("alt" in e for e in episodes):
        row["alt"] = summary(noise, [{**e, **e["alt"]} for e in episodes])
    if all("reversal" in e for e in episodes):
        row["rev"] = summary(noise, [{**e, **e["reversal"]} for e in episodes])
    return row


def _noisy_camera():
    from selfimitate_jax import boundaries

    return boundaries.noisy_camera_params()


def noise_rows(levels=OTHER_NOISE, speeds=SPEEDS, groups=GROUPS, seed=SEED, progress=True) -> list[dict]:
    """:func:`summary` of the same episodes at other sensor-noise levels, with the noisy-camera rule's
    (``boundaries.NOISY_CAMERA``) on the same ζ under ``alt``."""
    return [with_alt(noise, evaluate(speeds, groups, noise=noise, seed=seed, progress=progress,
                                     alt=_noisy_camera(), reversal=WITHOUT_CUE))
            for noise in levels]


def speed_rows(speeds=OTHER_SPEEDS, groups=GROUPS, seed=SEED, progress=True) -> list[dict]:
    """:func:`summary` of each episode at other peak speeds (σ = NOISE), with its median action length
    (and the noisy-camera rule's under ``alt``)."""
    return [dict(with_alt(NOISE, [e]), group=e["group"], speed=e["speed"],
                 length=float(np.median(e["ends"] - e["starts"] + 1)))
            for e in evaluate(speeds, groups, noise=NOISE, seed=seed, progress=progress, alt=_noisy_camera(),
                              reversal=WITHOUT_CUE)]




def per_action(episodes):
    labels = episodes[0]["labels"]
    rows = []
    for i, label in enumerate(labels):
        acc_s = [e["scores"].per_action_acc_start[i] for e in episodes]
        acc_e = [e["scores"].per_action_acc_end[i] for e in episodes]
        err_s = [e["scores"].per_action_err_start[i] for e in episodes]
        err_e = [e["scores"].per_action_err_end[i] for e in episodes]
        hits = [e["hits"][i] for e in episodes]
        missed = sum(int(e["scores"].matched[i] < 0) for e in episodes)
        ps, pe = PAPER.get(label, (float("nan"), float("nan")))
        rows.append(dict(label=label, acc_start=float(np.mean(acc_s)), acc_end=float(np.mean(acc_e)),
                         paper_start=ps, paper_end=pe,
                         err_start=float(np.nanmean(err_s)) if np.isfinite(err_s).any() else float("nan"),
                         err_end=float(np.nanmean(err_e)) if np.isfinite(err_e).any() else float("nan"),
                         hit3=float(np.sum(hits)) / (2 * len(episodes)), missed=missed))
    return rows


#: The comparison's reversal threshold: −1, the package's rule without the cue (stages 1–2's).
WITHOUT_CUE = -1.0
ALT_HEADER = " noisy-camera rule: start / end / F1 (segments, spurious) |"  # the alt column's header
REV_HEADER = " without the reversal cue: start / end / F1 (segments, spurious) |"  # the comparison's header


def _unmatched(runs) -> int:
    """Actions no segment is matched to, over ``runs`` (episodes, or one of their other rules' entries)."""
    return sum(int(np.sum(np.asarray(r["scores"].matched) < 0)) for r in runs)


def _reversal_line(episodes) -> list[str]:
    """The headline means without the reversal cue (the rule before stage 3), when evaluated."""
    if not all("reversal" in e for e in episodes):
        return []
    rev = per_action([{**e, **e["reversal"]} for e in episodes])
    missed = _unmatched(e["reversal"] for e in episodes)
    return ["Without the reversal cue (`selfimitate segment --reversal -1`, the rule as stages 1–2 chose it, "
            "before stage 3 added the cue: results/reversal_calibration.md), the same ζ score mean start "
            f"{np.mean([r['acc_start'] for r in rev]):.2f}%, end {np.mean([r['acc_end'] for r in rev]):.2f}%, "
            f"F1@±3 {np.mean([e['reversal']['scores'].f1 for e in episodes]):.3f}, with {missed} action"
            f"{'' if missed == 1 else 's'} unmatched (with it "
            f"{_unmatched(episodes)}).", ""]


def _bridged():
    from selfimitate_jax import boundaries
    from selfimitate_jax.reproductions.bridge_calibration import CHOSEN

    return boundaries.replace_params(boundaries.default_params(), **CHOSEN)


def _bridge_line(episodes) -> list[str]:
    """The headline means with the opt-in bridge (stage 4's chosen point), when evaluated, and the kicks'."""
    if not all("bridge" in e for e in episodes):
        return []
    from selfimitate_jax.reproductions.bridge_calibration import CHOSEN, KICKS

    on, off = per_action([{**e, **e["bridge"]} for e in episodes]), per_action(episodes)

    def kicks(rows):
        return ", ".join(f"{r['label']} {r['acc_start']:.1f} / {r['acc_end']:.1f}" for r in rows
                         if r["label"] in KICKS)

    segs = sum(len(e["bridge"]["result"]["segments"]) for e in episodes)
    missed = _unmatched(e["bridge"] for e in episodes)
    return [f"With the opt-in bridge (`selfimitate segment --bridge {CHOSEN['bridge']:g} --bridge-rest "
            f"{CHOSEN['bridge_rest']}`, stage 4's point: results/bridge_calibration.md; not the default), the "
            f"same ζ score mean start {np.mean([r['acc_start'] for r in on]):.2f}%, end "
            f"{np.mean([r['acc_end'] for r in on]):.2f}%, F1@±3 "
            f"{np.mean([e['bridge']['scores'].f1 for e in episodes]):.3f} ({segs} segments; {kicks(on)} %, "
            f"against {kicks(off)} % without it; {missed} action{'' if missed == 1 else 's'} unmatched, "
            f"without it {_unmatched(episodes)}).", ""]


def _alt_cell(r) -> str:
    return f"{r['acc_start']:.2f} / {r['acc_end']:.2f} / {r['f1']:.3f} ({r['segments']}, {r['spurious']})"


def _fmt(v, nd=2):
    return "—" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{nd}f}"


def write(episodes, out: Path, command: str, visible=None, noise=None, speeds=None) -> list[Path]:
    from selfimitate_jax import boundaries, ksfa
    from selfimitate_jax.io import atomic_path, write_text

    rows = per_action(episodes)
    csv_path, md_path = out / "table3.csv", out / "table3.md"
    with atomic_path(csv_path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["label", "acc_start", "acc_end", "paper_start", "paper_end", "err_start_frames",
                        "err_end_frames", "boundaries_within_3", "missed_episodes"])
            for r in rows:
                w.writerow([r["label"], f"{r['acc_start']:.3f}", f"{r['acc_end']:.3f}",
                            r["paper_start"], r["paper_end"], _fmt(r["err_start"], 3),
                            _fmt(r["err_end"], 3), f"{r['hit3']:.3f}", r["missed"]])
    mean_s = float(np.mean([r["acc_start"] for r in rows]))
    mean_e = float(np.mean([r["acc_end"] for r in rows]))
    paper_s = float(np.mean([r["paper_start"] for r in rows]))
    paper_e = float(np.mean([r["paper_end"] for r in rows]))
    f1s = [e["scores"].f1 for e in episodes]
    cfg, kp, bp = ksfa.default_config(), ksfa.default_params(), boundaries.default_params()
    lines = [
        "# Table 3 — Inc-KSFA segmentation accuracy per action",
        "",
        f"Command: `{command}`",
        "",
        f"6 simulated episodes (30 actions × speeds {', '.join(map(str, SPEEDS))} rad/s × groups "
        f"{', '.join(GROUPS)}), sensor noise σ = {NOISE} (seed {SEED}), one setting for all: frames "
        f"{cfg.frame_size[0]}×{cfg.frame_size[1]}, dictionary {cfg.capacity} ({cfg.full_policy}), rank "
        f"{cfg.rank}, {cfg.num_slow} slow features, temporal difference over {cfg.lag} frame"
        f"{'s' if cfg.lag > 1 else ''}, RBF σ = {float(kp.sigma):g}, admit "
        f"{float(kp.admit):g}; τ = {float(bp.tau):g}, hysteresis {float(bp.hysteresis):g}, noise gate "
        f"{float(bp.noise_gate):g}, onset gate {float(bp.onset_gate):g}, min duration "
        f"{int(bp.min_duration)}, min gap {int(bp.min_gap)}, join gap {int(bp.join_gap)}, start lead "
        f"{int(bp.start_lead)} frames, reversal cue {float(bp.reversal):g}.",
        "",
        "Accuracy (DESIGN.md): 100·max(0, 1 − |b̂ − b| / L) per boundary, 0 for an action no detected "
        "segment overlaps; averaged over the 6 episodes. err: mean |b̂ − b| in frames over the matched "
        "ones. ±3: fraction of the action's boundaries (start, end+1) within ±3 frames of a detected "
        "one. The paper's τ = 0.0125 is in its own units; ours was calibrated on the 2.5 rad/s "
        "episodes (seed 0) and held out on the others (notes below).",
        "",
        f"**Mean start accuracy {mean_s:.2f}% (paper {paper_s:.2f}%), mean end accuracy {mean_e:.2f}% "
        f"(paper {paper_e:.2f}%), mean F1@±3 {np.mean(f1s):.3f}.**",
        "",
        *_reversal_line(episodes),
        *_bridge_line(episodes),
        "| action | start % | end % | paper start % | paper end % | err start (fr) | err end (fr) "
        "| within ±3 | missed |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['label']} | {r['acc_start']:.2f} | {r['acc_end']:.2f} | "
                     f"{r['paper_start']:.3f} | {r['paper_end']:.3f} | {_fmt(r['err_start'])} | "
                     f"{_fmt(r['err_end'])} | {r['hit3']:.2f} | {r['missed']} |")
    lines += [f"| **mean** | **{mean_s:.2f}** | **{mean_e:.2f}** | {paper_s:.3f} | {paper_e:.3f} | | | | |",
              "", "Per episode:", "",
              "| group | speed | acc start % | acc end % | F1@±3 | precision | recall | err start | "
              "err end | latency (fr) | segments |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in episodes:
        s = e["scores"]
        lines.append(f"| {e['group']} | {e['speed']} | {s.acc_start:.2f} | {s.acc_end:.2f} | {s.f1:.3f} | "
                     f"{s.precision:.3f} | {s.recall:.3f} | {_fmt(s.err_start)} | {_fmt(s.err_end)} | "
                     f"{_fmt(s.latency)} | {s.num_pred} |")
    if visible:
        lines += [
            "", "## The first frames of motion, without noise (fixed group)", "",
            "The ground truth is the first frame of commanded motion, on a raised-cosine velocity ramp. "
            "Below, from the clean 160×120 frames of the fixed-group episodes: the commanded joint "
            "displacement at that frame (median over the 30 starts), and the fraction of starts whose "
            "frame-to-frame change at s, s+1, s+2 exceeds the largest change over the 10 still frames "
            "before s (the demonstrator's servo sway in the pause). By the size of its change alone, the "
            "frames before the first such s + k cannot be told from the pause; the last two columns "
            "score the noise-free frame-difference oracle that starts there, as Table 3 scores starts "
            "(`table3.start_visibility`).",
            "",
            "| speed (rad/s) | median action (frames) | commanded move at s (rad) | visible at s | by s+1 "
            "| by s+2 | oracle mean lag (fr) | oracle start % |",
            "|---|---|---|---|---|---|---|---|"]
        for v in visible:
            w = v["within"]
            lines.append(f"| {v['speed']} | {v['length']:.0f} | {v['move']:.1e} | {100 * w[0]:.0f} % | "
                         f"{100 * w[1]:.0f} % | {100 * w[2]:.0f} % | {v['lag']:.2f} | {v['acc']:.2f} |")
    if noise:
        here = with_alt(NOISE, episodes)
        rows = sorted([*noise, here], key=lambda r: r["noise"])
        alt = all("alt" in r for r in rows)
        rev = all("rev" in r for r in rows)
        lines += [
            "", "## Other sensor-noise levels (held out)", "",
            f"The same {len(episodes)} episodes and settings with Gaussian sensor noise of another σ "
            "(seed 0) on the 160×120 frames; the defaults were chosen at σ = 0.01 (the table above). "
            "Spurious: detected segments that overlap no action. First segment: where it starts, in "
            "frames after the first action's true start (one value per episode). Why the scores fall "
            "off above σ ≈ 0.015: notes, \"Sensor noise\"."
            + (f" Noisy-camera column: the same ζ decided by the noisy-camera rule (`segment "
               f"{boundaries.noisy_camera_flags()}`; "
               "`boundaries.noisy_camera_params()`), with its segments and spurious ones." if alt else "")
            + (" Last column: the same ζ decided by the defaults without the reversal cue (`--reversal -1`; "
               "the cue: results/reversal_calibration.md)." if rev else ""),
            "",
            f"| sensor noise σ | start % | end % | F1@±3 | segments (true: {here['true']}) | spurious "
            "| first segment vs first action (fr) |" + (ALT_HEADER if alt else "") + (REV_HEADER if rev else ""),
            "|---|---|---|---|---|---|---|" + ("---|" if alt else "") + ("---|" if rev else "")]
        for r in rows:
            tag = " (table above)" if r is here else ""
            first = ", ".join(f"{o:+d}" for o in r["first"])
            lines.append(f"| {r['noise']:g}{tag} | {r['acc_start']:.2f} | {r['acc_end']:.2f} | {r['f1']:.3f} | "
                         f"{r['segments']} | {r['spurious']} | {first} |" + (f" {_alt_cell(r['alt'])} |" if alt else "")
                         + (f" {_alt_cell(r['rev'])} |" if rev else ""))
    if speeds:
        salt = all("alt" in r for r in speeds)
        srev = all("rev" in r for r in speeds)
        lines += [
            "", "## Other speeds (held out)", "",
            f"The 30 actions at peak joint speeds outside 1.0–4.0 rad/s, sensor noise σ = {NOISE} (seed "
            f"{SEED}), the same settings. Why the slow episodes fragment: notes, \"Slow motion\".",
            "",
            "| group | speed (rad/s) | median action (frames) | start % | end % | F1@±3 | segments (true) "
            "| spurious |" + (ALT_HEADER if salt else "") + (REV_HEADER if srev else ""),
            "|---|---|---|---|---|---|---|---|" + ("---|" if salt else "") + ("---|" if srev else "")]
        for r in speeds:
            lines.append(f"| {r['group']} | {r['speed']:g} | {r['length']:.0f} | {r['acc_start']:.2f} | "
                         f"{r['acc_end']:.2f} | {r['f1']:.3f} | {r['segments']} ({r['true']}) | "
                         f"{r['spurious']} |" + (f" {_alt_cell(r['alt'])} |" if salt else "")
                         + (f" {_alt_cell(r['rev'])} |" if srev else ""))
    lines.append(NOTES)
    write_text(md_path, "\n".join(lines))
    return [csv_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    speeds = (4.0,) if quick else SPEEDS
    groups = ("fixed",) if quick else GROUPS
    episodes = evaluate(speeds, groups, alt=None if quick else _noisy_camera(),
                        reversal=None if quick else WITHOUT_CUE, bridge=None if quick else _bridged())
    visible = visibility(speeds) if "fixed" in groups else None
    noise = None if quick else noise_rows(speeds=speeds, groups=groups)
    other = None if quick else speed_rows(groups=groups)
    command = "selfimitate reproduce table3" + (" --quick" if quick else "")
    return write(episodes, Path(args.out), command, visible, noise, other)
