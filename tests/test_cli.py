"""The `selfimitate` command as a whole: the reproduction list."""

from __future__ import annotations

from selfimitate_jax.cli import main
from selfimitate_jax.commands.reproduce import targets


def test_reproduce_list_is_one_aligned_row_a_target(capsys):
    assert main(["reproduce", "--list"]) == 0
    rows = capsys.readouterr().out.splitlines()
    names = list(targets())
    assert [r.split()[0] for r in rows] == names and "table3" in names and "fig10" in names
    width = max(map(len, names))
    assert all(r[width:width + 2] == "  " and r[width + 2] != " " for r in rows)  # each help in one column


def test_reproduce_without_a_target_says_so_on_stderr(capsys):
    assert main(["reproduce"]) == 2
    got = capsys.readouterr()
    assert got.out == "" and got.err.startswith("selfimitate reproduce: error: name a target, one of:\n")
    assert "table3" in got.err
