"""The README's "As a library" code runs as written (its Python blocks in order, one namespace): the live
loop's decisions replay into the batch segments it shows, and the segments it learns give a library, a ρ
grid and three models the observer performs upright. Slow: it simulates and segments a full 30-action
episode (cached after the first run) and runs MJX."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import jax
import numpy as np
import pytest

from selfimitate_jax import library

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_readme_has_the_library_examples():
    blocks = python_blocks(README.read_text())
    assert len(blocks) >= 3 and "ksfa.run" in blocks[0] and "segmenter.update" in blocks[1]
    assert "learn_segments" in blocks[2] and "play.perform" in blocks[2]


@pytest.mark.slow
@pytest.mark.lenient_promotion  # MJX (the third block performs models)
def test_readme_library_examples_run_as_written():
    ns: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        for block in python_blocks(README.read_text()):
            exec(compile(block, str(README), "exec"), ns)  # noqa: S102
    segments = [tuple(map(int, s)) for s in ns["segments"]]
    assert len(segments) >= 20, segments  # a 30-action episode
    printed = out.getvalue()
    starts = [int(m) for m in re.findall(r"action from frame (\d+)", printed)]
    assert starts == [s for s, _ in segments], (starts, segments)  # live = batch, as the README says
    # the third block: the segments learned, a ρ grid, three models performed
    lib, linfo = ns["lib"], ns["linfo"]
    assert int(lib.num_models) >= 10 and int(lib.num_model_overflow) == 0
    assert sorted(set(int(m) for m in linfo.model)) == list(range(int(lib.num_models)))  # every segment learned
    ratios = [float(r) for r in jax.vmap(library.compression_ratio)(ns["libs"])]
    assert ratios[0] > ratios[-1] > 1.0, ratios  # ρ 0.5 merges more frames into a node than ρ 0.95
    played, perf = ns["played"], ns["perf"]
    learned = np.asarray(lib.num_samples)[:3]
    assert np.all(played.num_frames > 1) and np.all(played.num_frames <= learned), (played.num_frames, learned)
    assert perf.upright.all() and not perf.clipped.any(), perf
