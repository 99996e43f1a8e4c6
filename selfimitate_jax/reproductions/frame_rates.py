"""Held-out frame rates: the Table 3 episodes recorded by cameras at 15, 20, 25, 50, 60 and 100 fps,
segmented frame by frame with the defaults as stated (native) and matched to the 30 fps they were chosen
at (:mod:`selfimitate_jax.rate`, what ``selfimitate segment`` does by default).

Each episode is :func:`selfimitate_jax.sim.simulate_at_rate` (MuJoCo's C engine sampled at the rate),
sensor noise σ = 0.01 (seed 0) on every recorded frame. Scores as Table 3's, in the input's frames; the
F1 margin is ±0.1 s (±3 frames at 30 fps, ±10 at 100, ±6 at 60, ±5 at 50, ±2 at 20 and 25, ±1 at
15).

Writes results/frame_rates.csv (one row per rate, mode and episode) and results/frame_rates.md.
"""

from __future__ import annotations

from pathlib import Path


NAME = "frame_rates"
HELP = "Inc-KSFA on cameras at 15-100 fps: every frame as stated, against matched to 30 fps"

RATES = (15, 20, 25, 50, 60, 100)
MODES = ("native", "matched")
NOISE, SEED = 0.01, 0
FIELDS = ("fps", "mode", "group", "speed", "group_of_frames", "seen_fps", "acc_start", "acc_end", "f1",
          "err_start", "err_end", "latency_s", "segments", "actions")


def evaluate(rates=RATES, speeds=(1.0, 2.5, 4.0), groups=("fixed", "fluid"), progress=True) -> list[dict]:
    from selfimitate_jax import rate
    from selfimitate_jax.commands.segment import segment_frames
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import score_segments
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate_at_rate

    rows = []
    todo = [(r, g, s) for r in rates for g in groups for s in speeds]
    for fps, group, speed in pbar(todo, enabled=progress, desc="frame rates", unit="episode"):
        ep = simulate_at_rate(EpisodeSpec(ACTION_LABELS, speed, group, noise=NOISE, seed=SEED), fps)
        for mode in MODES:
            res = segment_frames(ep.frames, fps=fps, native_rate=mode == "native", progress=False)
            sc = score_segments(res["segments"], ep.starts, ep.ends, margin=rate.margin_frames(fps),
                                decided_at=[d[0] for d in res["decided"]])
            rows.append(dict(fps=fps, mode=mode, group=group, speed=speed,
                             group_of_frames=res["rate"]["group"], seen_fps=res["rate"]["seen_fps"],
                             acc_start=sc.acc_start, acc_end=sc.acc_end, f1=sc.f1, err_start=sc.err_start,
                             err_end=sc.err_end, latency_s=sc.latency / fps, segments=len(res["segments"]),
                             actions=len(ep.starts)))
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Means over the episodes of each (rate, mode)."""
    from selfimitate_jax.reproductions._heldout import SCORED, mean_by

    return mean_by(rows, ("fps", "mode"), SCORED + ("latency_s",), first=("seen_fps",))


NOTES = """
## Notes

- Why match: the defaults were chosen on 30 fps episodes, and the lag of Inc-KSFA's temporal
  difference (2 frames) and the rule's minimum duration (6), join gap (12), start lead (3), minimum gap
  and ζ smoothing are frame counts. Frame by frame at 60 fps each difference spans half the motion
  against the same sensor noise, so slow actions fragment (1.0 rad/s: 58 and 61 segments for 30); at 15
  fps the lag-2
  difference spans 133 ms and the brief reversals between fluid actions fall inside it, so they merge
  (fluid 2.5 and 4.0 rad/s: 25 and 19 segments; the reversal cue parts some, 19 and 12 without it).
