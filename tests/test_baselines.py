"""Baseline segmenters on small synthetic videos with known boundaries, and their input checks."""

from __future__ import annotations

import numpy as np
import pytest

from selfimitate_jax.baselines import SEGMENTERS, SegmentResult, Segmenter, make, mask_to_segments
from selfimitate_jax.baselines import synthetic
from selfimitate_jax.errors import InputError
from selfimitate_jax.metrics import score_segments

# Two motions of 25 and 30 frames with pauses before, between and after.
SEGMENTS = ((20, 44), (70, 99))


@pytest.fixture(scope="module")
def square():
    return synthetic.moving_square(SEGMENTS, 130)


@pytest.fixture(scope="module")
def noisy_square():
    return synthetic.moving_square(SEGMENTS, 130, noise=0.01, seed=1)


def _truth(ep):
    return list(zip(ep.starts.tolist(), ep.ends.tolist()))


def test_synthetic_ground_truth_is_where_the_frames_change(square):
    # frame t differs from t-1 exactly inside the motions (the simulator's convention)
    changed = np.any(square.frames[1:] != square.frames[:-1], axis=(1, 2))
    moving = np.zeros(len(square.frames), bool)
    moving[1:] = changed
    assert mask_to_segments(moving) == list(SEGMENTS)


@pytest.mark.parametrize("fixture", ["square", "noisy_square"])
def test_optical_flow_finds_the_square_start_and_stop(fixture, request):
    ep = request.getfixturevalue(fixture)
    res = make("optical_flow").segment(ep.frames, None, ep.fps)
    assert len(res.segments) == 2, res.segments
    sc = score_segments(res.segments, ep.starts, ep.ends, decided_at=res.decided_at)
    # the sin² profile starts and ends below the flow threshold for ~2 frames: within the F1 margin
    assert np.all(sc.per_action_err_start <= 3) and np.all(sc.per_action_err_end <= 3)
    assert sc.f1 == 1.0
    # online: each start is declared after it happened, within the confirmation delay
    for (s, _), d in zip(res.segments, res.decided_at):
        assert s <= d <= s + make("optical_flow").settings["on_frames"] + 1


def test_optical_flow_ignores_a_still_video_with_noise():
    ep = synthetic.moving_square((), 60, noise=0.01, seed=2)
    assert make("optical_flow").segment(ep.frames, None, 30.0).segments == []


def test_optical_flow_splits_a_direction_reversal_without_pause():
    # fluid: the square moves right then immediately left; the flow cluster vanishes at the turn
    ep = synthetic.moving_square(((20, 49), (50, 79)), 100)
    res = make("optical_flow").segment(ep.frames, None, ep.fps)
    sc = score_segments(res.segments, ep.starts, ep.ends)
    assert len(res.segments) == 2, res.segments
    assert sc.matched.tolist() == [0, 1]


def test_optical_flow_reads_the_same_from_a_video_file(square, tmp_path):
    from selfimitate_jax.frames import read_video

    path = synthetic.write_video(tmp_path / "square.avi", square.frames, square.fps)
    frames = read_video(path)
    assert frames.shape == square.frames.shape
    direct = make("optical_flow").segment(square.frames, None, square.fps).segments
    via_file = make("optical_flow").segment(frames, None, square.fps).segments
    assert len(via_file) == len(direct) == 2
    # Motion-JPEG is lossy: boundaries may move by a frame or two, not more
    assert np.max(np.abs(np.asarray(via_file) - np.asarray(direct))) <= 2


def test_joints_exact_on_the_synthetic_recording(square):
    res = make("joints").segment(None, square.joints, square.fps)
    sc = score_segments(res.segments, square.starts, square.ends, decided_at=res.decided_at)
    assert len(res.segments) == 2
    assert np.all(sc.per_action_err_start <= 1) and np.all(sc.per_action_err_end <= 1)
    assert all(s <= d for (s, _), d in zip(res.segments, res.decided_at))


