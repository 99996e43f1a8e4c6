"""The sweep driver end to end on a tiny grid: resumable after SIGKILL, sharded == unsharded, deterministic.

Each run is a subprocess of the real CLI (``selfimitate sweep``), as a user would start it. The episode
(two actions at 4 rad/s) is simulated once and cached; the compiled programs are shared through JAX's
persistent compilation cache.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.lenient_promotion

CONFIG = textwrap.dedent("""
    [episodes]
    actions = ["RAR90", "RAL90"]
    speeds = [4.0]
    groups = ["fixed"]
    seeds = [0]
    noise = 0.01

    [grid]
    rho = [0.6, 0.8, 0.9, 0.97]
    gamma = [0.005, 0.02]

    [run]
    segments = "ksfa"
    chunk_size = 2
    """)


def _env(**extra) -> dict:
    env = dict(os.environ)
    env["SELFIMITATE_NO_PROGRESS"] = "1"
    env.update(extra)
    return env


def _sweep(config: Path, out: Path, *args, env=None, check=True) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "selfimitate_jax.cli", "sweep", str(config), "--out", str(out), *args]
    proc = subprocess.run(cmd, env=env or _env(), capture_output=True, text=True, timeout=900)
    if check:
        assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def config(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "tiny.toml"
    path.write_text(CONFIG)
    return path


@pytest.fixture(scope="module")
def reference_run(config, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref")
    _sweep(config, out)
    return out


def test_results_have_every_column_and_point(reference_run):
    from selfimitate_jax.sweep import COLUMNS

    rows = _rows(reference_run / "results.csv")
    assert len(rows) == 8
    assert list(rows[0]) == list(COLUMNS)
    assert {(r["rho"], r["gamma"]) for r in rows} == {
        (repr(r), repr(g)) for g in (0.005, 0.02) for r in (0.6, 0.8, 0.9, 0.97)}
    for r in rows:
        assert int(r["num_nodes"]) >= 1 and float(r["compression_ratio"]) > 0
        assert int(r["num_samples"]) > 0 and float(r["mse"]) >= 0
    meta = (reference_run / "meta.json").read_text()
    assert '"wall_time_s"' in meta and '"versions"' in meta
    assert json.loads(meta)["deterministic_ops"] is True       # the CPU repeats bit for bit


def test_deterministic_ops_flag_is_read_from_xla_flags():
    from selfimitate_jax.sweep import DETERMINISTIC_FLAG, deterministic_ops

    assert deterministic_ops("cpu", "")
    assert not deterministic_ops("gpu", "--xla_gpu_triton_gemm_any=true")
    assert deterministic_ops("gpu", f"--xla_gpu_triton_gemm_any=true {DETERMINISTIC_FLAG}")
    assert not deterministic_ops("gpu", "--xla_gpu_deterministic_ops=false")


def test_same_seed_gives_identical_csv(config, reference_run, tmp_path):
    _sweep(config, tmp_path)
    assert (tmp_path / "results.csv").read_bytes() == (reference_run / "results.csv").read_bytes()


def test_sigkill_then_resume_gives_identical_csv(config, reference_run, tmp_path):
    # Throttle the run so it can be killed between chunks, not only before the first or after the last.
    cmd = [sys.executable, "-m", "selfimitate_jax.cli", "sweep", str(config), "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, env=_env(SELFIMITATE_SWEEP_THROTTLE_S="2"), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    first = tmp_path / "chunks" / "chunk_00000.csv"
    deadline = time.time() + 600
    while not first.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert first.exists(), proc.stderr.read().decode()[-3000:] if proc.poll() is not None else "timed out"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = sorted(p.name for p in (tmp_path / "chunks").glob("chunk_*.csv"))
    assert 1 <= len(done) < 4, done  # killed mid-run
    assert not (tmp_path / "results.csv").exists()
    assert not list((tmp_path / "chunks").glob(".chunk_*"))  # no partial chunk left behind
    resumed = _sweep(config, tmp_path)
    assert "resuming" in resumed.stderr
    assert (tmp_path / "results.csv").read_bytes() == (reference_run / "results.csv").read_bytes()


def test_a_resume_with_another_chunk_size_keeps_the_one_it_began_with(config, reference_run, tmp_path):
    """The chunk files are numbered in the chunks a sweep began with (2 points here): a resume with
    --chunk-size 3 goes on in chunks of 2, says so, and gives the same results (it stopped with a
    traceback, 'assembled 6 rows for 8 grid points'). A chunk file that holds other grid points (a
    sweep begun before the manifest kept its chunk size, or an edited one) is an InputError (one line)."""
    import shutil

    out = tmp_path / "run"
    shutil.copytree(reference_run, out)
    assert json.loads((out / "manifest.json").read_text())["chunk"] == 2
    for name in ("results.csv", "chunks/chunk_00002.csv", "chunks/chunk_00003.csv"):
        (out / name).unlink()
    resumed = _sweep(config, out, "--chunk-size", "3")
    assert "resuming in chunks of 2 grid points, as" in resumed.stderr and "(not 3)" in resumed.stderr
    assert "2/4 chunks already done" in resumed.stderr
    assert (out / "results.csv").read_bytes() == (reference_run / "results.csv").read_bytes()

    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["chunk"]  # as a manifest written before it kept the chunk size
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "results.csv").unlink()
    (out / "chunks" / "chunk_00003.csv").unlink()
    from selfimitate_jax import sweep
    from selfimitate_jax.errors import InputError
    from selfimitate_jax.sweep_config import load_config

    cfg = dataclasses.replace(load_config(config), chunk_size=3)  # as --chunk-size 3
    with pytest.raises(InputError, match="chunk_00000.csv does not hold grid points 0–2 of this sweep"):
        sweep.run_sweep(cfg, out, show_progress=False)  # refused before any episode is loaded
    assert "chunk" not in json.loads((out / "manifest.json").read_text())  # nothing recorded on a refusal


def test_chunks_too_large_for_the_device_are_one_line(config, reference_run, tmp_path, monkeypatch):
    """A chunk is a vmapped batch of libraries on each device: chunks whose libraries would take more than
    a third of the device's memory are refused in one line that names the size and the flag (an
    out-of-memory kill or XLA's RESOURCE_EXHAUSTED before)."""
    from selfimitate_jax import library, sweep
    from selfimitate_jax.errors import InputError
    from selfimitate_jax.sweep_config import load_config

    one = library.state_nbytes(library.default_config())
    assert sweep._device_memory() is not None  # a CPU: the machine's memory
    monkeypatch.setattr(sweep, "_device_memory", lambda: 3 * one + 3)  # one library fits, two do not
    load = sweep.load_episodes
    monkeypatch.setattr(sweep, "load_episodes", lambda *a: pytest.fail("refused only after simulating"))
    with pytest.raises(InputError, match=r"^2 libraries of 48 models × 64 nodes over 20 channels hold 22.2 MB, "
                                         r"and .* more than one device's 33.3 MB of memory; lower --chunk-size"):
        sweep.run_sweep(load_config(config), tmp_path / "big", show_progress=False)
    assert not list((tmp_path / "big" / "chunks").iterdir())
    monkeypatch.setattr(sweep, "load_episodes", load)
    monkeypatch.setattr(sweep, "_device_memory", lambda: 3 * 2 * one + 6)
    sweep.run_sweep(load_config(config), tmp_path / "fits", show_progress=False)
    assert (tmp_path / "fits" / "results.csv").read_bytes() == (reference_run / "results.csv").read_bytes()


