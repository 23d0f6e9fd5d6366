"""The console driving ros2_control's controllers as a real arm's driver takes them: the
arm-sim playing each controller (over both wire schemes, the servo model and MuJoCo),
and an independent rmw_zenoh implementation (zenoh-ros2-sdk) as the controller, decoding
what the console sends."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from console.links.base import JointState
from console.links.zenoh_link import ZenohLink, ZenohOptions, open_session
from console.recording.recorded_run import RecordedRun
from console.ros.commands import CommandChoice, Ros2Choices, command_plan
from console.web.ports import free_port
from tests.processes import Proc

EXTRA = "vehicle_lights,tether_winch"  # joints a vehicle's driver publishes beside the arm's


def _drive(tmp: Path, flags: list[str], sim_flags: list[str], duration_s: float) -> tuple[
        dict, dict, RecordedRun, Proc]:
    port = free_port()
    sim = Proc(["arm-sim", "--zenoh-listen", f"tcp/127.0.0.1:{port}", *flags, *sim_flags,
                "--extra-state-joints", EXTRA, "--stats", str(tmp / "sim.json")])
    run = Proc(["--headless", "--input", "demo", "--auto-start", "--quiet", "--link", "zenoh",
                "--zenoh-connect", f"tcp/127.0.0.1:{port}", *flags,
                "--duration", str(duration_s), "--record", str(tmp / "run.mcap"),
                "--report", str(tmp / "report.json")])
    try:
        sim.wait_for("arm-sim ready", 60)
        run.wait_for("-> running", 60)
        assert run.finish(120) == 0, "\n".join(run.lines)
        sim.p.terminate()
        assert sim.finish(30) == 0, "\n".join(sim.lines)
    finally:
        sim.kill()
        run.kill()
    counts = json.loads((tmp / "sim.json").read_text())
    report = json.loads((tmp / "report.json").read_text())
    return counts, report, RecordedRun.load(tmp / "run.mcap"), sim


def _followed(run: RecordedRun, joint: int) -> tuple[float, float]:
    """How far the arm's joint moved while running (rad), and how far on average its
    measured position was from the command sent (rad)."""
    sent, measured = run.commands, run.measured
    q_sent = np.array([v for v in sent.values])[:, joint]
    q_meas = np.interp(sent.times_s, measured.times_s,
                       np.array([v for v in measured.values])[:, joint])
    return float(np.ptp(q_meas)), float(np.mean(np.abs(q_meas - q_sent)))


def test_a_joint_trajectory_controller_and_a_gripper_controller_over_rmw_zenoh(tmp_path):
    """The arm through joint_trajectory_controller's spline (open_loop_control on, as
    docs/drivers.md says to stream), the hand through a forward_position controller of its
    own; states sorted by name with the vehicle's extra joints, as a driver publishes
    them."""
    flags = ["--ros2", "rmw_zenoh", "--command-interface", "joint_trajectory",
             "--gripper-interface", "forward_position",
             "--gripper-topic", "hand_controller/commands"]
    counts, report, run, sim = _drive(tmp_path, flags, ["--trajectory-open-loop"], 14)
    said = "\n".join(sim.lines)
    assert "joint_trajectory (trajectory_msgs/msg/JointTrajectory, 7 joints)" in said
    assert "on /hand_controller/commands" in said
    assert counts["commands_applied"] > 500 and counts.get("commands_bad", 0) == 0, counts
    assert report["states_received"] > 500 and report["states_refused"] == {}, report
    moved, off = _followed(run, 0)
    assert moved > 0.05 and off < 0.2, (moved, off)
    fingers = np.array([v for v in run.measured.values])[:, 7:]
    assert np.ptp(fingers, axis=0).max() > 0.05  # the demo hand grabs: the gripper moved


def test_a_float32_array_controller_drives_the_arm_in_mujoco_over_the_bridge(tmp_path):
    flags = ["--command-interface", "float32_array"]
    counts, report, run, _ = _drive(tmp_path, flags, ["--sim", "mujoco", "--no-camera"], 10)
    assert counts["commands_applied"] > 300 and counts.get("commands_bad", 0) == 0, counts
    assert report["states_refused"] == {}, report
    moved, off = _followed(run, 0)
    assert moved > 0.05 and off < 0.2, (moved, off)


@pytest.mark.socket
def test_arm_sim_refuses_what_its_controllers_would_and_says_why(capsys):
    from console.links.arm_sim import ArmSimProcess

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    names = ("a", "b", "hand")
    plan = command_plan(Ros2Choices(
        arm=CommandChoice("forward_position"),
        gripper=CommandChoice("joint_trajectory", "hand_controller/joint_trajectory")),
        ("a", "b"), ("hand",))
    sim = ArmSimProcess(names, np.zeros(3), np.ones(3), ZenohOptions(listen=(endpoint,)),
                        plan=plan)
    console = open_session(ZenohOptions(connect=(endpoint,)))
    try:
        arm = console.declare_publisher("forward_position_controller/commands")
        hand = console.declare_publisher("hand_controller/joint_trajectory")
        wrong = command_plan(Ros2Choices(arm=CommandChoice("joint_trajectory")),
                             ("hand", "thumb"), ())
        deadline = time.monotonic() + 10
        while sim.counts["commands_bad"] < 2 and time.monotonic() < deadline:
            arm.put(_array(3))  # three values for the controller's two joints
            hand.put(wrong.arm.interface.encode(np.zeros(2), np.zeros(2), 0.0))
            time.sleep(0.1)
        assert set(sim.refusals) == {
            "forward_position: 3 values for the 2 joints a, b",
            "joint_trajectory: names joints the controller does not have: thumb"}, sim.refusals
        assert sim.counts["commands_applied"] == 0
        said = capsys.readouterr().out
        assert "arm-sim: refused a command (forward_position: 3 values" in said
        assert said.count("refused a command") == 2  # each reason said once
    finally:
        console.close()
        sim.close()


def _array(n: int) -> bytes:
    from console.ros.commands.multi_array import ForwardPositionCommand

    return ForwardPositionCommand([f"j{i}" for i in range(n)]).encode(
        np.full(n, 0.3), np.zeros(n), 0.0)


@pytest.mark.parametrize(("interface", "topic", "typename"), [
    ("forward_position", "/forward_position_controller/commands",
     "std_msgs/msg/Float64MultiArray"),
    ("float32_array", "/command/joint_positions", "std_msgs/msg/Float32MultiArray"),
    ("joint_trajectory", "/joint_trajectory_controller/joint_trajectory",
     "trajectory_msgs/msg/JointTrajectory"),
])
def test_an_independent_controller_decodes_the_commands_in_its_joint_order(
        ros2_sdk, interface, topic, typename):
    """zenoh-ros2-sdk (tests/ros2_sdk.py) as the controller: the arrays in the order of its
    ``joints`` parameter, the right length and values."""
    z, router, port = ros2_sdk.sdk, ros2_sdk.router, ros2_sdk.port
    got: list = []
    controller = z.ROS2Subscriber(topic, typename, callback=got.append, domain_id=3,
                                  router_port=port, node_name="controller_manager")
    names = ("j1", "j2", "j3")
    order = ("j3", "j1", "j2")  # the controller's joints parameter
    options = ZenohOptions(connect=(router,), ros2="rmw_zenoh", ros_domain=3)
    link = ZenohLink(names, options, command_plan(Ros2Choices(
        arm=CommandChoice(interface, joints=order)), names))
    try:
        deadline = time.monotonic() + 15
        while len(got) < 5 and time.monotonic() < deadline:
            link.send(JointState(0.0, names, np.array([0.1, 0.2, 0.3]),
                                 np.array([1.0, 2.0, 3.0])))
            time.sleep(0.05)
        assert len(got) >= 5, link.describe()
        msg = got[-1]
        if interface == "joint_trajectory":
            assert list(msg.joint_names) == list(order)
            (point,) = msg.points
            assert np.allclose(point.positions, [0.3, 0.1, 0.2])
            assert np.allclose(point.velocities, [3.0, 1.0, 2.0])
            assert point.time_from_start.nanosec == 50_000_000
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0)
        else:
            assert len(msg.data) == 3 and np.allclose(msg.data, [0.3, 0.1, 0.2])
        assert "controller_manager" in link.describe()
    finally:
        link.close()
        controller.close()