def test_joints_hysteresis_and_valleys():
    fps = 30.0

    def run(v):
        q = np.zeros((len(v), 20))
        q[:, 3] = np.cumsum(v) / fps
        return make("joints").segment(None, q, fps).segments

    v = np.zeros(100)
    v[10:60] = 0.5  # rad/s
    assert run(v) == [(10, 59)]
    # slowing down but staying above `high` is one action
    v[30:33] = 0.2
    assert run(v) == [(10, 59)]
    # slowing below `high` and speeding up again is two actions (a fluid sequence), cut at the
    # slowest frame, even without reaching `low`
    v[30:33] = [0.08, 0.05, 0.07]
    assert run(v) == [(10, 31), (32, 59)]
    # a run that rises above `low` but never reaches `high` is not an action
    w = np.zeros(100)
    w[20:40] = 0.05
    assert run(w) == []
    # a pause of at least off_frames frames at or below `low` ends the action
    v[30:33] = 0.0
    v[33:36] = 0.0
    assert run(v) == [(10, 29), (36, 59)]


def test_kernelcpd_oracle_uses_the_true_number_of_change_points(square):
    res = make("kernelcpd").segment(square.frames, None, square.fps, true_segments=_truth(square))
    assert len(res.extra["change_points"]) == 4
    sc = score_segments(res.segments, square.starts, square.ends)
    assert sc.matched.tolist() == [0, 1]
    with pytest.raises(InputError, match="true_segments"):
        make("kernelcpd").segment(square.frames, None, square.fps)


def test_kernelcpd_penalty_runs_without_the_truth(square):
    seg = make("kernelcpd_pen")
    assert seg.settings["n_bkps"] == "not given"
    res = seg.segment(square.frames, None, square.fps)
    assert res.extra["pen"] == pytest.approx(3.0 * np.log(130))
    assert res.decided_at is None


def test_pieces_to_segments_keeps_the_energetic_pieces():
    from selfimitate_jax.baselines.peers import pieces_to_segments

    energy = np.r_[np.full(10, 0.1), np.full(5, 2.0), np.full(10, 0.1), np.full(5, 1.5), np.full(5, 0.1)]
    segs, e = pieces_to_segments([10, 15, 25, 30], energy)
    assert segs == [(10, 14), (25, 29)]
    assert e.shape == (5,)
    # consecutive moving pieces stay separate actions (fluid group)
    segs, _ = pieces_to_segments([10, 13, 15, 25, 30], energy)
    assert segs == [(10, 12), (13, 14), (25, 29)]


# --------------------------------------------------------------------------------------------
# One interface; bad input gives clear errors.

def test_every_registered_method_is_a_segmenter():
    assert {"optical_flow", "joints", "kernelcpd", "clasp", "clasp_stream", "inc_ksfa"} <= set(SEGMENTERS)
    for name in SEGMENTERS:
        seg = make(name)
        assert isinstance(seg, Segmenter)
        assert isinstance(seg.settings, dict) and seg.settings
    with pytest.raises(InputError, match="unknown segmenter 'nope'"):
        make("nope")


VIDEO_METHODS = ["optical_flow", "kernelcpd_pen", "clasp", "clasp_stream", "inc_ksfa"]


@pytest.mark.parametrize("name", VIDEO_METHODS)
def test_video_methods_reject_bad_video(name):
    seg = make(name)
    with pytest.raises(InputError, match="empty"):
        seg.segment(np.zeros((0, 120, 160), np.uint8), None, 30.0)
    with pytest.raises(InputError, match=r"1 frame"):
        seg.segment(np.zeros((1, 120, 160), np.uint8), None, 30.0)
    with pytest.raises(InputError, match="frames are required"):
        seg.segment(None, np.zeros((10, 20)), 30.0)
    with pytest.raises(InputError, match="uint8"):
        seg.segment(np.zeros((10, 120, 160), np.float64), None, 30.0)
    with pytest.raises(InputError, match=r"\(T, H, W\)"):
        seg.segment(np.zeros((10, 120, 160, 3), np.uint8), None, 30.0)
    with pytest.raises(InputError, match="fps"):
        seg.segment(np.zeros((10, 120, 160), np.uint8), None, 0.0)


def test_joints_reject_bad_recordings():
    seg = make("joints")
    with pytest.raises(InputError, match="empty"):
        seg.segment(None, np.zeros((0, 20)), 30.0)
    with pytest.raises(InputError, match=r"1 frame"):
        seg.segment(None, np.zeros((1, 20)), 30.0)
    with pytest.raises(InputError, match="joints are required"):
        seg.segment(np.zeros((5, 120, 160), np.uint8), None, 30.0)
    q = np.zeros((10, 20))
    q[4, 7] = np.nan
    with pytest.raises(InputError, match="NaN/inf values \\(first at frame 4\\)"):
        seg.segment(None, q, 30.0)
    with pytest.raises(InputError, match="low <= high"):
        make("joints", low=0.5, high=0.1)


