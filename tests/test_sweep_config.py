"""Sweep configs: the shipped TOML files parse; unknown keys and out-of-range values are clear errors."""

import textwrap

import pytest

from selfimitate_jax.errors import InputError
from selfimitate_jax.runtime import project_root
from selfimitate_jax.sweep_config import grid_points, load_config, parse_config


@pytest.mark.parametrize("name", ["fig10.toml", "vigilance.toml"])
def test_shipped_configs_parse(name):
    cfg = load_config(project_root() / "sweeps" / name)
    assert all(0 < r < 1 for r in cfg.rho) and min(cfg.rho) == 0.5 and max(cfg.rho) == 0.99
    assert all(g > 0 for g in cfg.gamma)


@pytest.mark.parametrize("name", ["fig10.toml", "vigilance.toml"])
def test_shipped_configs_hold_the_package_defaults(name):
    """A shipped grid's τ and σ axes (absent: the default alone) include the defaults Table 3 uses (held
    as float32: within 1e-6 of them), so a recalibration that moves a default cannot leave the shipped
    sweeps around the old one (vigilance.toml's τ grid was 0.15 / 0.2 / 0.3 long after τ became 0.1)."""
    from selfimitate_jax import boundaries, ksfa

    cfg = load_config(project_root() / "sweeps" / name)
    tau, sigma = float(boundaries.make_params().tau), float(ksfa.default_params().sigma)
    assert cfg.tau is None or any(abs(t - tau) < 1e-6 * tau for t in cfg.tau), (cfg.tau, tau)
    assert cfg.sigma is None or any(abs(s - sigma) < 1e-6 * sigma for s in cfg.sigma), (cfg.sigma, sigma)


def test_digest_ignores_chunk_size_but_not_grid():
    a = parse_config({"grid": {"rho": [0.5, 0.9]}, "run": {"chunk_size": 4}})
    b = parse_config({"grid": {"rho": [0.5, 0.9]}, "run": {"chunk_size": 8}})
    c = parse_config({"grid": {"rho": [0.5, 0.91]}})
    assert a.digest() == b.digest() != c.digest()


def test_segmentation_table_sets_the_rule_and_enters_the_digest():
    """[segmentation] holds the rest of the start/end rule (sorted pairs, make_params' names); without
    it the digest is the one configs had before the table existed (pinned: computed by that code), so
    their killed sweeps still resume."""
    plain = parse_config({"grid": {"rho": [0.5, 0.9]}})
    assert plain.rule == () and plain.digest() == "e0c759d389f75be1"
    assert load_config(project_root() / "sweeps" / "fig10.toml").digest() == "58b633ad4fe038cb"
    noisy = parse_config({"grid": {"rho": [0.5, 0.9], "tau": [0.2]},
                          "segmentation": {"smooth": 2, "noise_gate": 4, "join_gap": 16, "hysteresis": 0.3,
                                           "onset_gate": 1, "min_gap": 1, "start_lead": 0}})
    assert noisy.rule == (("hysteresis", 0.3), ("join_gap", 16), ("min_gap", 1), ("noise_gate", 4.0),
                          ("onset_gate", 1.0), ("smooth", 2), ("start_lead", 0))
    assert noisy.digest() != parse_config({"grid": {"rho": [0.5, 0.9], "tau": [0.2]}}).digest()
    from selfimitate_jax import boundaries

    # τ is the sweep's grid axis; the reversal threshold is left at the package's: with the noisy-camera
    # rule's min gap 1 it has no dip to act on (tests/test_boundaries.py checks that)
    assert {k: v for k, v in noisy.rule} == {k: v for k, v in boundaries.NOISY_CAMERA.items()
                                            if k not in ("tau", "reversal")}
    # the reversal cue can be set (or turned off) for a sweep, checked as make_params checks it
    off = parse_config({"grid": {"rho": [0.5, 0.9]}, "segmentation": {"reversal": -1}})
    assert off.rule == (("reversal", -1.0),) and off.digest() != plain.digest()
    with pytest.raises(InputError, match="reversal must be a cosine"):
        parse_config({"grid": {"rho": [0.5, 0.9]}, "segmentation": {"reversal": 1.5}}, source="bad.toml")


