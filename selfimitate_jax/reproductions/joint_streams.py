"""Inc-KSFA on the demonstrator's joint angles as a feature stream (a robot's joint log), not its picture.

``selfimitate segment`` takes any (T, C) stream (:mod:`selfimitate_jax.streams`); the stream defaults
(:class:`~selfimitate_jax.streams.StreamSegmentOptions`) were chosen on CMU mocap6 (results/mocap6.md):
human exercise routines at 10 fps, bouts of tens of seconds, noisy. This report runs them on the DARwIn-OP
demonstrator's own 20 joint angles at 30 fps, as its Dynamixel MX-28 servos read them (4096 steps a turn),
on Table 3's six episodes and results/repeated_frames.md's six held-out ones, each read clean and with
encoder jitter, beside a grid of the rule's threshold τ, minimum gap and delay embedding; the grid point
chosen on Table 3's six (the calibration's score, (start % + end %) / 200 + F1, over both readings) is
then read on the held-out six, which took no part in the choice.

Writes results/joint_streams.csv and results/joint_streams.md.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

NAME = "joint_streams"
HELP = ("Inc-KSFA on the demonstrator's joint angles as a stream (a robot's joint log): the stream defaults "
        "and a rule chosen on Table 3's six, read on six held-out episodes")

#: A Dynamixel MX-28's position resolution: 4096 steps a turn (0.088°).
RESOLUTION = 2.0 * math.pi / 4096
TAUS = (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 2.0)
MIN_GAPS_S = (1 / 30, 2 / 30, 0.1, 0.2, 0.3, 0.5, 1.0)  # 1, 2, 3, 6, 9, 15 and 30 frames at 30 fps
LAGS = (1, 3)
MARGIN = 3  # frames: ±0.1 s at 30 fps, as Table 3
#: A servo's reading of a still pose is not always the same step: each sample of the "jitter" reading is
#: one step off, up or down, with this probability (seeded per episode: :func:`jittered`).
JITTER = 0.1
READINGS = ("clean", "jitter")
FIELDS = ("set", "group", "speed", "reading", "tau", "min_gap_s", "lags", "acc_start", "acc_end", "f1",
          "err_start", "err_end", "segments", "actions")


def joint_stream(ep):
    """An episode's demonstrator joint angles (rad) as its servos read them: rounded to :data:`RESOLUTION`."""
    from selfimitate_jax import streams
    from selfimitate_jax.sim import JOINT_NAMES

    q = np.round(np.asarray(ep.joints, np.float64) / RESOLUTION) * RESOLUTION
    return streams.Stream(data=q, fps=float(ep.fps), channel_names=tuple(JOINT_NAMES),
                          units=("rad",) * q.shape[1], source=f"{ep.spec.group} {ep.spec.speed:g} rad/s")


def jittered(stream, spec):
    """``stream`` (:func:`joint_stream`) with encoder jitter: each sample one :data:`RESOLUTION` step up or
    down with probability :data:`JITTER`, the draw seeded by the episode (its group, speed and seed)."""
    import dataclasses
    import zlib

    rng = np.random.default_rng(zlib.crc32(f"{spec.group} {spec.speed:g} {spec.seed}".encode()))
    shape = stream.data.shape
    off = rng.choice(np.array([-1.0, 1.0]), size=shape) * (rng.random(shape) < JITTER)
    return dataclasses.replace(stream, data=stream.data + RESOLUTION * off)


def grid():
    """The rules tried: every (τ, minimum gap in s, lags), the stream defaults' among them."""
    return list(itertools.product(TAUS, MIN_GAPS_S, LAGS))


def evaluate(todo=None, rules=None, progress: bool = True) -> list[dict]:
    """One row per episode of ``todo`` (:func:`selfimitate_jax.reproductions.lossy_copies.episodes`) and
    rule of ``rules`` (:func:`grid`)."""
    import dataclasses

    from selfimitate_jax import streams
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.reproductions.lossy_copies import episodes
    from selfimitate_jax.sim import simulate

    todo = episodes() if todo is None else todo
    rules = grid() if rules is None else rules
    base = streams.StreamSegmentOptions()
    rows = []
    total = len(todo) * len(READINGS) * len(rules)
    with pbar(total=total, enabled=progress, desc="joint streams", unit="run") as bar:
        for which, spec in todo:
            ep = simulate(spec, progress=False)
            clean = joint_stream(ep)
            for reading, stream in zip(READINGS, (clean, jittered(clean, spec))):
                for tau, gap, lags in rules:
                    opts = dataclasses.replace(base, tau=tau, min_gap_s=gap, lags=lags)
                    seg = streams.segment_stream(stream, opts)
                    sc = score_segments([list(s) for s in seg.segments], ep.starts, ep.ends, margin=MARGIN)
                    rows.append(dict(set=which, group=spec.group, speed=spec.speed, reading=reading, tau=tau,
                                     min_gap_s=gap, lags=lags, acc_start=sc.acc_start, acc_end=sc.acc_end,
                                     f1=sc.f1, err_start=sc.err_start, err_end=sc.err_end,
                                     segments=len(seg.segments), actions=len(ep.starts)))
                    bar.update(1)
    return rows


def score(row: dict) -> float:
    """The calibration's score: (start % + end %) / 200 + F1."""
    return (row["acc_start"] + row["acc_end"]) / 200 + row["f1"]


def rule_of(row: dict) -> tuple:
    """A row's rule: ``(τ, minimum gap in s, lags)``."""
    return (row["tau"], row["min_gap_s"], row["lags"])


def by_rule(rows: list[dict], which: str, reading: str | None = None) -> dict:
    """``{(τ, gap, lags): mean score over the episodes of set `which`}``, of one ``reading`` (None: both)."""
    out: dict = {}
    for r in rows:
        if r["set"] == which and reading in (None, r["reading"]):
            out.setdefault(rule_of(r), []).append(score(r))
    return {k: float(np.mean(v)) for k, v in out.items()}


def choose(rows: list[dict]) -> tuple:
    """The rule of the best mean score on Table 3's six, clean and jittered readings together (ties: the
    first of :func:`grid`'s order)."""
    table3 = by_rule(rows, "Table 3")
    return max(table3, key=lambda k: table3[k])


