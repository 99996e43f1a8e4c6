"""`selfimitate learn` end to end on small synthetic episodes, and the real-episode acceptance runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from selfimitate_jax import library as L
from selfimitate_jax.cli import main


def write_episode(path, seed=0):
    """Two actions (raise then lower of joint 1) with pauses, in the layout `selfimitate simulate` writes."""
    rng = np.random.default_rng(seed)
    up = 1.2 * (0.5 - 0.5 * np.cos(np.pi * np.linspace(0, 1, 40)))
    still = np.zeros(15)
    angle = np.concatenate([still, up, np.full(15, 1.2), up[::-1], still])
    joints = np.zeros((len(angle), 20), np.float32)
    joints[:, 1] = angle
    joints += rng.normal(0, 0.002, joints.shape).astype(np.float32)
    np.savez(path, joints=joints, starts=np.array([15, 70]), ends=np.array([54, 109]),
             labels=np.array(["R1", "L1"]), fps=np.float64(30.0))
    return path


def test_learn_cli_ground_truth_and_segments(tmp_path, capsys):
    ep1 = write_episode(tmp_path / "a.npz", 0)
    ep2 = write_episode(tmp_path / "b.npz", 1)
    out = tmp_path / "lib.npz"
    assert main(["learn", str(ep1), str(ep2), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "2 models" in text and "purity 1.000" in text and "overflow: 0 frames" in text
    state, cfg, params = L.load_library(out)
    assert int(state.num_models) == 2 and cfg.tgarm.dim == 20 and cfg.blend == "seen"
    np.testing.assert_array_equal(np.asarray(state.num_seen)[:2], [2, 2])
    from selfimitate_jax.io import read_rows_csv

    rows = read_rows_csv(str(out) + ".segments.csv", texts=("input", "label"), ints=("start", "end", "model",
                                                                                       "founded"))
    assert [(r["label"], r["model"], r["founded"]) for r in rows] == [("R1", 0, 1), ("L1", 1, 1), ("R1", 0, 0),
                                                                      ("L1", 1, 0)]
    assert [r["start"] for r in rows] == [15, 70, 15, 70] and rows[1]["start_s"] == pytest.approx(70 / 30, 1e-3)
    prior = tmp_path / "prior.npz"
    assert main(["learn", str(ep1), str(ep2), "--blend", "prior", "--out", str(prior)]) == 0
    assert L.load_library(prior)[1].blend == "prior"
    with pytest.raises(SystemExit) as exit_:                  # argparse's choices: one line, exit 2
        main(["learn", str(ep1), "--blend", "mean", "--out", str(tmp_path / "x.npz")])
    assert exit_.value.code == 2 and "--blend: invalid choice: 'mean'" in capsys.readouterr().err

    seg = tmp_path / "seg.json"
    seg.write_text(json.dumps({"segments": [[12, 56], [68, 112]]}))
    assert main(["learn", str(ep1), "--segments", str(seg), "--out", str(out)]) == 0
    assert "Inc-KSFA segments" in capsys.readouterr().out


def test_an_episode_at_another_rate_is_learned_at_the_first_ones(tmp_path, capsys):
    """An episode .npz whose ``fps`` says 60 (it was learned as 30 fps) beside a 30 fps one: resampled to
    30 fps, its ground truth mapped; the same motion at twice the rate learns the library the 30 fps
    episode learns, and its segments record keeps its own frames. A bad ``fps`` is one line."""
    ep = write_episode(tmp_path / "a.npz", 0)
    z = dict(np.load(ep))
    t = np.arange(2 * len(z["joints"]) - 1) / 2.0  # every other frame is a.npz's, the others between
    fast = np.stack([np.interp(t, np.arange(len(z["joints"])), col) for col in z["joints"].T], 1)
    np.savez(tmp_path / "fast.npz", joints=fast.astype(np.float32), starts=2 * z["starts"],
             ends=2 * z["ends"] + 1, labels=z["labels"], fps=np.float64(60.0))
    assert main(["learn", str(ep), str(ep), "--out", str(tmp_path / "aa.npz")]) == 0
    capsys.readouterr()
    assert main(["learn", str(ep), str(tmp_path / "fast.npz"), "--out", str(tmp_path / "af.npz")]) == 0
    err = capsys.readouterr().err
    assert "fast.npz is at 60 fps, " in err and "resampled to 30 fps (linear in time, 249 frames to 125)" in err
    za, zf = np.load(tmp_path / "aa.npz"), np.load(tmp_path / "af.npz")
    assert za.files == zf.files and all(np.array_equal(za[k], zf[k]) for k in za.files)
    from selfimitate_jax.io import read_rows_csv

    rows = read_rows_csv(tmp_path / "af.npz.segments.csv", texts=("input", "label"),
                         ints=("start", "end", "model", "founded"))
    assert [(r["start"], r["end"], r["label"], r["model"]) for r in rows[2:]] == [(30, 109, "R1", 0),
                                                                                  (140, 219, "L1", 1)]
    assert [r["start_s"] for r in rows[2:]] == [r["start_s"] for r in rows[:2]]
    np.savez(tmp_path / "bad.npz", joints=fast.astype(np.float32), fps=np.float64(-60.0))
    assert main(["learn", str(ep), str(tmp_path / "bad.npz"), "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.npz: 'fps' must be one positive number, got -60.0" in err[0], err


def test_resampled_frames_map_onto_the_rows_of_their_time():
    """Each file frame's first and last row at the new rate: 30 → 60 fps, frame k is rows 2k, 2k + 1; 60 →
    30 fps, frames 2k and 2k + 1 are row k (the odd one has none of its own: it ends on the row before);
    ground truth too, a one-frame action keeping its start's row."""
    from selfimitate_jax.commands.learn import resample_episode

    x = np.arange(10, dtype=np.float32)[:, None]
    up = resample_episode({"joints": x, "starts": np.array([0, 4]), "ends": np.array([3, 9])}, 30.0, 60.0)
    assert len(up["joints"]) == 19 and up["slots"].tolist() == list(range(0, 19, 2))[:10]
    assert up["end_slots"].tolist() == [1, 3, 5, 7, 9, 11, 13, 15, 17, 18]  # the last frame's time is the last row
    assert (up["starts"].tolist(), up["ends"].tolist()) == ([0, 8], [7, 18])
    down = resample_episode({"joints": x, "starts": np.array([0, 3, 5]), "ends": np.array([1, 3, 9])}, 60.0, 30.0)
    assert len(down["joints"]) == 5 and down["slots"].tolist() == [0, 1, 1, 2, 2, 3, 3, 4, 4, 4]
    assert down["end_slots"].tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    assert (down["starts"].tolist(), down["ends"].tolist()) == ([0, 2, 3], [0, 2, 4])  # [3, 3]: no row, keeps 2


