"""One Reach packet: its IDs, its bytes on the wire, and why a frame is refused.

A packet is ``data | packet_id | device_id | length | crc`` (``length`` = len(data) + 4,
the footer's four bytes included), COBS-encoded and ended by one 0x00 on the wire:

    wire = COBS(raw) + b"\\x00",   len(wire) = length + 2

``crc`` is CRC-8 over every raw byte before it: polynomial x^8 + x^6 + x^3 + x^2 + 1
(0x4D), reflected in and out, register 0x00, final XOR 0xFF (check value of
``b"123456789"``: 0x7B). Values are float32 little-endian or single bytes. A raw packet
is at most ``MAX_RAW_BYTES``.
"""

from __future__ import annotations

import enum
import struct
import threading
from dataclasses import dataclass

from cobs import cobs
from crc import Calculator, Configuration

from console.reach.errors import BadPacket

MAX_RAW_BYTES = 64  # data and footer (the protocol's limit)
FOOTER_BYTES = 4
BROADCAST = 0xFF  # the device ID every device takes

_CRC_CONFIG = Configuration(width=8, polynomial=0x4D, init_value=0x00, final_xor_value=0xFF,
                            reverse_input=True, reverse_output=True)
# One calculator a thread: a crc Calculator keeps its register between calls, so two
# threads sharing one (a link's reader and writer) corrupt each other's sums.
_calculators = threading.local()


def crc8(raw: bytes) -> int:
    """The protocol's CRC-8 of ``raw`` (see the module's docstring)."""
    calculator = getattr(_calculators, "crc", None)
    if calculator is None:
        calculator = _calculators.crc = Calculator(_CRC_CONFIG, optimized=True)
    return int(calculator.checksum(raw))


class PacketId(enum.IntEnum):
    """The packets the console sends or reads (the protocol has more; others are refused
    as unknown)."""

    MODE = 0x01
    VELOCITY = 0x02  # f32, rad/s (mm/s for the jaws)
    POSITION = 0x03  # f32, rad (mm for the jaws), absolute
    CURRENT = 0x05  # f32, mA
    POSITION_LIMITS = 0x10  # 2 f32
    VELOCITY_LIMITS = 0x11
    CURRENT_LIMITS = 0x12
    REQUEST = 0x60  # 1-10 packet IDs, one reply each
    SERIAL_NUMBER = 0x61
    MODEL_NUMBER = 0x62
    TEMPERATURE = 0x66  # f32, degrees C
    HARDWARE_STATUS = 0x68  # 4 bytes of fault flags
    SOFTWARE_VERSION = 0x6C  # 3 bytes
    VOLTAGE = 0x90  # f32, V
    HEARTBEAT_SET = 0x91  # up to 10 packet IDs, 0 for unused
    HEARTBEAT_FREQUENCY = 0x92  # 1 byte, Hz (0: off)


class Mode(enum.IntEnum):
    """A device's MODE byte (those the console uses or may be told)."""

    STANDBY = 0x00
    DISABLE = 0x01
    POSITION = 0x02
    VELOCITY = 0x03
    CURRENT = 0x04
    POSITION_HOLD = 0x1D
    PASSIVE = 0x26


# Each packet's data: its struct format, or None for a list of 1..10 packet IDs.
LAYOUT: dict[PacketId, str | None] = {
    PacketId.MODE: "<B",
    PacketId.VELOCITY: "<f",
    PacketId.POSITION: "<f",
    PacketId.CURRENT: "<f",
    PacketId.POSITION_LIMITS: "<2f",
    PacketId.VELOCITY_LIMITS: "<2f",
    PacketId.CURRENT_LIMITS: "<2f",
    PacketId.REQUEST: None,
    PacketId.SERIAL_NUMBER: "<f",
    PacketId.MODEL_NUMBER: "<f",
    PacketId.TEMPERATURE: "<f",
    PacketId.HARDWARE_STATUS: "<4B",
    PacketId.SOFTWARE_VERSION: "<3B",
    PacketId.VOLTAGE: "<f",
    PacketId.HEARTBEAT_SET: None,
    PacketId.HEARTBEAT_FREQUENCY: "<B",
}
_FLOATS = {p for p, f in LAYOUT.items() if f is not None and f.endswith("f")}
MAX_ID_LIST = 10  # REQUEST and HEARTBEAT_SET name at most ten packets