def default_rule() -> tuple:
    from selfimitate_jax.streams import StreamSegmentOptions

    o = StreamSegmentOptions()
    return (o.tau, o.min_gap_s, o.lags)


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import paired, rounded

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = write_rows_csv(out / "joint_streams.csv", rows, FIELDS), out / "joint_streams.md"
    t3, ho = by_rule(rows, "Table 3"), by_rule(rows, "held out")
    part = {(w, rd): by_rule(rows, w, rd) for w in ("Table 3", "held out") for rd in READINGS}
    chosen, default = choose(rows), default_rule()

    def name(rule):
        return f"τ {rule[0]:g}, gap {rule[1]:.3g} s, lags {rule[2]}"

    lines = [
        "# Inc-KSFA on the demonstrator's joint angles as a stream — the stream defaults and a rule chosen "
        "on Table 3's six",
        "",
        f"Command: `{command}`",
        "",
        "The DARwIn-OP demonstrator's 20 joint angles at 30 fps (rad, rounded to the MX-28's 4096 steps a "
        "turn) of Table 3's six episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid) and "
        "results/repeated_frames.md's six shuffled held-out ones, segmented by `streams.segment_stream` "
        "with the stream defaults but for the threshold τ, the minimum gap and the delay embedding's lags "
        f"(0.2 s apart; 1: none). Each episode is read twice: clean, and with encoder jitter (each sample "
        f"one step off, up or down, with probability {JITTER:g}; seeded per episode). Scored as Table 3 (F1 "
        f"within ±{MARGIN} frames); score = (start % + end %) / 200 + F1. The rule is chosen on Table 3's "
        "six, both readings together; the held-out six took no part in it.",
        "",
        "| rule | Table 3's six | clean | jitter | held out | clean | jitter |",
        "|---|---|---|---|---|---|---|",
    ]

    def cells(rule):
        return " | ".join(f"{d.get(rule, float('nan')):.4f}" for d in (
            t3, part["Table 3", "clean"], part["Table 3", "jitter"], ho, part["held out", "clean"],
            part["held out", "jitter"]))

    ranked = sorted(t3, key=lambda k: -t3[k])
    best_clean = max(part["Table 3", "clean"], key=lambda k: part["Table 3", "clean"][k])
    extra = [k for k in (best_clean, default) if k not in ranked[:10]]
    for rule in ranked[:10] + extra:
        tag = (" (chosen)" if rule == chosen else " (the stream defaults)" if rule == default
               else " (best clean)" if rule == best_clean else "")
        lines.append(f"| {name(rule)}{tag} | {cells(rule)} |")
    lines += ["", f"Per episode, the stream defaults ({name(default)}) → the chosen rule ({name(chosen)}):", "",
              "| episodes | group | speed | reading | start % | end % | F1 | segments (true) |",
              "|---|---|---|---|---|---|---|---|"]
    for r, c in paired(rows, lambda x: rule_of(x) == default, lambda x: rule_of(x) == chosen,
                       ("set", "group", "speed", "reading")):
        lines.append(f"| {r['set']} | {r['group']} | {r['speed']:g} | {r['reading']} | "
                     f"{r['acc_start']:.1f} → {c['acc_start']:.1f} | {r['acc_end']:.1f} → {c['acc_end']:.1f} | "
                     f"{r['f1']:.3f} → {c['f1']:.3f} | {r['segments']} → {c['segments']} ({r['actions']}) |")
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


