"""Stage 3 of the segmentation calibration: where a one-frame dip of ζ is a boundary (the reversal cue).

Stage 2 (``start_calibration``) chose min gap 2: an end needs two frames below the low level, so a
one-frame dip of ζ no longer splits an action. Inside a slow motion such dips are noise (the per-frame
change is near the sensor's), and bridging them keeps the action whole; but where a fast raise meets
its lower with no pause (the fluid group: BAR180 + BAL180, RRAF + LRAF, BOD + BOU, SQD + SQU at 2–4
rad/s), ζ dips for a single frame at the top too, the two merge and the second is missed (held out, 14
of 600 actions, against 8 with min gap 1). What tells the two dips apart is the picture: at a reversal
the change of the frames turns straight back, inside a slow motion it keeps its direction. The motion
cue ``boundaries.motion_turn`` is the cosine between the frames' lag-k difference x_t − x_{t−k} and the
one before it, x_{t−k} − x_{t−2k} (k = Inc-KSFA's lag, 2): −1 where the motion turns back, ≈ −0.5 for
sensor noise alone (the two differences share the frame x_{t−k}), positive while it keeps its direction.
``BoundaryParams.reversal`` ends the action at such a dip when the cue falls below it within the dip or
at the frame rising out of it.

The same cue in Inc-KSFA's own slow-feature space does not work: with the narrow RBF kernel
(σ 0.025) each feature is a bump around one atom, which rises and falls as a slow motion passes it, so
the direction of the slow-feature change turns back at every atom the motion passes (cos < −0.9 inside
slow arm raises), and a test there splits slow actions as often as it finds reversals.

Calibration series: stage 1's six (2.5 rad/s, both groups, noise seeds 0, 3, 4), which guard what they
score (on the AVX-512 host of README's "Across machines" they had no merged pair; on Table 3's host the
fluid SQD + SQU of seeds 3 and 4 merge without the cue), and :func:`pace_specs`, five shuffled episodes
whose actions each take their own pace (fluid 2.0–4.0 rad/s, seeds 5 and 6; fixed 1.0–2.0 rad/s, seeds
5 and 6; fluid 1.0–2.0 rad/s, seed 7), where a threshold can both gain (merged fast pairs) and lose (slow actions).
Every value of :data:`REVERSALS` at stage 2's decision point (the package's other values) is scored as
stages 1 and 2 score, mean (start % + end %)/200 + F1@±3. Held out (never used to choose): stage 1's
four sets and :func:`fresh_specs`, four episodes no other report uses.

Writes results/reversal_calibration.csv and results/reversal_calibration.md. About 5 minutes on 2 CPU
cores once the episodes are cached (simulating the nine new ones takes about 6 more).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

NAME = "reversal_calibration"
HELP = "how the reversal cue's threshold was chosen (stage 3 of the decision rule)"

#: The thresholds scored (−1: the cue off, the rule of stages 1 and 2).
REVERSALS = (-1.0, -0.9, -0.8, -0.7, -0.6, -0.5, -0.4, -0.3, -0.2, 0.0)


def _specs(rows):
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    return [EpisodeSpec(ACTION_LABELS, shuffle=True, **r) for r in rows]


def pace_specs():
    """The calibration's own five episodes: each action at its own pace, drawn from the range given."""
    return _specs([dict(speed=2.0, speed_max=4.0, group="fluid", noise=0.01, seed=5),
                   dict(speed=2.0, speed_max=4.0, group="fluid", noise=0.01, seed=6),
                   dict(speed=1.0, speed_max=2.0, group="fixed", noise=0.01, seed=5),
                   dict(speed=1.0, speed_max=2.0, group="fixed", noise=0.01, seed=6),
                   dict(speed=1.0, speed_max=2.0, group="fluid", noise=0.01, seed=7)])


def fresh_specs():
    """Four held-out episodes no other report uses (paces, pauses and noise of their own)."""
    return _specs([dict(speed=1.2, speed_max=3.8, group="fixed", noise=0.012, seed=11, pause=0.5, pause_max=2.0),
                   dict(speed=1.2, speed_max=3.8, group="fluid", noise=0.012, seed=11),
                   dict(speed=2.5, speed_max=4.5, group="fluid", noise=0.01, seed=12),
                   dict(speed=0.8, speed_max=1.5, group="fixed", noise=0.01, seed=13)])


def _points(reversals) -> list[dict]:
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    return [{**cal.package_defaults()["decision"], "reversal": float(r)} for r in reversals]


def _misses(series, point) -> tuple[int, int, int]:
    """(actions no segment is matched to, segments, true actions) over the series at one decision point."""
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    c = cal.match_counts(series, point)
    return c["missed"], c["segments"], c["actions"]


