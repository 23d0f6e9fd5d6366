"""``python -m console arm-sim --link reach``: a Reach arm's devices without the arm.

It answers as the Alpha 5's or Bravo 7's devices do, over UDP (``--reach-udp HOST:PORT``,
replies to the sender) or a serial pseudo-terminal (``--reach-serial pty``: it opens one and
says its device): POSITION packets move each joint's servo (the servo model, or MuJoCo),
a demand past a joint's limit ignored as the arm ignores it; REQUESTs are answered, one
packet per ID asked for; MODE is taken (POSITION_HOLD holds where the joint is, until the
next POSITION); HARDWARE_STATUS goes out at 1 Hz while a fault is set.

Faults to inject: ``--drop P`` (a share of the answers lost), ``--delay-ms`` (answers held
back), ``--corrupt P`` (a share of the answers with a broken CRC), ``--silent-device ID``
(a device that stops answering after ``--silent-after`` s) and ``--hardware-fault
ID:A,B,C,D`` (HARDWARE_STATUS flags a device reports from ``--fault-after`` s).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import select
import signal
import socket
import sys
import threading
import time
import tty
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from console.links.controllers import ServoModel
from console.links.faults import DelayLine
from console.links.mujoco_arm import arm_in_scene
from console.links.sim import ArmModel
from console.reach import (
    ARMS,
    BROADCAST,
    Mode,
    Packet,
    PacketId,
    PacketReader,
    ReachArm,
)

RATE_HZ = 500.0  # the servos' update
FAULT_REPORT_S = 1.0


@dataclass(frozen=True)
class InjectedFaults:
    drop: float = 0.0
    delay_s: float = 0.0
    corrupt: float = 0.0
    silent_device: int | None = None
    silent_after_s: float = 0.0
    hardware_fault: tuple[int, bytes] | None = None
    fault_after_s: float = 0.0


class ReachDevices:
    """The arm's devices on one servo model: packets in, answers out."""

    def __init__(self, arm: ReachArm, names: tuple[str, ...], model: ServoModel,
                 lower: np.ndarray, upper: np.ndarray, faults: InjectedFaults,
                 seed: int | None = None) -> None:
        self.arm = arm
        self.model = model
        self.index = {a.device_id: names.index(a.joint) for a in arm.axes}
        self.lower, self.upper = lower, upper
        self.faults = faults
        self.modes = {a.device_id: Mode.STANDBY for a in arm.axes}
        self.counts: Counter[str] = Counter()
        self._rng = random.Random(seed)
        self._t0 = time.monotonic()
        self._last_report = -math.inf

    def elapsed_s(self) -> float:
        return time.monotonic() - self._t0

    def _silent(self, device_id: int) -> bool:
        f = self.faults
        return f.silent_device == device_id and self.elapsed_s() >= f.silent_after_s

    def _fault_flags(self, device_id: int) -> bytes:
        f = self.faults
        if f.hardware_fault and f.hardware_fault[0] == device_id \
                and self.elapsed_s() >= f.fault_after_s:
            return f.hardware_fault[1]
        return bytes(4)

    def take(self, packet: Packet) -> list[Packet]:
        """One packet to the arm; the answers it makes."""
        targets = list(self.index) if packet.device_id == BROADCAST else \
            [packet.device_id] if packet.device_id in self.index else []
        if not targets:
            self.counts["not_ours"] += 1
            return []
        answers: list[Packet] = []
        for device_id in targets:
            if self._silent(device_id):
                continue
            axis = self.arm.axis_of(device_id)
            assert axis is not None
            i = self.index[device_id]
            if packet.packet_id is PacketId.POSITION:
                self.counts["positions"] += 1
                value = packet.value() / axis.to_wire
                if not self.lower[i] <= value <= self.upper[i]:
                    self.counts["out_of_limits"] += 1  # the arm ignores it
                    continue
                self.modes[device_id] = Mode.POSITION
                self.model.set_goal(np.array([i]), np.array([value]))
            elif packet.packet_id is PacketId.MODE:
                self.counts["modes"] += 1
                try:
                    self.modes[device_id] = Mode(packet.data[0])
                except ValueError:  # a mode the console never sends: counted, not taken
                    self.counts["unknown_modes"] += 1
                    continue
                if packet.data[0] == Mode.POSITION_HOLD:
                    here = self.model.state().position[i]
                    self.model.set_goal(np.array([i]), np.array([here]))
            elif packet.packet_id is PacketId.REQUEST:
                self.counts["requests"] += 1
                answers += [a for asked in packet.data
                            if (a := self._answer(asked, device_id)) is not None]
            else:
                self.counts["ignored"] += 1
        return answers

    def _answer(self, asked: int, device_id: int) -> Packet | None:
        axis = self.arm.axis_of(device_id)
        assert axis is not None
        state = self.model.state()
        i = self.index[device_id]
        if asked == PacketId.POSITION:
            return Packet.of_floats(PacketId.POSITION, device_id,
                                    float(state.position[i]) * axis.to_wire)
        if asked == PacketId.VELOCITY:
            return Packet.of_floats(PacketId.VELOCITY, device_id,
                                    float(state.velocity[i]) * axis.to_wire)
        if asked == PacketId.MODE:
            return Packet.of_bytes(PacketId.MODE, device_id, self.modes[device_id])
        if asked == PacketId.HARDWARE_STATUS:
            return Packet(PacketId.HARDWARE_STATUS, device_id, self._fault_flags(device_id))
        return None

    def reports(self) -> list[Packet]:
        """HARDWARE_STATUS from each device with a fault set, once a second."""
        now = self.elapsed_s()
        if now - self._last_report < FAULT_REPORT_S:
            return []
        self._last_report = now
        return [Packet(PacketId.HARDWARE_STATUS, d, flags) for d in self.index
                if any(flags := self._fault_flags(d)) and not self._silent(d)]

    def outgoing(self, answers: list[Packet]) -> bytes:
        """The answers as they leave: some lost, some with a broken CRC (injected)."""
        out = bytearray()
        for a in answers:
            if self.faults.drop and self._rng.random() < self.faults.drop:
                self.counts["dropped"] += 1
                continue
            wire = bytearray(a.encode())
            if self.faults.corrupt and self._rng.random() < self.faults.corrupt:
                wire[-2] ^= 0x01  # the last COBS byte before the delimiter
                wire[-2] = wire[-2] or 0x02  # never a zero: the frame stays one frame
                self.counts["corrupted"] += 1
            out += wire
            self.counts["answers"] += 1
        return bytes(out)


