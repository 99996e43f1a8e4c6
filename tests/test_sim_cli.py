"""``selfimitate simulate``: help, a small real run, caching, and bad input (one line, exit 2)."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

from selfimitate_jax.cli import build_parser, main
from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, load_episode, simulate

SMALL = ["--actions", "RAR90,RAL90", "--speed", "4.0", "--group", "fluid"]


def test_help_explains_every_flag(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    assert "simulate" in capsys.readouterr().out
    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["simulate"]
    text = sub.format_help()
    for action in sub._actions:
        for flag in action.option_strings:
            assert flag in text
        assert action.help and len(action.help) > 10, action.dest


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """Episodes go to a fresh cache shared by this module's tests; compiled programs keep coming from
    the shared one."""
    import selfimitate_jax.runtime as runtime

    runtime.enable_compilation_cache()
    folder = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runtime, "enable_compilation_cache", lambda: None)
        mp.setenv("SELFIMITATE_CACHE", str(folder))
        yield folder


@pytest.mark.lenient_promotion
def test_small_run_writes_npz_and_preview_and_caches(tmp_path, cache, capsys):
    out, mp4 = tmp_path / "ep.npz", tmp_path / "ep.mp4"
    assert main(["simulate", *SMALL, "--noise", "0.01", "--out", str(out), "--preview", str(mp4)]) == 0
    with np.load(out, allow_pickle=False) as z:
        T = z["frames"].shape[0]
        assert z["frames"].shape == (T, 120, 160) and z["frames"].dtype == np.uint8
        assert z["joints"].shape == (T, 20) and z["joints"].dtype == np.float32
        assert list(z["labels"]) == ["RAR90", "RAL90"] and float(z["fps"]) == 30.0
        assert z["starts"].shape == z["ends"].shape == (2,) and z["starts"].dtype.kind == "i"
        assert (z["starts"] < z["ends"]).all() and z["ends"][-1] < T
    cap = cv2.VideoCapture(str(mp4))
    count = 0
    while cap.read()[0]:
        count += 1
    assert count == T
    # cached by configuration: the clean episode is in the cache; noise is added on the way out
    from selfimitate_jax.sim import cache_path

    assert cache_path(EpisodeSpec(("RAR90", "RAL90"), 4.0, "fluid", noise=0.01)).is_file()
    ep = load_episode(out)
    clean = simulate(EpisodeSpec(("RAR90", "RAL90"), 4.0, "fluid"), progress=False)
    diff = ep.frames.astype(float) - clean.frames
    assert 0.005 < diff.std() / 255 < 0.015
    np.testing.assert_array_equal(ep.joints, clean.joints)
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == ["ep.mp4", "ep.npz"]


def _fails(capsys, argv, pattern):
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


def test_unknown_action_lists_the_valid_ones(tmp_path, capsys):
    line = _fails(capsys, ["simulate", "--actions", "RAR180,WAVE", "--speed", "1", "--out",
                           str(tmp_path / "x.npz")], "unknown action 'WAVE'")
    assert all(label in line for label in ACTION_LABELS)
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("speed", ["0", "-2.5", "nan"])
def test_bad_speed(tmp_path, capsys, speed):
    _fails(capsys, ["simulate", "--actions", "all", "--speed", speed, "--out", str(tmp_path / "x.npz")],
           "speed must be a positive")
    assert not list(tmp_path.iterdir())


def test_empty_action_list(tmp_path, capsys):
    _fails(capsys, ["simulate", "--actions", " , ", "--speed", "1", "--out", str(tmp_path / "x.npz")],
           "empty")


def test_bad_order(tmp_path, capsys):
    _fails(capsys, ["simulate", "--actions", "RAL90", "--speed", "1", "--out", str(tmp_path / "x.npz")],
           "put RAR90 before it")


@pytest.mark.parametrize("flags, match", [
    (["--pause", "-0.5"], "pause must be a number of seconds >= 0, got -0.5"),
    (["--pause", "nan"], "pause must be a number of seconds >= 0, got nan"),
    (["--pause-max", "2"], "pause_max 2 s needs a pause"),
    (["--pause", "2", "--pause-max", "1"], "pause_max 1 s is below pause 2 s"),
    (["--pause", "0.5", "--group", "fluid"], "the 'fluid' group has no pauses"),
    (["--speed-max", "0.5"], "speed_max 0.5 rad/s is below speed 1 rad/s"),
    (["--speed-max", "inf"], "speed_max must be a number of rad/s, got inf"),
    (["--seed", "-1", "--noise", "0.01"], "seed must be an integer >= 0, got -1"),
])
def test_bad_pause_or_speed_range(tmp_path, capsys, flags, match):
    _fails(capsys, ["simulate", "--actions", "all", "--speed", "1", *flags, "--out", str(tmp_path / "x.npz")],
           match)
    assert not list(tmp_path.iterdir())


def test_unwritable_output(tmp_path, capsys):
    _fails(capsys, ["simulate", *SMALL, "--out", str(tmp_path / "missing" / "x.npz")], "does not exist")
    _fails(capsys, ["simulate", *SMALL, "--out", str(tmp_path)], "is a folder")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        import os

        if not os.access(ro, os.W_OK):  # root can write anywhere; the check is meaningless then
            _fails(capsys, ["simulate", *SMALL, "--out", str(ro / "x.npz")], "not writable")
    finally:
        ro.chmod(0o700)


def test_outputs_of_another_kind_are_refused_before_simulating(tmp_path, capsys, monkeypatch):
    """--out x.txt wrote an .npz archive under that name, which `segment` then read as a text stream
    ('cannot read x.txt: utf-8 codec ...'); --preview a.png wrote a file of no video (OpenCV opened the
    writer and warned at every frame). Both are one line now, before any simulation."""
    import selfimitate_jax.sim as sim

    monkeypatch.setattr(sim, "simulate", lambda *a, **k: pytest.fail("simulated"))
    _fails(capsys, ["simulate", *SMALL, "--out", str(tmp_path / "x.txt")],
           "an episode is an .npz archive, read as one by its suffix; name it x.npz")
    _fails(capsys, ["simulate", *SMALL, "--out", str(tmp_path / "x.npz"), "--preview", str(tmp_path / "a.png")],
           "--preview .*a.png: the preview is an mp4v video; name it .mp4 / .m4v / .mov / .avi / .mkv")
    assert not list(tmp_path.iterdir())


def test_a_preview_opencv_cannot_fill_is_refused(tmp_path):
    """The read-back after writing: a name OpenCV opens a writer for but cannot fill gives one line and
    no file."""
    from selfimitate_jax.commands.simulate import write_preview
    from selfimitate_jax.errors import InputError

    frames = np.random.default_rng(0).integers(0, 255, (5, 120, 160), dtype=np.uint8)
    assert cv2.VideoCapture(str(write_preview(frames, tmp_path / "ok.avi", 30.0))).read()[0]
    with pytest.raises(InputError, match="OpenCV wrote no readable mp4v video at .*a.png"):
        write_preview(frames, tmp_path / "a.png", 30.0)
    assert not (tmp_path / "a.png").exists()


def test_missing_asset(tmp_path, capsys, monkeypatch):
    from selfimitate_jax.sim import model as mdl

    monkeypatch.setattr(mdl, "assets_dir", lambda: tmp_path / "no_assets")
    _fails(capsys, ["simulate", *SMALL, "--out", str(tmp_path / "x.npz")], "missing asset")
    assert not (tmp_path / "x.npz").exists()


def test_non_numeric_speed_is_an_argparse_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["simulate", "--actions", "all", "--speed", "fast", "--out", str(tmp_path / "x.npz")])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "invalid float" in err


@pytest.mark.lenient_promotion
def test_an_episode_is_the_same_bits_however_it_is_asked_for():
    """On the CPU a vmapped rollout's bits depend on its batch size, so ``simulate_batch`` simulates one
    episode per rollout there: an episode asked for with another is the one asked for alone."""
    import jax

    from selfimitate_jax.sim import simulate_batch

    if jax.default_backend() != "cpu":
        pytest.skip("on an accelerator simulate_batch runs one vmapped batch by design")
    a = EpisodeSpec(("RAR90", "RAL90"), 4.0, "fixed")
    b = EpisodeSpec(("BOD", "BOU"), 4.0, "fluid")
    alone = simulate_batch([a], cache=False, progress=False)[0]
    together = simulate_batch([b, a], cache=False, progress=False)[1]
    np.testing.assert_array_equal(alone.joints, together.joints)
    np.testing.assert_array_equal(alone.frames, together.frames)


@pytest.mark.lenient_promotion
def test_simulate_batch_pads_and_caches(cache):
    import time

    from selfimitate_jax.sim import cache_path, simulate_batch

    specs = [EpisodeSpec(("RAR90", "RAL90"), 4.0, "fluid"), EpisodeSpec(("BOD", "BOU"), 4.0, "fixed"),
             EpisodeSpec(("RAR90", "RAL90"), 4.0, "fluid", noise=0.02, seed=1)]
    eps = simulate_batch(specs, progress=False, batch=True)  # one vmapped rollout, padded to the longest
    # one file per motion (the CLI test above may have cached the first): noise shares a simulation
    assert sorted(cache.glob("episodes/*.npz")) == sorted({cache_path(s) for s in specs})
    assert len({cache_path(s) for s in specs}) == 2
    for spec, ep in zip(specs, eps):
        sch = spec.schedule()
        assert ep.num_frames == sch.num_frames and ep.labels == spec.actions and ep.spec == spec
        np.testing.assert_array_equal(ep.starts, sch.frame_bounds()[0])
    np.testing.assert_array_equal(eps[0].joints, eps[2].joints)
    assert not np.array_equal(eps[0].frames, eps[2].frames)
    t = time.perf_counter()
    again = simulate_batch(specs[:2], progress=False)
    assert time.perf_counter() - t < 5                            # from the cache
    for a, b in zip(eps, again):
        np.testing.assert_array_equal(a.frames, b.frames)
