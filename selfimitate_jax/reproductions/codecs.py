"""Held-out video codecs: the Table 3 episodes written to a video file by common encoders, read back and
segmented as ``selfimitate segment`` reads a video, against the same frames segmented as they are.

Each episode is Table 3's (MJX, sensor noise σ = 0.01 on every pixel, seed 0, 30 fps) at two picture sizes:
160×120, Table 3's own frames, and 640×480, a VGA camera: the same poses and camera rendered at that size
(``sim.render_frames(size=)``), whose resize to Inc-KSFA's 40×30 averages 16×16 pixels, so its input
holds a quarter of the 160×120 frames' noise. Each is written grey as a colour camera's file holds it (the
grey level in each of B, G and R; the encoders keep their own chroma format). The encoders:

- through OpenCV's writer (every install has it): FFV1 (lossless: the check that the file path changes
  nothing), MJPEG, MPEG-4 Part 2 (``mp4v``, ``simulate --preview``'s writer), VP8 and VP9 (OpenCV's
  libvpx settings), each in its usual container;
- through an ``ffmpeg`` program, where one is found (:func:`find_ffmpeg`: ``$FFMPEG``, ``ffmpeg`` on the
  PATH, or the binary of the ``imageio-ffmpeg`` package): H.264 (libx264) at CRF 18, 23 (its default) and
  28, and H.265 (libx265) at CRF 28 (its default), preset medium, yuv420p: what a phone or a screen
  recorder writes. Without one those rows are left out, and the report says so.

Each file is read with :func:`selfimitate_jax.frames.preprocess_video` at the rate the file reports and
segmented with :func:`selfimitate_jax.commands.segment.segment_at_rate`, the defaults; scored as Table 3,
F1 within ±3 frames. Also measured, per file: its bit rate, and the picture's change in stillness (the
RMS over the 40×30 pixels of x_t − x_{t−2}, Inc-KSFA's temporal difference, over the frames more than 3
from any action, in grey levels), whose median and 90th percentile show how the encoder treats the
sensor noise.

Writes results/codecs.csv (one row per picture size, encoder and episode) and results/codecs.md.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

NAME = "codecs"
HELP = "Inc-KSFA on the Table 3 episodes written by common video encoders (FFV1 … H.264, H.265) and read back"

NOISE, SEED, MARGIN, FPS, STILL_PAD = 0.01, 0, 3, 30.0, 3
#: (name, writer, fourcc for OpenCV or ffmpeg's encoder arguments, file suffix)
CODECS = (("frames (no file)", "none", None, ""),
          ("FFV1 (lossless)", "opencv", "FFV1", ".mkv"),
          ("MJPEG", "opencv", "MJPG", ".avi"),
          ("MPEG-4 Part 2 (mp4v)", "opencv", "mp4v", ".mp4"),
          ("VP8", "opencv", "VP80", ".mkv"),
          ("VP9", "opencv", "VP90", ".mkv"),
          ("H.264 CRF 18", "ffmpeg", ("-c:v", "libx264", "-preset", "medium", "-crf", "18"), ".mp4"),
          ("H.264 CRF 23 (x264's default)", "ffmpeg", ("-c:v", "libx264", "-preset", "medium", "-crf", "23"),
           ".mp4"),
          ("H.264 CRF 28", "ffmpeg", ("-c:v", "libx264", "-preset", "medium", "-crf", "28"), ".mp4"),
          ("H.265 CRF 28 (x265's default)", "ffmpeg",
           ("-c:v", "libx265", "-preset", "medium", "-crf", "28", "-x265-params", "log-level=error"), ".mp4"))
SIZES = ((160, 120), (640, 480))
#: encoders written at the first size only: OpenCV's libvpx settings encode 640×480 at about 18 (VP8) and
#: 3 (VP9) frames a second on a 2-core host, 10 and 70 minutes for the six episodes
SMALL_ONLY = ("VP8", "VP9")
FIELDS = ("picture", "codec", "writer", "group", "speed", "kbit_s", "still_median_grey", "still_p90_grey",
          "acc_start", "acc_end", "f1", "err_start", "err_end", "starts_within_1", "starts_early", "segments",
          "actions")


def find_ffmpeg() -> str | None:
    """The ``ffmpeg`` program the H.264 / H.265 rows are written with: ``$FFMPEG``, else ``ffmpeg`` on the
    PATH, else the ``imageio-ffmpeg`` package's binary; None where there is none.

    Raises:
      InputError: ``$FFMPEG`` is set and names no program that can be run.
    """
    from selfimitate_jax.errors import InputError

    given = os.environ.get("FFMPEG")
    if given:
        found = shutil.which(given)
        if found is None:
            raise InputError(f"$FFMPEG is {given!r}, which is no program that can be run (unset it to look "
                             "for ffmpeg on the PATH)")
        return found
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:
        return None


def ffmpeg_version(ffmpeg: str) -> str:
    """The first line of ``ffmpeg -version``, up to its copyright."""
    out = subprocess.run([ffmpeg, "-hide_banner", "-version"], capture_output=True, text=True, check=True).stdout
    return out.splitlines()[0].split(" Copyright")[0] if out else "ffmpeg"


def encode(frames: np.ndarray, codec: tuple, path: Path, fps: float = FPS, ffmpeg: str | None = None) -> Path:
    """Grey uint8 ``frames`` ``(T, H, W)`` written by one of :data:`CODECS` to ``path`` (its suffix
    added); returns the file's path.

    Raises:
      InputError: OpenCV cannot open the writer (a build without the encoder).
      RuntimeError: no ffmpeg for an ffmpeg encoder, or ffmpeg fails.
    """
    from selfimitate_jax.commands.simulate import write_preview

    _, writer, spec, suffix = codec
    path = Path(path).with_suffix(suffix)
    height, width = frames.shape[1:]
    if writer == "opencv":
        return write_preview(frames, path, fps, fourcc=spec)
    if writer != "ffmpeg" or ffmpeg is None:
        raise RuntimeError(f"{codec[0]} needs an ffmpeg program (none found)")
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "gray", "-s", f"{width}x{height}",
           "-r", f"{fps:g}", "-i", "-", *spec, "-pix_fmt", "yuv420p", str(path)]
    with subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        try:
            for i in range(0, len(frames), 256):  # a long 640×480 episode is not copied whole
                proc.stdin.write(np.ascontiguousarray(frames[i:i + 256], np.uint8).tobytes())
        except BrokenPipeError:
            pass  # ffmpeg stopped: its message follows
        proc.stdin.close()
        err = proc.stderr.read()
    if proc.returncode:
        raise RuntimeError(f"ffmpeg failed on {codec[0]}: {err.decode(errors='replace').strip()}")
    return path


def still_change(xs: np.ndarray, starts, ends, lag: int = 2, pad: int = STILL_PAD) -> np.ndarray:
    """The RMS over pixels of x_t − x_{t−lag} for the frames t whose span [t − lag, t] lies more than
    ``pad`` frames from every action [start, end]: the picture's change where nothing moves."""
    xs = np.asarray(xs, np.float64)
    moving = np.zeros(len(xs), bool)
    for s, e in zip(starts, ends):
        moving[max(0, s - pad):e + pad + 1] = True
    still = ~moving
    ok = still[lag:] & still[:-lag]
    d = np.sqrt(np.mean((xs[lag:] - xs[:-lag]) ** 2, axis=1))
    return d[ok]


