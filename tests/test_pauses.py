"""Held-out pauses (``selfimitate reproduce pauses``): an episode with brief pauses through the CLI, the
report's counts and writer, and the committed report against its CSV."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from selfimitate_jax.io import read_rows_csv
from selfimitate_jax.reproductions import pauses

RESULTS = Path(__file__).resolve().parents[1] / "results"


@pytest.mark.lenient_promotion  # simulates the episode (MJX) when the cache is cold
def test_brief_pauses_are_joined_by_default_and_kept_with_join_gap_0(tmp_path, capsys):
    """``simulate --pause 0.25`` (7-8 still frames between six arm actions) through ``segment``: the
    default join gap (12 frames) puts each end and the next start on one shared boundary inside the
    pause; ``--join-gap 0`` keeps every pause as a gap, and the ends and F1 come back."""
    from selfimitate_jax.cli import main

    ep = tmp_path / "ep.npz"
    assert main(["simulate", "--actions", "RAR90,RAL90,LAR90,LAL90,BAR90,BAL90", "--speed", "2.5",
                 "--pause", "0.25", "--noise", "0.01", "--out", str(ep)]) == 0
    assert "6 actions, speed 2.5 rad/s, group fixed, pauses 0.25 s" in capsys.readouterr().out
    with np.load(ep) as z:
        starts, ends = z["starts"], z["ends"]
    still = starts[1:] - ends[:-1] - 1
    assert ((still >= 7) & (still <= 8)).all(), still  # 0.25 s at 30 fps
    seg = {}
    for jg in ("12", "0"):
        out = tmp_path / f"seg{jg}.json"
        assert main(["segment", str(ep), "--join-gap", jg, "--out", str(out)]) == 0
        seg[jg] = json.loads(out.read_text())
    joined, kept = seg["12"]["segments"], seg["0"]["segments"]
    assert len(joined) == len(kept) == 6
    assert all(b[0] == a[1] + 1 for a, b in zip(joined, joined[1:]))  # one shared boundary each
    for (a, b), e, s in zip(zip(kept, kept[1:]), ends[:-1], starts[1:]):
        assert b[0] - a[1] - 1 >= 4 and a[1] < s and b[0] > e  # a gap, inside the true pause's span
    m0, m12 = seg["0"]["metrics"], seg["12"]["metrics"]
    assert m0["acc_end"] > 95 > m12["acc_end"] and m0["f1"] > m12["f1"] + 0.2


def test_merged_actions_counts_actions_swallowed_by_a_neighbours_segment():
    """An action no segment is matched to counts as merged when a segment matched to another action
    overlaps it (the one-to-one matching gives the shared segment to one of them); a missed action that
    no segment overlaps does not."""
    from selfimitate_jax.metrics import score_segments

    starts, ends = np.array([10, 40, 70, 100]), np.array([29, 59, 89, 119])
    apart = [(10, 29), (40, 59), (70, 89), (100, 119)]
    assert pauses.merged_actions(apart, starts, ends, score_segments(apart, starts, ends).matched) == 0
    swallowed = [(10, 59), (70, 89)]  # the first two merged; the last missed (nothing overlaps it)
    sc = score_segments(swallowed, starts, ends)
    assert list(np.asarray(sc.matched) < 0).count(True) == 2
    assert pauses.merged_actions(swallowed, starts, ends, sc.matched) == 1
    assert pauses.merged_actions([], starts, ends, np.full(4, -1)) == 0


def _row(condition, rule, speed, acc_start, f1, segments, **kw):
    base = dict(condition=condition, rule=rule, group="fixed", speed=speed, acc_start=acc_start, acc_end=90.0,
                f1=f1, err_start=2.0, err_end=3.0, latency=9.0, segments=segments, actions=30, merged=0,
                spurious=0, frames=1000, pause_min_s=0.25, pause_max_s=0.25)
    return {**base, **kw}


def test_report_means_over_speeds_and_sums_the_counts(tmp_path):
    rows = [_row("0.25 s", "default", 2.5, 80.0, 0.5, 32, merged=2),
            _row("0.25 s", "default", 4.0, 90.0, 0.7, 34, spurious=1),
            _row("0.25 s", "join gap 0", 2.5, 95.0, 0.9, 30),
            _row("0.25 s", "join gap 0", 4.0, 95.0, 0.9, 31)]
    summ = pauses.summary(rows)
    assert [(s["condition"], s["rule"]) for s in summ] == [("0.25 s", "default"), ("0.25 s", "join gap 0")]
    assert summ[0]["score"] == pytest.approx((85.0 + 90.0) / 200 + 0.6)
    assert (summ[0]["merged"], summ[0]["spurious"], summ[0]["segments"]) == (2, 1, [32, 34])
    csv_path, md_path = pauses.write(rows, tmp_path, "cmd")
    assert csv_path.read_text().splitlines()[0] == ",".join(pauses.FIELDS)
    assert len(csv_path.read_text().strip().splitlines()) == 5
    md = md_path.read_text()
    assert "| 0.25 s | default | 85.00 | 90.00 | 0.600 | 1.4750 | 2.00 / 3.00 | 2 | 1 | 32, 34 |" in md
    assert "| 0.25 s | join gap 0 | fixed | 4 | 95.00 | 90.00 | 0.900 | 31 |" in md


def test_committed_pauses_report_is_made_from_its_csv(tmp_path):
    """results/pauses.md is what the report writer makes of results/pauses.csv, to the byte, and it
    covers every condition × rule × speed."""
    ints, texts = ("segments", "actions", "merged", "spurious", "frames"), ("condition", "rule", "group")
    rows = read_rows_csv(RESULTS / "pauses.csv", texts, ints)
    assert len(rows) == len(pauses.CONDITIONS) * len(pauses.RULES) * len(pauses.SPEEDS)
    assert {(r["condition"], r["rule"]) for r in rows} == {(c[0], r[0]) for c in pauses.CONDITIONS
                                                           for r in pauses.RULES}
    pauses.write(rows, tmp_path, "selfimitate reproduce pauses")
    assert (tmp_path / "pauses.md").read_text() == (RESULTS / "pauses.md").read_text()
    assert (tmp_path / "pauses.csv").read_text() == (RESULTS / "pauses.csv").read_text()