def test_learn_cli_goes_on_learning_a_library_of_episodes(tmp_path, capsys):
    """An episode library continued with a second episode is the library both learn in one call; its
    purity and Rand index are over every segment on record."""
    ep1, ep2 = write_episode(tmp_path / "a.npz", 0), write_episode(tmp_path / "b.npz", 1)
    both, lib = tmp_path / "both.npz", tmp_path / "lib.npz"
    assert main(["learn", str(ep1), str(ep2), "--out", str(both)]) == 0
    one_call = capsys.readouterr().out.splitlines()
    assert main(["learn", str(ep1), "--out", str(lib)]) == 0
    assert main(["learn", str(ep2), "--library", str(lib), "--out", str(tmp_path / "lib2.npz")]) == 0
    text = capsys.readouterr().out
    assert "continued " in text and "2 models, 80 frames learned before (2 segments on record)" in text
    assert "learned 2 segments" in text and ": 2 models (0 of them new)" in text
    za, zb = np.load(both), np.load(tmp_path / "lib2.npz")
    assert all(np.array_equal(za[k], zb[k]) for k in za.files)
    purity = [line for line in one_call if line.startswith("purity")][0].split(" (")[0]
    assert purity + " (all 4 segments on record, the new ones ground-truth" in text
    assert not (tmp_path / "lib2.npz.streams.json").exists()
    # A record beside the library that is not learn's is refused, not silently replaced.
    for text, says in (("a,b\n1,2\n", "not a learn segments record (columns ['a', 'b']"),
                       ("", "not a learn segments record (columns []"),
                       (b"\xff\xfe", "is damaged (UnicodeDecodeError")):
        rec = tmp_path / "lib.npz.segments.csv"
        rec.write_bytes(text if isinstance(text, bytes) else text.encode())
        assert main(["learn", str(ep2), "--library", str(lib), "--out", str(tmp_path / "x.npz")]) == 2
        assert says in capsys.readouterr().err


