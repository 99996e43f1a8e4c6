"""Held-out mixed speeds: the Table 3 episodes with each action at its own peak speed, drawn uniformly
from 1.0–4.0 rad/s, segmented with the defaults.

Table 3 and the calibration hold one speed per episode; a person demonstrating does not keep one pace.
The speed matters to Inc-KSFA beyond the size of each frame's change: ζ_t = δ_t / μ_{t−1} (eq. 18)
divides by the running mean of δ over the whole past, so a slow action after fast ones is measured
against a mean the fast ones raised. Episodes: ``EpisodeSpec(ACTION_LABELS, 1.0, group,
speed_max=4.0, seed=s)`` (``selfimitate simulate --speed 1 --speed-max 4 --seed s``) for three draws
s = 0, 1, 2 (the draw also seeds the sensor noise, σ = 0.01), both groups, MJX. Beside them, Table 3's
six episodes (one speed each) scored in the same run.

Writes results/mixed_speeds.csv (one row per episode), results/mixed_speeds_actions.csv (one row per
action of the mixed episodes: its speed, the one before it, its scores) and results/mixed_speeds.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "mixed_speeds"
HELP = "Inc-KSFA when every action has its own speed (1-4 rad/s in one episode) against Table 3's one speed each"

NOISE, MARGIN, LO, HI = 0.01, 3, 1.0, 4.0
SEEDS, GROUPS, TABLE3_SPEEDS = (0, 1, 2), ("fixed", "fluid"), (1.0, 2.5, 4.0)
FIELDS = ("condition", "group", "seed", "speed", "acc_start", "acc_end", "f1", "err_start", "err_end",
          "segments", "actions", "frames")
ACTION_FIELDS = ("group", "seed", "index", "label", "speed", "prev_speed", "frames", "acc_start", "acc_end")
#: the action's own speed (rad/s) bins, and "the one before" faster / slower by more than this
BINS, STEP = ((1.0, 2.0), (2.0, 3.0), (3.0, 4.0)), 1.0


def mixed_spec(group: str, seed: int):
    """The mixed-speed episode of ``group`` and draw ``seed`` (sensor noise σ = NOISE, seeded too)."""
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec

    return EpisodeSpec(ACTION_LABELS, LO, group, seed=seed, noise=NOISE, speed_max=HI)


def evaluate(seeds=SEEDS, groups=GROUPS, table3_speeds=TABLE3_SPEEDS, progress=True):
    """``(rows, action_rows)``: per episode, and per action of the mixed episodes."""
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    todo = [("mixed", g, s, None) for g in groups for s in seeds]
    todo += [("Table 3", g, 0, v) for g in groups for v in table3_speeds]
    rows, action_rows = [], []
    for condition, group, seed, speed in pbar(todo, enabled=progress, desc="mixed speeds", unit="episode"):
        mixed = condition == "mixed"
        spec = mixed_spec(group, seed) if mixed else EpisodeSpec(ACTION_LABELS, speed, group, seed=seed,
                                                                  noise=NOISE)
        ep = simulate(spec, progress=False)
        res = segment_frames(ep.frames, progress=False)
        sc = score_segments(res["segments"], ep.starts, ep.ends, margin=MARGIN)
        rows.append(dict(condition=condition, group=group, seed=seed, speed=-1.0 if mixed else speed,
                         acc_start=sc.acc_start, acc_end=sc.acc_end, f1=sc.f1, err_start=sc.err_start,
                         err_end=sc.err_end, segments=len(res["segments"]), actions=len(ep.starts),
                         frames=ep.num_frames))
        if mixed:
            v = np.asarray(spec.speeds())
            for i, label in enumerate(ep.labels):
                action_rows.append(dict(group=group, seed=seed, index=i, label=label, speed=float(v[i]),
                                        prev_speed=float(v[i - 1]) if i else -1.0,
                                        frames=int(ep.ends[i] - ep.starts[i] + 1),
                                        acc_start=float(sc.per_action_acc_start[i]),
                                        acc_end=float(sc.per_action_acc_end[i])))
    return rows, action_rows


def binned(action_rows: list[dict]) -> list[dict]:
    """Mean start / end accuracy of the mixed episodes' actions by their own speed: all of them, then by
    the action before (faster by more than :data:`STEP` rad/s, within it, slower by more; first
    actions only in "all"). Empty groups are left out."""
    out = []
    for lo, hi in BINS:
        inbin = [r for r in action_rows if lo <= r["speed"] < hi or (hi == BINS[-1][1] and r["speed"] == hi)]
        after = [r for r in inbin if r["index"] > 0]
        for name, sel in (("all", inbin),
                          (f"after a faster one (by > {STEP:g})", [r for r in after if r["prev_speed"] > r["speed"] + STEP]),
                          (f"after one within {STEP:g}", [r for r in after if abs(r["prev_speed"] - r["speed"]) <= STEP]),
                          (f"after a slower one (by > {STEP:g})", [r for r in after if r["prev_speed"] < r["speed"] - STEP])):
            if sel:
                out.append(dict(bin=f"{lo:g}–{hi:g}", which=name, n=len(sel),
                                acc_start=float(np.mean([r["acc_start"] for r in sel])),
                                acc_end=float(np.mean([r["acc_end"] for r in sel]))))
    return out


NOTES = """
## Notes

