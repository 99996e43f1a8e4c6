"""Joint-angle streams whose recorder dropped frames: segmented as the frames come, and on its clock.

A logger that cannot keep up (a busy bus, a robot's controller, a motion-capture PC) leaves samples out
and writes the others with their times. ``selfimitate segment`` takes such a stream's time column out of
its channels and, where the times say frames are missing, places the frames on the recorder's clock
(:func:`selfimitate_jax.streams.segment_on_clock`, as a variable-rate video is placed: results/
variable_rate.md). This report drops a share of the frames of each CMU mocap6 sequence (real human
motion, 12 joint angles at 10 fps, ``shared/data/mocap6``), writes the rest as a CSV with a
``time [ms]`` column, reads it back as ``segment`` does and segments it with the stream defaults two
ways: **as the frames come** (at the rate the times show, as if evenly spaced) and **on the recorder's
clock**. Both are scored in seconds against the segmentation of the whole stream (what the recorder
would have given had it dropped nothing): boundary F1 within ±0.1 s (one frame) and ±0.5 s.

Writes results/stream_clock.csv and results/stream_clock.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAME = "stream_clock"
HELP = "joint-angle streams with dropped frames (CMU mocap6): segmented as they come vs on the recorder's clock"

SHARES = (0.1, 0.2, 0.3)  # the share of the frames dropped
SEEDS = (0, 1, 2)
MARGINS_S = (0.1, 0.5)
MODES = ("as the frames come", "on the recorder's clock")
FIELDS = ("sequence", "share", "seed", "mode", "frames", "missing", "filled", "held", "segments",
          "full_segments", "f1_near", "f1_wide")


def boundaries_s(segments_s) -> list[float]:
    """Each segment's start and end (seconds), sorted."""
    return sorted([a for a, _ in segments_s] + [b for _, b in segments_s])


def agreement(pred_s, ref_s, margin_s: float) -> float:
    """Boundary F1 of ``pred_s`` against ``ref_s`` (seconds, :func:`boundaries_s`), matched one to one
    within ``margin_s``; 1 where neither has a boundary."""
    from selfimitate_jax.metrics import match_points

    if not pred_s and not ref_s:
        return 1.0
    ms = lambda xs: [int(round(x * 1000.0)) for x in xs]  # noqa: E731 — whole milliseconds
    hit = match_points(ms(pred_s), ms(ref_s), int(round(margin_s * 1000.0)))
    return 0.0 if hit == 0 else 2.0 * hit / (len(pred_s) + len(ref_s))


def write_timed_csv(stream, keep: np.ndarray, path: Path) -> Path:
    """The frames ``keep`` of ``stream`` as a CSV with their times, ``time [ms]`` first, as a recorder that
    dropped the others writes it."""
    t = np.asarray(keep, np.float64) * 1000.0 / stream.fps
    header = ",".join(["time [ms]"] + [f"{n} [{u}]" for n, u in zip(stream.channel_names, stream.units)])
    rows = [",".join([f"{ti:.3f}"] + [repr(float(v)) for v in x]) for ti, x in zip(t, stream.data[keep])]
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


