"""The controllers arm-sim plays: joint_trajectory_controller's spline, and the forwarding
controllers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.links.controllers import ForwardController, TrajectoryController
from console.ros.commands import JointTarget, TargetPoint

finite = st.floats(-3, 3, allow_nan=False, allow_infinity=False)


def _target(t, q, v=None):
    return JointTarget(("a",), (TargetPoint(t, np.array([q]), None if v is None
                                            else np.array([v])),))


@given(q0=finite, v0=finite, q1=finite, v1=finite, span=st.floats(0.05, 2.0))
def test_the_cubic_starts_where_the_arm_is_and_arrives_at_the_point_at_its_time(
        q0, v0, q1, v1, span):
    c = TrajectoryController()
    c.take(_target(span, q1, v1), 10.0, np.array([q0]), np.array([v0]))
    assert c.setpoint(10.0)[0] == pytest.approx(q0, abs=1e-9)
    assert c.setpoint(10.0 + span)[0] == pytest.approx(q1, abs=1e-9)
    assert c.setpoint(99.0)[0] == q1  # held after the last point
    eps = 1e-9  # the velocities at both ends match
    assert (c.setpoint(10.0 + eps)[0] - q0) / eps == pytest.approx(v0, abs=1e-3)
    assert (q1 - c.setpoint(10.0 + span - eps)[0]) / eps == pytest.approx(v1, abs=1e-3)


def test_positions_only_are_interpolated_linearly_and_a_new_trajectory_replaces_the_old():
    c = TrajectoryController()
    assert c.setpoint(0.0) is None
    c.take(_target(1.0, 2.0), 0.0, np.array([0.0]), np.array([5.0]))
    assert c.setpoint(0.25)[0] == pytest.approx(0.5)
    c.take(_target(1.0, -1.0), 0.5, np.array([1.0]), np.array([0.0]))
    assert c.setpoint(1.0)[0] == pytest.approx(0.0)


def test_a_forwarding_controller_takes_each_command_at_once():
    c = ForwardController()
    assert c.setpoint(0.0) is None
    c.take(_target(0.0, 0.7), 0.0, np.array([0.0]), np.array([0.0]))
    assert c.setpoint(0.0)[0] == 0.7


def test_open_loop_each_trajectory_starts_from_the_setpoint_not_the_measured_state():
    closed, open_ = TrajectoryController(), TrajectoryController(open_loop=True)
    for c in (closed, open_):
        c.take(_target(1.0, 2.0), 0.0, np.array([0.0]), np.array([0.0]))
    # The arm lags: measured at 0.1 while the setpoint is at 1.0 half way.
    for c in (closed, open_):
        c.take(_target(1.0, 2.0), 0.5, np.array([0.1]), np.array([0.0]))
    assert closed.setpoint(0.5)[0] == pytest.approx(0.1)
    assert open_.setpoint(0.5)[0] == pytest.approx(1.0)
