"""Snapshots from the loop process to the UI: shared memory, the newest wins.

The loop writes every tick's snapshot and never waits; the UI reads whenever it draws and
never blocks the writer. Two slots and a sequence number (a seqlock):

    writer, snapshot n:  slot = n mod 2;  slot.seq <- 0;  slot.data <- bytes;
                         slot.seq <- n;   header <- (n, now)
    reader:              n <- header.seq;  a <- slot(n).seq;  copy slot(n).data;
                         b <- slot(n).seq;  keep the copy only if a == b == n

A slot being rewritten while the reader copies it has changed its ``seq`` (to 0, then to
n + 2), so a torn copy is never used; the reader tries again. Snapshots are pickled; the
UI process is the loop's own parent, the only one that can map this memory.

The header also holds when the newest snapshot was written (``time.perf_counter``, the
machine's monotonic clock, the same in every process): a reader judges the writer's
health by the writer's own clock, so a reader that was itself stalled (stopped, swapped
out) never takes its own stall for the writer's.
"""

from __future__ import annotations

import pickle
import struct
import time
from typing import Any

HEADER = struct.Struct("<Qd")  # seq, when it was written (perf_counter s)
SLOT_HEADER = struct.Struct("<QI")  # seq, length
SLOT_BYTES = 256 * 1024
READ_TRIES = 5


class SnapshotTooLarge(ValueError):
    pass


def buffer_size(slot_bytes: int = SLOT_BYTES) -> int:
    return HEADER.size + 2 * (SLOT_HEADER.size + slot_bytes)


def _slot_offset(seq: int, slot_bytes: int) -> int:
    return HEADER.size + (seq % 2) * (SLOT_HEADER.size + slot_bytes)


class SnapshotWriter:
    """The loop's side. ``buffer``: a writable buffer of ``buffer_size()`` bytes."""

    def __init__(self, buffer: Any, slot_bytes: int = SLOT_BYTES) -> None:
        self._mem = memoryview(buffer).cast("B")
        if len(self._mem) < buffer_size(slot_bytes):
            raise ValueError("the snapshot buffer is too small")
        self._slot_bytes = slot_bytes
        self.seq: int = HEADER.unpack_from(self._mem, 0)[0]

    def publish(self, snapshot: object) -> None:
        data = pickle.dumps(snapshot, protocol=pickle.HIGHEST_PROTOCOL)
        if len(data) > self._slot_bytes:
            raise SnapshotTooLarge(f"a snapshot of {len(data)} bytes does not fit its "
                                   f"{self._slot_bytes}-byte slot")
        seq = self.seq + 1
        off = _slot_offset(seq, self._slot_bytes)
        SLOT_HEADER.pack_into(self._mem, off, 0, 0)  # being written
        start = off + SLOT_HEADER.size
        self._mem[start:start + len(data)] = data
        SLOT_HEADER.pack_into(self._mem, off, seq, len(data))
        HEADER.pack_into(self._mem, 0, seq, time.perf_counter())
        self.seq = seq


class SnapshotReader:
    """The UI's side: ``read()`` gives the newest snapshot (None before the first)."""

    def __init__(self, buffer: Any, slot_bytes: int = SLOT_BYTES) -> None:
        self._mem = memoryview(buffer).cast("B")
        self._slot_bytes = slot_bytes
        self._seq = 0
        self._value: object | None = None

    @property
    def seq(self) -> int:
        """The newest snapshot's number (it counts ticks)."""
        seq: int = HEADER.unpack_from(self._mem, 0)[0]
        return seq

    @property
    def published_perf(self) -> float:
        """When the newest snapshot was written (perf_counter s), 0.0 before the first:
        the writer's heartbeat, on its own clock."""
        # Read until two readings agree: one taken while the writer stores it is not used.
        at: float = HEADER.unpack_from(self._mem, 0)[1]
        for _ in range(READ_TRIES):
            again: float = HEADER.unpack_from(self._mem, 0)[1]
            if again == at:
                break
            at = again
        return at

    def read(self) -> object | None:
        for _ in range(READ_TRIES):
            seq = HEADER.unpack_from(self._mem, 0)[0]
            if seq == 0 or seq == self._seq:
                return self._value
            off = _slot_offset(seq, self._slot_bytes)
            before, length = SLOT_HEADER.unpack_from(self._mem, off)
            if before != seq or length > self._slot_bytes:
                continue
            start = off + SLOT_HEADER.size
            data = bytes(self._mem[start:start + length])
            after, _ = SLOT_HEADER.unpack_from(self._mem, off)
            if after != seq:
                continue  # rewritten while we copied it
            self._value = pickle.loads(data)
            self._seq = seq
            return self._value
        return self._value  # the writer kept overtaking us: the last whole one