def evaluate(names=None, shares=SHARES, seeds=SEEDS, progress: bool = True) -> list[dict]:
    """One row per mocap6 sequence of ``names`` (default: every one), share dropped, seed and mode."""
    import dataclasses
    import tempfile

    from selfimitate_jax import mocap, rate, streams
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.reproductions.variable_rate import dropped

    folder = mocap.data_dir()
    names = mocap.sequence_names(folder) if names is None else list(names)
    rows = []
    with pbar(total=len(names) * len(shares) * len(seeds), enabled=progress, desc="stream clock",
              unit="stream") as bar, tempfile.TemporaryDirectory() as tmp:
        for name in names:
            whole = streams.load_stream(folder / f"{name}.dat")
            full = streams.segment_stream(whole)
            ref = boundaries_s([[a / whole.fps, (b + 1) / whole.fps] for a, b in full.segments])
            for share in shares:
                for seed in seeds:
                    keep = np.setdiff1d(np.arange(whole.num_frames), dropped(whole.num_frames, share, seed))
                    timed = streams.load_stream(write_timed_csv(whole, keep, Path(tmp) / f"{name}.csv"))
                    times_ms = timed.times_s * 1000.0
                    for mode in MODES:
                        if mode == MODES[0]:  # the rate the times show, the frames as if evenly spaced
                            seg, clk = streams.segment_stream(dataclasses.replace(timed, times_s=None)), None
                        else:
                            seg, clk = streams.segment_on_clock(timed)
                        got = boundaries_s(rate.segment_times(times_ms, seg.segments, 1000.0 / timed.fps))
                        rows.append(dict(
                            sequence=name, share=share, seed=seed, mode=mode, frames=whole.num_frames,
                            missing=whole.num_frames - len(keep), filled=0 if clk is None else clk.filled,
                            held=0 if clk is None else clk.held, segments=len(seg.segments),
                            full_segments=len(full.segments), f1_near=agreement(got, ref, MARGINS_S[0]),
                            f1_wide=agreement(got, ref, MARGINS_S[1])))
                    bar.update(1)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Means over the sequences and seeds of each (share, mode), with ``gain``: the change of the mean
    F1 within ±0.1 s from the frames as they come, and ``gains``: how many streams gain, and lose, more
    than 0.001 in it."""
    out = []
    for share in dict.fromkeys(r["share"] for r in rows):
        base = {(r["sequence"], r["seed"]): r["f1_near"] for r in rows if r["share"] == share
                and r["mode"] == MODES[0]}
        for mode in MODES:
            sel = [r for r in rows if r["share"] == share and r["mode"] == mode]
            if not sel:
                continue
            d = [r["f1_near"] - base[(r["sequence"], r["seed"])] for r in sel]
            out.append(dict(share=share, mode=mode, streams=len(sel),
                            **{k: float(np.mean([r[k] for r in sel]))
                               for k in ("missing", "filled", "held", "segments", "full_segments", "f1_near",
                                         "f1_wide")},
                            gain=float(np.mean(d)), gains=(sum(x > 0.001 for x in d), sum(x < -0.001 for x in d))))
    return out


NOTES = """
## Notes

- **Why**: as the frames come, a stream whose recorder dropped frames is read as if evenly spaced. The
  delay embedding's lags (0.2 s apart) then span more time where frames are missing, ζ jumps there,
  and every duration of the rule (the minimum duration, the minimum gap) is a count of the frames that
  came, not a time. On the clock the missing frames are blended from the frames either side (a gap of
  up to 7; a longer one, a stall, held as the frame before), the clock is segmented at its rate and
  segments are mapped back to the file's frames; both modes are scored in seconds from the file's times.
- **The reference** is the whole stream's own segmentation, not the mocap6 labels: the question is what
  the dropped frames cost, and the stream defaults' boundaries lie well off the labels' (results/
  mocap6.md: boundary F1 0.14 within ±0.5 s, holding until the next start), which would hide it.
- **What it gives** (the rows above): on the clock the whole stream's boundaries are found within one
  frame (±0.1 s) at F1 0.747 / 0.611 / 0.525 with 10 / 20 / 30 % dropped, against 0.560 / 0.370 /
  0.190 as the frames come; 32 of the 36 streams gain, 4 lose. Three of the four losses are 14_14's
  (10 % seed 1: 1.000 → 0.700, where the frames as they come happened to give the whole stream's five
  segments). On the clock the count of segments stays near the whole stream's (5.67 … 5.75 against
  5.50, one extra here and there where a blended stretch splits an action); as the frames come it falls
  as more are dropped (4.92 → 3.83: actions merge where the minimum gap, a count of frames, spans more
  time). filled is one short of missing where the last frame was dropped: past the file's last frame
  the clock has no slot.
- **Nothing was chosen here**: the clock and its blending are the variable-rate video's
  (`rate.clock`, `rate.on_clock`, `rate.CLOCK_BLEND`), and the stream defaults are results/mocap6.md's.
  The drops are `variable_rate.dropped`'s (each frame after the first dropped with the share's
  probability), seeds 0, 1, 2. Before this report, a first look by hand (a fixed count dropped, the first
  and last frames kept, seeds 0, 1, 2, scored within ±0.15 s) gave 0.613 / 0.623 on the clock against
  0.446 / 0.387 as the frames come with 10 % / 20 % dropped; 30 % was first run here.
