import numpy as np
import pinocchio as pin
import pytest

from console.inputs.gizmo import GizmoOperator, frame_for_target
from console.pipeline.hand import HandFrame
from console.pipeline.leap import parse_frame
from console.pipeline.mapping import AxisMap, Baseline, hand_offset, target_pose
from console.robots import load_robot
from console.ui.tuning import all_controls_cover_params


@pytest.mark.parametrize("robot_name", ["hdt_adroit", "panda"])
@pytest.mark.parametrize("dxyz,drpy", [
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.05, -0.03, 0.02), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (0.2, -0.1, 0.3)),
    ((-0.04, 0.1, -0.05), (-0.3, 0.25, -0.2)),
])
def test_the_gizmo_frame_maps_back_to_the_gizmo_pose(robot_name, dxyz, drpy):
    robot = load_robot(robot_name)
    init = robot.initial_pose
    axis_map = robot.settings.axis_map
    target = pin.SE3(pin.rpy.rpyToMatrix(*drpy) @ init.rotation, init.translation + dxyz)
    base = parse_frame(frame_for_target(init, init, axis_map, 0.005, 0.0, 1))
    moved = parse_frame(frame_for_target(target, init, axis_map, 0.005, 0.1, 2))
    assert isinstance(base, HandFrame) and isinstance(moved, HandFrame)
    back = target_pose(init, hand_offset(moved, Baseline.of(base), axis_map, 0.005))
    assert np.allclose(back.translation, target.translation, atol=1e-9)
    assert np.linalg.norm(pin.log3(back.rotation.T @ target.rotation)) < 1e-6


def test_the_gizmo_source_streams_frames_at_its_rate():
    src = GizmoOperator(pin.SE3.Identity(), AxisMap(), 0.005)
    frames = []
    for k in range(120):
        frames += src.poll(k / 120)
    assert 55 <= len(frames) <= 62  # ~60 Hz over one second
    assert all(isinstance(parse_frame(f), HandFrame) for f in frames)


def test_every_parameter_has_a_control():
    assert all_controls_cover_params()
