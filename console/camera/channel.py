"""The loop process's channel for camera frames: each new frame with the tick whose
snapshot first carried it, in shared memory of its own (the newest wins), read by the
camera's relay process (``console.camera.relay``), never by the UI."""

from __future__ import annotations

import dataclasses
from multiprocessing.connection import Connection
from typing import Any

from console.camera.frames import CameraFrame
from console.pipeline.controller import TickResult
from console.runtime.snapshot_channel import SLOT_BYTES, buffer_size

# A frame that fits the snapshot fits here, with its tick.
CAMERA_SLOT_BYTES = SLOT_BYTES + 64 * 1024


@dataclasses.dataclass(frozen=True)
class CameraPost:
    """A new camera frame, and the tick whose snapshot first carried it (the arm drawn
    over it is that tick's command)."""

    frame: CameraFrame
    tick: TickResult | None


@dataclasses.dataclass(frozen=True)
class CameraChannel:
    """Where a loop process posts each new camera frame (``CameraPost``): shared memory
    of ``camera_slot_size()`` bytes (the newest wins), and a pipe it writes a byte down for
    each, to wake the reader. The write never blocks: a reader that stopped reading costs
    the loop nothing."""

    slot: Any
    ready: Connection  # the pipe's writing end


def camera_slot_size() -> int:
    return buffer_size(CAMERA_SLOT_BYTES)
