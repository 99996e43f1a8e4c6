"""The stderr lines ``selfimitate segment`` prints about its input: a picture enlarged, held copies
blended, too few frames, a camera's clock, a flicker, the bridge's join gap, a frame rate matched."""

from __future__ import annotations

import sys

def say_upscaled(path, source, crop) -> None:
    """A stderr line where the picture (or its crop) is smaller than Inc-KSFA's frame: it is enlarged,
    and its motions are coarser than the defaults were chosen on."""
    from selfimitate_jax import ksfa

    if source is None:
        return
    width, height = (crop[2], crop[3]) if crop is not None else source
    fw, fh = ksfa.default_config().frame_size
    if width < fw or height < fh:
        what = "crop" if crop is not None else "picture"
        print(f"selfimitate segment: warning: the {what} of {path} is {width}×{height} pixels, smaller "
              f"than the {fw}×{fh} frames Inc-KSFA segments: it is enlarged, and the defaults were "
              f"chosen on 160×120 pictures", file=sys.stderr)


def say_repeats(path, rep: dict, num_frames: int) -> None:
    """A stderr line where held copies were blended (a live camera's picture, or a slower camera's), one
    where a lossy file's near copies were, or, with --native-rate, where the picture repeats in runs
    longer than Inc-KSFA's temporal difference spans and was kept as it is."""
    if rep["filled"]:
        why = (f", in a live camera's picture (its noise changes {100 * rep['changed']:.0f} % of the values "
               f"between pictures; the picture changes every {rep['every']:.3g} frames)" if rep["live"] else
               f" (the picture changes every {rep['every']:.3g} frames, a slower camera's)")
        print(f"selfimitate segment: {rep['repeated']} of {num_frames} frames of {path} repeat the frame "
              f"before them{why}: {rep['filled']} held copies are blended from the pictures either side "
              "(a slower camera, or frames a recorder dropped; --native-rate keeps them)", file=sys.stderr)
    if rep["near"]:
        print(f"selfimitate segment: {rep['near']} frames of {path} nearly repeat the picture before them "
              "while the scene moves on both sides (a lossy encoder's copies of frames a recorder dropped or "
              "of a slower camera's pictures): blended from the pictures either side (--native-rate keeps "
              "them)", file=sys.stderr)
    if rep["filled"] or rep["near"]:
        return
    if rep["slow"]:  # the CLI blends a slow picture's copies: kept, they are --native-rate's
        print(f"selfimitate segment: warning: {rep['repeated']} of {num_frames} frames of {path} repeat the "
              f"frame before them (the picture changes every {rep['every']:.3g} frames, more than the "
              f"{rep['span']} Inc-KSFA's temporal difference spans): with --native-rate every frame is kept, "
              "and ζ is 0 where it compares a picture with its own copy", file=sys.stderr)


def say_too_short(path, n: int, fps: float, lag: int, min_duration: int) -> None:
    """The warning for an input of ``n`` frames (seen at ``fps``), fewer than an action needs."""
    print(f"selfimitate segment: warning: {path} gives {n} frame{'' if n == 1 else 's'} at {fps:g} fps, fewer "
          f"than the {lag + min_duration} an action needs to be found (Inc-KSFA's lag {lag} + the rule's "
          f"minimum duration {min_duration})", file=sys.stderr)