- **Not measured**: streams at a higher rate (mocap6, at 10 fps, is the real stream at hand; there a
  dropped frame is a tenth of a second), a recorder whose clock drifts or jitters (the times here are
  exact to the millisecond), and stalls (no gap here is longer than 7 frames, so nothing is held).
"""


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import paired, rounded

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = write_rows_csv(out / "stream_clock.csv", rows, FIELDS), out / "stream_clock.md"
    names = list(dict.fromkeys(r["sequence"] for r in rows))
    lines = [
        "# Joint-angle streams whose recorder dropped frames — Inc-KSFA as the frames come, and on the "
        "recorder's clock (`segment`'s default for a stream with a time column)",
        "",
        f"Command: `{command}`",
        "",
        f"CMU mocap6 sequences {', '.join(names)} (12 joint angles at 10 fps), each with a share of its frames "
        "dropped (seeds " + ", ".join(map(str, dict.fromkeys(r["seed"] for r in rows))) + ") and the rest "
        "written as a CSV with a `time [ms]` column, read back as `selfimitate segment` reads a stream and "
        "segmented with the stream defaults. **as the frames come**: at the rate the times show, as if evenly "
        "spaced. **on the recorder's clock**: `streams.segment_on_clock`. Scored in seconds against the "
        f"whole stream's segmentation: boundary F1 within ±{MARGINS_S[0]:g} s (one frame) and "
        f"±{MARGINS_S[1]:g} s. missing: frames dropped, per stream; filled / held: the clock's frames "
        "blended, and held in stalls; gain: the change of F1 within ±0.1 s from the frames as they come "
        "(streams gaining, losing more than 0.001).",
        "",
        "| dropped | mode | streams | missing | filled | held | segments (whole: "
        f"{np.mean([r['full_segments'] for r in rows]):.2f}) | F1 ±{MARGINS_S[0]:g} s | F1 ±{MARGINS_S[1]:g} s | "
        "gain | streams +/− |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary(rows):
        lines.append(f"| {100 * s['share']:.0f} % | {s['mode']} | {s['streams']} | {s['missing']:.1f} | "
                     f"{s['filled']:.1f} | {s['held']:.1f} | {s['segments']:.2f} | {s['f1_near']:.3f} | "
                     f"{s['f1_wide']:.3f} | {s['gain']:+.3f} | {s['gains'][0]} / {s['gains'][1]} |")
    lines += ["", "Per stream (F1 within ±0.1 s, as the frames come → on the clock):", "",
              "| sequence | dropped | seed | segments | F1 ±0.1 s | F1 ±0.5 s |", "|---|---|---|---|---|---|"]
    for r, c in paired(rows, lambda x: x["mode"] == MODES[0], lambda x: x["mode"] == MODES[1],
                       ("sequence", "share", "seed")):
        lines.append(f"| {r['sequence']} | {100 * r['share']:.0f} % | {r['seed']} | {r['segments']} → "
                     f"{c['segments']} (whole {r['full_segments']}) | {r['f1_near']:.3f} → {c['f1_near']:.3f} | "
                     f"{r['f1_wide']:.3f} → {c['f1_wide']:.3f} |")
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


def read_rows(path: Path) -> list[dict]:
    """The rows of a stream_clock CSV, typed as :func:`evaluate` makes them."""
    from selfimitate_jax.io import read_rows_csv

    return read_rows_csv(path, texts=("sequence", "mode"),
                         ints=("seed", "frames", "missing", "filled", "held", "segments", "full_segments"))


def run(args) -> list[Path]:
    """Every sequence, share and seed; with ``--quick`` the first sequence at 20 %, seed 0."""
    quick = bool(getattr(args, "quick", False))
    if quick:
        from selfimitate_jax import mocap

        rows = evaluate(mocap.sequence_names(mocap.data_dir())[:1], shares=(0.2,), seeds=(0,))
    else:
        rows = evaluate()
    return write(rows, Path(args.out), f"selfimitate reproduce {NAME}" + (" --quick" if quick else ""))