def test_episode_schedule_keys_reach_the_specs_and_the_digest():
    """[episodes] shuffle / pause / pause_max / speed_max: held-out schedules for a sweep. The pauses are the fixed
    group's (a fluid episode has none); at their defaults the digest is the one configs had before the
    keys existed (the pinned digest above)."""
    from selfimitate_jax.sweep import episode_specs

    raw = {"grid": {"rho": [0.5, 0.9]}, "episodes": {"groups": ["fixed", "fluid"], "seeds": [1, 2],
                                                     "shuffle": True, "pause": 0.25, "pause_max": 2.0}}
    cfg = parse_config(raw)
    specs = episode_specs(cfg)
    assert [(s.group, s.seed, s.shuffle, s.pause, s.pause_max) for s in specs] == [
        ("fixed", 1, True, 0.25, 2.0), ("fixed", 2, True, 0.25, 2.0),
        ("fluid", 1, True, None, None), ("fluid", 2, True, None, None)]
    assert not (specs[0].pauses() == specs[1].pauses()).all()  # each seed its own draw
    plain = parse_config({"grid": {"rho": [0.5, 0.9]}})
    assert plain.digest() == "e0c759d389f75be1"
    assert parse_config({"grid": {"rho": [0.5, 0.9]}, "episodes": {"shuffle": False}}).digest() == plain.digest()
    digests = {parse_config({"grid": {"rho": [0.5, 0.9]}, "episodes": e}).digest()
               for e in ({"shuffle": True}, {"pause": 0.5}, {"pause": 0.5, "pause_max": 1.0}, {"speed_max": 4.0})}
    assert len(digests) == 4 and plain.digest() not in digests
    mixed = episode_specs(parse_config({"grid": {"rho": [0.5]}, "episodes": {"speeds": [1.0, 2.0], "speed_max": 4.0}}))
    assert [(s.speed, s.speed_max) for s in mixed] == [(1.0, 4.0), (2.0, 4.0)]
    assert mixed[0].speeds().min() >= 1.0 and mixed[1].speeds().min() >= 2.0


@pytest.mark.parametrize("episodes, match", [
    ({"shuffle": 1}, r"shuffle = 1 must be true or false"),
    ({"pause": -0.5}, r"pause = -0.5 is out of range"),
    ({"pause": [0.5, 1.0]}, r"pause = \[0.5, 1.0\] must be one number"),
    ({"pause_max": 2.0}, r"pause_max = 2.0 needs a pause"),
    ({"pause": 2.0, "pause_max": 1.0}, r"pause_max = 1.0 is below pause = 2.0"),
    ({"pause": 0.5, "groups": ["fluid"]}, r"pause = 0.5 is for the fixed group"),
    ({"speeds": [1.0, 2.5], "speed_max": 2.0}, r"speed_max = 2.0 is below speeds = \[1.0, 2.5\]"),
    ({"speed_max": 0.0}, r"speed_max = 0.0 is out of range"),
    ({"noise": [0.01, 0.02]}, r"noise = \[0.01, 0.02\] must be one number"),
])
def test_bad_episode_schedule_values_name_the_value(episodes, match):
    with pytest.raises(InputError, match=match):
        parse_config({"grid": {"rho": [0.5]}, "episodes": episodes})


@pytest.mark.parametrize("raw, match", [
    ({"grid": {"rho": [0.5]}, "segmentation": {"smooth": 31}}, r"\[segmentation\] smooth must be in \[1, 30\]"),
    ({"grid": {"rho": [0.5]}, "segmentation": {"smooth": 2.5}}, r"smooth = 2.5 must be a whole number"),
    ({"grid": {"rho": [0.5]}, "segmentation": {"noise_gate": [1.5, 4.0]}}, r"noise_gate = \[1.5, 4.0\] must be one"),
    ({"grid": {"rho": [0.5]}, "segmentation": {"hysteresis": 0.0}}, r"hysteresis must be in \(0, 1\]"),
    ({"grid": {"rho": [0.5]}, "segmentation": {"tau": 0.2}}, r"unknown key 'tau' in \[segmentation\]"),
    ({"grid": {"rho": [0.5]}, "segmentation": {"join_gap": True}}, r"join_gap = True must be a whole number"),
])
def test_bad_segmentation_values_name_the_value(raw, match):
    with pytest.raises(InputError, match=match):
        parse_config(raw)