def pictures(ep, size: tuple[int, int]) -> np.ndarray:
    """The episode ``ep`` (simulated with Table 3's noise) as a camera of ``size`` (width, height) films it:
    Table 3's own frames at 160×120, else its poses rendered at that size (the same camera and field of
    view) with the same sensor noise on every pixel."""
    from selfimitate_jax.sim import add_sensor_noise, load_model, render_frames
    from selfimitate_jax.sim.render import HEIGHT, WIDTH

    if tuple(size) == (WIDTH, HEIGHT):
        return ep.frames
    return add_sensor_noise(render_frames(load_model(), ep.qpos, size=size), NOISE, SEED)


def evaluate(codecs=CODECS, sizes=SIZES, speeds=(1.0, 2.5, 4.0), groups=("fixed", "fluid"),
             ffmpeg: str | None = None, progress=True) -> list[dict]:
    """One row per picture size of ``sizes``, encoder of ``codecs`` and episode; the ffmpeg rows only with
    ``ffmpeg``, those of :data:`SMALL_ONLY` only at the first of :data:`SIZES`."""
    import tempfile

    import cv2

    from selfimitate_jax import frames as fr
    from selfimitate_jax.commands.segment import segment_at_rate
    from selfimitate_jax.io import progress as pbar
    from selfimitate_jax.metrics import match_segments, score_segments
    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    codecs = [c for c in codecs if c[1] != "ffmpeg" or ffmpeg is not None]
    writers = {"none": "", "opencv": f"OpenCV {cv2.__version__}",
               "ffmpeg": ffmpeg_version(ffmpeg) if ffmpeg is not None else ""}
    todo = [(g, s) for g in groups for s in speeds]
    per_size = {z: [c for c in codecs if tuple(z) == SIZES[0] or c[0] not in SMALL_ONLY] for z in sizes}
    rows = []
    total = len(todo) * sum(map(len, per_size.values()))
    with pbar(total=total, enabled=progress, desc="codecs", unit="file") as bar, \
            tempfile.TemporaryDirectory() as tmp:
        for (group, speed), size in ((t, z) for t in todo for z in sizes):
            ep = simulate(EpisodeSpec(ACTION_LABELS, speed, group, noise=NOISE, seed=SEED), progress=False)
            frames = pictures(ep, size)
            seconds = len(frames) / FPS
            for codec in per_size[size]:
                if codec[1] == "none":  # preprocess converts a 640×480 episode in chunks
                    xs, fps, kbit = fr.preprocess(frames), FPS, float("nan")
                else:
                    path = encode(frames, codec, Path(tmp) / "episode", FPS, ffmpeg)
                    xs, fps = fr.preprocess_video(path), fr.video_fps(path)
                    kbit = path.stat().st_size * 8 / 1000 / seconds
                    path.unlink()
                if len(xs) != len(ep.frames):
                    raise RuntimeError(f"{codec[0]}: {len(xs)} frames read back of {len(ep.frames)}")
                res = segment_at_rate(xs, fps, progress=False, near_copies=False)  # the rows before it
                sc = score_segments(res["segments"], ep.starts, ep.ends, margin=MARGIN)
                pred = np.asarray(res["segments"], np.int64).reshape(-1, 2)
                true = np.stack([ep.starts, ep.ends], axis=1)
                matched = match_segments(pred, true)
                ok = matched >= 0
                off = pred[matched[ok], 0] - true[ok, 0]
                still = still_change(xs, ep.starts, ep.ends)
                rows.append(dict(picture=f"{size[0]}×{size[1]}", codec=codec[0], writer=writers[codec[1]],
                                 group=group, speed=speed, kbit_s=kbit,
                                 still_median_grey=255 * float(np.median(still)),
                                 still_p90_grey=255 * float(np.percentile(still, 90)),
                                 acc_start=sc.acc_start, acc_end=sc.acc_end, f1=sc.f1, err_start=sc.err_start,
                                 err_end=sc.err_end, starts_within_1=float(np.sum(np.abs(off) <= 1) / len(true)),
                                 starts_early=int(np.sum(off < -MARGIN)), segments=len(pred),
                                 actions=len(ep.starts)))
                bar.update(1)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Means over the episodes of each picture size and encoder."""
    from selfimitate_jax.reproductions._heldout import SCORED, mean_by

    out = mean_by(rows, ("picture", "codec"),
                  SCORED + ("kbit_s", "still_median_grey", "still_p90_grey", "starts_within_1"))
    for s in out:
        s["starts_early"] = sum(r["starts_early"] for r in rows
                                if (r["picture"], r["codec"]) == (s["picture"], s["codec"]))
    return out


NOTES = """
## Notes

