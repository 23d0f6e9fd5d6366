"""The input-source interface the control thread polls."""

from __future__ import annotations

from typing import Protocol


class InputSource(Protocol):
    def poll(self, now_s: float) -> list[str]:
        """Frames that became available up to ``now_s`` (seconds since the run began)."""

    @property
    def finished(self) -> bool:
        """True once a finite source has delivered its last frame."""

    def close(self) -> None: ...
