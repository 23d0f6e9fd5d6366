"""Recordings from anywhere: decompression bombs and lying sizes are refused by name, with
memory bounded; damaged messages are dropped and counted, the rest read."""

from __future__ import annotations

import io
import json
import resource
import struct

import lz4.frame
import numpy as np
import pinocchio as pin
import pytest
import zstandard

from console.links.base import JointState
from console.recording.bounded_mcap import MAX_CHUNK_BYTES, McapRefused, RecordStream
from console.recording.mcap_recorder import McapRecorder, read_messages
from console.recording.recorded_run import RecordedRun

MAGIC = b"\x89MCAP0\r\n"


def _record(opcode: int, body: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(body)) + body


def _string(text: str) -> bytes:
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def _chunk(data: bytes, compression: str, claimed: int) -> bytes:
    body = struct.pack("<QQQI", 0, 1, claimed, 0) + _string(compression) \
        + struct.pack("<Q", len(data)) + data
    return _record(0x06, body)


def _header() -> bytes:
    return MAGIC + _record(0x01, _string("") + _string("bomb"))


def _zstd_bomb(inflated: int) -> bytes:
    """A zstd frame of ``inflated`` zero bytes (its header says so), a few kB long."""
    out = io.BytesIO()
    with zstandard.ZstdCompressor(level=3).stream_writer(out, closefd=False,
                                                         size=inflated) as w:
        block = bytes(1 << 24)
        for _ in range(inflated // len(block)):
            w.write(block)
    return out.getvalue()


def _lz4_bomb(inflated: int) -> bytes:
    """An lz4 frame of ``inflated`` zero bytes, made a block at a time."""
    compressor = lz4.frame.LZ4FrameCompressor(compression_level=1)
    parts = [compressor.begin()]
    block = bytes(1 << 24)
    for _ in range(inflated // len(block)):
        parts.append(compressor.compress(block))
    parts.append(compressor.flush())
    return b"".join(parts)


def _peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_a_chunk_that_inflates_past_its_claim_is_refused_within_its_claim(tmp_path,
                                                                          compression):
    inflated = 1 << 30  # 1 GiB of zeros in a few kB
    data = _zstd_bomb(inflated) if compression == "zstd" else _lz4_bomb(inflated)
    assert len(data) < 8 << 20
    path = tmp_path / "bomb.mcap"
    path.write_bytes(_header() + _chunk(data, compression, claimed=4096))
    before = _peak_rss_mib()
    with pytest.raises(McapRefused) as refused:
        read_messages(path)
    said = str(refused.value)
    assert str(path) in said and "chunk at byte 29" in said and "inflates past" in said
    # Nothing near the bomb's size was held (the claim bounds what is inflated).
    assert _peak_rss_mib() - before < 200


def test_a_chunk_that_claims_more_than_a_chunk_may_hold_is_refused_unread(tmp_path):
    path = tmp_path / "claims.mcap"
    path.write_bytes(_header() + _chunk(b"\x00" * 64, "zstd", claimed=200 << 30))
    with pytest.raises(McapRefused, match=rf"{path}: chunk at byte 29: it claims "
                                          rf"{200 << 30} bytes uncompressed"):
        read_messages(path)
    with pytest.raises(ValueError, match="claims"):
        RecordedRun.load(path)  # the viewer's reason names the file and the record


def test_a_record_that_claims_more_than_the_limit_is_refused(tmp_path):
    path = tmp_path / "huge.mcap"
    path.write_bytes(_header() + struct.pack("<BQ", 0x05, 1 << 40) + b"\x00" * 32)
    with pytest.raises(McapRefused, match="message at byte 29: it claims"):
        read_messages(path)


def test_not_an_mcap_file_is_said_so(tmp_path):
    path = tmp_path / "no.mcap"
    path.write_bytes(b"hello")
    with pytest.raises(McapRefused, match="not a readable MCAP recording"):
        read_messages(path)


def test_the_limit_fits_a_console_recording(tmp_path):
    """The console's own recordings (chunks of about a megabyte) read whole."""
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, "base_link")
    names = ("j1", "j2")
    for k in range(2000):
        rec.joint_command(JointState(k * 0.01, names, np.array([k * 1e-3, 0.0]), np.zeros(2)))
        rec.ee_pose(pin.SE3.Identity(), k * 0.01)
        rec.state("running", "Running", k * 0.01)
    rec.close()
    read = read_messages(path)
    assert not read.cut and not read.dropped
    assert sum(1 for m in read.messages if m[0] == "/joint_commands") == 2000
    assert 8 * path.stat().st_size < MAX_CHUNK_BYTES


def test_deep_json_in_a_recording_is_dropped_counted_and_the_rest_plays(tmp_path):
    path = tmp_path / "deep.mcap"
    rec = McapRecorder(path, "base_link")
    names = ("j1",)
    for k in range(50):
        rec.joint_command(JointState(k * 0.01, names, np.array([0.01 * k]), np.zeros(1)))
    rec.state("running", "Running", 0.0)
    rec.event("deep", {"x": json.loads("[" * 500 + "]" * 500)}, 0.1)  # fine, shallow-ish
    rec._queue.put(("/console/state", "string", "[" * 100_000 + "]" * 100_000, 0.2))
    rec._queue.put(("/console/events", "string", '{"a":' * 50_000 + "1" + "}" * 50_000,
                    0.3))
    rec.state("paused", "Paused", 0.4)
    rec.close()
    run = RecordedRun.load(path)
    assert run.dropped == {"/console/state": 1, "/console/events": 1}
    assert "2 unreadable messages dropped" in run.dropped_said
    assert [s for s, _ in run.states.values] == ["running", "paused"]
    assert len(run.commands) == 50


def test_a_cut_file_reads_up_to_its_last_whole_record(tmp_path):
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, "base_link")
    for k in range(200):
        rec.joint_command(JointState(k * 0.01, ("j1",), np.array([0.0]), np.zeros(1)))
    rec.close()
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    stream = RecordStream(cut)
    list(stream.records())
    assert stream.cut