- Nothing was chosen here: the segmentation is `selfimitate segment`'s defaults, the encoders' settings
  their own (OpenCV's for its writers; preset medium and the CRFs named for x264 and x265). Made on the host
  with AVX-512, where Table 3's frames score 1.8246 (91.81 / 95.40 / 0.889; the committed table3.md, made on
  the other host: 92.20 / 95.08 / 0.890). About 25 minutes on this 2-core host, most of it the 640×480
  files.
- The files are segmented as `selfimitate segment` read a video when this report was made: exact copies
  only (`segment_at_rate`'s `near_copies` off). `segment` now also blends a video's near copies, the
  copies a lossy encoder coded again (results/lossy_copies.md); in these files, every frame its own,
  it finds 2 – 8 frames an episode in x264 CRF 28 and x265 CRF 28 and none in x264 CRF 23 or mp4v,
  moving their 160×120 rows by at most 0.001 there (the host without AVX-512, ffmpeg 5.1.9).
- **The file path itself changes nothing.** FFV1 is lossless, and its rows are the frames' own to the digit
  at both sizes: OpenCV's reader, the grey conversion and the resize to 40×30 give Inc-KSFA the same input
  from a file as from the frames. Every other row's difference is its encoder's.
- **At a camera's size (640×480) the encoders cost little:** every one scores within 0.012 of the frames
  (1.7859): MJPEG 1.7887, mp4v 1.7853, H.264 CRF 18 1.7821, CRF 23 1.7807, CRF 28 1.7757, H.265 CRF 28
  1.7743. Each 40×30 pixel averages 16×16 of the file's, so an encoder's errors in its small blocks average
  out, and the noise there is a quarter of the 160×120 frames' already (still change 0.23 against 0.91 grey
  levels): H.264 CRF 23 still takes half of it out (0.11), which matters little.
