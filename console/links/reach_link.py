"""``--link reach``: a Reach Robotics arm (Alpha 5, Bravo 7) over its own packet protocol,
by UDP (the Bravo's Ethernet) or a serial line (RS-232, or RS-485 half duplex).

What goes to the arm, every cycle:

- a POSITION packet to each joint's device with the latest command (radians; the jaws
  in millimetres of opening), unless the emergency stop is on;
- a REQUEST of POSITION and VELOCITY to each device, one device at a time (a request to
  every device at once makes them answer together, and on a shared line they collide).

On the emergency stop, MODE POSITION_HOLD to every device, once, and no POSITION packets
until it is reset (a POSITION packet would take a device out of the hold): the arm holds
where it is by its own servo loops, the jaws their grip, even if the console then goes.
Pause and lock send the held command as ever. On close, the same MODE POSITION_HOLD.
Nothing is sent that would make the arm go limp (DISABLE, PASSIVE) or change a saved
setting (HEARTBEAT_FREQUENCY is saved by the arm: the console asks instead).

What comes back: a joint state once every device has answered with its position since the
last (a device that stops answering stops the states: the control loop's watchdog calls
the link lost and holds), HARDWARE_STATUS faults (said in the link's line and recorded;
over once the device stops reporting them, as it does when they clear), and frames that
are not packets, counted by reason and dropped.

The cycle runs at the loop's rate on UDP; on a serial line at the fastest 115200 baud
carries for this arm (``serial_cycle_hz``), said in the link's line.
"""

from __future__ import annotations

import contextlib
import math
import socket
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from console.links.base import HardwareFault, JointState, LinkEvent, LinkFeatures
from console.reach import (
    BROADCAST,
    BadPacket,
    Mode,
    Packet,
    PacketId,
    PacketReader,
    ReachArm,
    encode_all,
    hardware_faults,
)

BAUD = 115200
BYTES_PER_S = BAUD / 10  # 8N1: ten bits a byte
SERIAL_MARGIN = 0.8  # of the line's bytes the cycle may use
UDP_CYCLE_HZ = 120.0
MAX_DATAGRAM = 1500
DEFAULT_UDP_PORT = 6789
SILENT_DEVICE_S = 0.5  # a device unheard this long is named in the link's line
# A device sends HARDWARE_STATUS once a second while a fault is set and stops when it
# clears: faults unreported this long are over.
FAULTS_EXPIRE_S = 2.5


class Transport(Protocol):
    def write(self, data: bytes) -> None: ...
    def read(self, timeout_s: float) -> bytes:
        """What came (b"" when nothing did within ``timeout_s``)."""
    def describe(self) -> str: ...
    def close(self) -> None: ...


