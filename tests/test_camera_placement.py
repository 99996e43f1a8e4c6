"""Other observer poses (sim.place_observer) and the camera-placement report's crop box and writer."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from selfimitate_jax.errors import InputError
from selfimitate_jax.sim import actions as act
from selfimitate_jax.sim import model as mdl
from selfimitate_jax.sim.render import render_frames


@pytest.fixture(scope="module")
def standing():
    scene = mdl.load_model()
    return scene, mdl.standing_qpos(scene, act.standing_pose())[None]


def _camera(model):
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, mdl.CAMERA)
    return data.cam_xpos[cam].copy(), data.cam_xmat[cam].reshape(3, 3).copy()


def test_place_observer_moves_only_the_camera(standing):
    scene, qpos = standing
    np.testing.assert_array_equal(render_frames(mdl.place_observer(scene), qpos), render_frames(scene, qpos))
    home, _ = _camera(scene)
    for distance, yaw in ((1.7, 0.0), (0.95, 90.0), (1.3, -30.0)):
        moved = mdl.place_observer(scene, distance, yaw)
        pos, rot = _camera(moved)
        # the camera keeps its height and its offset from the observer's torso, turned round the origin
        assert pos[2] == pytest.approx(home[2], abs=1e-9)
        assert math.hypot(*pos[:2]) == pytest.approx(math.hypot(*home[:2]) + distance - 0.95, abs=1e-6)
        assert math.degrees(math.atan2(pos[1], pos[0])) == pytest.approx(yaw, abs=1e-6)
        look = -rot[:, 2]  # a MuJoCo camera looks along its −z
        assert np.degrees(np.arctan2(-look[1], -look[0])) == pytest.approx(yaw, abs=1e-6)
        np.testing.assert_array_equal(moved.body_pos[1:3], scene.body_pos[1:3])  # the rest as it was
        assert scene.body_pos[moved.body("observer").id][0] == pytest.approx(0.95)  # a copy, not an edit
    far = render_frames(mdl.place_observer(scene, 1.7), qpos)[0]
    near = render_frames(scene, qpos)[0]
    assert (far > 200).sum() < 0.5 * (near > 200).sum()  # the demonstrator's light parts, smaller
    side = render_frames(mdl.place_observer(scene, lateral=0.15), qpos)[0]
    assert np.nonzero(side > 200)[1].mean() > np.nonzero(near > 200)[1].mean() + 10  # right of centre
    for bad, says in (({"distance": 0.2}, "distance must be > 0.3 m, got 0.2"),
                      ({"yaw_deg": float("nan")}, "yaw_deg must be a finite number")):
        with pytest.raises(InputError, match=says):
            mdl.place_observer(scene, **bad)


def test_motion_box_holds_the_motion_at_4_to_3():
    from selfimitate_jax.reproductions.camera_placement import motion_box

    clip = np.full((10, 120, 160), 50, np.uint8)
    for t in range(10):
        clip[t, 40:60, 70 + 2 * t:80 + 2 * t] = 200  # a block sliding right: x 70..97, y 40..59
    x, y, w, h = motion_box([clip])
    assert x <= 70 and x + w >= 98 and y <= 40 and y + h >= 60
    assert abs(w / h - 4 / 3) < 0.05 and 0 <= x and x + w <= 160 and 0 <= y and y + h <= 120
    assert motion_box([np.zeros((4, 120, 160), np.uint8)]) == (0, 0, 160, 120)  # nothing moves
    edge = np.zeros((3, 120, 160), np.uint8)
    edge[1:, 0:100, 0:10] = 255  # motion at the left edge and nearly full height: the box stays inside
    x, y, w, h = motion_box([edge])
    assert (x, y) == (0, 0) and h == 120 and w == 160


def test_camera_placement_report_writes_one_row_per_placement_crop_and_episode(tmp_path):
    from selfimitate_jax.reproductions import camera_placement as cp

    base = dict(distance=1.7, yaw_deg=0.0, lateral=0.0, group="fixed", speed=2.5, err_start=1.0,
                err_end=2.0, actions=30)
    rows = [dict(base, placement="1.7 m", crop="", acc_start=80.0, acc_end=82.0, f1=0.6, segments=40),
            dict(base, placement="1.7 m", crop="41 21 78 59", acc_start=90.0, acc_end=92.0, f1=0.8,
                 segments=31)]
    summ = cp.summary(rows)
    assert [(s["placement"], s["crop"]) for s in summ] == [("1.7 m", ""), ("1.7 m", "41 21 78 59")]
    assert summ[1]["score"] == pytest.approx(0.91 + 0.8)
    csv_path, md_path = cp.write(rows, tmp_path, "cmd")
    assert len(csv_path.read_text().strip().splitlines()) == 3
    md = md_path.read_text()
    assert "| 1.7 m | – | 80.00 | 82.00 | 0.600 | 1.4100 | 40 |" in md
    assert "| 1.7 m | 41 21 78 59 | 90.00 | 92.00 | 0.800 | 1.7100 | 31 |" in md
    assert cp.PLACEMENTS[0][1:] == (mdl.OBSERVER_DISTANCE, 0.0, 0.0, False)  # Table 3's view first
