"""The vehicle's camera: JPEG frames, as ROS 2 ``sensor_msgs/msg/CompressedImage``.

A frame is checked whole before anyone sees it: a JPEG (its start and end markers, then
decoded in full, so a truncated or corrupt one is never shown half), of a size a console
can carry (``MAX_JPEG_BYTES``, ``MAX_SIDE``), with a format string that says JPEG. What
fails is counted by reason and dropped. Checking runs where the frame arrives (Zenoh's
thread, or the renderer's), never on the control thread.
"""

from __future__ import annotations

import io
import math
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image

from console.ros.types import from_cdr, msg_type, to_cdr

COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_KEY = "camera/image/compressed"
MAX_JPEG_BYTES = 150_000  # a snapshot (a 256 kB slot) carries the frame: 320x240 is ~6 kB
MAX_SIDE = 1920


class BadImage(ValueError):
    """A frame that is not a usable JPEG (the reason is the message)."""


@dataclass(frozen=True)
class CameraFrame:
    jpeg: bytes
    width: int
    height: int
    stamp_s: float  # wall time the image was taken (the message's header stamp)
    seq: int  # counts frames accepted, from 1
    received_s: float = 0.0  # wall time it was accepted here (0: not known, a recording's)


def encode_jpeg(rgb: np.ndarray, quality: int = 80) -> bytes:
    out = io.BytesIO()
    Image.fromarray(rgb).save(out, format="JPEG", quality=quality)
    return out.getvalue()


def check_jpeg(data: bytes) -> tuple[int, int]:
    """(width, height) of a whole, decodable JPEG; BadImage otherwise."""
    if len(data) > MAX_JPEG_BYTES:
        raise BadImage(f"image of {len(data)} bytes (at most {MAX_JPEG_BYTES})")
    if not (data.startswith(b"\xff\xd8") and data.rstrip(b"\x00").endswith(b"\xff\xd9")):
        raise BadImage("not a whole JPEG (truncated, or another format)")
    try:
        with Image.open(io.BytesIO(data)) as im:
            if im.format != "JPEG":
                raise BadImage(f"a {im.format} image, not JPEG")
            width, height = im.size
            if width > MAX_SIDE or height > MAX_SIDE or width < 1 or height < 1:
                raise BadImage(f"image of {width}x{height} (at most {MAX_SIDE} a side)")
            im.load()  # decode it all: a corrupt middle fails here, not on screen
    except BadImage:
        raise
    except Exception as exc:  # Pillow raises several types on broken data
        raise BadImage(f"JPEG does not decode ({type(exc).__name__})") from exc
    return width, height


def compressed_image_cdr(jpeg: bytes, stamp_s: float, frame_id: str = "camera") -> bytes:
    sec = math.floor(stamp_s)
    msg = msg_type(COMPRESSED_IMAGE)(
        header=msg_type("std_msgs/msg/Header")(stamp=msg_type("builtin_interfaces/msg/Time")(
            sec=sec, nanosec=min(int((stamp_s - sec) * 1e9), 999_999_999)), frame_id=frame_id),
        format="jpeg", data=np.frombuffer(jpeg, dtype=np.uint8))
    return to_cdr(msg, COMPRESSED_IMAGE)


def decode_compressed_image(payload: bytes) -> tuple[float, bytes]:
    """(stamp, JPEG bytes) of a CompressedImage whose format says JPEG (``jpeg``, or
    image_transport's ``bgr8; jpeg compressed bgr8``); BadImage otherwise. The JPEG itself
    is not checked here (``check_jpeg``)."""
    if len(payload) > MAX_JPEG_BYTES + 4096:
        raise BadImage(f"message of {len(payload)} bytes (at most {MAX_JPEG_BYTES} of image)")
    try:
        msg: Any = from_cdr(payload, COMPRESSED_IMAGE)  # rosbags: untyped
    except Exception as exc:  # rosbags raises several types on truncated or foreign data
        raise BadImage(f"not a CDR CompressedImage ({type(exc).__name__})") from exc
    fmt = str(msg.format).lower()
    if "jpeg" not in fmt and "jpg" not in fmt:
        raise BadImage(f"format {str(msg.format)[:40]!r}, not JPEG")
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, bytes(msg.data)


class CameraStream:
    """The newest accepted frame and the counts: written from any thread, read by the loop
    (a reference, no copy)."""

    def __init__(self, on_frame: Any = None) -> None:
        self._lock = threading.Lock()
        self._on_frame = on_frame  # called with each accepted frame, on the offering thread
        self._latest: CameraFrame | None = None
        self.accepted = 0
        self.dropped: Counter[str] = Counter()

    def offer(self, jpeg: bytes, stamp_s: float) -> bool:
        """Check ``jpeg`` and keep it as the newest frame; False (counted) if refused."""
        try:
            width, height = check_jpeg(jpeg)
        except BadImage as exc:
            self.refuse(str(exc))
            return False
        with self._lock:
            self.accepted += 1
            frame = self._latest = CameraFrame(jpeg, width, height, stamp_s, self.accepted,
                                               time.time())
        if self._on_frame is not None:
            self._on_frame(frame)
        return True

    def refuse(self, reason: str) -> None:
        with self._lock:
            self.dropped[reason] += 1

    def latest(self) -> CameraFrame | None:
        return self._latest

    def describe(self) -> str:
        with self._lock:
            frame, bad = self._latest, sum(self.dropped.values())
            last = max(self.dropped, key=self.dropped.__getitem__) if bad else ""
        if frame is None:
            said = "camera: no frames yet"
        else:
            age = time.time() - frame.stamp_s
            said = (f"camera: {self.accepted} frames, {frame.width}x{frame.height}, last "
                    f"{age * 1e3:.0f} ms old")
        return said + (f", {bad} dropped (most: {last})" if bad else "")
