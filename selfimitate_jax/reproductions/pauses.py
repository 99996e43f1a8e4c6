"""Held-out pauses: the Table 3 fixed-group episodes with other still times between the actions,
segmented with the defaults.

The defaults were chosen on episodes whose demonstrator holds still exactly 1.0 s (``FIXED_PAUSE``)
between actions; a person demonstrating does not keep time. Here the 30 actions at 1.0, 2.5 and
4.0 rad/s are performed with every pause 0.25, 0.5, 2.0 or 3.0 s, or each drawn uniformly from
0.25–2.0 s (``EpisodeSpec(pause=, pause_max=)``, ``selfimitate simulate --pause --pause-max``), MJX
as the dataset, sensor noise σ = 0.01 (seed 0). 1.0 s is Table 3's own fixed group. A pause of 0.25 s
is 7.5 frames: less than the rule's join gap (12), so two actions separated by it are one stretch of ζ
above the low level that the rule must split at its dip.

Scores as Table 3's (±3 frames). ``merged``: true actions no detected segment is matched to although
one overlaps them, a segment matched to a neighbour (the pause between them was not seen: the one-to-one
matching gives a segment to one action only); ``spurious``: detected segments overlapping no action.

Writes results/pauses.csv (one row per pause and episode) and results/pauses.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "pauses"
HELP = "Inc-KSFA when the demonstrator pauses 0.25-3 s (or irregularly) between actions instead of 1 s"

NOISE, SEED, MARGIN = 0.01, 0, 3
#: (name, group, pause s, pause_max s); pause None: the group's own (fixed: Table 3's 1.0 s each)
CONDITIONS = (("0.25 s", "fixed", 0.25, None), ("0.5 s", "fixed", 0.5, None),
              ("1.0 s (Table 3)", "fixed", None, None), ("2.0 s", "fixed", 2.0, None),
              ("3.0 s", "fixed", 3.0, None), ("0.25–2.0 s, irregular", "fixed", 0.25, 2.0),
              ("none (fluid, Table 3)", "fluid", None, None))
SPEEDS = (1.0, 2.5, 4.0)
#: (name, the decision rule's values that differ from the defaults), decided on the same ζ
RULES = (("default", {}), ("join gap 0", {"join_gap": 0}))
FIELDS = ("condition", "rule", "group", "speed", "acc_start", "acc_end", "f1", "err_start", "err_end",
          "latency", "segments", "actions", "merged", "spurious", "frames", "pause_min_s", "pause_max_s")


def spec_of(group: str, pause, pause_max, speed: float):
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    return EpisodeSpec(ACTION_LABELS, speed, group, seed=SEED, noise=NOISE, pause=pause, pause_max=pause_max)


def merged_actions(segments, starts, ends, matched) -> int:
    """How many true actions were swallowed by a neighbour's segment: no detected segment is matched to
    them (``matched``, one-to-one: ``metrics.score_segments``) although one that is matched to another
    action overlaps them."""
    pred = np.asarray(segments, np.int64).reshape(-1, 2)
    m = np.asarray(matched)
    used = np.zeros(len(pred), bool)
    used[m[m >= 0]] = True
    return int(sum(1 for i, (s, e) in enumerate(zip(starts, ends))
                   if m[i] < 0 and np.any(used & (pred[:, 0] <= e) & (pred[:, 1] >= s))))


def evaluate(conditions=CONDITIONS, speeds=SPEEDS, rules=RULES, progress=True) -> list[dict]:
    import jax.numpy as jnp

    from selfimitate_jax import boundaries
    from selfimitate_jax.commands.learn import label_segments
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import simulate

    rows = []
    todo = [(c, s) for c in conditions for s in speeds]
    for (name, group, pause, pause_max), speed in pbar(todo, enabled=progress, desc="pauses", unit="episode"):
        ep = simulate(spec_of(group, pause, pause_max, speed), progress=False)
        res = segment_frames(ep.frames, progress=False)
        zeta = jnp.asarray(res["zeta"])  # at 30 fps one value per frame
        gaps = (ep.starts[1:] - ep.ends[:-1] - 1) / ep.fps  # still frames between actions, in s
        for rule, values in rules:
            if values:
                bparams = boundaries.make_params(**values)
                segs, decided = boundaries.segment_series(zeta, bparams, res["turn"], res["energy"])
            else:
                segs, decided = res["segments"], res["decided"]
            sc = score_segments(segs, ep.starts, ep.ends, margin=MARGIN, decided_at=[d[0] for d in decided])
            rows.append(dict(condition=name, rule=rule, group=group, speed=speed, acc_start=sc.acc_start,
                             acc_end=sc.acc_end, f1=sc.f1, err_start=sc.err_start, err_end=sc.err_end,
                             latency=sc.latency, segments=len(segs), actions=len(ep.starts),
                             merged=merged_actions(segs, ep.starts, ep.ends, sc.matched),
                             spurious=label_segments(segs, ep.starts, ep.ends, ep.labels).count("none"),
                             frames=ep.num_frames, pause_min_s=float(gaps.min()),
                             pause_max_s=float(gaps.max())))
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Means over the speeds of each (condition, rule), with the merged and spurious counts summed."""
    from selfimitate_jax.reproductions._heldout import SCORED, mean_by

    out = mean_by(rows, ("condition", "rule"), SCORED + ("err_start", "err_end"))
    for s in out:
        sel = [r for r in rows if (r["condition"], r["rule"]) == (s["condition"], s["rule"])]
        s["merged"] = sum(r["merged"] for r in sel)
        s["spurious"] = sum(r["spurious"] for r in sel)
    return out