def test_segment_result_rejects_inconsistent_segments():
    with pytest.raises(ValueError, match="overlap"):
        SegmentResult([(0, 5), (5, 9)])
    with pytest.raises(ValueError, match="ends before"):
        SegmentResult([(4, 3)])
    with pytest.raises(ValueError, match="decided_at"):
        SegmentResult([(0, 5)], [1, 2])


# --------------------------------------------------------------------------------------------
# Conditions of the evaluation.

def test_lighting_step_falls_in_a_pause_and_changes_only_later_frames(square):
    from selfimitate_jax.baselines.evaluate import apply_lighting, lighting_frame

    at = lighting_frame(square.starts, square.ends)
    assert 44 + 3 < at < 70 - 3  # well inside the pause between the two motions
    lit = apply_lighting(square.frames, at)
    assert np.array_equal(lit[:at], square.frames[:at])
    assert np.all(lit[at:].astype(int) >= square.frames[at:])
    assert np.any(lit[at] != square.frames[at])
    with pytest.raises(InputError, match="pauses"):
        lighting_frame([10, 20], [19, 30])


def test_optical_flow_survives_the_lighting_step(square):
    from selfimitate_jax.baselines.evaluate import apply_lighting, lighting_frame

    lit = apply_lighting(square.frames, lighting_frame(square.starts, square.ends))
    res = make("optical_flow").segment(lit, None, square.fps)
    assert score_segments(res.segments, square.starts, square.ends).f1 == 1.0


# --------------------------------------------------------------------------------------------
# The Inc-KSFA adapter is the other modules' pipeline with their defaults, nothing more.

def test_inc_ksfa_adapter_is_the_pipeline_unchanged(noisy_square):
    import jax.numpy as jnp

    from selfimitate_jax import boundaries, ksfa
    from selfimitate_jax.frames import preprocess

    ep = noisy_square
    res = make("inc_ksfa").segment(ep.frames, None, ep.fps)
    cfg = ksfa.default_config()
    xs = jnp.asarray(preprocess(ep.frames, size=cfg.frame_size))
    valid = jnp.ones(xs.shape[0], dtype=bool)
    _, info = ksfa.run(cfg, ksfa.default_params(), xs, valid)
    segs, decided = boundaries.segments_from_info(
        boundaries.detect(info.zeta, valid, boundaries.default_params(), boundaries.motion_turn(xs, cfg.lag)))
    assert res.segments == segs
    assert res.decided_at == [d[0] for d in decided]
    assert all(s <= d for (s, _), d in zip(res.segments, res.decided_at))
    # a precomputed ζ gives the same decisions without the scan
    again = make("inc_ksfa").segment(ep.frames, None, ep.fps, zeta=np.asarray(info.zeta))
    assert again.segments == res.segments


def test_inc_ksfa_description_keeps_each_setting_kind():
    """The settings written beside Table 4 and the robustness report: counts as ints, switches as bools."""
    from selfimitate_jax import boundaries, ksfa

    d = make("inc_ksfa").describe()
    for k in boundaries.INT_FIELDS:
        assert type(d[f"boundaries.{k}"]) is int, k
    for k in boundaries.BOOL_FIELDS:
        assert type(d[f"boundaries.{k}"]) is bool, k
    assert d["boundaries.tau"] == pytest.approx(float(boundaries.default_params().tau))
    assert d["ksfa.lag"] == ksfa.default_config().lag


# --------------------------------------------------------------------------------------------
# ClaSP (numba compiles for about a minute on first use: slow).

@pytest.fixture(scope="module")
def one_move():
    pytest.importorskip("claspy")
    # still at A for 250 frames, a 50-frame move, still at B: one change of state
    return synthetic.moving_square(((250, 299),), 600, noise=0.01, distance=60)


@pytest.mark.slow
def test_clasp_finds_the_change_of_pose(one_move):
    res = make("clasp").segment(one_move.frames, None, one_move.fps)
    cps = res.extra["change_points"]
    assert cps and any(240 <= c <= 310 for c in cps), cps
    assert res.decided_at is None


@pytest.mark.slow
def test_streaming_clasp_reports_the_change_after_it_happened(one_move):
    res = make("clasp_stream").segment(one_move.frames, None, one_move.fps)
    reported = res.extra["reported"]
    near = [(c, t) for c, t in reported if 240 <= c <= 310]
    assert near, reported
    assert all(t >= c for c, t in reported)  # online: never before the change itself
