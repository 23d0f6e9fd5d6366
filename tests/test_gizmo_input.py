import numpy as np
import pinocchio as pin
import pytest

from console.inputs.gizmo import GizmoOperator, frame_for_target
from console.pipeline.hand import HandFrame
from console.pipeline.leap import parse_frame
from console.pipeline.mapping import AxisMap, Baseline, hand_offset, target_pose
from console.robots import load_robot
from console.ui.tuning import all_controls_cover_params
from tests.consoles import config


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


def _palm(source: GizmoOperator, t_s: float) -> np.ndarray:
    frames = source.poll(t_s)
    assert len(frames) == 1
    hand = parse_frame(frames[0])
    assert isinstance(hand, HandFrame)
    return hand.palm_position_m


def test_a_new_scale_leaves_the_gizmos_hand_where_it_is(hdt):
    init = hdt.initial_pose
    source = GizmoOperator(init, hdt.settings.axis_map, 0.005)
    source.set_target(pin.SE3(init.rotation, init.translation + [0.0, 0.04, 0.0]))
    before = _palm(source, 0.0)
    source.scale_m_per_mm = 0.0025
    assert np.allclose(_palm(source, 0.1), before, atol=1e-12)  # nothing jumps
    # From here, 10 mm of drag is 4 mm of hand at the new scale (it was 2 mm).
    source.set_target(pin.SE3(init.rotation, init.translation + [0.0, 0.05, 0.0]))
    assert np.linalg.norm(_palm(source, 0.2) - before) == pytest.approx(0.004, abs=1e-9)


def test_with_the_gizmo_resting_on_the_tool_a_new_scale_moves_nothing(hdt):
    """Issue 17: the arm went unreachable, untouched, when the scale was set to 0.01."""
    import dataclasses

    from console.params import Params
    from console.pipeline.controller import Command
    from console.pipeline.states import State
    from console.runner import LoopSpec, build_loop
    from console.runtime import inbox

    loop = build_loop(LoopSpec(hdt.settings, Params(), config(
        input_spec="gizmo")), hdt)
    dt = 1 / 120
    t = 0.0

    def run(seconds: float):
        nonlocal t
        snap = None
        for _ in range(round(seconds / dt)):
            snap = loop.step(t, dt)
            t += dt
        return snap

    run(0.2)
    loop.post(inbox.SendCommand(Command.START))
    run(0.2)
    goal = hdt.initial_pose.translation + np.array([0.0, 0.04, 0.0])
    loop.post(inbox.GizmoTarget.of(hdt.initial_pose.rotation, goal))
    settled = run(5.0)
    assert np.linalg.norm(settled.tick.ee_pose.translation - goal) < 0.002
    for scale in (0.01, 0.001, 0.005):
        loop.post(inbox.SetParams(dataclasses.replace(Params(), scale_m_per_mm=scale)))
        after = run(1.0)
        assert after.tick.state is State.RUNNING
        assert np.linalg.norm(after.tick.ee_pose.translation - goal) < 0.002
        assert np.allclose(after.tick.q, settled.tick.q, atol=0.005)
    loop.stop()
