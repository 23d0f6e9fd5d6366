"""Drive the console in a real headless browser: Debian's Chromium through Playwright.

Also records the WebSocket frames the page receives from the server, decoded, so a
benchmark or test can tell what reached the browser and when.
"""

from __future__ import annotations

import shutil
import time
from typing import Any

import msgspec
import zstandard

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-background-networking",
                 "--disable-component-update", "--no-first-run", "--disable-sync"]


class WsRecorder:
    """Every binary frame the page receives from the server, with the time (this
    process's ``time.perf_counter``) it was relayed here.

    viser's client talks over a WebSocket inside a Web Worker, out of reach of page
    scripts; Playwright sees it at the network level. The relay from the browser to this
    process adds its own delay, so times measured with it are upper bounds.
    """

    def __init__(self, page: Any) -> None:
        self.frames: list[tuple[float, bytes]] = []
        page.on("websocket", self._on_ws)

    def _on_ws(self, ws: Any) -> None:
        ws.on("framereceived", self._on_frame)

    def _on_frame(self, payload: Any) -> None:
        if isinstance(payload, bytes | bytearray):
            self.frames.append((time.perf_counter(), bytes(payload)))

    def take(self) -> list[tuple[float, list[dict[str, Any]]]]:
        out = []
        frames, self.frames = self.frames, []
        for t, data in frames:
            try:
                out.append((t, decode_frame(data)))
            except Exception:  # not a scene frame in viser's format: skip it
                continue
        return out


def chromium_path() -> str:
    path = shutil.which("chromium") or CHROMIUM
    return path


def launch(playwright: Any) -> Any:
    return playwright.chromium.launch(executable_path=chromium_path(), headless=True,
                                      args=CHROMIUM_ARGS)


def decode_frame(data: bytes) -> list[dict[str, Any]]:
    """The messages of one viser WebSocket frame (zstd-compressed msgpack)."""
    raw_len = int.from_bytes(data[0:8], "little")
    comp_len = int.from_bytes(data[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[16:16 + comp_len],
                                                    max_output_size=raw_len)
    payload = msgspec.msgpack.decode(inner)
    return list(payload.get("messages", ()))
