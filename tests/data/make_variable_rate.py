"""Writes the variable-frame-rate test files beside this script: two actions of the simulated
demonstrator (RAR90 then RAL90, 2.5 rad/s, fixed group, sensor noise σ = 0.01, seed 0, 160×120, 30 fps)
with 20 % of the frames dropped at random (seed 5) and the others kept at their own times, through x264
CRF 23 into MP4 and Matroska (``variable_rate.mp4``, ``variable_rate.mkv``), and what they hold
(``variable_rate.json``: the frames dropped, the actions' starts and ends in the camera's frames, the
ffmpeg that wrote them). Run from the project root with an ffmpeg found as
``selfimitate reproduce variable_rate`` finds it::

    python tests/data/make_variable_rate.py
"""

import json
from pathlib import Path

from selfimitate_jax.reproductions import codecs, variable_rate as vr
from selfimitate_jax.sim import EpisodeSpec, simulate

HERE = Path(__file__).resolve().parent


def main() -> None:
    ffmpeg = codecs.find_ffmpeg()
    if ffmpeg is None:
        raise SystemExit("no ffmpeg: set $FFMPEG, put ffmpeg on the PATH or pip install imageio-ffmpeg")
    ep = simulate(EpisodeSpec(("RAR90", "RAL90"), 2.5, "fixed", noise=0.01), progress=False)
    drop = vr.dropped(len(ep.frames), 0.2, seed=5)
    x264 = {c[0]: c for c in codecs.CODECS}["H.264 CRF 23 (x264's default)"]
    for suffix in (".mp4", ".mkv"):
        vr.write_vfr(ep.frames, drop, HERE / "variable_rate", x264[:3] + (suffix,), ffmpeg)
    (HERE / "variable_rate.json").write_text(json.dumps({
        "frames": len(ep.frames), "fps": 30.0, "dropped": drop.tolist(), "starts": ep.starts.tolist(),
        "ends": ep.ends.tolist(), "labels": list(ep.labels), "written_by": codecs.ffmpeg_version(ffmpeg),
        "codec": x264[0]}) + "\n")


if __name__ == "__main__":
    main()
