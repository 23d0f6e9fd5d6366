"""The Reach protocol's codec: byte for byte against the protocol's worked packets and
check values, COBS at its edges, round trips, and against pybravo (an independent MIT
implementation) both ways."""

from __future__ import annotations

import struct

import pybravo.protocol as pybravo
import pytest
from hypothesis import given
from hypothesis import strategies as st

from console.reach import (
    ALPHA_5,
    BRAVO_7,
    BadPacket,
    Mode,
    Packet,
    PacketId,
    PacketReader,
    crc8,
    decode_frame,
    encode_all,
    hardware_faults,
)
from console.reach.packets import LAYOUT, MAX_RAW_BYTES
from console.reach.stream import MAX_FRAME_BYTES


def test_the_crc_matches_its_check_value_and_the_protocols_examples():
    assert crc8(b"123456789") == 0x7B
    assert crc8(bytes.fromhex("9EEF8340030108")) == 0xB8
    assert crc8(bytes.fromhex("01020304 01FF08")) == 0x5D
    assert crc8(bytes.fromhex("FF12AD2356")) == 0xF3


@pytest.mark.parametrize(("packet", "wire"), [
    # A request for the jaws' position.
    (Packet.of_bytes(PacketId.REQUEST, 0x01, PacketId.POSITION), "06 03 60 01 05 52 00"),
    # The protocol's own example: 4.123 as a POSITION to device 1.
    (Packet.of_floats(PacketId.POSITION, 0x01, 4.123), "09 9E EF 83 40 03 01 08 B8 00"),
    (Packet.of_bytes(PacketId.REQUEST, 0xFF, PacketId.POSITION), "06 03 60 FF 05 1B 00"),
    # Zeros in the data: COBS at work.
    (Packet.of_floats(PacketId.POSITION, 0x02, 0.0), "01 01 01 01 05 03 02 08 D7 00"),
    (Packet.of_bytes(PacketId.MODE, 0xFF, Mode.STANDBY), "01 05 01 FF 05 5B 00"),
    (Packet.of_bytes(PacketId.HEARTBEAT_FREQUENCY, 0xFF, 10), "06 0A 92 FF 05 CA 00"),
])
def test_packets_encode_and_decode_byte_for_byte(packet, wire):
    assert packet.encode() == bytes.fromhex(wire)
    assert decode_frame(bytes.fromhex(wire)[:-1]) == packet


def test_the_protocols_float_example_reads_as_4_123():
    packet = decode_frame(bytes.fromhex("09 9E EF 83 40 03 01 08 B8"))
    assert packet.packet_id is PacketId.POSITION and packet.device_id == 1
    assert packet.value() == pytest.approx(4.123, abs=1e-6)


def _frame(raw: bytes) -> bytes:
    from cobs import cobs
    return bytes(cobs.encode(raw))


def _raw(data: bytes, packet_id: int, device_id: int, length: int | None = None) -> bytes:
    body = data + bytes((packet_id, device_id, len(data) + 4 if length is None else length))
    return body + bytes((crc8(body),))


@pytest.mark.parametrize(("frame", "reason"), [
    (bytes.fromhex("09 9E EF 83 40 03 01 08 B9"), "crc"),  # the CRC one off
    (bytes.fromhex("09 9E EF 83 40 03 01 07 B8"), "length"),  # LENGTH one short
    (_frame(_raw(struct.pack("<f", 1.0), 0x03, 0x01, length=9)), "length"),
    (_frame(b"\x03\x01"), "short"),
    (b"\x05\x01", "cobs"),  # the code byte points past the frame's end
    (_frame(_raw(b"\x01", 0x44, 0x01)), "unknown"),
    (_frame(_raw(b"\x01\x02", 0x03, 0x01)), "payload"),  # a POSITION of two bytes
    (_frame(_raw(b"", 0x60, 0x01)), "payload"),  # a REQUEST naming nothing
    (_frame(_raw(bytes(range(1, 62)), 0x60, 0x01)), "length"),  # past 64 bytes
])
def test_a_bad_frame_is_refused_with_its_reason(frame, reason):
    with pytest.raises(BadPacket) as refused:
        decode_frame(frame)
    assert refused.value.reason == reason


def test_a_packet_the_console_would_send_wrongly_is_refused_before_the_wire():
    with pytest.raises(BadPacket, match="payload"):
        Packet(PacketId.POSITION, 1, b"\x00\x00").encode()
    with pytest.raises(ValueError, match="does not carry floats"):
        Packet.of_floats(PacketId.MODE, 1, 2.0)
    with pytest.raises(ValueError, match="not a byte"):
        Packet.of_floats(PacketId.POSITION, 256, 0.0).encode()


@st.composite
def packets(draw) -> Packet:
    packet_id = draw(st.sampled_from(list(PacketId)))
    fmt = LAYOUT[packet_id]
    if fmt is None:
        data = bytes(draw(st.lists(st.integers(0, 255), min_size=1, max_size=10)))
    else:
        data = draw(st.binary(min_size=struct.calcsize(fmt), max_size=struct.calcsize(fmt)))
    return Packet(packet_id, draw(st.integers(0, 255)), data)


