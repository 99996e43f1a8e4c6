"""`selfimitate imitate`: bad input is one line and exit 2; each action is performed by the model its
demonstrations are recognised as (a hand-made library); the segment record round-trips; end to end on a
tiny library (slow: one MJX compile)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from selfimitate_jax.cli import main


def _run(capsys, *argv):
    code = main(list(argv))
    err = capsys.readouterr().err
    return code, err


def test_missing_library_file(tmp_path, capsys):
    code, err = _run(capsys, "imitate", str(tmp_path / "nope.npz"), "--out", str(tmp_path / "o"))
    assert code == 2 and "does not exist" in err and len(err.strip().splitlines()) == 1


def test_library_without_segment_record(tmp_path, capsys):
    from selfimitate_jax import library

    cfg = library.default_config(num_models=2, capacity=4)
    path = library.save_library(tmp_path / "lib.npz", library.init(cfg), cfg, library.default_params())
    code, err = _run(capsys, "imitate", str(path), "--out", str(tmp_path / "o"))
    assert code == 2 and "lib.segments.json" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "lib.segments.json").write_text("{not json")
    code, err = _run(capsys, "imitate", str(path), "--out", str(tmp_path / "o"))
    assert code == 2 and "damaged" in err
    (tmp_path / "lib.segments.json").write_text(json.dumps({"format": "something else"}))
    code, err = _run(capsys, "imitate", str(path), "--out", str(tmp_path / "o"))
    assert code == 2 and "not a library segment record" in err


def test_segments_without_episodes_is_an_error(tmp_path, capsys):
    """--segments belongs to --episodes; alone it would be ignored (the library's record is used)."""
    seg = tmp_path / "seg.json"
    seg.write_text(json.dumps({"segments": [[0, 9]]}))
    code, err = _run(capsys, "imitate", str(tmp_path / "lib.npz"), "--segments", str(seg),
                     "--out", str(tmp_path / "o"))
    assert code == 2 and "--segments applies with --episodes only" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


def test_bad_action_label(tmp_path, capsys):
    code, err = _run(capsys, "imitate", str(tmp_path / "x.npz"), "--actions", "RAR180,NOPE",
                     "--out", str(tmp_path / "o"))
    assert code == 2 and "NOPE" in err


def _hand_made_library():
    """Three 2-D left-to-right models of two states each (slot 3 empty), covariance 0.05·I:
    model 0 moves (0, 0) → (1, 0), model 1 (0, 2) → (1, 2), model 2 (3, 3) → (4, 3)."""
    import jax
    import jax.numpy as jnp

    from selfimitate_jax import library

    cfg = library.default_config(dim=2, num_models=4, capacity=4)
    st = library.init(cfg)
    starts = np.array([[0.0, 0.0], [0.0, 2.0], [3.0, 3.0]])
    var = 0.05
    means = np.zeros((4, 4, 2), np.float32)
    active = np.zeros((4, 4), bool)
    log_pi = np.full((4, 4), -np.inf, np.float32)
    log_a = np.full((4, 4, 4), -np.inf, np.float32)
    for m, s0 in enumerate(starts):
        means[m, 0], means[m, 1] = s0, s0 + [1.0, 0.0]
        active[m, :2] = True
        log_pi[m, 0] = 0.0
        log_a[m, 0, :2] = np.log([0.8, 0.2])
        log_a[m, 1, 1] = 0.0
    eye = np.broadcast_to(np.eye(2, dtype=np.float32), (4, 4, 2, 2))
    t = st.tgarm._replace(
        means=jnp.asarray(means), covs=jnp.asarray(eye * var), whiten=jnp.asarray(eye / np.sqrt(var)),
        log_dets=jnp.full((4, 4), 2.0 * np.log(var), jnp.float32),
        counts=jnp.asarray(active * 5.0, jnp.float32), active=jnp.asarray(active),
        num_active=jnp.asarray(active.sum(1), jnp.int32))
    st = st._replace(tgarm=t, log_pi=jnp.asarray(log_pi), log_A=jnp.asarray(log_a),
                     model_active=jnp.asarray([True, True, True, False]),
                     num_models=jnp.asarray(3, jnp.int32), num_seen=jnp.asarray([1, 3, 1, 0], jnp.int32),
                     visits=jnp.asarray(active * np.array([1, 3, 1, 0])[:, None], jnp.int32))
    return jax.tree.map(lambda a: a[None], st), cfg, starts


def test_actions_are_performed_by_the_recognised_model_not_the_majority_label():
    from types import SimpleNamespace

    import jax

    from selfimitate_jax import imitate_run as run_mod
    from selfimitate_jax import library
    from selfimitate_jax.errors import InputError

    states, cfg, starts = _hand_made_library()
    # What each model learned (evaluation only): model 1 took one RAL90 segment and two segments labelled
    # RAR90 (e.g. fragments of a RAR90 whose labels overlap it), so its majority label is RAR90 and RAL90
    # is no model's majority; the majority rule also gives RAR90 to model 1 (2 segments) over model 0 (1).
    models = np.array([[0, 1, 1, 1, 2]])
    labels = ["RAR90", "RAR90", "RAR90", "RAL90", "SQD"]
    learned = run_mod.Learned(states, cfg, library.make_params(rho=[0.85], gamma=[0.01]), models,
                              [(0, 0, 0)] * 5, labels, [])
    assert learned.matches(0) == {"RAR90": 1, "SQD": 2}
    # Two episodes demonstrate RAR90 along model 0's path, RAL90 along model 1's and SQD along model 2's.
    rng = np.random.default_rng(0)
    path = {lab: starts[m] + np.linspace(0.0, 1.0, 12)[:, None] * [1.0, 0.0]
            for lab, m in (("RAR90", 0), ("RAL90", 1), ("SQD", 2))}
    episodes = []
    for order in (("RAR90", "RAL90", "SQD"), ("SQD", "RAR90", "RAL90")):
        joints = np.concatenate([path[lab] for lab in order]) + rng.normal(0.0, 0.05, (36, 2))
        episodes.append(SimpleNamespace(labels=order, starts=np.array([0, 12, 24]),
                                        ends=np.array([11, 23, 35]), joints=joints.astype(np.float32)))
    items, recs, demos = run_mod.recognise_actions([learned], episodes)
    assert [(lab, m) for _, _, lab, m in items] == [("RAR90", 0), ("RAL90", 1), ("SQD", 2)]
    assert [r.votes for r in recs] == [2, 2, 2] and all(np.isfinite(r.score) for r in recs)
    assert demos["RAL90"] == [(0, 12, 23), (1, 24, 35)]
    # The scores are the library's own (score_segments on each demonstration).
    _, table, valid, owner = run_mod.demonstration_table(episodes, ["RAR90", "RAL90", "SQD"])
    scores = run_mod.recognise_demonstrations(learned, table, valid)
    assert scores.shape == (1, 6, 4) and np.all(np.isneginf(scores[0, :, 3]))
    one = np.asarray(library.score_segments(jax.tree.map(lambda a: a[0], states), table, valid))
    np.testing.assert_allclose(scores[0], one, rtol=1e-6)
    assert owner == ["RAR90"] * 2 + ["RAL90"] * 2 + ["SQD"] * 2
    # Asked for an action the episodes never show: a clear error.
    with pytest.raises(InputError, match="no demonstration of BOD"):
        run_mod.recognise_actions([learned], episodes, ["RAR90", "BOD"])
    # A library with no learned model cannot recognise anything.
    empty = run_mod.Learned(jax.tree.map(lambda a: a[None], library.init(cfg)), cfg, learned.params, models,
                            [(0, 0, 0)] * 5, labels, [])
    with pytest.raises(InputError, match="no learned model"):
        run_mod.recognise_actions([empty], episodes)


def _tiny_learned(labels=("RAR90", "RAL90")):
    """A library learned on the true segments of a short clean episode (its joints as recorded)."""
    from selfimitate_jax import imitate_run as run_mod
    from selfimitate_jax.sim import EpisodeSpec, simulate

    ep = simulate(EpisodeSpec(labels, 2.5, "fixed"), progress=False)
    truth = [[(int(s), int(e)) for s, e in zip(ep.starts, ep.ends)]]
    from selfimitate_jax import library

    return run_mod.learn_libraries([ep], truth, (0.85,), 0.01,
                                   lib_cfg=library.default_config(num_models=4)), ep


@pytest.mark.slow
@pytest.mark.lenient_promotion
def test_segment_record_round_trip_and_cli_end_to_end(tmp_path, capsys):
    from selfimitate_jax import imitate_run as run_mod

    learned, ep = _tiny_learned()
    lib, side = run_mod.save_learned(tmp_path / "lib.npz", learned, 0)
    back, episodes = run_mod.load_learned(lib, show_progress=False)
    assert back.segments == learned.segments and back.labels == learned.labels
    assert np.array_equal(back.models, learned.models[:1])
    np.testing.assert_array_equal(episodes[0].joints, ep.joints)
    code = main(["imitate", str(lib), "--out", str(tmp_path / "o"), "--mirror"])
    out = capsys.readouterr().out
    assert code == 0, out
    rows = (tmp_path / "o" / "imitation.csv").read_text().splitlines()
    assert rows[0].startswith("label,") and [r.split(",")[0] for r in rows[1:]] == ["RAR90", "RAL90"]
    assert (tmp_path / "o" / "imitation.mp4").stat().st_size > 1000
    assert "upright 2/2" in out
    import csv

    table = list(csv.DictReader(open(tmp_path / "o" / "imitation.csv")))
    # On true segments of two clean actions, recognition and the majority label pick the same model.
    assert [r["agrees"] for r in table] == ["1", "1"] and [r["recognised"] for r in table] == ["1", "1"]
    assert [r["model"] for r in table] == [r["majority_model"] for r in table]
    # Without the segment record, the episodes' true actions are recognised by the library instead.
    from selfimitate_jax.sim import save_episode

    side.unlink()
    ep_path = save_episode(ep, tmp_path / "ep.npz")
    code = main(["imitate", str(lib), "--episodes", str(ep_path), "--out", str(tmp_path / "r"), "--no-video"])
    out2 = capsys.readouterr().out
    assert code == 0, out2
    again = (tmp_path / "r" / "imitation.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in again[1:]] == ["RAR90", "RAL90"] and "upright 2/2" in out2
