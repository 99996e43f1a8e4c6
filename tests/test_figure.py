"""`selfimitate figure fig10`: the committed sweeps drawn, one (τ, σ) of several chosen and said, bad input
one line."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

from selfimitate_jax.cli import main
from selfimitate_jax.errors import InputError
from selfimitate_jax.figures import axis_values, read_results, select_tau_sigma

ROOT = Path(__file__).resolve().parents[1]
GPU = ROOT / "results" / "gpu" / "sweep_results.csv"  # the vigilance sweep: τ 0.05 / 0.1 / 0.2
FIG10 = ROOT / "results" / "fig10_sweep"  # one τ and σ


def test_one_tau_of_several_is_drawn_and_the_others_are_named(tmp_path, capsys):
    results = read_results(GPU)
    assert axis_values(results, "tau") == [0.05, 0.1, 0.2]
    assert main(["figure", "fig10", str(GPU), "--out", str(tmp_path / "a.png")]) == 0
    err = capsys.readouterr().err
    assert "drew tau 0.05; the results also hold tau 0.1, 0.2 (--tau draws another)" in err
    assert "sigma" not in err  # one σ: nothing to say
    assert main(["figure", "fig10", str(GPU), "--out", str(tmp_path / "b.png"), "--tau", "0.2"]) == 0
    assert "drew tau 0.2; the results also hold tau 0.05, 0.1" in capsys.readouterr().err
    sel, chosen = select_tau_sigma(results, tau=0.2)
    assert chosen == {"tau": 0.2, "sigma": pytest.approx(0.025)}
    assert sel.sum() == len(results["rho"]) // 3 and np.all(results["tau"][sel] == 0.2)
    assert (tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "a.png").read_bytes() != (tmp_path / "b.png").read_bytes()


def test_a_sweep_folder_of_one_tau_says_nothing_more(tmp_path, capsys):
    assert main(["figure", "fig10", str(FIG10), "--out", str(tmp_path / "f.png")]) == 0
    got = capsys.readouterr()
    assert got.err == "" and got.out == f"wrote {tmp_path / 'f.png'}\n"


@pytest.mark.parametrize("flags, match", [
    (["--tau", "0.3"], r"--tau 0.3 is not in the results \(tau: 0.05, 0.1, 0.2\)"),
    (["--sigma", "0.03"], r"--sigma 0.03 is not in the results \(sigma: 0.025\)"),
])
def test_a_value_the_results_lack_is_one_line(tmp_path, capsys, flags, match):
    import re

    assert main(["figure", "fig10", str(GPU), "--out", str(tmp_path / "x.png"), *flags]) == 2
    err = capsys.readouterr().err
    assert re.search(match, err) and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x.png").exists()


def test_truth_segment_results_have_no_tau_axis(tmp_path):
    """A sweep of ground-truth segments records τ and σ as nan: there is nothing to choose."""
    with open(GPU, newline="") as f:
        rows = list(csv.DictReader(f))[:4]
    for r in rows:
        r["tau"] = r["sigma"] = "nan"
    path = tmp_path / "truth.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    sel, chosen = select_tau_sigma(read_results(path))
    assert chosen == {} and sel.all()
    with pytest.raises(InputError, match="no tau axis"):
        select_tau_sigma(read_results(path), tau=0.1)


def test_input_that_is_not_a_sweep_result_is_one_line(tmp_path, capsys):
    shutil.copy(ROOT / "sweeps" / "fig10.toml", tmp_path / "fig10.toml")
    for given, match in ((tmp_path / "fig10.toml", "is not a sweep result (missing columns"),
                         (tmp_path / "nowhere", "does not exist (run `selfimitate sweep")):
        assert main(["figure", "fig10", str(given), "--out", str(tmp_path / "x.png")]) == 2
        assert match in capsys.readouterr().err
