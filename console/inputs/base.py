"""The input-source interface the control thread polls."""

from __future__ import annotations

import threading
from collections import deque
from typing import Protocol


class InputSource(Protocol):
    def poll(self, now_s: float) -> list[str]:
        """Frames that became available up to ``now_s`` (seconds since the run began)."""

    @property
    def finished(self) -> bool:
        """True once a finite source has delivered its last frame."""

    def close(self) -> None: ...


class FrameQueue:
    """Frames a live source's own thread receives, waiting for the control thread's poll.

    Bounded: when the loop stalls the oldest frames go first (the newest hand is what
    matters), and how many went is counted."""

    def __init__(self, max_frames: int) -> None:
        self._frames: deque[str] = deque(maxlen=max_frames)
        self._lock = threading.Lock()
        self.dropped = 0

    def push(self, frame: str) -> None:
        with self._lock:
            if len(self._frames) == self._frames.maxlen:
                self.dropped += 1
            self._frames.append(frame)

    def drain(self) -> list[str]:
        with self._lock:
            out = list(self._frames)
            self._frames.clear()
        return out
