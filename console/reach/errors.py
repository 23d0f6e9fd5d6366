"""The Reach protocol's own exceptions."""

from __future__ import annotations

# Why a frame was dropped; the link counts drops under these names.
REASONS = ("cobs", "short", "length", "crc", "unknown", "payload", "overlong")


class BadPacket(ValueError):
    """A frame that is not a packet the console takes: ``reason`` is one of ``REASONS``,
    ``detail`` says what was wrong."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail
