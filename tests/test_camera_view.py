"""What is drawn over the camera's image (console/ui/camera_view.py): the commanded arm
and the target where the camera's model puts them, in the image's own pixels."""

from __future__ import annotations

import dataclasses
import re
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from console.camera.overlay import camera_overlay
from console.robots.config import load_robot


def numbers(svg: str, pattern: str) -> list[np.ndarray]:
    return [np.array([float(v) for v in re.split("[ ,]", m)]).reshape(-1, 2)
            for m in re.findall(pattern, svg)]


def test_the_commanded_arm_and_the_target_are_drawn_where_the_camera_sees_them():
    robot = load_robot("hdt_adroit")
    overlay = camera_overlay(robot)
    assert overlay is not None
    q = robot.initial_joints
    target = pin.SE3(np.eye(3), robot.kinematics.fk(q).translation + [0.0, 0.05, 0.0])
    # A tick's q: the arm's joints, then the hand's.
    tick = SimpleNamespace(q=np.concatenate([q, robot.hand_initial]), target_pose=target)
    for width, height in ((320, 240), (640, 480)):  # any resolution of the same camera
        svg = overlay.svg(tick, width, height)
        assert f'viewBox="0 0 {width} {height}"' in svg
        (line,) = numbers(svg, r'<polyline points="([^"]+)"')
        uv, _ = overlay.camera.project(robot.kinematics.chain_points(q))
        assert np.allclose(line, uv * width / 320, atol=0.06)
        (ring,) = re.findall(r'<circle cx="([0-9.]+)" cy="([0-9.]+)" r="7"', svg)
        (t_uv,), _ = overlay.camera.project(target.translation)
        assert np.allclose(np.array(ring, float), t_uv * width / 320, atol=0.06)
    # No target (nothing asked yet): the arm alone.
    assert 'r="7"' not in overlay.svg(SimpleNamespace(q=tick.q, target_pose=None), 320, 240)


def test_an_image_of_another_shape_or_a_target_behind_the_camera_draws_no_line_out_of_place():
    robot = load_robot("hdt_adroit")
    overlay = camera_overlay(robot)
    assert overlay is not None
    assert overlay.fits(1280, 960) and not overlay.fits(400, 240)
    mount = robot.settings.camera
    behind = 2 * np.array(mount.position_m) - np.array(mount.look_at_m)
    q = np.concatenate([robot.initial_joints, robot.hand_initial])
    svg = overlay.svg(SimpleNamespace(q=q, target_pose=pin.SE3(np.eye(3), behind)), 320, 240)
    assert 'r="7"' not in svg and "nan" not in svg.lower()


def test_a_robot_without_a_camera_has_no_overlay():
    robot = load_robot("hdt_adroit")
    bare = SimpleNamespace(settings=SimpleNamespace(camera=None), kinematics=robot.kinematics,
                           joint_names=robot.joint_names)
    assert camera_overlay(bare) is None


def test_the_overlay_is_worked_out_once_for_every_tab_shown_the_same_tick():
    robot = load_robot("hdt_adroit")
    overlay = camera_overlay(robot)
    assert overlay is not None
    calls = []

    def counted(q):
        calls.append(q)
        return robot.kinematics.chain_points(q[:7])

    counting = dataclasses.replace(overlay, chain_points=counted)
    q = np.concatenate([robot.initial_joints, robot.hand_initial])
    tick = SimpleNamespace(q=q, target_pose=None)
    first = counting.svg(tick, 320, 240)
    assert [counting.svg(tick, 320, 240) for _ in range(3)] == [first] * 3
    assert len(calls) == 1
    assert counting.svg(tick, 640, 480) != first and len(calls) == 2  # another size
    moved = SimpleNamespace(q=q + 0.1, target_pose=None)  # the next tick: drawn anew
    assert counting.svg(moved, 640, 480) != counting.svg(tick, 640, 480)
    assert len(calls) == 4