@pytest.mark.parametrize("raw, match", [
    ({"grid": {"rho": [0.5, 1.0]}}, r"rho = 1.0 is out of range"),
    ({"grid": {"rho": [0.0]}}, r"rho = 0.0 is out of range"),
    ({"grid": {"rho": [0.5], "gamma": [0.0]}}, r"gamma = 0.0 is out of range"),
    ({"grid": {"rho": [0.5], "tau": [-0.1]}}, r"tau = -0.1 is out of range"),
    ({"grid": {"rho": []}}, r"rho is an empty list"),
    ({"grid": {"rho": [0.5], "sigmaa": [1.0]}}, r"unknown key 'sigmaa' in \[grid\]"),
    ({"gird": {"rho": [0.5]}}, r"unknown table \[gird\]"),
    ({"rho": [0.5]}, r"rho = \.\.\. stands outside any table; it belongs in \[grid\]"),
    ({"grid": {"rho": [0.5]}, "chunks": 4}, r"chunks = \.\.\. stands outside any table; tables: episodes"),
    ({"grid": {}}, r"rho is required"),
    ({"grid": {"rho": ["a"]}}, r"rho = 'a' is not a finite number"),
    ({"grid": {"rho": [0.5]}, "episodes": {"groups": ["fast"]}}, r"groups = \['fast'\]"),
    ({"grid": {"rho": [0.5]}, "run": {"segments": "oracle"}}, r"segments = 'oracle'"),
    ({"grid": {"rho": [0.5]}, "run": {"chunk_size": 0}}, r"chunk_size = 0"),
    ({"grid": {"rho": [0.5], "tau": [0.1, 0.2]}, "run": {"segments": "truth"}},
     r"\[grid\] tau has no effect with \[run\] segments = \"truth\""),
    ({"grid": {"rho": [0.5], "sigma": [0.02]}, "segmentation": {"smooth": 3}, "run": {"segments": "truth"}},
     r"\[grid\] sigma, \[segmentation\] has no effect"),
    ({"grid": {"rho": [0.5]}, "episodes": {"speeds": [0.0]}}, r"speeds = 0.0 is out of range"),
])
def test_bad_values_name_the_value(raw, match):
    with pytest.raises(InputError, match=match):
        parse_config(raw)


@pytest.mark.parametrize("raw", [
    {"grid": {"rho": [1.5]}},
    {"grid": {"rho": []}},
    {"grid": {"rho": ["a"]}},
    {"grid": {"rho": [0.5]}, "episodes": {"noise": -1}},
    {"grid": {"rho": [0.5]}, "episodes": {"pause": [0.5, 1.0]}},
    {"grid": {"rho": [0.5]}, "segmentation": {"hysteresis": "x"}},
    {"grid": {"rho": [0.5]}, "run": {"chunk_size": 0}},
])
def test_every_config_error_names_its_file(raw):
    """A range or type error names the file as the other errors do, so a user with several configs knows
    which one is wrong."""
    with pytest.raises(InputError, match=r"^grids/a\.toml: \["):
        parse_config(raw, source="grids/a.toml")


def test_bad_files(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[grid\nrho = 1")
    with pytest.raises(InputError, match="not valid TOML"):
        load_config(bad)
    ok = tmp_path / "ok.toml"
    ok.write_text(textwrap.dedent("""
        [grid]
        rho = [0.6, 0.7]
        gamma = [0.01, 0.02]
        tau = [1.0]
        """))
    cfg = load_config(ok)
    g = grid_points(cfg.rho, cfg.gamma, cfg.tau, (2.0,))
    # (σ, τ, γ, ρ) order: ρ fastest.
    assert g["rho"].tolist() == [0.6, 0.7, 0.6, 0.7] and g["gamma"].tolist() == [0.01, 0.01, 0.02, 0.02]


def test_a_bridge_with_a_short_join_gap_in_a_config_is_warned_of(tmp_path, capsys, monkeypatch):
    """[segmentation] bridge with a join gap shorter than the motion energy's lag + the rest: `selfimitate
    sweep` says so in one stderr line before it runs, as `selfimitate segment` does; the package's join
    gap (12 ≥ 8 + 3 − 1) or no bridge says nothing. The sweep itself is replaced (the warning is the
    config's, not the run's)."""
    import selfimitate_jax.sweep
    from selfimitate_jax import boundaries
    from selfimitate_jax.cli import main

    assert boundaries.short_join_gap(0.0, 3, 4) is None
    assert boundaries.short_join_gap(1.25, 3, 10) is None and boundaries.short_join_gap(1.25, 3, 9)
    assert "a gap of 3–5 frames" in boundaries.short_join_gap(1.25, 2, 2, energy_lag=4)
    ran = []
    monkeypatch.setattr(selfimitate_jax.sweep, "run_sweep",
                        lambda cfg, out, **kw: ran.append(cfg.rule) or out / "results.csv")
    for table, warned in (('bridge = 1.25\njoin_gap = 4', True), ('bridge = 1.25', False),
                          ('join_gap = 4', False)):
        path = tmp_path / "grid.toml"
        path.write_text(f'[grid]\nrho = [0.5, 0.9]\n\n[segmentation]\n{table}\n')
        assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 0
        err = capsys.readouterr().err
        assert ("selfimitate sweep: warning: with the bridge and join gap 4, a gap of 5–10 frames is bridged "
                "unless" in err) is warned, err
    assert len(ran) == 3