def test_learn_cli_grows_a_full_library(tmp_path, capsys):
    """A bank of one model is full after the first action (the second is counted, not learned); continued
    with --num-models 4 it grows and learns the next episode's actions; it never shrinks."""
    ep1, ep2 = write_episode(tmp_path / "a.npz", 0), write_episode(tmp_path / "b.npz", 1)
    lib = tmp_path / "lib.npz"
    assert main(["learn", str(ep1), "--num-models", "1", "--out", str(lib)]) == 0
    assert "1 segments not learned (library full)" in capsys.readouterr().out
    assert main(["learn", str(ep2), "--library", str(lib), "--num-models", "4", "--out", str(lib)]) == 0
    text = capsys.readouterr().out
    assert f"grew {lib} from 1 models × 64 nodes to 4 × 64" in text and ": 2 models (1 of them new)" in text
    state, cfg, _ = L.load_library(lib)
    assert cfg.num_models == 4 and int(state.num_models) == 2 and int(state.num_model_overflow) == 1
    assert main(["learn", str(ep2), "--library", str(lib), "--num-models", "2", "--out", str(lib)]) == 2
    assert "--num-models 2 is smaller than the 4 " in capsys.readouterr().err


def test_a_library_learned_again_from_episodes_drops_the_stream_record_of_the_one_it_replaces(tmp_path):
    """lib.npz learned from a 3-channel log, then again from episodes: the log's .streams.json stayed
    beside it and made the new library unplayable (its channels and units were the log's)."""
    from selfimitate_jax.play import library_channels

    t = np.arange(90) / 30.0
    np.save(tmp_path / "log.npy", np.stack([np.sin(t), np.cos(t), np.sin(2 * t)], 1))
    (tmp_path / "seg.json").write_text(json.dumps({"segments": [[0, 44], [45, 89]]}))
    lib = tmp_path / "lib.npz"
    assert main(["learn", str(tmp_path / "log.npy"), "--fps", "30", "--segments", str(tmp_path / "seg.json"),
                 "--out", str(lib)]) == 0
    assert (tmp_path / "lib.npz.streams.json").is_file()
    assert main(["learn", str(write_episode(tmp_path / "a.npz")), "--out", str(lib)]) == 0
    assert not (tmp_path / "lib.npz.streams.json").exists()
    assert library_channels(lib, 20).source.startswith("episodes")


def test_learn_reads_segments_from_standard_input(tmp_path, capsys, monkeypatch):
    """``segment ... --out - | learn ... --segments -``: the library of the same segments given as a file."""
    import io

    ep = write_episode(tmp_path / "a.npz")
    seg = json.dumps({"num_frames": 125, "segments": [[12, 56], [68, 112]]})
    (tmp_path / "seg.json").write_text(seg)
    assert main(["learn", str(ep), "--segments", str(tmp_path / "seg.json"), "--out", str(tmp_path / "f.npz")]) == 0
    monkeypatch.setattr("sys.stdin", io.StringIO(seg))
    assert main(["learn", str(ep), "--segments", "-", "--out", str(tmp_path / "p.npz")]) == 0
    za, zb = np.load(tmp_path / "f.npz"), np.load(tmp_path / "p.npz")
    assert all(np.array_equal(za[k], zb[k]) for k in za.files)
    capsys.readouterr()
    monkeypatch.setattr("sys.stdin", io.StringIO('{"segments": [[0, 500]]}'))
    assert main(["learn", str(ep), "--segments", "-", "--out", str(tmp_path / "x.npz")]) == 2
    assert "standard input: segment [0, 500] is outside the episode's frames 0..124" in capsys.readouterr().err
    assert main(["learn", str(ep), str(ep), "--segments", "-", "--segments", "-", "--out",
                 str(tmp_path / "x.npz")]) == 2
    assert "standard input ('-') can be read once: as one episode or as one --segments" in capsys.readouterr().err


@pytest.mark.parametrize("argv,msg", [
    (["--rho", "1.5"], "--rho 1.5 is out of range (0 < ρ < 1)"),
    (["--gamma", "0"], "--gamma 0.0 is out of range (γ > 0)"),
    (["--capacity", "100000"], "a library of 48 models × 100000 nodes over 20 channels holds 2,415.8 GB"),
    (["--segments", "SEG", "--segments", "SEG"], "--segments files for 1 episodes"),
])
def test_learn_cli_bad_input(tmp_path, capsys, argv, msg):
    ep = write_episode(tmp_path / "a.npz")
    seg = tmp_path / "seg.json"
    seg.write_text(json.dumps({"segments": [[0, 10]]}))
    argv = [str(seg) if a == "SEG" else a for a in argv]
    assert main(["learn", str(ep), "--out", str(tmp_path / "x.npz"), *argv]) == 2
    assert msg in capsys.readouterr().err


