"""The stream_clock report: mocap6 streams with dropped frames, as they come and on the recorder's clock."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from selfimitate_jax import mocap, streams
from selfimitate_jax.reproductions import stream_clock as sc

DATA = mocap.data_dir(must_exist=False)
needs_data = pytest.mark.skipif(not (DATA / "BehaviorNames.txt").is_file(),
                                reason=f"mocap6 data not found at {DATA} (set ${mocap.ENV_VAR})")


def test_agreement_is_boundary_f1_in_seconds():
    assert sc.boundaries_s([[1.0, 2.5], [0.2, 0.4]]) == [0.2, 0.4, 1.0, 2.5]
    assert sc.agreement([], [], 0.1) == 1.0
    assert sc.agreement([1.0], [], 0.1) == 0.0
    ref = [1.0, 2.0, 3.0, 4.0]
    assert sc.agreement(ref, ref, 0.1) == 1.0
    assert sc.agreement([1.1, 2.0, 3.2], ref, 0.1) == pytest.approx(2 * 2 / 7)  # 3.2 is 0.2 s off
    assert sc.agreement([1.1, 2.0, 3.2], ref, 0.5) == pytest.approx(2 * 3 / 7)


def test_timed_csv_reads_back_as_the_kept_frames(tmp_path):
    rng = np.random.default_rng(0)
    s = streams.Stream(data=rng.normal(size=(30, 2)), fps=10.0, channel_names=("a", "b"), units=("deg", "?"))
    keep = np.array([0, 1, 2, 5, 6, 9, 29])
    back = streams.load_stream(sc.write_timed_csv(s, keep, tmp_path / "s.csv"))
    assert back.channel_names == ("a", "b") and back.units == ("deg", "?") and back.time_unit == "ms"
    np.testing.assert_allclose(back.data, s.data[keep], rtol=1e-6)
    np.testing.assert_allclose(back.times_s, keep / 10.0)
    assert back.fps == 10.0 and back.fps_from == "times"
    clk = back.clock()
    np.testing.assert_array_equal(clk.slots, keep)
    assert (clk.filled, clk.held) == (4, 19)  # gaps of 2 and 2 blended, the stall of 19 held


def _rows():
    rows = []
    for seq, near in (("a", (0.5, 0.7)), ("b", (0.6, 0.4))):
        for mode, f1 in zip(sc.MODES, near):
            rows.append(dict(sequence=seq, share=0.2, seed=0, mode=mode, frames=100, missing=20,
                             filled=0 if mode == sc.MODES[0] else 20, held=0, segments=5, full_segments=5,
                             f1_near=f1, f1_wide=f1 + 0.1))
    return rows


def test_summary_gains_and_losses():
    base, clock = sc.summary(_rows())
    assert base["gain"] == 0.0 and base["gains"] == (0, 0)
    assert clock["f1_near"] == pytest.approx(0.55) and clock["gain"] == pytest.approx(0.0)
    assert clock["gains"] == (1, 1) and clock["streams"] == 2 and clock["filled"] == 20.0


def test_report_made_from_its_csv_is_the_same(tmp_path):
    a = sc.write(_rows(), tmp_path / "a", "cmd")
    b = sc.write(sc.read_rows(a[0]), tmp_path / "b", "cmd")
    assert a[1].read_text() == b[1].read_text() and a[0].read_text() == b[0].read_text()
    assert "| a | 20 % | 0 | 5 → 5 (whole 5) | 0.500 → 0.700 |" in a[1].read_text()


def test_committed_report_is_its_csv(tmp_path):
    root = Path(__file__).resolve().parents[1] / "results"
    rows = sc.read_rows(root / "stream_clock.csv")
    assert len(rows) == 4 * len(sc.SHARES) * len(sc.SEEDS) * len(sc.MODES)
    out = sc.write(rows, tmp_path, "selfimitate reproduce stream_clock")
    assert out[1].read_text() == (root / "stream_clock.md").read_text()


@needs_data
def test_quick_run_on_mocap6(tmp_path):
    """One sequence, 20 % dropped: the clock places every kept frame and the rows are whole."""
    rows = sc.evaluate(mocap.sequence_names(DATA)[:1], shares=(0.2,), seeds=(0,), progress=False)
    assert [r["mode"] for r in rows] == list(sc.MODES)
    base, clock = rows
    assert base["missing"] == clock["missing"] > 0 and base["filled"] == 0
    assert clock["missing"] - 1 <= clock["filled"] + clock["held"] <= clock["missing"]
    assert all(0.0 <= r[k] <= 1.0 for r in rows for k in ("f1_near", "f1_wide"))
