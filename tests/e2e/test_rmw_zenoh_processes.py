"""rmw_zenoh through a Zenoh router process: the console and the arm-sim both connect to it,
as on a vehicle network; and an independent implementation of rmw_zenoh's format
(zenoh-ros2-sdk, offline) as the third-party peer at the arm's end."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from console.links import rmw_zenoh as rz
from console.links.base import JointState
from console.links.zenoh_link import ZenohLink, ZenohOptions, open_session
from console.recording.recorded_run import RecordedRun
from console.web.ports import free_port
from tests.processes import Proc, stop_router, zenoh_router

DOMAIN = "5"
JS = "sensor_msgs/msg/JointState"


@pytest.fixture
def router():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    p = zenoh_router(endpoint)
    yield endpoint
    stop_router(p)


def test_console_and_arm_through_a_router_hold_on_a_stalled_driver_and_resume(
        router, tmp_path):
    """Through the router with the faults of the bridge's tests: latency, jitter and loss
    each way, then the driver frozen for 1.5 s."""
    ros = ["--ros2", "rmw_zenoh", "--ros-domain", DOMAIN, "--zenoh-connect", router]
    sim = Proc(["arm-sim", *ros, "--stall-after", "9", "--stall-for", "1.5",
                "--latency-ms", "20", "--jitter-ms", "10", "--loss", "0.02", "--seed", "3",
                "--stats", str(tmp_path / "sim.json"), "--duration", "18"])
    sim.wait_for("arm-sim ready", 30)
    assert any("5/joint_commands/sensor_msgs::msg::dds_::JointState_/RIHS01_a13ee3a3" in line
               for line in sim.lines), sim.lines
    run = Proc(["--headless", "--input", "demo", "--auto-start", "--quiet", "--link", "zenoh",
                *ros, "--duration", "14", "--record", str(tmp_path / "run.mcap"),
                "--report", str(tmp_path / "report.json")])
    spy = open_session(ZenohOptions(connect=(router,)))
    try:
        run.wait_for("-> running", 30)
        graph = [str(r.ok.key_expr) for r in spy.liveliness().get(f"@ros2_lv/{DOMAIN}/**")
                 if r.ok is not None]
        nodes = {rz.parse_token(k, int(DOMAIN)).node for k in graph}
        assert {"gesture_console", "arm_sim"} <= nodes, graph
        kinds = {(e.node, e.kind, e.topic) for e in (rz.parse_token(k, int(DOMAIN))
                                                      for k in graph)}
        assert {("gesture_console", "MP", "/joint_commands"),
                ("gesture_console", "MS", "/joint_states"),
                ("arm_sim", "MP", "/joint_states"),
                ("arm_sim", "MS", "/joint_commands")} <= kinds
        assert run.finish(60) == 0, "\n".join(run.lines)
        assert sim.finish(60) == 0
    finally:
        spy.close()
        sim.kill()
        run.kill()
    counts = json.loads((tmp_path / "sim.json").read_text())
    report = json.loads((tmp_path / "report.json").read_text())
    assert counts["commands_applied"] > 500 and "commands_refused_by_wire" not in counts
    assert counts["commands_lost"] > 0  # the injected loss, which the console rides out
    assert report["states_received"] > 500 and report["states_refused"] == {}
    run_back = RecordedRun.load(tmp_path / "run.mcap")
    names = list(run_back.states.values)
    names = [state for state, _ in names]
    i = names.index("running")
    # The driver froze: the console held (link lost), then came back through the lock.
    assert "link_lost" in names[i:], names
    lost = names.index("link_lost", i)
    assert names[lost + 1] == "locked", names


def test_an_independent_rmw_zenoh_peer_gets_the_commands_and_drives_the_states(ros2_sdk):
    z, router, port = ros2_sdk.sdk, ros2_sdk.router, ros2_sdk.port
    got: list = []
    sub = z.ROS2Subscriber("/joint_commands", JS, callback=got.append, domain_id=int(DOMAIN),
                           router_port=port, node_name="third_party_driver")
    pub = z.ROS2Publisher("/joint_states", JS, domain_id=int(DOMAIN), router_port=port,
                          node_name="third_party_driver")
    names = ("a", "b", "c")
    link = ZenohLink(names, ZenohOptions(connect=(router,), ros2="rmw_zenoh",
                                         ros_domain=int(DOMAIN)))
    header, stamp = z.get_message_class("std_msgs/msg/Header"), z.get_message_class(
        "builtin_interfaces/msg/Time")
    try:
        assert pub.type_hash == rz.type_hash(JS)  # its own hash, computed its own way
        deadline = time.monotonic() + 15
        while (len(got) < 20 or link.state_count < 20) and time.monotonic() < deadline:
            link.send(JointState(0.0, names, np.array([0.1, 0.2, 0.3]), np.zeros(3)))
            pub.publish(header=header(stamp=stamp(sec=1, nanosec=0), frame_id=""),
                        name=list(names), position=np.array([1.0, 2.0, 3.0]),
                        velocity=np.zeros(3), effort=np.zeros(0))
            time.sleep(0.02)
        assert len(got) >= 20 and link.state_count >= 20, (len(got), link.describe())
        assert list(got[-1].name) == list(names)
        assert np.allclose(got[-1].position, [0.1, 0.2, 0.3])
        assert np.allclose(link.measured().position, [1.0, 2.0, 3.0])
        assert not link.rejected
        assert "/joint_states from third_party_driver" in link.describe()
    finally:
        link.close()
        sub.close()
        pub.close()