NOTES = """
## Notes

- **Why the stream defaults fail here**: they were chosen on mocap6 (human routines at 10 fps, noisy,
  bouts of tens of seconds). On the robot's joints, whose encoders read a still pose as the same steps
  frame after frame, ζ is near 0 in a pause and 0.1 – 5 in a motion after the first (whose ζ is above
  100; by hand on Table 3's fixed 2.5 rad/s episode, its joints unrounded): the defaults' τ = 2 misses
  most actions, and their minimum gap of 1 s, with the 0.4 s the delay
  embedding spreads a motion over, is longer than Table 3's 1 s pauses, so the actions it does find
  merge. Averaged over Table 3's six: start 22.2 %, end 21.8 %, F1 0.114.
- **The rule chosen** on Table 3's six, clean and jittered readings together: τ 0.002, a minimum gap of
  1 frame (0.0333 s), no delay embedding (lags 1); on the CLI `selfimitate segment joints.csv --tau 0.002
  --min-gap 1 --lags 1` at 30 fps (the gap is in the stream's frames). Table 3's six, clean: start
  94.4 %, end 95.2 %, F1 0.738 (fixed 94.7 / 95.3 / 0.889, fluid 94.2 / 95.1 / 0.587); jittered 89.4 /
  90.3 / 0.713. Held out, clean: 92.6 / 92.6 / 0.740 (fixed 94.9 / 95.1 / 0.876, fluid 90.3 / 90.1 /
  0.603); jittered 86.7 / 87.8 / 0.700. τ sits near the noise gate's own level: the still steps give
  ζ ≈ 0, so a motion of a few steps a frame starts an action.
- **Jitter is why τ is not smaller, and where the choice is weakest.** On the clean readings alone the
  score rises as τ falls to 0.0005 (Table 3's six 1.7066; τ 0 is far worse, 1.30, by hand), but with
  jitter the small τ take its steps for motion: τ 0.0005 scores 1.5210 jittered, 0.002 1.6116, 0.005
  1.6166. Held out, τ 0.005 with a 1-frame gap is best of the 154 rules (1.6638; jittered 1.6649 against
  the chosen rule's 1.5723), the chosen one fourth (1.6190): for a servo whose still reading wanders,
  `--tau 0.005 --min-gap 1 --lags 1` held up better.
- **Where it falls short**: F1, from extra segments (38 – 40 against 30). By hand at 2.5 rad/s (with the
  rule chosen before the jittered reading, τ 0.01 and a 2-frame gap): the fixed
  episode's ten extra segments are the kicks' (RKE, LKE), each cut into six pieces where the joints stand
  still between the kick's phases (as the video rule cuts them without its bridge: results/table3.md);
  in the fluid episode the kicks again (six and seven pieces) and a piece of a frame or two at the start
  of three actions, where the action before them ends. A kick's phases meet at rest for an instant, as
  two fluid actions do, so no gap length tells them apart. The video pipeline scores higher on the same
  six (results/table3.md: 92.20 % / 95.08 % / F1 0.890 with its defaults).
- **What was in view**: the grid was first τ 0.05 … 2 and gaps 0.1 … 1 s; its best (τ 0.05, 0.1 s, lags
  1) lay on the edge, so the grid was widened, to gaps of 1 and 2 frames and τ 0.01 and 0.005 (chosen
  then, on clean readings: τ 0.01, a 2-frame gap; now 1.6225 with both readings, 1.6113 held out), and
  then to τ 0.002, 0.001 and 0.0005 with the jittered reading added and the choice set, before the run,
  on both readings. The chosen τ is interior (0.001 scores 1.6461, 0.0005 1.6138); a 1-frame gap is the
  least there is. The held-out scores were read only after each choice. Best with the delay embedding
  kept (lags 3): τ 0.05, a 1-frame gap, 0.9280 on Table 3's six.
- **Held out further**, by hand: eight of results/fresh_episodes.md's episodes (seeds 31, 34, … 52:
  other paces and pauses), clean and with jitter of its own draw, a 1-frame gap: τ 0.002 1.682 / 1.553,
  τ 0.005 1.663 / 1.630, τ 0.01 1.643 / 1.626; the stream defaults 0.332 clean; the earlier rule (τ
  0.01, 2-frame gap) 1.641 / 1.603.
- **Dropped samples**, by hand (the chosen rule, clean readings): 10 / 20 / 30 % of each episode's
  samples dropped (`variable_rate.dropped`, seeds 0, 1, 2) and the rest segmented as they come or, with
  their times, on the recorder's clock (`streams.segment_on_clock`), scored in the episode's frames.
  Table 3's six: 1.664 / 1.625 / 1.543 as they come, 1.678 / 1.659 / 1.612 on the clock (whole: 1.686);
  held out 1.637 / 1.565 / 1.526 and 1.645 / 1.592 / 1.551 (whole: 1.666).
- **Not measured**: a servo whose still reading wanders more than a step, other rates than 30 fps, real
  robot logs. The stream defaults stay mocap6's: this rule is for a clean joint log.
"""


def read_rows(path: Path) -> list[dict]:
    """The rows of a joint_streams CSV, typed as :func:`evaluate` makes them."""
    from selfimitate_jax.io import read_rows_csv

    return read_rows_csv(path, texts=("set", "group", "reading"), ints=("lags", "segments", "actions"))


def run(args) -> list[Path]:
    """Every episode and rule; with ``--quick`` Table 3's fixed 2.5 rad/s episode and four rules."""
    from selfimitate_jax.reproductions.lossy_copies import episodes

    quick = bool(getattr(args, "quick", False))
    if quick:
        todo = episodes(heldout=False, speeds=(2.5,), groups=("fixed",))
        rows = evaluate(todo, [default_rule(), (0.1, 0.2, 1), (0.2, 0.3, 1), (0.1, 0.2, 3)])
    else:
        rows = evaluate()
    return write(rows, Path(args.out), f"selfimitate reproduce {NAME}" + (" --quick" if quick else ""))