def test_changed_config_is_refused_unless_restart(config, reference_run, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(reference_run, out)
    changed = tmp_path / "changed.toml"
    changed.write_text(CONFIG.replace("0.97", "0.98"))
    proc = _sweep(changed, out, check=False)
    assert proc.returncode == 2
    assert "different config" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    _sweep(changed, out, "--restart")
    assert any(r["rho"] == "0.98" for r in _rows(out / "results.csv"))


def test_a_folder_with_nothing_made_takes_a_changed_config(config, tmp_path):
    """An impossible order of actions is refused before --out is touched; a folder that holds a
    manifest but no finished chunk (a sweep stopped before its first chunk) is not results to discard:
    a changed config runs there without --restart. A folder with chunks is still refused."""
    from selfimitate_jax import sweep
    from selfimitate_jax.errors import InputError
    from selfimitate_jax.sweep_config import load_config

    bad = tmp_path / "bad.toml"
    bad.write_text(CONFIG.replace('["RAR90", "RAL90"]', '["RAR90", "RAR90"]'))
    proc = _sweep(bad, tmp_path / "never", check=False)
    assert proc.returncode == 2 and "put RAL90 before RAR90" in proc.stderr, proc.stderr
    assert not (tmp_path / "never").exists()

    out = tmp_path / "run"
    sweep._prepare_out(out, load_config(config), restart=False)  # as a sweep killed before its first chunk
    changed = tmp_path / "changed.toml"
    changed.write_text(CONFIG.replace("0.97", "0.98"))
    sweep._prepare_out(out, load_config(changed), restart=False)
    assert json.loads((out / "manifest.json").read_text())["digest"] == sweep.run_digest(load_config(changed))
    (out / "chunks" / "chunk_00000.csv").write_text("rho\n0.6\n")
    with pytest.raises(InputError, match="different config"):
        sweep._prepare_out(out, load_config(config), restart=False)


def test_results_under_other_package_defaults_are_not_resumed(config, reference_run, tmp_path, monkeypatch):
    """A manifest made under other Inc-KSFA defaults is refused like a changed config (no silent mix)."""
    import shutil

    from selfimitate_jax import ksfa, sweep
    from selfimitate_jax.sweep_config import load_config

    cfg = load_config(config)
    out = tmp_path / "run"
    shutil.copytree(reference_run, out)
    sweep._prepare_out(out, cfg, restart=False)  # same defaults: accepted
    before = sweep.run_digest(cfg)
    base = ksfa.default_params()
    monkeypatch.setattr(ksfa, "default_params", lambda dtype=None: base._replace(sigma=base.sigma * 2))
    assert sweep.run_digest(cfg) != before
    with pytest.raises(Exception, match="different config or package defaults"):
        sweep._prepare_out(out, cfg, restart=False)


def test_sharded_equals_unsharded(config, reference_run, tmp_path):
    env = _env(XLA_FLAGS="--xla_force_host_platform_device_count=4")
    _sweep(config, tmp_path / "four", "--devices", "4", env=env)
    meta = (tmp_path / "four" / "meta.json").read_text()
    assert meta.count("CpuDevice") == 4 or meta.count("cpu") >= 4
    four = _rows(tmp_path / "four" / "results.csv")
    one = _rows(reference_run / "results.csv")
    assert len(four) == len(one)
    for a, b in zip(four, one):
        for key in a:
            if key in ("mse", "compression_ratio", "purity", "adjusted_rand"):
                assert float(a[key]) == pytest.approx(float(b[key]), rel=1e-5, abs=1e-9), key
            else:
                assert a[key] == b[key], key


def test_committed_fig10_sweep_was_made_under_the_package_defaults():
    """results/fig10_sweep/manifest.json's digest is run_digest of sweeps/fig10.toml with today's package
    defaults: the committed sweep resumes rather than being refused, and a change of defaults that
    would move it fails here until it is regenerated (the reversal threshold among them)."""
    import json
    from pathlib import Path

    from selfimitate_jax import sweep
    from selfimitate_jax.sweep_config import load_config

    root = Path(__file__).resolve().parents[1]
    manifest = json.loads((root / "results" / "fig10_sweep" / "manifest.json").read_text())
    from selfimitate_jax import boundaries

    assert sweep.package_defaults()["boundary_params"]["reversal"] == pytest.approx(boundaries.REVERSAL_THRESHOLD)
    assert manifest["digest"] == sweep.run_digest(load_config(root / "sweeps" / "fig10.toml"))


def test_default_sigma_and_tau_are_recorded_as_written():
    """Without σ / τ axes a sweep runs at the package defaults and records them as they are written
    (0.025 and 0.1, not their float32 widened: 0.025000000372529), while the programs get the same
    float32; a config's axes are kept as given."""
    import numpy as np

    from selfimitate_jax import boundaries, ksfa, sweep
    from selfimitate_jax.sweep_config import parse_config

    sigmas, taus = sweep.sigma_tau_axes(parse_config({"grid": {"rho": [0.5]}}))
    assert sigmas == (0.025,) and taus == (0.1,)
    assert np.float32(sigmas[0]) == ksfa.default_params().sigma
    assert np.float32(taus[0]) == boundaries.default_params().tau
    given = parse_config({"grid": {"rho": [0.5], "tau": [0.2], "sigma": [0.03]}})
    assert sweep.sigma_tau_axes(given) == ((0.03,), (0.2,))
    root = Path(__file__).resolve().parents[1]
    assert {(r["sigma"], r["tau"]) for r in _rows(root / "results" / "fig10_compression.csv")} == {("0.025", "0.1")}