class _Endpoint:
    """Where the packets come from and go: a UDP socket (answers to each sender) or a
    pseudo-terminal's master side."""

    def __init__(self, udp: tuple[str, int] | None) -> None:
        self._readers: dict[object, PacketReader] = {}
        self.sock: socket.socket | None = None
        self.master: int | None = None
        if udp is not None:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(udp)
            host, port = self.sock.getsockname()[:2]
            self.where = f"udp {host}:{port}"
        else:
            self.master, slave = os.openpty()
            tty.setraw(slave)  # no echo, no line discipline: bytes as they are
            self._slave = slave
            self.where = f"serial {os.ttyname(slave)}"

    def fileno(self) -> int:
        if self.sock is not None:
            return self.sock.fileno()
        assert self.master is not None
        return self.master

    def receive(self) -> list[tuple[object, list[Packet], Counter[str]]]:
        if self.sock is not None:
            data, sender = self.sock.recvfrom(2048)
        else:
            assert self.master is not None
            data, sender = os.read(self.master, 4096), "pty"
        reader = self._readers.setdefault(sender, PacketReader())
        packets = reader.feed(data)
        dropped = Counter(reader.dropped)
        reader.dropped.clear()
        return [(sender, packets, dropped)]

    def send(self, to: object, data: bytes) -> None:
        if not data:
            return
        try:
            if self.sock is not None:
                assert isinstance(to, tuple)
                self.sock.sendto(data, to)
            else:
                assert self.master is not None
                os.write(self.master, data)
        except OSError:
            pass

    def senders(self) -> list[object]:
        return list(self._readers)

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
        if self.master is not None:
            os.close(self.master)
            os.close(self._slave)


def serve(devices: ReachDevices, endpoint: _Endpoint, stop: threading.Event,
          duration_s: float | None, stats: Path | None) -> None:
    period = 1.0 / RATE_HZ
    held: DelayLine[tuple[object, bytes]] = DelayLine(devices.faults.delay_s)
    next_stats = 0.0
    while not stop.is_set():
        now = devices.elapsed_s()
        if duration_s is not None and now >= duration_s:
            break
        ready, _, _ = select.select([endpoint], [], [], period)
        if ready:
            for sender, packets, dropped in endpoint.receive():
                devices.counts.update({f"refused_{k}": v for k, v in dropped.items()})
                answers = [a for p in packets for a in devices.take(p)]
                if answers:
                    held.push((sender, devices.outgoing(answers)), now)
        reports = devices.reports()
        if reports:
            for sender in endpoint.senders():
                held.push((sender, devices.outgoing(reports)), now)
        for sender, data in held.due(devices.elapsed_s()):
            endpoint.send(sender, data)
        devices.model.advance(devices.elapsed_s())
        if stats is not None and now >= next_stats:
            next_stats = now + 0.5
            _write_stats(stats, devices)
    if stats is not None:
        _write_stats(stats, devices)


