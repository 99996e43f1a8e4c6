"""Held-out repeats: the Table 3 episodes performed twice over in one stream (the 30 actions, then the
30 again: 60 actions), segmented with the defaults, each pass scored on its own.

Inc-KSFA is incremental: by the second pass every pose is in its dictionary, the whitening and the slow
features have seen every motion, and the 256-atom dictionary is full (its stated policy, ``replace_lru``,
replaces the least recently matched atom). The defaults were chosen on single passes. A segmenter
that reads only novelty would go quiet on the repeats; ζ compares each frame's slow-feature change
with its running mean (eq. 18), so it should not.

Episodes: ``EpisodeSpec(ACTION_LABELS * 2, speed, group)``, MJX, sensor noise σ = 0.01 (seed 0); both
groups, 1.0 / 2.5 / 4.0 rad/s. A detected segment belongs to the pass its start falls in (the passes
are split halfway between the 30th action's end and the 31st's start). The dictionary columns:
atoms admitted and replaced by the end of the first pass (the same online run stopped there) and of
the stream.

Writes results/repeats.csv (one row per episode and pass) and results/repeats.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "repeats"
HELP = "Inc-KSFA on the 30 actions performed twice in one stream: the second pass against the first"

NOISE, SEED, MARGIN, PASSES = 0.01, 0, 3, 2
SPEEDS, GROUPS = (1.0, 2.5, 4.0), ("fixed", "fluid")
FIELDS = ("group", "speed", "pass", "acc_start", "acc_end", "f1", "err_start", "err_end", "segments",
          "actions", "admitted", "replaced", "capacity", "frames")


def pass_of(segments, split: int) -> np.ndarray:
    """``(S,)`` 1 or 2: the pass each detected segment's start falls in (``split`` is pass 1's last
    frame)."""
    starts = np.asarray([s[0] for s in segments], int).reshape(-1)
    return np.where(starts <= split, 1, 2)


def evaluate(speeds=SPEEDS, groups=GROUPS, progress=True) -> list[dict]:
    from selfimitate_jax import ksfa
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    capacity = ksfa.default_config().capacity
    rows = []
    todo = [(g, s) for g in groups for s in speeds]
    for group, speed in pbar(todo, enabled=progress, desc="repeats", unit="episode"):
        ep = simulate(EpisodeSpec(ACTION_LABELS * PASSES, speed, group, seed=SEED, noise=NOISE), progress=False)
        n = len(ACTION_LABELS)
        split = int(ep.ends[n - 1] + ep.starts[n]) // 2
        full = segment_frames(ep.frames, progress=False)
        first = segment_frames(ep.frames[:split + 1], progress=False)  # the same online run, stopped there
        which = pass_of(full["segments"], split)
        for k, (res, sel) in enumerate(((first, slice(0, n)), (full, slice(n, 2 * n))), start=1):
            segs = [s for s, w in zip(full["segments"], which) if w == k]
            sc = score_segments(segs, ep.starts[sel], ep.ends[sel], margin=MARGIN)
            rows.append(dict(group=group, speed=speed, **{"pass": k}, acc_start=sc.acc_start,
                             acc_end=sc.acc_end, f1=sc.f1, err_start=sc.err_start, err_end=sc.err_end,
                             segments=len(segs), actions=n, admitted=res["dictionary"]["num_admitted"],
                             replaced=res["dictionary"]["num_replaced"], capacity=capacity,
                             frames=split + 1 if k == 1 else ep.num_frames))
    return rows


NOTES = """
## Notes

- The passes are one stream: the second pass is segmented by the state the first left (dictionary,
  whitening, slow features, the rule's noise reference ν), as a robot watching a demonstrator who
  repeats the lesson would be.
- The first pass is Table 3's episode up to its last action's end: the same schedule, physics and
  sensor noise (the noise is drawn frame after frame from the same seed). Where Table 3's episode then
  stands still for its 1.0 s tail, here the second pass begins (after a 1.0 s pause in the fixed
  group, at once in the fluid group).
- The second pass scores a little below the first (1.8245 → 1.8212; per episode −0.045 to +0.083):
  the fluid group loses (−0.009 to −0.045), fixed 1.0 rad/s gains +0.083, fixed 2.5 and 4.0 rad/s lose
  0.022 and 0.002. It fragments less in the fixed 1.0 rad/s episode (37 → 34 segments for 30; fluid
  35 → 35). With stage 1's decision point (results/start_calibration.md) the second pass scores above
  the first, 1.7524 → 1.7561, and without the reversal cue well below it, 1.8135 → 1.7763 (both fluid
  second passes at 2.5 and 4.0 rad/s merge, 31 and 31 segments against 32 and 33 with it), so the loss
  comes with stage 2's rule and the cue (stage 3, results/reversal_calibration.md) takes back most of
  it. The fluid 4.0 rad/s second pass has fewer segments than its first (33 against 36, one action
  unmatched: boundaries merged), why was not measured.
  The first pass's start mean is Table 3's (92.20); ends 95.07 against 95.08 (fluid 2.5 rad/s 94.79
  against 94.85 %) and F1 0.888 against 0.890 (in the fluid 4.0 rad/s episode one more segment, 36
  against 35): in the fluid group the second pass follows without a pause.
- The dictionary nearly fills in the first pass (209–255 atoms admitted, none replaced). The second
  admits only 23–111 more, its poses being mostly those of the first: they fill the dictionary, then
  replace (4–68 atoms by the stream's end,
  `replace_lru`: the atom least recently matched goes). A full dictionary costs nothing here.
- The report was made on Table 3's host (the EPYC without AVX-512 of README's "Across machines"), on
  an empty episode cache.
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import mean_by, per_episode_lines, rounded

    out.mkdir(parents=True, exist_ok=True)
    rows = rounded(rows)
    csv_path, md_path = write_rows_csv(out / "repeats.csv", rows, FIELDS), out / "repeats.md"
    lines = [
        "# Held-out repeats — Inc-KSFA on the 30 actions performed twice in one stream",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid) with the 30 actions "
        "performed twice over in one stream (`EpisodeSpec(ACTION_LABELS * 2, ...)`), MJX, sensor noise "
        f"σ = {NOISE} (seed {SEED}), segmented in one online run with the package defaults (chosen on "
        "single passes); each pass scored on its own as Table 3 (F1 within ±3 frames).",
        "",
        "| pass | start % | end % | F1@±3 | score | segments (true 30): fixed 1.0, 2.5, 4.0, fluid 1.0, 2.5, "
        "4.0 rad/s | atoms admitted by its end | replaced by its end |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in mean_by(rows, ("pass",)):
        sel = [r for r in rows if r["pass"] == s["pass"]]
        lines.append(f"| {s['pass']} | {s['acc_start']:.2f} | {s['acc_end']:.2f} | {s['f1']:.3f} | "
                     f"{s['score']:.4f} | {', '.join(map(str, s['segments']))} | "
                     f"{', '.join(str(r['admitted']) for r in sel)} | "
                     f"{', '.join(str(r['replaced']) for r in sel)} |")
    lines += per_episode_lines(rows, ("pass",), lambda r: (str(r["pass"]),))
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    rows = evaluate(speeds=(4.0,) if quick else SPEEDS, groups=("fluid",) if quick else GROUPS)
    command = "selfimitate reproduce repeats" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)