NOTES = """
## Notes

- Pause: the still frames between one action's last commanded frame and the next one's first (columns
  `pause_min_s` / `pause_max_s` of the CSV; 0.25 s is 7–8 frames at 30 fps).
- From 0.5 s to 3.0 s, and irregular pauses of 0.25–2.0 s, the defaults hold within 0.07 of the 1.0 s
  they were chosen at. 0.25 s is the one that fails, and the cause is the join (`boundaries`): a start
  confirmed at most `join_gap` (12) frames after the last end shares one boundary with it, at the frame
  of least ζ in the gap, because between two fluid actions the velocity passes through zero and ζ dips
  below the low level for a few frames. A 0.25 s pause is such a gap too: the end of one action and the
  start of the next are put on one frame inside the pause, about half of it from each true boundary,
  outside F1's ±3 frames. No pair is merged into one segment; the boundaries are misplaced.
- By the gap alone the two cannot be told apart (measured with stage 1's decision point, cue off, on
  Table 3's host; the AVX-512 host's hand count of README's "Across machines" in brackets). Between
  detected segments decided without joins (the frames between the segments matched to two neighbouring
  actions), the gap is 1–6.5 frames (10th–90th percentile, median 3) at a fluid boundary and 7–13
  (median 10) in a 0.25 s pause [1–5, 7–11], and the join gap trades one for the other: on these series
  join gap 0 / 3 / 5 / 8 / 12 frames scores 1.728 / 1.739 / 1.739 / 1.650 / 1.392 on the 0.25 s pauses
  [1.737 / 1.745 / 1.742 / 1.646 / 1.398] and 1.475 / 1.609 / 1.679 / 1.724 / 1.745 on the fluid group
  [1.474 / 1.600 / 1.679 / 1.726 / 1.747]. Nor does ζ inside the gap separate them: its longest run
  below the noise reference ν is 0–4 frames at a fluid boundary and 1–10 in a 0.25 s pause (medians 2
  and 3) [1–4, 1–9]. With the package's rule (stage 2's start lead and onset gate, stage 3's reversal
  cue) the gaps are 1–4 frames (median 1) and 5.5–12 (median 7), still overlapping, and join gap 0 / 3 /
  5 / 8 / 12 scores 1.814 / 1.820 / 1.822 / 1.788 / 1.483 on the 0.25 s pauses and 1.542 / 1.649 /
  1.740 / 1.802 / 1.811 on the fluid group (12 and 0 are the table's rows). Join gap 8 would give 0.009
  of the fluid group for 0.305 on these pauses, but these are held-out episodes: the calibration's
  fixed group pauses 1.0 s, where 12 was chosen, and the default is not re-chosen on what it is tested
  on.
- So the default stays as chosen (with the fluid group), and a demonstrator known to hold still between
  actions, even briefly, is segmented with `segment --join-gap 0`: on the 0.25 s pauses ends 85.6 →
  94.4 %, F1 0.629 → 0.883, starts 85.1 → 91.8 %; on pauses of 0.5 s and longer it moves the score by
  −0.010 to +0.030.
- The reversal cue (the default since stage 3, results/reversal_calibration.md) moved the 4.0 rad/s
  episodes. With pauses of 0.5–3.0 s each has one segment more, overlapping no action (the spurious
  column), and ends 1.0–1.3 points higher. At 0.25 s and in the fluid episode one action was unmatched
  without it (in the fluid episode BAL180, merged with BAR180: results/table3.md); now every action is
  matched (start / end 79.1 / 77.2 → 81.8 / 83.3 % at 0.25 s, 88.8 / 90.1 → 92.8 / 95.7 % fluid; the
  same ζ decided with `--reversal -1`, measured on this host).
- The 1.0 s and fluid rows are Table 3's episodes, and this report was made on Table 3's host (the
  EPYC without AVX-512 of README's "Across machines", on an empty episode cache).
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import per_episode_lines, rounded

    out.mkdir(parents=True, exist_ok=True)
    rows = rounded(rows)
    csv_path, md_path = write_rows_csv(out / "pauses.csv", rows, FIELDS), out / "pauses.md"
    lines = [
        "# Held-out pauses — Inc-KSFA when the demonstrator pauses longer, shorter or irregularly",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 fixed-group episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s) with the still time between "
        "actions changed (`EpisodeSpec(pause=, pause_max=)`, `selfimitate simulate --pause --pause-max`; "
        f"irregular: each pause uniform in the range, seeded), MJX, sensor noise σ = {NOISE} (seed {SEED}), "
        "segmented with the package defaults, which were chosen with 1.0 s pauses and the fluid group's "
        "none (last rows: Table 3's fluid episodes). Each episode's ζ is also decided without joining "
        "(`segment --join-gap 0`: every gap below the low level is a pause). Scored as Table 3 (F1 within "
        "±3 frames). Merged: true actions sharing their detected segment with another; spurious: detected "
        "segments overlapping no action.",
        "",
        "| pause | rule | start % | end % | F1@±3 | score | err start / end (fr) | merged | spurious | "
        "segments (true 30): 1.0, 2.5, 4.0 rad/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary(rows):
        lines.append(f"| {s['condition']} | {s['rule']} | {s['acc_start']:.2f} | {s['acc_end']:.2f} | "
                     f"{s['f1']:.3f} | {s['score']:.4f} | {s['err_start']:.2f} / {s['err_end']:.2f} | "
                     f"{s['merged']} | {s['spurious']} | {', '.join(map(str, s['segments']))} |")
    lines += per_episode_lines(rows, ("pause", "rule"), lambda r: (r["condition"], r["rule"]))
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    conditions = CONDITIONS[:1] if quick else CONDITIONS
    rows = evaluate(conditions=conditions, speeds=(4.0,) if quick else SPEEDS)
    command = "selfimitate reproduce pauses" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)