def new_boundaries(series, labels, off: dict, on: dict, margin: int = 3) -> dict:
    """Where the starts the cue adds (at ``on``, not at ``off``) fall: within ``margin`` frames of a true
    boundary (an action's start or end + 1), inside a kick (whose extend-then-retract is a reversal inside
    one label), or elsewhere; and how many of ``off``'s starts are gone."""
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    out = dict(true=0, kick=0, other=0, gone=0)
    for (_, starts, ends, *_), labs, a, b in zip(series, labels, cal.segments(series, off), cal.segments(series, on)):
        was, now = {s for s, _ in a}, {s for s, _ in b}
        truth = np.concatenate([starts, np.asarray(ends) + 1])
        for x in sorted(now - was):
            i = int(np.searchsorted(starts, x, side="right")) - 1
            if np.min(np.abs(truth - x)) <= margin:
                out["true"] += 1
            elif 0 <= i < len(labs) and labs[i] in ("RKE", "LKE"):
                out["kick"] += 1
            else:
                out["other"] += 1
        out["gone"] += len(was - now)
    return out


def run(args) -> list[Path]:
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    quick = bool(getattr(args, "quick", False))
    ks = cal.package_defaults()["ksfa"]
    specs = cal.calibration_specs(quick) + ([] if quick else pace_specs())
    series = cal.zeta_series(specs, **ks, turn=True)
    labels = {"calibration series": labels_of(specs)}
    reversals = REVERSALS[::3] if quick else REVERSALS
    points = _points(reversals)
    scores = cal.score_grid(series, cal.batched_params(points), len(points))
    held = {}
    if not quick:
        sets = {**cal.heldout_sets(), "fresh: 4 episodes of their own paces (seeds 11–13)": fresh_specs()}
        held = {name: cal.zeta_series(s, **ks, turn=True) for name, s in sets.items()}
        labels.update({name: labels_of(s) for name, s in sets.items()})
    return report(points, scores, series, held, labels, Path(args.out), quick=quick)


def labels_of(specs) -> list:
    """Each episode's action labels in performed order (from the episode cache)."""
    from selfimitate_jax.sim import simulate

    return [list(simulate(s, progress=False).labels) for s in specs]


def report(points, scores, series, held: dict, labels: dict, out: Path, *, quick: bool) -> list[Path]:
    from selfimitate_jax.io import atomic_path, write_text
    from selfimitate_jax.reproductions import segmentation_calibration as cal

    obj = cal.objective(scores)
    off = next(i for i, p in enumerate(points) if p["reversal"] <= -1)
    b = int(np.argmax(obj))
    counts = [_misses(series, p) for p in points]
    csv_path, md_path = out / f"{NAME}.csv", out / f"{NAME}.md"
    with atomic_path(csv_path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["reversal", "acc_start", "acc_end", "f1", "objective", "missed", "segments", "best"])
            for i, p in enumerate(points):
                w.writerow([f"{p['reversal']:g}", f"{scores[i, 0]:.4f}", f"{scores[i, 1]:.4f}",
                            f"{scores[i, 2]:.4f}", f"{obj[i]:.4f}", counts[i][0], counts[i][1], int(i == b)])
    rule = ", ".join(f"{k} {v:g}" for k, v in points[0].items() if k not in ("join_at_min", "reversal"))
    command = f"selfimitate reproduce {NAME}" + (" --quick" if quick else "")
    lines = ["# Reversal calibration — where a one-frame dip of ζ is a boundary", "",
             f"Command: `{command}`", "",
             ("Calibration series: " + ("the quick run's one two-action episode" if quick else
                                        f"stage 1's six (2.5 rad/s) and {len(series) - 6} episodes whose "
                                        "actions each take their own pace (module docstring)")
              + ", ζ with the package's "
              f"Inc-KSFA setting; stage 2's decision rule ({rule}) with each reversal threshold "
              "(−1: off, stage 2's rule as it chose it). Score = (start % + end %)/200 + F1@±3, mean over the "
              f"{len(series)} series; missed: actions no segment overlaps, of "
              f"{counts[0][2]}."), "",
             "| reversal | start % | end % | F1@±3 | score | missed | segments |", "|---|---|---|---|---|---|---|"]
    for i, p in enumerate(points):
        mark = " (best)" if i == b else " (off)" if i == off else ""
        lines.append(f"| {p['reversal']:g}{mark} | {scores[i, 0]:.2f} | {scores[i, 1]:.2f} | "
                     f"{scores[i, 2]:.3f} | {obj[i]:.4f} | {counts[i][0]} | {counts[i][1]} |")
    gain = float(obj[b] - obj[off])
    lines += ["", f"Best: reversal {points[b]['reversal']:g}, {gain:+.4f} over the cue off "
              f"(re-run margin {cal.REOPEN_MARGIN:g})."]
    where = {"calibration series": new_boundaries(series, labels["calibration series"], points[off], points[b])}
    if held:
        lines += ["", "## Held out: the cue off against the best threshold", "",
                  "| episodes | reversal | start % | end % | F1@±3 | score | missed | segments (true) |",
                  "|---|---|---|---|---|---|---|---|"]
        two = [points[off], points[b]]
        for name, ser in held.items():
            sc = cal.score_grid(ser, cal.batched_params(two), 2)
            for p, s in zip(two, sc):
                m, n, t = _misses(ser, p)
                lines.append(f"| {name} | {p['reversal']:g} | {s[0]:.2f} | {s[1]:.2f} | {s[2]:.3f} | "
                             f"{float(cal.objective(s)):.4f} | {m} | {n} ({t}) |")
            where[name] = new_boundaries(ser, labels[name], points[off], points[b])
    lines += ["", f"## Where the starts the cue adds fall (reversal {points[b]['reversal']:g} against off)", "",
              "Within ±3 frames of a true boundary; inside a kick (RKE, LKE: the leg extends, then retracts, "
              "a reversal inside one label); elsewhere. Gone: starts of the rule without the cue that it "
              "no longer has.", "",
              "| episodes | at a true boundary | inside a kick | elsewhere | gone |", "|---|---|---|---|---|"]
    for name, w in where.items():
        lines.append(f"| {name} | {w['true']} | {w['kick']} | {w['other']} | {w['gone']} |")
    lines += ["", NOTES.strip()]
    write_text(md_path, "\n".join(lines) + "\n")
    return [csv_path, md_path]


def read_best(path) -> float:
    """The best reversal threshold of a written ``reversal_calibration.csv``."""
    with open(path, newline="") as f:
        return float(next(r for r in csv.DictReader(f) if r["best"] == "1")["reversal"])


NOTES = """
## Notes

- **The package default.** `boundaries.REVERSAL_THRESHOLD`, this table's best, is `make_params`'s
  default reversal (`tests/test_segmentation_calibration.py` checks that it is the CSV's best row), and
  every report that segments frames (Table 3, Figs. 8–11, the held-out reports, the imitation runs) was
  regenerated with it; table3 and camera_placement keep the rule without it as a computed column.
  `selfimitate segment --reversal -1` turns it off. `boundaries.detect` needs the frames' cue
  (`boundaries.motion_turn`) with it. Feature streams have no picture: they run with it off and the flag
  is refused for them. Stages 1 and 2 (`segmentation_calibration`, `start_calibration`) chose their
  values before it and still score with it off (`segmentation_calibration.BEFORE_CUE`).
- What it costs is the kicks. A kick's leg extends and then retracts, a reversal inside one label, and
  at 1.5–3.25 rad/s the cue splits the kick there too: on the shuffled held-out sets most of the starts
  it adds are inside kicks (the table above), so their F1 falls with the extra segments while start and
  end accuracy still rise (the kick is matched by one of its pieces either way: results/table3.md,
  "Kicks"). Elsewhere the added starts are at true boundaries, the fast fluid pairs that min gap 2
  merges.
- Its weak side is a noisy picture. For sensor noise alone the cue sits near −0.5, the threshold, so in
  pauses where ζ already makes spurious pieces (σ ≥ 0.02) it splits some of them further: on Table 3's
  six episodes (results/table3.md, last column of "Other sensor-noise levels") spurious segments go
  13 → 15 at σ 0.02 and 14 → 25 at σ 0.03, though start and end accuracy still rise there. At σ ≤ 0.015
  it scores above the rule without it; at 0.5 rad/s it changes next to nothing (+0.001 in the fluid
  group); at 5.0 rad/s it scores +0.065 in the fluid group and the same in the fixed one (the "Other
  speeds" table; on the AVX-512 host of README's "Across machines" +0.05 and −0.009).
- The cue is computed from the frames Inc-KSFA reads (40×30, after any crop, steadying, deflicker and
  frame-rate matching), frame by frame in `segmenter.update` (`boundaries.turn_step`, 2·lag frames of
  memory) and in one pass in `selfimitate segment`; the decisions are made at the same frames as
  without it except at a reversed dip, whose end is decided on the frame rising out of it (one frame
  sooner than a real pause's end, after min gap 2).
- Why the calibration has its own episodes: on stage 1's six (2.5 rad/s) every threshold from −0.9 to
  −0.4 scores the same, so they cannot choose it. On Table 3's host that is 1.8971 against 1.8757 with
  the cue off (−0.3 … 0: 1.8897–1.8895): the fluid SQD + SQU of noise seeds 3 and 4, merged without the
  cue, split at any of them (start_calibration.md, notes); on the AVX-512 host no fluid pair merged there
  and no threshold of −0.4 or below changed the score. The paced episodes hold both what the cue mends
  (fast fluid pairs) and what it can break (slow actions, whose dips must stay bridged).
- Made on Table 3's host (the EPYC without AVX-512 of README's "Across machines"), on an empty episode
  cache. The AVX-512 host chose the same threshold: −0.5 scored 1.8426 there against 1.8389 for −0.4,
  +0.0243 over the cue off (here 1.8499, 1.8448, +0.0383), and left the same 8 of 720 held-out actions
  unmatched against 18 with the cue off.
"""