def _write_stats(path: Path, devices: ReachDevices) -> None:
    data: dict[str, float] = dict(devices.counts)
    data["elapsed_s"] = devices.elapsed_s()
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data))
    tmp.replace(path)


def _flags(text: str) -> tuple[int, bytes]:
    try:
        device, _, flags = text.partition(":")
        values = bytes(int(f, 0) for f in flags.split(","))
        if len(values) != 4:
            raise ValueError
        return int(device, 0), values
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: give DEVICE:A,B,C,D (e.g. 0x03:0,0x20,0,0)") from None


def add_reach_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--reach-udp", metavar="HOST:PORT",
                   help="with --link reach: answer on this UDP address (port 0: any free)")
    p.add_argument("--reach-serial", metavar="pty",
                   help="with --link reach: 'pty' to answer on a new pseudo-terminal (its "
                        "device said in the ready line)")
    p.add_argument("--drop", type=float, default=0.0, metavar="P",
                   help="with --link reach: a share of the answers lost")
    p.add_argument("--delay-ms", type=float, default=0.0,
                   help="with --link reach: answers held back this long")
    p.add_argument("--corrupt", type=float, default=0.0, metavar="P",
                   help="with --link reach: a share of the answers with a broken CRC")
    p.add_argument("--silent-device", type=lambda s: int(s, 0), metavar="ID",
                   help="with --link reach: this device stops answering (after "
                        "--silent-after)")
    p.add_argument("--silent-after", type=float, default=0.0, metavar="S")
    p.add_argument("--hardware-fault", type=_flags, metavar="ID:A,B,C,D",
                   help="with --link reach: HARDWARE_STATUS flags a device reports (from "
                        "--fault-after)")
    p.add_argument("--fault-after", type=float, default=0.0, metavar="S")


def main(args: argparse.Namespace) -> int:
    """arm-sim --link reach, with arm-sim's parsed arguments."""
    from console.links.reach_link import parse_udp
    from console.robots.config import load_robot

    try:
        robot = load_robot(args.robot, args.urdf, args.robot_settings)
        if robot.name not in ARMS:
            raise ValueError(f"--link reach plays a Reach arm (--robot "
                             f"{' or '.join(ARMS)}), not {robot.name}")
        if (args.reach_udp is None) == (args.reach_serial is None):
            raise ValueError("--link reach needs --reach-udp HOST:PORT or --reach-serial pty")
        if args.reach_serial not in (None, "pty"):
            raise ValueError("--reach-serial: arm-sim answers on a new pseudo-terminal: "
                             "give 'pty'")
        if not (0 <= args.drop < 1 and 0 <= args.corrupt < 1 and args.delay_ms >= 0):
            raise ValueError("--drop and --corrupt are shares in [0, 1); --delay-ms >= 0")
        udp = parse_udp(args.reach_udp) if args.reach_udp is not None else None
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    arm = ARMS[robot.name]
    names = robot.joint_names
    initial = np.concatenate([robot.initial_joints, robot.hand_initial])
    model: ServoModel = arm_in_scene(robot, initial, args.response_time) \
        if args.sim == "mujoco" else ArmModel(
            names, initial, np.concatenate([robot.kinematics.max_velocity,
                                            robot.hand_max_velocity]), args.response_time)
    faults = InjectedFaults(args.drop, args.delay_ms / 1e3, args.corrupt, args.silent_device,
                            args.silent_after, args.hardware_fault, args.fault_after)
    devices = ReachDevices(arm, names, model,
                           np.concatenate([robot.kinematics.lower, robot.hand_lower]),
                           np.concatenate([robot.kinematics.upper, robot.hand_upper]),
                           faults, args.seed)
    endpoint = _Endpoint(udp)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    said = [f"drop {args.drop:.0%}" if args.drop else "",
            f"delay {args.delay_ms:g} ms" if args.delay_ms else "",
            f"corrupt {args.corrupt:.0%}" if args.corrupt else "",
            f"device {args.silent_device:#04x} silent after {args.silent_after:g} s"
            if args.silent_device is not None else "",
            f"hardware fault on device {args.hardware_fault[0]:#04x} after "
            f"{args.fault_after:g} s" if args.hardware_fault else ""]
    print(f"arm-sim ready: robot {robot.name} ({args.sim}), reach protocol on "
          f"{endpoint.where}; {', '.join(s for s in said if s) or 'no faults'}", flush=True)
    try:
        serve(devices, endpoint, stop, args.duration, args.stats)
    finally:
        endpoint.close()
    c = devices.counts
    print(f"arm-sim done: {c['positions']} positions, {c['requests']} requests, "
          f"{c['answers']} answers", flush=True)
    return 0