@given(packets())
def test_every_packet_round_trips_and_its_frame_is_within_the_limits(packet):
    wire = packet.encode()
    assert wire.count(0) == 1 and wire.endswith(b"\x00")
    assert len(wire) == len(packet.data) + 4 + 2
    assert len(wire) - 1 <= MAX_FRAME_BYTES
    assert decode_frame(wire[:-1]) == packet


@given(st.lists(packets(), min_size=1, max_size=8), st.data())
def test_a_stream_cut_anywhere_gives_every_packet_once(sent, data):
    wire = encode_all(sent)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(wire)), max_size=6)))
    reader, got = PacketReader(), []
    for a, b in zip([0, *cuts], [*cuts, len(wire)], strict=True):
        got += reader.feed(wire[a:b])
    assert got == sent
    assert not reader.dropped


@given(packets(), st.integers(0, 100), st.integers(0, 7))
def test_a_corrupted_packet_in_a_stream_is_dropped_and_the_next_one_read(packet, at, bit):
    bad = bytearray(packet.encode()[:-1])
    bad[at % len(bad)] ^= 1 << bit
    good = Packet.of_floats(PacketId.POSITION, 2, 1.5)
    reader = PacketReader()
    got = reader.feed(bytes(bad) + b"\x00" + good.encode())
    # A flipped bit may make a zero (two frames) or, rarely, another valid packet: never
    # the packet it was, and the good one always comes through.
    assert got[-1] == good
    assert packet not in got[:-1]
    assert sum(reader.dropped.values()) >= (0 if len(got) > 1 else 1)


def test_line_noise_without_a_delimiter_is_dropped_once_and_the_reader_recovers():
    reader = PacketReader()
    assert reader.feed(b"\x55" * 500) == []
    good = Packet.of_floats(PacketId.POSITION, 3, -0.25)
    assert reader.feed(b"\x55" * 10 + b"\x00" + good.encode()) == [good]
    assert reader.dropped == {"overlong": 1}
    assert len(reader._frame) == 0


def test_empty_frames_between_packets_are_no_drops():
    good = Packet.of_floats(PacketId.VELOCITY, 4, 0.1)
    reader = PacketReader()
    assert reader.feed(b"\x00\x00" + good.encode() + b"\x00") == [good]
    assert not reader.dropped


def test_a_run_of_254_nonzero_bytes_is_longer_than_any_packet_and_dropped():
    # COBS's longest block (254 data bytes, code 0xFF) cannot be a packet of 64 bytes.
    reader = PacketReader()
    assert reader.feed(b"\xff" + bytes(range(1, 255)) + b"\x00") == []
    assert reader.dropped == {"overlong": 1}


def test_the_largest_packet_fits_the_limit():
    packet = Packet(PacketId.REQUEST, 1, bytes(range(1, 11)))
    assert len(packet.raw()) <= MAX_RAW_BYTES


def test_the_arms_devices_count_from_the_jaws():
    assert ALPHA_5.device_ids == (5, 4, 3, 2, 1)
    assert BRAVO_7.device_ids == (7, 6, 5, 4, 3, 2, 1)
    assert BRAVO_7.axis_of(1).joint == "axis_a" and BRAVO_7.axis_of(1).to_wire == 1000.0
    assert ALPHA_5.axis_of(0x0E) is None


def test_hardware_status_flags_are_said_in_words():
    assert hardware_faults(bytes(4)) == ()
    assert hardware_faults(bytes((0x20, 0x20, 0, 0x10))) == (
        "temperature high", "over current", "supply voltage low")
    assert hardware_faults(bytes((0x03, 0, 0, 0))) == ("encoder fault",)
    assert hardware_faults(bytes((0, 0, 0x01, 0))) == ("unknown fault flag C:0x01",)


# pybravo (MIT, on PyPI) as an independent implementation: its packets read by ours and
# ours by it, for the packets and devices it knows.
_THEIR_PACKETS = {p.value for p in pybravo.PacketID} & {p.value for p in PacketId}
_THEIR_DEVICES = sorted(d.value for d in pybravo.DeviceID)


@given(packets().filter(lambda p: p.packet_id in _THEIR_PACKETS),
       st.sampled_from(_THEIR_DEVICES))
def test_pybravo_reads_our_packets_and_we_read_its(packet, device_id):
    ours = Packet(packet.packet_id, device_id, packet.data)
    theirs = pybravo.Packet(pybravo.DeviceID(device_id), pybravo.PacketID(packet.packet_id),
                            packet.data)
    assert ours.encode() == theirs.encode()
    read = pybravo.Packet.decode(ours.encode())
    assert (read.packet_id.value, read.device_id.value, read.data) == \
        (packet.packet_id, device_id, packet.data)
    assert decode_frame(theirs.encode()[:-1]) == ours


def test_the_crc_is_right_from_many_threads_at_once():
    # A link's reader and writer checksum at once (a shared calculator once gave wrong
    # sums under that).
    import threading

    wrong: list[int] = []

    def hammer() -> None:
        for _ in range(3000):
            value = crc8(b"123456789")
            if value != 0x7B:
                wrong.append(value)

    threads = [threading.Thread(target=hammer) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not wrong