class UdpTransport:
    """The arm at ``host:port``; its replies come back to the socket that sent."""

    def __init__(self, host: str, port: int) -> None:
        self.address = (host, port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.connect(self.address)  # only the arm's datagrams are taken
        except OSError as exc:  # a name that does not resolve, no route
            self._sock.close()
            raise ValueError(f"--reach-udp {host}:{port}: {exc}") from None

    def write(self, data: bytes) -> None:
        # Nobody at the port (ICMP refused) or the network down: the states stop, and the
        # watchdog says so.
        with contextlib.suppress(OSError):
            self._sock.send(data)

    def read(self, timeout_s: float) -> bytes:
        self._sock.settimeout(timeout_s)
        try:
            return self._sock.recv(MAX_DATAGRAM)
        except (TimeoutError, ConnectionRefusedError, OSError):
            return b""

    def describe(self) -> str:
        return f"udp {self.address[0]}:{self.address[1]}"

    def close(self) -> None:
        self._sock.close()


class SerialTransport:
    """A serial device at 115200 8N1, no flow control (pyserial)."""

    def __init__(self, device: str, half_duplex: bool) -> None:
        import serial  # pyserial

        self.device = device
        self.half_duplex = half_duplex
        try:
            self._port = serial.Serial(device, BAUD, bytesize=8, parity="N", stopbits=1,
                                       timeout=0.01, write_timeout=0.5)
        except (serial.SerialException, ValueError) as exc:
            raise ValueError(f"cannot open the serial device {device}: {exc}") from None

    def write(self, data: bytes) -> None:
        import serial

        with contextlib.suppress(serial.SerialException):
            self._port.write(data)

    def read(self, timeout_s: float) -> bytes:
        import serial

        if self._port.timeout != timeout_s:  # pyserial reconfigures the port on a change
            self._port.timeout = timeout_s
        try:
            first = self._port.read(1)
            return first + self._port.read(self._port.in_waiting) if first else b""
        except serial.SerialException:
            return b""

    def describe(self) -> str:
        return f"serial {self.device} ({'RS-485' if self.half_duplex else 'RS-232'})"

    def close(self) -> None:
        self._port.close()


def parse_udp(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (PORT defaults to the arm's 6789); ValueError with the reason."""
    host, _, port = text.rpartition(":") if ":" in text else (text, "", "")
    try:
        number = int(port) if port else DEFAULT_UDP_PORT
    except ValueError:
        raise ValueError(f"--reach-udp {text!r}: the port is not a number") from None
    if not host or not 0 < number < 65536:
        raise ValueError(f"--reach-udp {text!r}: give HOST:PORT (the Bravo's own: "
                         f"192.168.2.3:{DEFAULT_UDP_PORT})")
    return host, number


def _cycle_bytes(devices: int) -> tuple[int, int]:
    """Bytes a cycle writes and reads: a POSITION and a two-ID REQUEST to each device, a
    POSITION and a VELOCITY back from each."""
    out = devices * (len(Packet.of_floats(PacketId.POSITION, 1, 0.0).encode())
                     + len(Packet.of_bytes(PacketId.REQUEST, 1, 3, 2).encode()))
    back = devices * 2 * len(Packet.of_floats(PacketId.POSITION, 1, 0.0).encode())
    return out, back


def serial_cycle_hz(devices: int, half_duplex: bool) -> float:
    """The fastest cycle 115200 baud carries for ``devices`` devices: what goes out and
    what comes back share the line in half duplex (RS-485), not in full (RS-232)."""
    out, back = _cycle_bytes(devices)
    per_cycle = out + back if half_duplex else max(out, back)
    return SERIAL_MARGIN * BYTES_PER_S / per_cycle


@dataclass
class _Device:
    position: float | None = None  # the URDF's unit
    velocity: float = 0.0
    heard_s: float | None = None  # when it last answered (monotonic)
    fresh: bool = False  # a position since the last joint state
    faults: tuple[str, ...] = ()
    faults_heard_s: float = 0.0


@dataclass
class _Shared:
    """What the reader, the writer and the loop share, under ``lock``."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    latest: JointState | None = None
    state_count: int = 0
    command: np.ndarray | None = None  # positions in the URDF's units, arm then jaws
    hold: bool = False  # the emergency stop: MODE POSITION_HOLD, no positions
    hold_sent: bool = False
    refused: Counter[str] = field(default_factory=Counter)
    last_refusal: str = ""
    events: list[LinkEvent] = field(default_factory=list)
    replies: int = 0  # POSITION and VELOCITY answers since the cycle's write


class ReachLink(LinkFeatures):
    """The arm ``arm`` behind ``transport``; ``names``: the robot's joints (each must be
    one of the arm's devices)."""

    def __init__(self, arm: ReachArm, names: tuple[str, ...], transport: Transport,
                 cycle_hz: float | None = None) -> None:
        by_joint = {a.joint: a for a in arm.axes}
        unknown = [n for n in names if n not in by_joint]
        if unknown:
            raise ValueError(f"{arm.name} has no device for {', '.join(unknown)}")
        self.arm = arm
        self.names = names
        self.axes = tuple(by_joint[n] for n in names)
        self.transport = transport
        half = isinstance(transport, SerialTransport) and transport.half_duplex
        serial_line = isinstance(transport, SerialTransport)
        self.cycle_hz = cycle_hz or (serial_cycle_hz(len(names), half) if serial_line
                                     else UDP_CYCLE_HZ)
        self._half_duplex = half
        # How long the devices' answers take on the line: nothing goes out meanwhile
        # (half duplex), with a margin.
        self._reply_window_s = _cycle_bytes(len(names))[1] / BYTES_PER_S + 0.005
        self._devices = {a.device_id: _Device() for a in self.axes}
        self._shared = _Shared()
        self._reader = PacketReader()
        self._stop = threading.Event()
        self._closed = False
        self._replied = threading.Event()
        self._threads = [threading.Thread(target=self._read_loop, name="reach-read",
                                          daemon=True),
                         threading.Thread(target=self._write_loop, name="reach-write",
                                          daemon=True)]
        for t in self._threads:
            t.start()

    # The control loop's side -----------------------------------------------------------

    def send(self, command: JointState) -> None:
        if command.names != self.names:
            raise ValueError("the command's joints are not the link's")
        with self._shared.lock:
            self._shared.command = np.asarray(command.position, dtype=float).copy()

    def measured(self) -> JointState | None:
        with self._shared.lock:
            return self._shared.latest

    @property
    def state_count(self) -> int:
        with self._shared.lock:
            return self._shared.state_count

    @property
    def connected(self) -> bool:
        return not self._closed

    def emergency_stop(self, engaged: bool) -> None:
        """Engaged: the arm told to hold (MODE POSITION_HOLD), no positions sent; reset:
        positions again."""
        with self._shared.lock:
            if engaged and not self._shared.hold:
                self._shared.hold_sent = False
            self._shared.hold = engaged

    def drain_events(self) -> list[LinkEvent]:
        with self._shared.lock:
            events, self._shared.events = self._shared.events, []
        return events

    def refused_states(self) -> dict[str, int]:
        with self._shared.lock:
            return dict(self._shared.refused)

    def describe(self) -> str:
        now = time.monotonic()
        with self._shared.lock:
            count = self._shared.state_count
            refused = sum(self._shared.refused.values())
            last = self._shared.last_refusal
            hold = self._shared.hold
        said = (f"reach {self.arm.name} ({self.transport.describe()}, {self.cycle_hz:.0f} Hz):"
                f" {count} states")
        silent = [f"{a.joint} (device {a.device_id:#04x})" for a in self.axes
                  if (h := self._devices[a.device_id].heard_s) is None
                  or now - h > SILENT_DEVICE_S]
        if silent:
            said += f"; not answering: {', '.join(silent)}"
        faults = [f"{a.joint}: {', '.join(d.faults)}" for a in self.axes
                  if (d := self._devices[a.device_id]).faults]
        if faults:
            said += f"; faults: {'; '.join(faults)}"
        if hold:
            said += "; emergency stop: the arm told to hold"
        if refused:
            said += f"; {refused} packets dropped (last: {last})"
        return said

    def close(self) -> None:
        if self._closed:
            return
        self._stop.set()
        for t in self._threads:
            t.join(timeout=1.0)
        # The arm holds where it is (not DISABLE: that may leave it limp under its load).
        self.transport.write(Packet.of_bytes(PacketId.MODE, BROADCAST,
                                             Mode.POSITION_HOLD).encode())
        self.transport.close()
        self._closed = True

    # The threads ------------------------------------------------------------------------

    def _cycle_packets(self) -> list[Packet]:
        with self._shared.lock:
            command = self._shared.command
            hold = self._shared.hold
            send_hold = hold and not self._shared.hold_sent
            self._shared.hold_sent = self._shared.hold_sent or hold
        packets: list[Packet] = []
        if send_hold:
            packets.append(Packet.of_bytes(PacketId.MODE, BROADCAST, Mode.POSITION_HOLD))
        if command is not None and not hold:
            packets += [Packet.of_floats(PacketId.POSITION, a.device_id, float(q) * a.to_wire)
                        for a, q in zip(self.axes, command, strict=True)]
        packets += [Packet.of_bytes(PacketId.REQUEST, a.device_id, PacketId.POSITION,
                                    PacketId.VELOCITY) for a in self.axes]
        return packets

    def _write_loop(self) -> None:
        period = 1.0 / self.cycle_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            with self._shared.lock:
                self._shared.replies = 0
            self._replied.clear()
            self.transport.write(encode_all(self._cycle_packets()))
            if self._half_duplex:
                # Nothing goes out while the devices answer: until they all have, or the
                # time their answers take on the line (and a margin) has passed.
                self._replied.wait(self._reply_window_s)
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:  # fell behind (a stall): start again from now
                next_t = time.monotonic()
            elif delay > 0:
                self._stop.wait(delay)

    def _read_loop(self) -> None:
        while not self._stop.is_set():
            chunk = self.transport.read(0.05)
            if not chunk:
                self._expire_faults(time.monotonic())
                continue
            for packet in self._reader.feed(chunk):
                self._take(packet)
            self._expire_faults(time.monotonic())
            dropped = self._reader.dropped
            if dropped:
                with self._shared.lock:
                    self._shared.refused.update(dropped)
                    if self._reader.last_drop is not None:
                        self._shared.last_refusal = str(self._reader.last_drop)
                dropped.clear()

    def _refuse(self, reason: str, detail: str) -> None:
        with self._shared.lock:
            self._shared.refused[reason] += 1
            self._shared.last_refusal = f"{reason}: {detail}"

    def _take(self, packet: Packet) -> None:
        device = self._devices.get(packet.device_id)
        axis = self.arm.axis_of(packet.device_id)
        if device is None or axis is None:
            self._refuse("device", f"a packet from device {packet.device_id:#04x}, not one "
                         f"of the {self.arm.name}'s")
            return
        now = time.monotonic()
        if packet.packet_id in (PacketId.POSITION, PacketId.VELOCITY):
            value = packet.value() / axis.to_wire
            if not math.isfinite(value):
                self._refuse("value", f"{packet.packet_id.name} {value} from {axis.joint}")
                return
            device.heard_s = now
            if packet.packet_id is PacketId.POSITION:
                device.position, device.fresh = value, True
            else:
                device.velocity = value
            with self._shared.lock:
                self._shared.replies += 1
                if self._shared.replies >= 2 * len(self.axes):
                    self._replied.set()
            self._publish_if_complete()
        elif packet.packet_id is PacketId.HARDWARE_STATUS:
            device.heard_s = device.faults_heard_s = now
            self._set_faults(axis.joint, axis.device_id, hardware_faults(packet.data))
        # Other answers (a MODE echoed, a model number) are no state: nothing to take.

    def _set_faults(self, joint: str, device_id: int, faults: tuple[str, ...]) -> None:
        device = self._devices[device_id]
        if faults != device.faults:
            device.faults = faults
            with self._shared.lock:
                self._shared.events.append(HardwareFault(joint, device_id, faults))

    def _expire_faults(self, now: float) -> None:
        for axis in self.axes:
            device = self._devices[axis.device_id]
            if device.faults and now - device.faults_heard_s > FAULTS_EXPIRE_S:
                self._set_faults(axis.joint, axis.device_id, ())

    def _publish_if_complete(self) -> None:
        devices = [self._devices[a.device_id] for a in self.axes]
        if not all(d.fresh and d.position is not None for d in devices):
            return
        position = np.array([d.position for d in devices], dtype=float)
        velocity = np.array([d.velocity for d in devices], dtype=float)
        for d in devices:
            d.fresh = False
        state = JointState(time.time(), self.names, position, velocity)
        with self._shared.lock:
            self._shared.latest = state
            self._shared.state_count += 1


def open_reach_link(arm: ReachArm, names: tuple[str, ...], udp: str | None,
                    serial_device: str | None, rs485: bool = False) -> ReachLink:
    """The link the options name (exactly one of ``udp`` and ``serial_device``);
    ValueError with the reason."""
    if (udp is None) == (serial_device is None):
        raise ValueError("--link reach needs one of --reach-udp HOST:PORT and "
                         "--reach-serial DEVICE")
    transport: Transport
    if udp is not None:
        transport = UdpTransport(*parse_udp(udp))
    else:
        assert serial_device is not None
        transport = SerialTransport(serial_device, rs485)
    return ReachLink(arm, names, transport)


__all__ = ["BadPacket", "HardwareFault", "ReachLink", "SerialTransport", "UdpTransport",
           "open_reach_link", "parse_udp", "serial_cycle_hz"]