- **At 160×120, encoders that keep the sensor noise** (MJPEG, mp4v, VP8, VP9, H.264 at CRF 18: still change
  0.76–0.91 grey levels, against 0.91 for the frames) cost 0.000–0.033 of score: H.264 CRF 18 1.8243, VP8
  1.8192, VP9 1.8150, MJPEG 1.8018, mp4v 1.7920. Per episode the changes go both ways (mp4v: −0.131 on the
  fluid 2.5 rad/s episode, where fluid neighbours merge twice, −0.050 on the fixed one, at most 0.016 on the
  other four), as a decision that sits near τ flips one way or the other; the 2.5 rad/s episodes alone
  (flicker.md's "Through a codec") lose more than the six on average.
- **At 160×120, encoders that take the noise out.** H.264 at CRF 23 (x264's default) and 28 and H.265 at CRF
  28 (x265's default) spend 12–24 kbit/s on this small picture and copy its still parts from frame to frame:
  the still change falls to 0.01–0.16 grey levels (median). That is the picture of a camera without noise:
  Table 3's six rendered without sensor noise (by hand, the same host) have a still change of 0.02 (median)
  and 0.30 (90th percentile), against 0.01–0.16 and 0.26–0.35 here, and score 1.8063 (91.61 / 93.83 /
  0.879), 0.018 below the noisy frames. H.264 at CRF 23 and 28 score 1.7913 and 1.7932, 0.013–0.015 below
  that: most of what they lose is what a noise-free camera loses under defaults chosen on noisy frames
  (Table 3's noise rows), the rest their artefacts. Their starts are found within a frame less often (0.58
  and 0.54 of them, against 0.71), and 3 and 5 of 180 more than 3 frames early.
- **At 160×120, H.265 at CRF 28 loses most** (1.7616): the slow 1.0 rad/s episodes fragment (40 and 41
  segments for 30, against 37 and 36; the fixed one's first 180° arm raise in four pieces, against two). It
  is not the motion looking still in the pixels: inside the six 180° arm actions of the fixed 1.0 rad/s
  episode, 5.6 % of the frames change by less than twice the still change's 90th percentile, against 51 % in
  the frames themselves (the encoder steadies the still picture more than the slow motion). Not traced
  further.
- **The 640×480 frames score 1.7859, 0.039 below Table 3's, before any encoder.** Table 3's renderer samples
  each pixel at its centre (an edge jumps a whole pixel at once: `sim.render_frames`); a camera's pixel
  gathers the light over its area, as the 640×480 picture does once resized to 40×30. Taken apart by hand
  (the six, the same host): rendered 160×120 with 4×4 samples per pixel (camera_shake's picture) and Table
  3's noise, 1.8003, without noise 1.7920; at 640×480 without noise 1.7918, with σ = 0.01 a pixel 1.7859
  (this report's row), with σ = 0.04 a pixel (Table 3's noise once averaged to 40×30) 1.7877. With noise the
  sampling costs 0.024–0.039, without it 0.014 (1.7918–1.7920 against 1.8063); the level of the noise at
  40×30, from none to Table 3's, moves an area-sampled picture's score by 0.006–0.008. The loss is in
  decisions that flip (2–3 of 180 actions unmatched, against none), not in the boundaries' precision (starts
  within a frame: 0.69–0.75 of them, against 0.71). It holds over the sensor noise's draws: on draws 0–4 (by
  hand) the 4×4-sampled 160×120 picture scores 1.7633–1.8003 (mean 1.7836) against Table 3's 1.8118–1.8246
  (mean 1.8155), below it on every draw, by 0.022–0.049. Every calibration stage chose the defaults on the
  centre-sampled frames; camera_shake.md's still-head rows (4×4 samples, the other host: 1.790 bare room,
  1.769 textured, against Table 3's 1.827) show the same. The kernel width does not give it back (by hand,
  seed 0): RBF σ 0.015 / 0.02 / 0.035 score 1.7695 / 1.7614 / 1.7750 on the 4×4-sampled picture against
  1.8003 at the default 0.025, as on the centre-sampled frames (1.7420 / 1.7335 / 1.7898 against 1.8246).
  The decision rule gives part of it back: over τ 0.05 / 0.1 / 0.2 × hysteresis 0.5 / 0.7 × min gap 1–3 ×
  join gap 8 / 12 / 16 × start lead 2–4 (162 points on the same ζ, seed 0, by hand) the 4×4-sampled
  picture's best is the defaults with join gap 16 and lead 4 (1.8188; the defaults rank 14th), which is also
  the best point for the centre-sampled frames here (1.8292 against 1.8246, 6th); a longer join costs short
  pauses (pauses.md: 0.25 s pauses already lose with 12). Not re-chosen here: one draw, and it would re-make
  every result. results/area_sampling.md takes it further, on 43 episodes in both pictures: the five draws
  above are draws of the same poses, and most of the loss is one action of Table 3's 2.5 rad/s episodes
  (BOD, a pending start dropped at a one-frame dip); on other episodes area sampling goes both ways (+0.048
  on a shuffled held-out set). Of the decision points that gain there, the report's candidate fails a
  held-out set; onset gate 2 holds on all of them, by less than the margin. The defaults stay for now.
- **Looked at, not built: a dither.** Gaussian noise added to the 40×30 input before Inc-KSFA (σ 0.0025:
  Table 3's σ = 0.01 averaged over the 4×4 pixels of each; seed 5) brings the 160×120 noise-free encoders up
  (H.264 CRF 23 1.7913 → 1.8105, CRF 28 1.7932 → 1.8062, H.265 1.7616 → 1.7939) but costs the frames
  themselves 0.024 (1.8011) and mp4v 0.013; at σ 0.0015 it lowers both H.264 rows (1.7858, 1.7844). Not
  monotone in σ, one draw, and it would have to tell a denoised file from a noisy one first; at 640×480 the
  encoders lose too little for it to matter. Not built.
- **Left:** larger pictures (1280×720, 1920×1080: their renders and files are 3–7× the 640×480 ones'); VP8
  and VP9 at 640×480 (OpenCV's settings, 70 minutes for VP9); a real camera's noise, which its demosaicing
  and denoising make neither white nor the same on every pixel; its own sharpening.
"""


def written_by(rows: list[dict]) -> str:
    """The report's sentence on what wrote the files (the rows' ``writer``), and on missing ffmpeg rows."""
    names = {}
    for r in rows:
        if r["writer"]:
            names.setdefault(r["writer"], []).append(r["codec"])
    text = "Written by " + "; ".join(f"{w} ({', '.join(dict.fromkeys(c))})" for w, c in names.items()) + "."
    if not any(r["codec"].startswith(("H.264", "H.265")) for r in rows):
        text += (" No H.264 or H.265 rows: they need an ffmpeg program (`$FFMPEG`, `ffmpeg` on the PATH, or "
                 "`pip install imageio-ffmpeg`), and none was found or none was asked for.")
    return text


def write(rows: list[dict], out: Path, command: str) -> list[Path]:
    from selfimitate_jax.io import write_rows_csv, write_text
    from selfimitate_jax.reproductions._heldout import per_episode_lines, rounded

    rows = rounded(rows)  # as the CSV holds them: the report is the same made from a run or from its CSV
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = write_rows_csv(out / "codecs.csv", rows, FIELDS), out / "codecs.md"
    lines = [
        "# Held-out video codecs — Inc-KSFA on the Table 3 episodes written to a file and read back",
        "",
        f"Command: `{command}`",
        "",
        "The Table 3 episodes (30 actions × 1.0 / 2.5 / 4.0 rad/s × fixed / fluid, sensor noise "
        f"σ = {NOISE} on every pixel, seed {SEED}, 30 fps) as 160×120 pictures (Table 3's frames) and as "
        "640×480 ones (the same poses and camera rendered at that size), written by each encoder with its "
        "own settings, read back as `selfimitate segment` reads a video and segmented with the defaults; "
        "the first row of each size segments the frames themselves; VP8 and VP9 at 160×120 only (OpenCV's "
        "libvpx settings encode 640×480 at about 18 and 3 frames a second on a 2-core host). Scored as "
        f"Table 3; F1 within ±{MARGIN} frames. {written_by(rows)}",
        "",
        "Bit rate: of the file. Still change: the RMS over the 40×30 pixels of x_t − x_{t−2} (Inc-KSFA's "
        f"temporal difference) over the frames more than {STILL_PAD} from any action, in grey levels of 255: "
        "each episode's median and 90th percentile, averaged over the episodes. Starts ±1: the share of true "
        f"starts found within a frame; early: the starts found more than {MARGIN} frames early (summed over the "
        "episodes).",
        "",
        "| picture | encoder | kbit/s | still change (grey levels): median, p90 | start % | end % | F1@±3 | "
        "score | starts ±1 | early | segments (true 30): fixed 1.0, 2.5, 4.0, fluid 1.0, 2.5, 4.0 rad/s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summary(rows):
        rate = "—" if not np.isfinite(s["kbit_s"]) else f"{s['kbit_s']:.0f}"
        lines.append(f"| {s['picture']} | {s['codec']} | {rate} | "
                     f"{s['still_median_grey']:.2f}, {s['still_p90_grey']:.2f} | "
                     f"{s['acc_start']:.2f} | {s['acc_end']:.2f} | {s['f1']:.3f} | {s['score']:.4f} | "
                     f"{s['starts_within_1']:.2f} | {s['starts_early']} | {', '.join(map(str, s['segments']))} |")
    lines += per_episode_lines(rows, ("picture", "encoder"), lambda r: (r["picture"], r["codec"]))
    write_text(md_path, "\n".join(lines) + "\n" + NOTES)
    return [csv_path, md_path]


def run(args) -> list[Path]:
    quick = bool(getattr(args, "quick", False))
    ffmpeg = find_ffmpeg()
    codecs = CODECS[:4] if quick else CODECS
    rows = evaluate(codecs=codecs, sizes=SIZES[:1] if quick else SIZES,
                    speeds=(4.0,) if quick else (1.0, 2.5, 4.0), groups=("fixed",) if quick else ("fixed", "fluid"),
                    ffmpeg=ffmpeg)
    command = "selfimitate reproduce codecs" + (" --quick" if quick else "")
    return write(rows, Path(args.out), command)
