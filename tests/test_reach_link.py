"""The Reach link against the simulated arm's devices, over real UDP sockets on 127.0.0.1
(the devices served in a thread of the test's process): commands followed, states read,
the emergency stop held by the arm, every injected fault counted or said."""

from __future__ import annotations

import argparse
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from console.cli import reach_options
from console.links.base import HardwareFault, JointState
from console.links.reach_link import (
    BYTES_PER_S,
    SERIAL_MARGIN,
    ReachLink,
    UdpTransport,
    _cycle_bytes,
    parse_udp,
    serial_cycle_hz,
)
from console.links.reach_sim import InjectedFaults, ReachDevices, _Endpoint, serve
from console.links.sim import ArmModel
from console.reach import ARMS, Mode, Packet, PacketId
from console.robots import load_robot
from tests.consoles import eventually


@contextmanager
def arm_and_link(name: str = "reach_bravo7", faults: InjectedFaults | None = None
                 ) -> Iterator[tuple[ReachDevices, ReachLink, np.ndarray]]:
    robot = load_robot(name)
    faults = faults or InjectedFaults()
    names = robot.joint_names
    initial = np.concatenate([robot.initial_joints, robot.hand_initial])
    model = ArmModel(names, initial, np.concatenate([robot.kinematics.max_velocity,
                                                     robot.hand_max_velocity]), 0.02)
    devices = ReachDevices(ARMS[name], names, model,
                           np.concatenate([robot.kinematics.lower, robot.hand_lower]),
                           np.concatenate([robot.kinematics.upper, robot.hand_upper]),
                           faults, seed=1)
    endpoint = _Endpoint(("127.0.0.1", 0))
    stop = threading.Event()
    server = threading.Thread(target=serve, args=(devices, endpoint, stop, None, None),
                              daemon=True)
    server.start()
    port = endpoint.sock.getsockname()[1] if endpoint.sock else 0
    link = ReachLink(ARMS[name], names, UdpTransport("127.0.0.1", port))
    try:
        yield devices, link, initial
    finally:
        link.close()
        stop.set()
        server.join(timeout=5)
        endpoint.close()


def command(link: ReachLink, q: np.ndarray) -> None:
    link.send(JointState(0.0, link.names, q, np.zeros_like(q)))


pytestmark = pytest.mark.socket


def test_the_arm_follows_the_commands_and_its_states_come_back():
    with arm_and_link() as (devices, link, initial):
        eventually(lambda: link.state_count > 5)
        state = link.measured()
        assert state is not None and state.names == link.names
        assert np.allclose(state.position, initial, atol=1e-5)
        goal = initial + np.array([0.1, -0.1, 0.05, 0.2, -0.1, 0.1, -0.01])
        command(link, goal)
        eventually(lambda: np.allclose(link.measured().position, goal, atol=1e-3))
        assert devices.counts["out_of_limits"] == 0
        # The jaws went as millimetres: the device saw 25 mm, the state says 0.025 m.
        jaws = devices.model.state().position[-1]
        assert jaws == pytest.approx(goal[-1], abs=1e-3)
        assert "reach reach_bravo7 (udp 127.0.0.1:" in link.describe()
        assert not link.refused_states()


def test_the_emergency_stop_has_the_arm_hold_by_itself_and_sends_no_positions():
    with arm_and_link() as (devices, link, initial):
        command(link, initial)
        eventually(lambda: devices.counts["positions"] > 20)
        link.emergency_stop(True)
        eventually(lambda: all(m is Mode.POSITION_HOLD for m in devices.modes.values()))
        held_at = devices.counts["positions"]
        moved = initial + np.array([0.2, 0.2, 0.2, 0.2, 0.2, 0.2, -0.01])
        command(link, moved)  # the loop keeps sending; none of it reaches the arm
        count = link.state_count
        eventually(lambda: link.state_count > count + 20)  # states still come
        assert devices.counts["positions"] == held_at
        assert np.allclose(link.measured().position, initial, atol=1e-4)
        assert "emergency stop" in link.describe()
        link.emergency_stop(False)
        eventually(lambda: all(m is Mode.POSITION for m in devices.modes.values()))
        eventually(lambda: np.allclose(link.measured().position, moved, atol=1e-3))


def test_closing_the_link_leaves_the_arm_holding():
    with arm_and_link() as (devices, link, initial):
        command(link, initial)
        eventually(lambda: devices.counts["positions"] > 10)
        link.close()
        eventually(lambda: all(m is Mode.POSITION_HOLD for m in devices.modes.values()))


