import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.pipeline.leap import parse_frame
from console.pipeline.mapping import AxisMap, Baseline, hand_offset, target_pose
from console.pipeline.singularity import assess
from console.pipeline.velocity_limit import limit_step
from tests.frames import frame


def test_axis_permutation_signs_and_scale():
    m = AxisMap()  # the study's: leap x -> robot y, leap y -> robot z, leap z -> robot x
    base = parse_frame(frame(0.0, (0, 200, 0)))
    moved = parse_frame(frame(0.1, (10, 220, -30)))
    off = hand_offset(moved, Baseline.of(base), m, 0.005)
    assert np.allclose(off[:3], [-30 * 0.005, 10 * 0.005, 20 * 0.005])
    assert np.allclose(off[3:], 0)
    flipped = AxisMap(position_sign=(-1.0, 1.0, -1.0))
    off = hand_offset(moved, Baseline.of(base), flipped, 0.005)
    assert np.allclose(off[:3], [30 * 0.005, 10 * 0.005, -20 * 0.005])


def test_hdt_orientation_mapping_roll_is_minus_yaw_yaw_is_minus_roll():
    base = parse_frame(frame(0.0))
    yawed = parse_frame(frame(0.1, direction=(math.sin(0.2), 0, -math.cos(0.2))))
    off = hand_offset(yawed, Baseline.of(base), AxisMap(), 0.005)
    assert off[3] == pytest.approx(-0.2)  # roll = -leap yaw
    assert off[4] == pytest.approx(0.0) and off[5] == pytest.approx(0.0)
    rolled = parse_frame(frame(0.1, normal=(math.sin(0.3), -math.cos(0.3), 0)))
    off = hand_offset(rolled, Baseline.of(base), AxisMap(), 0.005)
    assert off[5] == pytest.approx(-0.3)  # yaw = -leap roll
    pitched = parse_frame(frame(0.1, direction=(0, math.sin(0.1), -math.cos(0.1))))
    assert hand_offset(pitched, Baseline.of(base), AxisMap(), 0.005)[4] == pytest.approx(0.1)


def test_target_pose_applies_offset_to_the_initial_pose():
    init = pin.SE3(pin.rpy.rpyToMatrix(3.136, -1.343, -3.134), np.array([-0.268, -0.07, -0.614]))
    assert target_pose(init, np.zeros(6)).isApprox(init)
    t = target_pose(init, np.array([0.01, 0, 0, 0, 0, 0.1]))
    assert np.allclose(t.translation, init.translation + [0.01, 0, 0])
    assert np.allclose(t.rotation, pin.rpy.rpyToMatrix(0, 0, 0.1) @ init.rotation)


def test_bad_axis_maps_are_refused():
    with pytest.raises(ValueError):
        AxisMap(position_from=("x", "x", "y"))
    with pytest.raises(ValueError):
        AxisMap(rotation_sign=(2.0, 1.0, 1.0))


@given(
    st.lists(st.floats(-3, 3), min_size=4, max_size=4),
    st.lists(st.floats(-3, 3), min_size=4, max_size=4),
    st.floats(0.001, 0.05),
    st.floats(0.1, 2.0),
)
def test_velocity_limit_never_exceeds_any_joint_speed_and_keeps_direction(q, goal, dt, vmax):
    q, goal = np.array(q), np.array(goal)
    speeds = np.array([vmax, vmax / 2, vmax * 2, vmax])
    step = limit_step(q, goal, speeds, dt, 0.6, 0.5)
    moved = step.q - q
    assert np.all(np.abs(moved) <= speeds * dt + 1e-12)
    d = goal - q
    if np.linalg.norm(d) > 1e-9 and np.linalg.norm(moved) > 1e-12:
        # synchronised: the step is a positive multiple of the remaining move
        cos = moved @ d / (np.linalg.norm(moved) * np.linalg.norm(d))
        assert cos == pytest.approx(1.0)


def test_large_jumps_move_at_the_reduced_speed_and_arrive_together():
    speeds = np.full(3, 0.5)
    q = np.zeros(3)
    goal = np.array([2.0, 1.0, -0.5])
    dt = 1 / 120
    steps = 0
    while np.max(np.abs(goal - q)) > 1e-9 and steps < 10000:
        s = limit_step(q, goal, speeds, dt, 0.6, 0.5)
        if np.max(np.abs(goal - q)) > 0.6:
            assert s.large_jump
            assert np.max(np.abs(s.velocity)) <= 0.25 + 1e-9
        q = s.q
        steps += 1
    assert np.allclose(q, goal)


def test_singularity_scale_falls_then_refuses():
    assert assess(10, 60, 250).speed_scale == 1.0
    mid = assess(155, 60, 250)
    assert mid.near and not mid.refuse and 0.1 < mid.speed_scale < 1.0
    assert assess(300, 60, 250).refuse
    assert assess(math.inf, 60, 250).refuse
