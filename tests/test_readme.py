"""The README's "As a library" code runs as written (its Python blocks in order, one namespace), and the
live loop's decisions replay into the batch segments it shows. Slow: it simulates and segments a full
30-action episode (cached after the first run)."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_readme_has_the_library_examples():
    blocks = python_blocks(README.read_text())
    assert len(blocks) >= 2 and "ksfa.run" in blocks[0] and "segmenter.update" in blocks[1]


@pytest.mark.slow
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
