"""The held-out lossy-copies report (results/lossy_copies.md): its loop over episodes, paces, encoders
and modes, its writer, and the committed report made from its CSV."""

from __future__ import annotations

from pathlib import Path

import pytest

from selfimitate_jax.reproductions import lossy_copies as lc

RESULTS = Path(__file__).resolve().parents[1] / "results"


def test_lossy_copies_writer_gains_against_the_exact_copies_row(tmp_path):
    base = dict(set="Table 3", encoder="H.264 CRF 28", writer="ffmpeg version x", pace="10 % dropped (seed 1)",
                err_start=1.0, err_end=2.0, actions=30, filled=0)
    rows = [dict(base, mode="exact copies", group="fixed", speed=1.0, near=0, acc_start=90.0, acc_end=92.0,
                 f1=0.8, segments=32),
            dict(base, mode="near copies blended", group="fixed", speed=1.0, near=40, acc_start=92.0,
                 acc_end=92.0, f1=0.82, segments=31),
            dict(base, mode="exact copies", group="fluid", speed=1.0, near=0, acc_start=90.0, acc_end=90.0,
                 f1=0.9, segments=30),
            dict(base, mode="near copies blended", group="fluid", speed=1.0, near=20, acc_start=90.0,
                 acc_end=90.0, f1=0.88, segments=30)]
    csv_path, md_path = lc.write(rows, tmp_path, "cmd")
    md = md_path.read_text()
    # fixed +0.03, fluid −0.02: the mean gains 0.005, one episode each way
    assert ("| Table 3 | H.264 CRF 28 | 10 % dropped (seed 1) | near copies blended | 30 | 0 | 91.00 | 91.00 | "
            "0.850 | 1.7600 | +0.0050 | 1 / 1 | 31, 30 |") in md
    assert "| exact copies | 0 | 0 | 90.00 | 91.00 | 0.850 | 1.7550 | +0.0000 | 0 / 0 | 32, 30 |" in md
    assert "Written by ffmpeg version x (H.264 CRF 28)." in md and md.endswith(lc.NOTES)
    assert lc.read_rows(csv_path) == rows
    mp4v = [dict(r, encoder="MPEG-4 Part 2 (mp4v)", writer="OpenCV 5") for r in rows]
    assert "No H.264 or H.265 rows: they need an ffmpeg program" in lc.write(mp4v, tmp_path, "cmd")[1].read_text()


def test_the_committed_lossy_copies_report_is_made_from_its_csv(tmp_path):
    """results/lossy_copies.md is what :func:`lc.write` makes of results/lossy_copies.csv, to the byte, with
    every episode, pace, encoder and mode."""
    rows = lc.read_rows(RESULTS / "lossy_copies.csv")
    assert len(rows) == len(lc.episodes()) * len(lc.PACES) * len(lc.ENCODERS) * len(lc.MODES)
    lc.write(rows, tmp_path, "selfimitate reproduce lossy_copies")
    assert (tmp_path / "lossy_copies.md").read_text() == (RESULTS / "lossy_copies.md").read_text()
    assert (tmp_path / "lossy_copies.csv").read_text() == (RESULTS / "lossy_copies.csv").read_text()


@pytest.mark.lenient_promotion
def test_lossy_copies_evaluate_segments_each_file_both_ways():
    """The report's loop on a two-action episode, every frame its own and 20 % of its frames dropped,
    through mp4v (every install has it): both modes segment the same file read back whole; the exact
    mode blends no near copy, and where the near mode finds none either, the two score alike (mp4v keeps
    much of the noise, so a short clip's re-coded copies do not read as near copies: the near copies
    themselves are tested in tests/test_rate.py)."""
    from selfimitate_jax import sim

    spec = sim.EpisodeSpec(("RAR90", "RAL90"), 2.5, "fixed", noise=0.01)
    paces = (lc.PACES[0], lc.PACES[2])
    rows = lc.evaluate([("Table 3", spec)], paces=paces, encoders=("MPEG-4 Part 2 (mp4v)",), progress=False)
    assert [(r["pace"], r["mode"]) for r in rows] == [(p[0], m[0]) for p in paces for m in lc.MODES]
    assert all(r["writer"].startswith("OpenCV") and r["actions"] == 2 and r["segments"] >= 1 for r in rows)
    scored = ("acc_start", "acc_end", "f1", "segments", "filled")
    for exact, near in (rows[0:2], rows[2:4]):
        assert exact["near"] == 0 and near["near"] >= 0 and exact["filled"] == near["filled"]
        if near["near"] == 0:
            assert {k: near[k] for k in scored} == {k: exact[k] for k in scored}
