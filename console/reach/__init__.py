"""Reach Robotics' packet protocol (the Alpha 5's and Bravo 7's serial and UDP links):
pure codec, no sockets or threads; the link (``console.links``) carries its bytes.

- ``packets``: one packet's IDs, bytes and CRC (``Packet``, ``PacketId``, ``Mode``).
- ``stream``: packets out of a byte stream or datagram (``PacketReader``), drops counted.
- ``devices``: which device moves which joint (``ALPHA_5``, ``BRAVO_7``) and the fault
  flags in words (``hardware_faults``).
- ``errors``: ``BadPacket`` and the reasons a frame is dropped.
"""

from console.reach.devices import ALPHA_5, ARMS, BRAVO_7, Axis, ReachArm, hardware_faults
from console.reach.errors import REASONS, BadPacket
from console.reach.packets import BROADCAST, Mode, Packet, PacketId, crc8, decode_frame
from console.reach.stream import PacketReader, encode_all

__all__ = [
    "ALPHA_5", "ARMS", "BRAVO_7", "BROADCAST", "REASONS", "Axis", "BadPacket", "Mode",
    "Packet", "PacketId", "PacketReader", "ReachArm", "crc8", "decode_frame", "encode_all",
    "hardware_faults",
]