- How (`selfimitate_jax.rate`; designed on 60 and 15 fps, then fixed before 20, 25, 50 and 100 fps
  were scored): frames of a camera at ≥ 45 fps are averaged in groups of round(fps / 30); the
  defaults' frame counts are scaled to the rate then seen (round(n · seen / 30), at least 1). With
  stage 1's decision point (results/start_calibration.md), at 60 fps picking every second frame instead of averaging scored the same (1.7306 against 1.7257 with noise
  seed 0, 1.7544 against 1.7548 with seed 1); averaging was kept because it is the same area resampling
  the frames get in space and it uses every frame. Running at 60 fps with the counts doubled instead
  (lag 4, minimum duration 12, join gap 24) scored 1.7204, and costs twice the frames.
- With stage 1's decision point the same episodes at 30 fps from the C engine scored 90.28 / 93.59 /
  0.838 (Table 3 then, from MJX: 90.71 / 92.83 / 0.837): the engines' frames differ by 0.004–0.055 grey
  levels on average.
- Where matching loses: at 20 fps, as a whole (1.7569 → 1.7221): frame by frame the reversal cue
  now keeps most fast fluid neighbours apart (fluid 4.0 rad/s: 28 segments, 19 without the cue), while
  matched (unchanged by the cue) the slow actions split (1.0 rad/s: 42 and 44 segments, against 30 and
  32) and the fixed 2.5 rad/s F1 falls (0.918 → 0.848); matched, the fluid 4.0 rad/s episode still
  merges less (starts 67.9 → 91.9 %). At 50 fps (seen at 25) the starts of the fluid 4.0 rad/s episode
  (92.3 → 85.7 %: at 25 fps fast fluid neighbours merge) while F1 rises. At 25 fps (minimum duration
  5, join gap 10 instead of 6 and 12) matching loses 0.002; every other rate gains 0.11–0.39.
- Not scaled: the rule's noise-level rate (per frame) and the Inc-KSFA kernel.
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import per_episode_lines, rounded

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = write_rows_csv(out / "frame_rates.csv", rows, FIELDS), out / "frame_rates.md"
    summ = summary(rows)
    lines = [
        "# Held-out frame rates — Inc-KSFA every frame (native) against matched to 30 fps",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid) as cameras at other rates "
        "record them (`sim.simulate_at_rate`: MuJoCo's C engine, the state sampled at the rate), sensor noise "
        f"σ = {NOISE} (seed {SEED}) on every recorded frame, the package defaults. **native**: every frame, "
        "the frame counts as stated at 30 fps (`segment --native-rate`). **matched**: `selfimitate segment`'s "
        "default (`selfimitate_jax.rate`): frames of a camera at ≥ 45 fps averaged in groups of round(fps / 30), "
        "the defaults' frame counts scaled to the rate seen. Scored as Table 3 (accuracy per boundary "
        "relative to the action's length, in the input's frames); F1 within ±0.1 s. At 30 fps the two are "
        "the same thing (Table 3: 92.20 / 95.08 / 0.890).",
        "",
        "| fps | mode | seen at (fps) | start % | end % | F1@±0.1 s | score | latency (s) | segments (true 30): "
        "fixed 1.0, 2.5, 4.0, fluid 1.0, 2.5, 4.0 rad/s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summ:
        lines.append(f"| {s['fps']:g} | {s['mode']} | {s['seen_fps']:.4g} | {s['acc_start']:.2f} | "
                     f"{s['acc_end']:.2f} | {s['f1']:.3f} | {s['score']:.4f} | {s['latency_s']:.2f} | "
                     f"{', '.join(map(str, s['segments']))} |")
    lines += per_episode_lines(rows, ("fps", "mode"), lambda r: (f"{r['fps']:g}", r["mode"]))
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    rows = evaluate(rates=(60,) if quick else RATES, speeds=(4.0,) if quick else (1.0, 2.5, 4.0),
                    groups=("fixed",) if quick else ("fixed", "fluid"))
    command = "selfimitate reproduce frame_rates" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)