def test_corrupted_and_lost_answers_are_counted_and_the_states_go_on():
    with arm_and_link(faults=InjectedFaults(drop=0.05, corrupt=0.2)) as (_, link, _):
        eventually(lambda: link.refused_states().get("crc", 0) >= 10 and link.state_count > 10)
        # A flipped bit in the last byte breaks the CRC (or, rarely, the COBS frame).
        assert set(link.refused_states()) <= {"crc", "cobs", "length", "short"}
        assert "packets dropped (last: " in link.describe()


def test_a_hardware_fault_is_said_in_words_recorded_and_over_when_it_clears():
    faults = InjectedFaults(hardware_fault=(0x03, bytes((0, 0x20, 0, 0x10))))
    with arm_and_link(faults=faults) as (devices, link, _):
        events: list[object] = []
        eventually(lambda: bool(events.extend(link.drain_events()) or events))
        assert events[0] == HardwareFault("axis_c", 0x03, ("over current",
                                                            "supply voltage low"))
        assert "faults: axis_c: over current, supply voltage low" in link.describe()
        # The fault clears: the device stops reporting it, and the link says it is over.
        devices.faults = InjectedFaults()
        eventually(lambda: bool(events.extend(link.drain_events()) or len(events) > 1))
        assert events[1] == HardwareFault("axis_c", 0x03, ())
        assert "faults" not in link.describe()


def test_a_device_that_stops_answering_stops_the_states_and_is_named():
    faults = InjectedFaults(silent_device=0x02, silent_after_s=0.5)
    with arm_and_link(faults=faults) as (_, link, _):
        eventually(lambda: "not answering: axis_b (device 0x02)" in link.describe())
        count = link.state_count
        eventually(lambda: "axis_b" in link.describe())
        # No state completes without the wrist's answer: the watchdog's heartbeat stops.
        assert link.state_count <= count + 1


def test_a_position_past_a_limit_is_ignored_by_the_arm_as_the_real_one_ignores_it():
    with arm_and_link() as (devices, link, initial):
        past = initial.copy()
        past[0] = 7.0  # beyond the base's 6.3 rad
        command(link, past)
        eventually(lambda: devices.counts["out_of_limits"] > 5)
        assert devices.model.state().position[0] == pytest.approx(initial[0], abs=1e-6)


def test_a_packet_from_a_device_the_arm_has_not_is_refused():
    robot = load_robot("reach_alpha5")

    class Silent:
        def write(self, data: bytes) -> None: ...
        def read(self, timeout_s: float) -> bytes:
            threading.Event().wait(timeout_s)
            return b""
        def describe(self) -> str:
            return "nothing"
        def close(self) -> None: ...

    link = ReachLink(ARMS["reach_alpha5"], robot.joint_names, Silent())
    try:
        link._take(Packet.of_floats(PacketId.POSITION, 0x07, 1.0))  # the Bravo's base
        link._take(Packet.of_floats(PacketId.POSITION, 0x05, float("nan")))
        assert link.refused_states() == {"device": 1, "value": 1}
        assert link.state_count == 0
    finally:
        link.close()


def test_a_serial_line_cycles_as_fast_as_115200_baud_carries():
    for devices in (5, 7):
        full, half = serial_cycle_hz(devices, False), serial_cycle_hz(devices, True)
        out, back = _cycle_bytes(devices)
        # Half duplex shares the line both ways; full duplex needs only the longer way.
        assert half * (out + back) == pytest.approx(SERIAL_MARGIN * BYTES_PER_S)
        assert full * max(out, back) == pytest.approx(SERIAL_MARGIN * BYTES_PER_S)
        assert half < full < 120


@pytest.mark.parametrize(("said", "reason"), [
    (dict(link="reach"), "needs one of --reach-udp"),
    (dict(link="reach", reach_udp="a:1", reach_serial="/dev/x"), "needs one of"),
    (dict(link="sim", reach_udp="a:1"), "need --link reach"),
    (dict(link="reach", reach_udp="a:1", reach_rs485=True), "--reach-rs485 is a serial"),
    (dict(link="reach", reach_udp="host:port"), "the port is not a number"),
    (dict(link="reach", reach_udp=":6789"), "give HOST:PORT"),
])
def test_bad_reach_options_are_refused_with_the_reason(said, reason):
    args = argparse.Namespace(**{"reach_udp": None, "reach_serial": None,
                                 "reach_rs485": False, **said})
    with pytest.raises(ValueError, match=reason):
        reach_options(args)


def test_the_bravos_own_address_is_the_default_port():
    assert parse_udp("192.168.2.3") == ("192.168.2.3", 6789)
    assert parse_udp("10.0.0.5:7000") == ("10.0.0.5", 7000)