def say_clock(path, clk: dict, num_frames: int, native: bool, fps_given: bool = False,
               stream: bool = False) -> None:
    """A stderr line where a video's frames come unevenly in time (a variable frame rate): how they were
    placed on the camera's clock, or, with --native-rate, that they were not; one where the rate given
    (--fps) is slower than the frames' times say. The same for a feature ``stream``'s time column (a
    recorder's clock; its seconds are ``segments_s``; there is no --native-rate)."""
    from selfimitate_jax.rate import CLOCK_BLEND

    if not clk["variable"]:
        if fps_given and clk["late"]:
            given = f"the rate given, {clk['fps']:g} fps," if stream else f"--fps {clk['fps']:g}"
            print(f"selfimitate segment: warning: {clk['late']} of the {num_frames} frames of {path} come less "
                  f"than a frame period of {given} after the frame before (their times say a faster "
                  f"{'recorder' if stream else 'camera'}); its frames are segmented as they come, at that rate",
                  file=sys.stderr)
        return
    gaps = clk["num_slots"] - num_frames
    head = (f"selfimitate segment: {path} has a variable frame rate: its {num_frames} frames span "
            f"{clk['num_slots']} frame periods of {clk['period_ms']:.4g} ms ({clk['fps']:.4g} fps), {gaps} "
            f"frames missing (a {'recorder' if stream else 'camera'} that dropped them)")
    if native:
        print(f"{head}; with --native-rate its frames are segmented as they come, as if evenly spaced",
              file=sys.stderr)
        return
    what = [f"{clk['filled']} blended from the frames either side"] if clk["filled"] else []
    if clk["held"]:
        what.append(f"{clk['held']} in gaps longer than {CLOCK_BLEND} frames held as the frame before "
                    "(a stall)")
    if clk["late"]:
        what.append(f"{clk['late']} frames placed after their time (they came faster than the clock)")
    tail = ("segments_s: in seconds" if stream
            else "segment_times: in seconds; --native-rate takes the frames as they come")
    print(f"{head}: segmented on that clock, {'; '.join(what)}; segments are in the file's frames ({tail})",
          file=sys.stderr)


def say_brightness(light: dict) -> None:
    """A stderr line where the picture's brightness flickers or moves and --deflicker is off, or where
    frames could not be normalised."""
    from selfimitate_jax.frames import FLICKER_RANGE, FLICKER_STEP

    step, span = light["median_step"], light["range"]
    if not light["normalised"] and step is not None and (step > FLICKER_STEP or span > FLICKER_RANGE):
        print(f"selfimitate segment: warning: the picture's brightness changes by a median "
              f"{100 * step:.2g} % from frame to frame and by {100 * span:.2g} % over the stream "
              f"(flicker, auto-exposure, a light switched on; above {100 * FLICKER_STEP:g} % or "
              f"{100 * FLICKER_RANGE:g} % the defaults read such changes as motion: results/flicker.md); "
              "--deflicker divides them out", file=sys.stderr)
    left = light["unreferenced"] + light["dark"] if light["normalised"] else 0
    if left:
        print(f"selfimitate segment: warning: {left} of {light['frames']} frames kept their brightness "
              f"({light['unreferenced']} before the first frame with enough mid-grey pixels to be the "
              f"reference, {light['dark']} nearly black)", file=sys.stderr)


def say_bridge_gaps(rule: dict, counts: dict) -> None:
    """One stderr line where the bridge is on with a join gap so short that some gaps it bridges cannot
    show a rest (:func:`~selfimitate_jax.boundaries.short_join_gap`)."""
    from selfimitate_jax import boundaries

    why = boundaries.short_join_gap(rule["bridge"], counts["bridge_rest"], counts["join_gap"],
                                    counts["energy_lag"])
    if why:
        print(f"selfimitate segment: warning: {why}", file=sys.stderr)


def say_rate(fps: float, rate: dict) -> None:
    """One stderr line on how a frame input off 30 fps was matched (nothing changes silently)."""
    stated = rate["counts_stated"]
    what = [f"frames averaged in groups of {rate['group']}"] if rate["group"] > 1 else []
    what.append(f"seen at {rate['seen_fps']:g} fps")
    changed = [f"{k.replace('_', ' ')} {stated[k]} → {v}" for k, v in rate["counts"].items() if v != stated[k]]
    if changed:
        what.append("frame counts " + ", ".join(changed))
    print(f"selfimitate segment: {fps:g} fps input: {'; '.join(what)} (--native-rate keeps every frame "
          "and the counts as stated)", file=sys.stderr)