def test_a_library_too_large_for_the_memory_is_one_line(monkeypatch):
    """The size check counts the state exactly (the bytes of an allocated library) and refuses only what
    passes the share of the memory: --capacity 100 000 was killed by the kernel, with no message."""
    import jax

    from selfimitate_jax.commands import learn
    from selfimitate_jax.errors import InputError

    cfg = L.default_config(dim=5, num_models=3, capacity=16)
    assert L.state_nbytes(cfg) == sum(leaf.nbytes for leaf in jax.tree.leaves(L.init(cfg)))
    assert L.state_nbytes(L.default_config()) == pytest.approx(11.1e6, rel=0.01)
    monkeypatch.setattr("selfimitate_jax.runtime.physical_memory_bytes", lambda: 3 * L.state_nbytes(cfg) + 3)
    learn.check_memory(cfg)  # within the share: learned
    monkeypatch.setattr("selfimitate_jax.runtime.physical_memory_bytes", lambda: 3 * L.state_nbytes(cfg) - 3)
    with pytest.raises(InputError, match="more than this machine's .* MB of memory; lower --capacity"):
        learn.check_memory(cfg)
    monkeypatch.setattr("selfimitate_jax.runtime.physical_memory_bytes", lambda: None)
    learn.check_memory(L.default_config(capacity=100000))  # a system that does not say: not refused


def test_learn_cli_bad_files(tmp_path, capsys):
    ep = write_episode(tmp_path / "a.npz")
    bad = tmp_path / "seg.json"
    bad.write_text(json.dumps({"segments": [[100, 500]]}))
    assert main(["learn", str(ep), "--segments", str(bad), "--out", str(tmp_path / "x.npz")]) == 2
    assert "outside the episode" in capsys.readouterr().err
    # segments `segment` made of another input (its frame count is in the JSON) are not this episode's
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"input": "clip.mp4", "num_frames": 120, "segments": [[12, 56]]}))
    assert main(["learn", str(ep), "--segments", str(other), "--out", str(tmp_path / "x.npz")]) == 2
    assert "holds the segments of clip.mp4 (120 frames), and the episode has 125 frames" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_bytes(b"junk")
    assert main(["learn", str(tmp_path / "junk.npz"), "--out", str(tmp_path / "x.npz")]) == 2
    assert "cannot read" in capsys.readouterr().err
    # Ground truth that cannot be right is refused (it used to be learned and scored: purity 1.000).
    for truth, says in (({"starts": [1, 2], "ends": [3]}, "2 starts but 1 ends"),
                        ({"starts": [5], "ends": [30]}, "not within frames 0..9"),
                        ({"starts": [5], "ends": [3]}, "with start ≤ end")):
        bad = tmp_path / "bad_truth.npz"
        np.savez(bad, joints=np.zeros((10, 20), np.float32), **{k: np.array(v) for k, v in truth.items()})
        assert main(["learn", str(bad), "--out", str(tmp_path / "x.npz")]) == 2
        assert says in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.lenient_promotion
def test_thirty_actions_no_forgetting_on_representation():
    """The 30 actions of the fixed 1.0 rad/s episode from ground truth, then all of them again: no
    model's per-frame log-likelihood on its own action goes down."""
    import jax

    from selfimitate_jax.sim import ACTION_LABELS, EpisodeSpec, simulate

    ep = simulate(EpisodeSpec(ACTION_LABELS, 1.0, "fixed"))
    segs, valid = L.segments_from_bounds(ep.joints, zip(ep.starts, ep.ends))
    cfg, params = L.default_config(), L.default_params()
    learn = jax.jit(L.learn_segments, static_argnums=0)
    s1, i1 = learn(cfg, params, segs, valid)
    before = np.asarray(jax.jit(L.score_segments)(s1, segs, valid))
    s2, _ = learn(cfg, params, segs, valid, None, s1)
    after = np.asarray(jax.jit(L.score_segments)(s2, segs, valid))
    own = np.asarray(i1.model)
    idx = np.where(own >= 0)[0]
    assert len(idx) == 30
    assert np.all(after[idx, own[idx]] >= before[idx, own[idx]] - 1e-3)
    assert L.purity(own, list(ep.labels)) >= 0.8


def test_output_into_a_closed_pipe_ends_without_a_traceback(tmp_path):
    """``selfimitate learn ... | head -1``: the reader leaves before the summary is printed; the command ends
    with status 141 (a shell's SIGPIPE) and no traceback, the library written."""
    import os
    import subprocess
    import sys

    ep = write_episode(tmp_path / "a.npz")
    proc = subprocess.Popen([sys.executable, "-m", "selfimitate_jax.cli", "learn", str(ep), "--out",
                             str(tmp_path / "lib.npz")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "SELFIMITATE_NO_PROGRESS": "1", "JAX_PLATFORMS": "cpu"})
    proc.stdout.close()  # before anything is printed
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=300) == 141, err
    assert "Traceback" not in err and (tmp_path / "lib.npz").is_file()
