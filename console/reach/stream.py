"""Packets out of a byte stream (serial) or datagrams (UDP, which may hold several).

Frames end at each 0x00. A frame that is not a packet is dropped and counted by its
reason (``errors.REASONS``); bytes past ``MAX_FRAME_BYTES`` without a 0x00 (a lost
delimiter, line noise) are dropped up to the next one, counted once as "overlong", so a
reader never holds more than a frame's worth.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from console.reach.errors import BadPacket
from console.reach.packets import MAX_RAW_BYTES, Packet, decode_frame

# The longest frame COBS makes of the longest raw packet (one overhead byte per 254).
MAX_FRAME_BYTES = MAX_RAW_BYTES + 1


@dataclass
class PacketReader:
    """Feed it bytes as they come; it returns the packets completed by them."""

    dropped: Counter[str] = field(default_factory=Counter)
    last_drop: BadPacket | None = None
    _frame: bytearray = field(default_factory=bytearray)
    _skipping: bool = False

    def feed(self, chunk: bytes) -> list[Packet]:
        packets: list[Packet] = []
        start = 0
        while start <= len(chunk):
            end = chunk.find(b"\x00", start)
            piece = chunk[start:] if end < 0 else chunk[start:end]
            if not self._skipping:
                self._frame += piece
                if len(self._frame) > MAX_FRAME_BYTES:
                    self._drop(BadPacket("overlong", f"no 0x00 in {len(self._frame)} bytes"))
                    self._frame.clear()
                    self._skipping = True
            if end < 0:
                break
            if self._skipping:
                self._skipping = False
            elif self._frame:  # consecutive 0x00 are empty frames: nothing to decode
                try:
                    packets.append(decode_frame(bytes(self._frame)))
                except BadPacket as e:
                    self._drop(e)
            self._frame.clear()
            start = end + 1
        return packets

    def _drop(self, why: BadPacket) -> None:
        self.dropped[why.reason] += 1
        self.last_drop = why


def encode_all(packets: list[Packet]) -> bytes:
    """Packets one after another, as one datagram or one write."""
    return b"".join(p.encode() for p in packets)