@dataclass(frozen=True)
class Packet:
    """One packet: ``data`` for ``device_id`` (0xFF: every device)."""

    packet_id: PacketId
    device_id: int
    data: bytes

    @classmethod
    def of_floats(cls, packet_id: PacketId, device_id: int, *values: float) -> Packet:
        fmt = LAYOUT[packet_id]
        if packet_id not in _FLOATS or fmt is None:
            raise ValueError(f"{packet_id.name} does not carry floats")
        return cls(packet_id, device_id, struct.pack(fmt, *values))

    @classmethod
    def of_bytes(cls, packet_id: PacketId, device_id: int, *values: int) -> Packet:
        return cls(packet_id, device_id, bytes(values))

    def floats(self) -> tuple[float, ...]:
        fmt = LAYOUT[self.packet_id]
        if self.packet_id not in _FLOATS or fmt is None:
            raise ValueError(f"{self.packet_id.name} does not carry floats")
        return struct.unpack(fmt, self.data)

    def value(self) -> float:
        """The one float of a POSITION, VELOCITY, CURRENT, VOLTAGE ... packet."""
        values = self.floats()
        if len(values) != 1:
            raise ValueError(f"{self.packet_id.name} carries {len(values)} floats")
        return values[0]

    def raw(self) -> bytes:
        """The packet before COBS: data, footer and CRC."""
        check_data(self.packet_id, self.data)
        if not 0 <= self.device_id <= 0xFF:
            raise ValueError(f"device ID {self.device_id} is not a byte")
        body = self.data + bytes((self.packet_id, self.device_id,
                                  len(self.data) + FOOTER_BYTES))
        return body + bytes((crc8(body),))

    def encode(self) -> bytes:
        """The packet as sent: COBS, then the 0x00 that ends it."""
        return bytes(cobs.encode(self.raw())) + b"\x00"


def check_data(packet_id: PacketId, data: bytes) -> None:
    """BadPacket("payload") unless ``data`` is what ``packet_id`` carries."""
    fmt = LAYOUT[packet_id]
    if fmt is None:
        if not 1 <= len(data) <= MAX_ID_LIST:
            raise BadPacket("payload", f"{packet_id.name} names {len(data)} packets "
                            f"(1 to {MAX_ID_LIST})")
    elif len(data) != struct.calcsize(fmt):
        raise BadPacket("payload", f"{packet_id.name} carries {len(data)} bytes, "
                        f"not {struct.calcsize(fmt)}")


def decode_frame(frame: bytes) -> Packet:
    """One frame (the bytes between two 0x00, neither included) as a packet; BadPacket
    with the reason ("cobs", "short", "length", "crc", "unknown", "payload") otherwise."""
    try:
        raw = bytes(cobs.decode(frame))
    except cobs.DecodeError as e:
        raise BadPacket("cobs", f"not COBS: {e}") from None
    if len(raw) < FOOTER_BYTES:
        raise BadPacket("short", f"{len(raw)} bytes, fewer than the footer's four")
    if len(raw) > MAX_RAW_BYTES:
        raise BadPacket("length", f"{len(raw)} bytes, more than {MAX_RAW_BYTES}")
    if raw[-2] != len(raw):
        raise BadPacket("length", f"says {raw[-2]} bytes, has {len(raw)}")
    if crc8(raw[:-1]) != raw[-1]:
        raise BadPacket("crc", f"CRC {raw[-1]:#04x}, computed {crc8(raw[:-1]):#04x}")
    try:
        packet_id = PacketId(raw[-4])
    except ValueError:
        raise BadPacket("unknown", f"packet ID {raw[-4]:#04x}") from None
    data = raw[:-4]
    check_data(packet_id, data)
    return Packet(packet_id, raw[-3], data)
