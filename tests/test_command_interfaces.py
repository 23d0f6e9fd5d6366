"""The command interfaces both ways (what the console encodes, a controller decodes), the
refusals a controller would give, and the plans robot.toml and the command line make."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.ros.commands import (
    INTERFACES,
    BadCommand,
    CommandChoice,
    Ros2Choices,
    check_choices,
    command_plan,
    ros2_choices_from_table,
)
from console.ros.commands.joint_trajectory import JointTrajectoryCommand
from console.ros.commands.multi_array import Float32ArrayCommand, ForwardPositionCommand
from console.ros.types import from_cdr, msg_type, to_cdr

JOINTS = ("shoulder", "elbow", "wrist")
finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)


@pytest.mark.parametrize("name", list(INTERFACES))
@given(position=st.lists(finite, min_size=3, max_size=3),
       velocity=st.lists(finite, min_size=3, max_size=3))
def test_what_the_console_encodes_a_controller_decodes(name, position, velocity):
    interface = INTERFACES[name](JOINTS)
    target = interface.decode(interface.encode(np.array(position), np.array(velocity), 12.5))
    assert target.names == JOINTS and len(target.points) == 1
    tol = 1e-6 * (1 + np.abs(position)) if name == "float32_array" else 0
    assert np.allclose(target.points[0].position, position, rtol=0, atol=tol + 1e-12)
    if name in ("joint_state", "joint_trajectory"):
        assert np.allclose(target.points[0].velocity, velocity)


def test_the_array_is_in_the_controllers_joint_order_and_without_names():
    msg = from_cdr(ForwardPositionCommand(("b", "a")).encode(
        np.array([2.0, 1.0]), np.zeros(2), 0.0), "std_msgs/msg/Float64MultiArray")
    assert list(msg.data) == [2.0, 1.0] and list(msg.layout.dim) == []
    msg32 = from_cdr(Float32ArrayCommand(("a",)).encode(np.array([0.5]), np.zeros(1), 0.0),
                     "std_msgs/msg/Float32MultiArray")
    assert msg32.data.dtype == np.float32


@pytest.mark.parametrize("name", ["forward_position", "float32_array"])
def test_an_array_of_the_wrong_length_is_refused_with_the_counts(name):
    two = INTERFACES[name](("a", "b")).encode(np.array([1.0, 2.0]), np.zeros(2), 0.0)
    with pytest.raises(BadCommand, match=r"2 values for the 3 joints a, b, c"):
        INTERFACES[name](("a", "b", "c")).decode(two)


def test_the_console_never_encodes_a_non_finite_or_short_command():
    with pytest.raises(ValueError, match="non-finite positions"):
        ForwardPositionCommand(JOINTS).encode(np.array([0, np.nan, 0]), np.zeros(3), 0.0)
    with pytest.raises(ValueError, match="2 positions"):
        JointTrajectoryCommand(JOINTS).encode(np.zeros(2), np.zeros(3), 0.0)


def _trajectory(names, points, stamp_sec=0):
    m = msg_type
    return to_cdr(m("trajectory_msgs/msg/JointTrajectory")(
        header=m("std_msgs/msg/Header")(stamp=m("builtin_interfaces/msg/Time")(
            sec=stamp_sec, nanosec=0), frame_id=""),
        joint_names=list(names),
        points=[m("trajectory_msgs/msg/JointTrajectoryPoint")(
            positions=np.asarray(p, float), velocities=np.asarray(v, float),
            accelerations=np.zeros(0), effort=np.zeros(0),
            time_from_start=m("builtin_interfaces/msg/Duration")(sec=0, nanosec=int(t * 1e9)))
            for t, p, v in points]), "trajectory_msgs/msg/JointTrajectory")


@pytest.mark.parametrize(("names", "points", "reason"), [
    (("shoulder", "elbow", "wrist", "gripper"), [(0.1, [0] * 4, [])],
     "does not have: gripper"),
    (("shoulder", "elbow", "elbow"), [(0.1, [0] * 3, [])], "names elbow twice"),
    (("shoulder", "elbow"), [(0.1, [0] * 2, [])], "leaves out wrist"),
    (JOINTS, [], "no points"),
    (JOINTS, [(0.1, [0, 0], [])], "2 positions in point 0"),
    (JOINTS, [(0.1, [0] * 3, [1])], "1 velocities in point 0"),
    (JOINTS, [(0.2, [0] * 3, []), (0.1, [0] * 3, [])], "point 1's time does not increase"),
    (JOINTS, [(0.1, [0, float("nan"), 0], [])], "non-finite positions"),
])
def test_a_trajectory_a_controller_would_refuse_is_refused_with_its_reason(
        names, points, reason):
    with pytest.raises(BadCommand, match=reason):
        JointTrajectoryCommand(JOINTS).decode(_trajectory(names, points))


def test_a_trajectory_in_another_joint_order_is_read_by_name():
    target = JointTrajectoryCommand(JOINTS).decode(_trajectory(
        ("wrist", "shoulder", "elbow"), [(0.1, [3, 1, 2], [0.3, 0.1, 0.2])]))
    assert list(target.points[0].position) == [1, 2, 3]
    assert list(target.points[0].velocity) == [0.1, 0.2, 0.3]
    assert target.points[0].time_from_start_s == pytest.approx(0.1)


def test_the_console_sends_one_point_ahead_at_a_zero_stamp_with_or_without_velocities():
    msg = from_cdr(JointTrajectoryCommand(JOINTS, time_from_start_s=1.25).encode(
        np.ones(3), np.full(3, 0.5), 99.0), "trajectory_msgs/msg/JointTrajectory")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0)
    (point,) = msg.points
    assert (point.time_from_start.sec, point.time_from_start.nanosec) == (1, 250_000_000)
    assert list(point.velocities) == [0.5] * 3
    bare = from_cdr(JointTrajectoryCommand(JOINTS, with_velocity=False).encode(
        np.ones(3), np.ones(3), 0.0), "trajectory_msgs/msg/JointTrajectory")
    assert len(bare.points[0].velocities) == 0
    with pytest.raises(ValueError, match=r"\(0, 10\] s"):
        JointTrajectoryCommand(JOINTS, time_from_start_s=0.0)


def test_garbage_is_refused_by_every_interface():
    for interface in INTERFACES.values():
        with pytest.raises(BadCommand, match="not a CDR"):
            interface(JOINTS).decode(b"\x00\x01\x00\x00\xff")


ARM, HAND = ("j1", "j2"), ("finger_a", "finger_b")


def test_the_default_plan_is_todays_one_joint_state_for_every_joint():
    plan = command_plan(Ros2Choices(), ARM, HAND)
    assert plan.arm.interface.name == "joint_state" and plan.gripper is None
    assert plan.arm.interface.joints == ARM + HAND
    assert (plan.arm.key, plan.state_key) == ("joint_commands", "joint_states")


def test_a_ros2_control_controller_takes_the_arm_and_the_gripper_its_own():
    plan = command_plan(Ros2Choices(
        arm=CommandChoice("forward_position", joints=("j2", "j1")),
        gripper=CommandChoice("joint_trajectory", "/gripper_controller/joint_trajectory"),
        namespace="alpha"), ARM, HAND)
    assert plan.arm.topic == "/alpha/forward_position_controller/commands"
    assert plan.arm.interface.joints == ("j2", "j1")
    assert plan.gripper is not None and plan.gripper.interface.joints == HAND
    assert plan.gripper.topic == "/gripper_controller/joint_trajectory"  # absolute
    assert plan.state_topic == "/alpha/joint_states"
    assert command_plan(Ros2Choices(arm=CommandChoice("forward_position")), ARM, HAND
                        ).arm.interface.joints == ARM  # the hand not commanded


@pytest.mark.parametrize(("choices", "reason"), [
    (Ros2Choices(arm=CommandChoice("forward_position", joints=("j1",))), "leave out j2"),
    (Ros2Choices(arm=CommandChoice(joints=("j1", "j2", "j3"))), "'j3' is not a joint"),
    (Ros2Choices(arm=CommandChoice(joints=("j1", "j1", "j2"))), "j1 named twice"),
    (Ros2Choices(gripper=CommandChoice("forward_position")), "needs its command topic"),
    (Ros2Choices(gripper=CommandChoice("forward_position", "g", ("j1",))),
     "not a joint of the robot's hand"),
    (Ros2Choices(arm=CommandChoice("joint_state", "a/cmd"), gripper=CommandChoice(
        "forward_position", "a/cmd")), "both commanded on /a/cmd"),
    (Ros2Choices(arm=CommandChoice(topic="bad topic")), "not a ROS 2 topic name"),
    (Ros2Choices(arm=CommandChoice("velocity")), "not a command interface"),
    (Ros2Choices(state_topic="joint_commands"), "both on /joint_commands"),
    (Ros2Choices(namespace="9lives"), "not a ROS 2 name"),
])
def test_a_plan_that_does_not_fit_the_robot_is_refused_with_the_reason(choices, reason):
    with pytest.raises(ValueError, match=reason):
        command_plan(choices, ARM, HAND)


def test_the_command_line_goes_over_the_robots_table():
    table = ros2_choices_from_table({
        "command_interface": "joint_trajectory", "namespace": "bravo",
        "trajectory_time_from_start_s": 0.1,
        "gripper": {"command_interface": "forward_position", "command_topic": "g/commands"}},
        "robot.toml [ros2]")
    said = Ros2Choices(arm=CommandChoice(topic="/my/commands"), trajectory_time_s=0.2)
    plan = command_plan(said.over(table), ARM, HAND)
    assert plan.arm.interface.name == "joint_trajectory" and plan.arm.topic == "/my/commands"
    assert isinstance(plan.arm.interface, JointTrajectoryCommand)
    assert plan.arm.interface.time_from_start_s == 0.2
    assert plan.gripper is not None and plan.gripper.topic == "/bravo/g/commands"


@pytest.mark.parametrize(("table", "reason"), [
    ({"command_interfaces": "x"}, "unknown keys command_interfaces"),
    ({"command_interface": 3}, "must be a string"),
    ({"controller_joints": "j1"}, "list of joint names"),
    ({"gripper": {"topic": "x"}}, r"unknown keys in \[ros2.gripper\]: topic"),
    ({"trajectory_time_from_start_s": "fast"}, "must be a number"),
    ({"command_interface": "effort"}, "not a command interface"),
])
def test_a_bad_ros2_table_is_refused_naming_the_key(table, reason):
    with pytest.raises(ValueError, match=reason):
        ros2_choices_from_table(table, "robot.toml [ros2]")


def test_what_the_command_line_says_is_checked_before_the_robot_is_known():
    check_choices(Ros2Choices(arm=CommandChoice("forward_position", "/x/commands")))
    with pytest.raises(ValueError, match=r"\(0, 10\]"):
        check_choices(Ros2Choices(trajectory_time_s=-1))
    with pytest.raises(ValueError, match="not a ROS 2 topic"):
        check_choices(Ros2Choices(state_topic="joint states"))


def test_a_robots_toml_carries_its_ros2_table_and_a_bad_one_names_the_file(tmp_path):
    from console.robots.config import settings_from_toml
    from console.robots.paths import ROBOT_DESCRIPTION_DIR

    source = ROBOT_DESCRIPTION_DIR / "ur5" / "robot.toml"
    text = source.read_text()
    good = tmp_path / "robot.toml"
    good.write_text(text + '\n[ros2]\ncommand_interface = "forward_position"\n'
                    'namespace = "ur"\n')
    settings = settings_from_toml(good, urdf_override=tmp_path / "ur5.urdf")
    assert settings.ros2.arm.interface == "forward_position"
    assert settings.ros2.namespace == "ur"
    bad = tmp_path / "bad.toml"
    bad.write_text(text + '\n[ros2]\ncommand_interface = "servoj"\n')
    with pytest.raises(ValueError, match=r"bad.toml \[ros2\].*'servoj' is not a command"):
        settings_from_toml(bad, urdf_override=tmp_path / "ur5.urdf")