- Mixed: every action's peak speed uniform in 1.0–4.0 rad/s, one draw per seed (`EpisodeSpec.speeds`,
  its own stream of the seed; the sensor noise uses the seed too). A move too short to reach its
  speed within its two 0.25 s velocity ramps peaks lower, as in every episode.
- Mixed speeds hold, within what a boundary or two moves: score 1.8245 against Table 3's 1.8267
  (fixed 1.8380 against 1.8423, fluid 1.8109 against 1.8111); starts are higher (94.55 against
  92.20 %; Table 3's lowest are its 1.0 rad/s episodes', 89.07 and 89.36 %), ends and F1 lower
  (93.48 / 0.884 against 95.08 / 0.890). On the AVX-512 host (README, "Across machines") the same code
  scored 1.8291 against 1.8246, so which of the two leads is not a finding. The reversal cue (the
  default since stage 3, results/reversal_calibration.md), against the same ζ without it, adds a
  segment to the fluid draws 0 and 1 (32 → 33; 1.7386 → 1.7561 and 1.8036 → 1.8212), raises the fixed
  draw 0 (1.8021 → 1.8180, F1 0.873 → 0.889) and moves the fixed draws 1 and 2 by less than 0.001
  (the fluid draw 2 was not measured without it); Table 3's six gain 1.8161 → 1.8267.
- A slow action after fast ones starts as well, although ζ divides by the running mean of δ, but for
  the kicks: the 1–2 rad/s actions after one faster by more than 1 rad/s start at 89.70 % against
  96.24 % after one within 1 rad/s, and the gap is two actions, RKE of draw 1 in both groups (1.73
  rad/s after 3.56: starts 10.1 and 12.4 %, ends 99.2 and 98.4 %), a kick matched by its last piece as
  in Table 3 (every kick here has one boundary at 98–100 % and the other at 10–17 %); without them
  96.83 % (22 actions). Their ends are higher (97.56 against 96.20 %, 24 and 38 actions). Over all
  actions after the first, the correlation of the speed drop from the action before with the start /
  end accuracy is −0.07 / +0.15. The two groups share the three draws, so each of the 90 drawn speeds
  is in the bins twice, once per group.
- Table 3's rows are its six episodes segmented in this run, on the machine Table 3 was made on (the
  EPYC without AVX-512).
"""


def write(rows: list[dict], action_rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import mean_by, rounded

    out.mkdir(parents=True, exist_ok=True)
    rows, action_rows = rounded(rows), rounded(action_rows)
    csv_path = write_rows_csv(out / "mixed_speeds.csv", rows, FIELDS)
    act_path = write_rows_csv(out / "mixed_speeds_actions.csv", action_rows, ACTION_FIELDS)
    md_path = out / "mixed_speeds.md"
    lines = [
        "# Held-out mixed speeds — Inc-KSFA when every action has its own speed",
        "",
        f"Command: `{command}`",
        "",
        "The 30 actions of Table 3 with each action's peak speed drawn uniformly from "
        f"{LO:g}–{HI:g} rad/s in one episode (`EpisodeSpec(speed_max=)`, `selfimitate simulate --speed-max`), "
        f"three draws (seeds {', '.join(map(str, SEEDS))}) × fixed / fluid, MJX, sensor noise σ = {NOISE}, "
        "the package defaults (chosen on one speed per episode); beside them Table 3's six episodes (one "
        "speed each: 1.0, 2.5, 4.0 rad/s), scored in the same run. Scored as Table 3 (F1 within ±3 frames).",
        "",
        "| episodes | group | start % | end % | F1@±3 | score | segments (true 30) |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in mean_by(rows, ("condition", "group")):
        lines.append(f"| {s['condition']} | {s['group']} | {s['acc_start']:.2f} | {s['acc_end']:.2f} | "
                     f"{s['f1']:.3f} | {s['score']:.4f} | {', '.join(map(str, s['segments']))} |")
    for s in mean_by(rows, ("condition",)):
        lines.append(f"| {s['condition']} | both | {s['acc_start']:.2f} | {s['acc_end']:.2f} | "
                     f"{s['f1']:.3f} | {s['score']:.4f} | |")
    lines += ["", "The mixed episodes' actions by their own speed, and by the speed of the action before "
              "(rad/s):", "",
              "| own speed (rad/s) | actions | n | start % | end % |", "|---|---|---|---|---|"]
    for b in binned(action_rows):
        lines.append(f"| {b['bin']} | {b['which']} | {b['n']} | {b['acc_start']:.2f} | {b['acc_end']:.2f} |")
    lines += ["", "Score: (start % + end %)/200 + F1, the calibration's. Per episode:", "",
              "| episodes | group | speed (rad/s) | seed | start % | end % | F1 | segments | frames |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        pace = f"{LO:g}–{HI:g} drawn" if r["condition"] == "mixed" else f"{r['speed']:g}"
        lines.append(f"| {r['condition']} | {r['group']} | {pace} | {r['seed']} | {r['acc_start']:.2f} | "
                     f"{r['acc_end']:.2f} | {r['f1']:.3f} | {r['segments']} | {r['frames']} |")
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, act_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    rows, action_rows = evaluate(seeds=(0,) if quick else SEEDS, groups=("fluid",) if quick else GROUPS,
                                 table3_speeds=(4.0,) if quick else TABLE3_SPEEDS)
    command = "selfimitate reproduce mixed_speeds" + (" --quick" if quick else "")
    return write(rows, action_rows, Path(args.out), command)
