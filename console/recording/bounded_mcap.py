"""Read an MCAP file record by record with every size bounded, whatever the file claims.

A recording comes from anywhere (a colleague's, a download), and MCAP's own readers trust
it: a chunk's zstd frame that says it holds 5 GiB is given 5 GiB (``zstandard.decompress``
sizes its output from the frame's header), an lz4 chunk inflates with no bound at all, and
a record that claims 200 GiB is read as one. Here:

- every record is at most ``MAX_RECORD_BYTES`` as written in the file (a console writes
  chunks of about 1 MiB);
- a chunk may claim at most ``MAX_CHUNK_BYTES`` uncompressed, and is inflated with a
  streaming decompressor that stops at what it claimed: one that inflates past its claim
  is refused, never held in memory beyond it;
- a whole file may inflate to at most ``MAX_FILE_INFLATED_BYTES``.

A refusal is an ``McapRefused`` naming the file, the record (its kind and byte offset)
and the reason. A file that ends mid-record (a console killed while recording) reads up
to its last whole record, and says so (``cut``).
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema

MAGIC = b"\x89MCAP0\r\n"
MAX_RECORD_BYTES = 256 << 20
MAX_CHUNK_BYTES = 64 << 20
MAX_FILE_INFLATED_BYTES = 2 << 30
_RECORD_HEAD = struct.Struct("<BQ")
_NAMES = {int(v): k.lower() for k, v in vars(Opcode).items() if isinstance(v, int)}


class McapRefused(McapError):
    """A file, or a record in it, that is not read: it says which, where and why."""


@dataclass(frozen=True)
class Record:
    """A record the console reads (a schema, a channel, a message or metadata), and
    where it was: its byte offset in the file (the chunk's, for one inside a chunk)."""

    record: Schema | Channel | Message | Metadata
    offset: int


@dataclass
class RecordStream:
    """The records of one file, read lazily (``records()``); ``cut`` once the file was
    found to end before its footer."""

    path: Path
    cut: bool = False
    inflated_bytes: int = 0

    def refuse(self, what: str, offset: int, reason: str) -> McapRefused:
        return McapRefused(f"{self.path}: {what} at byte {offset}: {reason}")

    def records(self) -> Iterator[Record]:
        with self.path.open("rb") as fh:
            magic = fh.read(len(MAGIC))
            if magic != MAGIC:
                raise McapRefused(f"{self.path}: not a readable MCAP recording (it does not "
                                  "start with MCAP's magic bytes)")
            yield from self._file_records(fh)

    def _file_records(self, fh: BinaryIO) -> Iterator[Record]:
        while True:
            offset = fh.tell()
            head = fh.read(_RECORD_HEAD.size)
            if len(head) < _RECORD_HEAD.size:
                self.cut = True  # no footer: the writer was stopped mid-file
                return
            opcode, length = _RECORD_HEAD.unpack(head)
            kind = _NAMES.get(opcode, f"record 0x{opcode:02x}")
            if opcode == Opcode.FOOTER:
                return
            if length > MAX_RECORD_BYTES:
                raise self.refuse(kind, offset, f"it claims {length} bytes, more than the "
                                  f"{MAX_RECORD_BYTES} a record may have here")
            if opcode not in (Opcode.CHUNK, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE,
                              Opcode.METADATA):
                fh.seek(length, io.SEEK_CUR)  # indexes, statistics, attachments: not needed
                continue
            body = fh.read(length)
            if len(body) < length:
                self.cut = True
                return
            if opcode == Opcode.CHUNK:
                yield from self._chunk_records(body, offset)
            else:
                record = self._parse(opcode, body, kind, offset)
                if record is not None:
                    yield Record(record, offset)

    def _parse(self, opcode: int, body: bytes, kind: str,
               offset: int) -> Schema | Channel | Message | Metadata | None:
        stream = ReadDataStream(io.BytesIO(body))
        try:
            if opcode == Opcode.SCHEMA:
                schema: Schema = Schema.read(stream)
                return schema
            if opcode == Opcode.CHANNEL:
                channel: Channel = Channel.read(stream)
                return channel
            if opcode == Opcode.MESSAGE:
                message: Message = Message.read(stream, len(body))
                return message
            if opcode == Opcode.METADATA:
                metadata: Metadata = Metadata.read(stream)
                return metadata
        except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
            raise self.refuse(kind, offset, f"unreadable ({type(exc).__name__}: {exc})") \
                from None
        return None

    def _chunk_records(self, body: bytes, offset: int) -> Iterator[Record]:
        try:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
        except (McapError, struct.error, UnicodeDecodeError, ValueError) as exc:
            raise self.refuse("chunk", offset, f"unreadable ({type(exc).__name__}: {exc})") \
                from None
        claimed = chunk.uncompressed_size
        if claimed > MAX_CHUNK_BYTES:
            raise self.refuse("chunk", offset, f"it claims {claimed} bytes uncompressed, "
                              f"more than the {MAX_CHUNK_BYTES} a chunk may have here")
        if self.inflated_bytes + claimed > MAX_FILE_INFLATED_BYTES:
            raise self.refuse("chunk", offset, "the file inflates past "
                              f"{MAX_FILE_INFLATED_BYTES} bytes, more than a recording "
                              "may have here")
        data = self._inflate(chunk, claimed, offset)
        self.inflated_bytes += len(data)
        inner = io.BytesIO(data)
        while True:
            head = inner.read(_RECORD_HEAD.size)
            if len(head) < _RECORD_HEAD.size:
                return
            opcode, length = _RECORD_HEAD.unpack(head)
            if length > len(data):
                raise self.refuse("chunk", offset, f"a record in it claims {length} bytes, "
                                  f"more than the chunk holds ({len(data)})")
            part = inner.read(length)
            if len(part) < length:
                raise self.refuse("chunk", offset, "a record in it runs past its end")
            if opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                record = self._parse(opcode, part, f"{_NAMES[opcode]} in the chunk", offset)
                if record is not None:
                    yield Record(record, offset)

    def _inflate(self, chunk: Chunk, claimed: int, offset: int) -> bytes:
        """The chunk's records, inflated no further than it claimed (+1 byte, to tell)."""
        try:
            if chunk.compression == "zstd":
                import zstandard

                reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data))
                data = _read_at_most(reader, claimed + 1)
            elif chunk.compression == "lz4":
                import lz4.frame

                data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data,
                                                                   max_length=claimed + 1)
            elif chunk.compression == "":
                data = chunk.data
            else:
                raise self.refuse("chunk", offset, f"compression {chunk.compression!r} is "
                                  "not one MCAP defines")
        except McapRefused:
            raise
        except Exception as exc:  # the decompressors' own errors, whatever their types
            raise self.refuse("chunk", offset, f"it does not decompress ({exc})") from None
        if len(data) > claimed:
            raise self.refuse("chunk", offset, f"it inflates past the {claimed} bytes it "
                              "claims")
        return data


def _read_at_most(reader: BinaryIO, limit: int) -> bytes:
    out = bytearray()
    while len(out) < limit:
        piece = reader.read(min(1 << 20, limit - len(out)))
        if not piece:
            break
        out += piece
    return bytes(out)
