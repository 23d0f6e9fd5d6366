"""The vehicle camera's pinhole model (console/pipeline/camera_projection.py), against
its definition and against MuJoCo's own rendering of the same camera."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from console.pipeline.camera_projection import CameraPoseError, PinholeCamera
from console.robots.config import load_robot
from tests.budget import examples

coord = st.floats(-3.0, 3.0, allow_nan=False)
point = st.tuples(coord, coord, coord).map(np.array)


def camera(position, look_at, fovy_deg=60.0, w=320, h=240) -> PinholeCamera:
    return PinholeCamera.looking_at(position, look_at, fovy_deg, w, h)


@settings(max_examples=examples(200), deadline=None)
@given(point, point, st.floats(0.2, 5.0), st.floats(10.0, 150.0))
def test_points_on_the_line_of_sight_land_in_the_middle_and_the_fov_edge_on_the_edge(
        position, look_at, along, fovy_deg):
    if np.linalg.norm(look_at - position) < 1e-3:
        return
    cam = camera(position, look_at, fovy_deg)
    forward = (look_at - position) / np.linalg.norm(look_at - position)
    uv, ahead = cam.project(np.array([look_at, position + along * forward]))
    assert ahead.all()
    assert np.allclose(uv, [[160.0, 120.0]] * 2, atol=1e-6)
    # Half the vertical field of view above the line of sight: the image's top edge.
    up = cam.rotation[:, 1]
    edge = position + along * (forward + math.tan(math.radians(fovy_deg) / 2) * up)
    right = position + along * forward + 0.1 * along * cam.rotation[:, 0]
    behind = position - along * forward
    uv, ahead = cam.project(np.array([edge, right, behind]))
    assert uv[0] == pytest.approx([160.0, 0.0], abs=1e-6)
    assert uv[1][0] > 160.0 and uv[1][1] == pytest.approx(120.0, abs=1e-6)
    assert ahead.tolist() == [True, True, False] and np.isnan(uv[2]).all()


def test_the_image_keeps_the_worlds_up_and_a_camera_needs_a_direction():
    cam = camera(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    (above, below), _ = cam.project(np.array([[1.0, 0.0, 0.2], [1.0, 0.0, -0.2]]))
    assert above[1] < 120.0 < below[1]  # +z up in the picture
    straight_down = camera(np.zeros(3), np.array([0.0, 0.0, -1.0]))
    assert np.isfinite(straight_down.rotation).all()
    with pytest.raises(CameraPoseError):
        camera(np.ones(3), np.ones(3))


@pytest.mark.parametrize("name", ["hdt_adroit", "panda", "ur5"])
def test_mujocos_render_shows_the_buoys_and_the_tool_where_the_model_puts_them(name):
    """The buoys are yellow spheres and the background black: the projected centre of
    each buoy must be on a yellow pixel, the projected tool tip on the arm."""
    # mujoco as the console imports it (EGL chosen first; the default GL aborts headless).
    from console.links.mujoco_arm import CAMERA_NAME, arm_in_scene, mujoco

    robot = load_robot(name)
    mount = robot.settings.camera
    assert mount is not None and robot.settings.trial is not None
    arm = arm_in_scene(robot, np.concatenate([robot.initial_joints, robot.hand_initial]))
    mujoco.mj_forward(arm.model, arm.data)
    renderer = mujoco.Renderer(arm.model, mount.height, mount.width)
    try:
        renderer.update_scene(arm.data, camera=CAMERA_NAME)
        image = renderer.render().astype(int)
    finally:
        renderer.close()
    cam = PinholeCamera.looking_at(np.array(mount.position_m), np.array(mount.look_at_m),
                                   mount.fovy_deg, mount.width, mount.height)
    trial = robot.settings.trial
    centres = np.array([trial.left.centre_m, trial.right.centre_m])
    tip = robot.kinematics.chain_points(robot.initial_joints)[-1]
    uv, ahead = cam.project(np.vstack([centres, tip]))
    assert ahead.all()
    for u, v in uv[:2]:
        r, g, b = image[int(v), int(u)]
        assert r > 180 and g > 150 and b < 170, (name, u, v, (r, g, b))  # yellow
    u, v = uv[2]
    assert image[int(v), int(u)].sum() > 150, (name, u, v)  # the arm, not the black water
    assert uv[0][0] < uv[1][0]  # the left buoy on the left


@settings(max_examples=examples(50), deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=7, max_size=7))
def test_the_arm_as_a_line_starts_at_the_base_and_ends_at_the_tool(fractions):
    kin = load_robot("hdt_adroit").kinematics
    q = kin.lower + np.array(fractions[:kin.n]) * (kin.upper - kin.lower)
    points = kin.chain_points(q)
    assert points.shape == (kin.n + 2, 3)
    assert np.allclose(points[0], 0.0) and np.allclose(points[-1], kin.fk(q).translation)
