"""A viser tab spoken from Python, without a browser: for benchmarks and for the tests
that try what a script (or an attacker) could send a console.

It speaks viser's wire format: msgpack messages to the server, zstd-compressed msgpack
frames back (``browser.decode_frame``). It keeps the GUI elements and commands the server
announces, by label, so ``click("Sign in")`` sends what a click in a real tab sends.

A signed-in tab's page runs the console's watch script (``web_assets/watch.js``); this
client does what it does (``watch=True``, the default): reads the tab's socket and key
from the script it is sent, and reports on that socket, ten times a second, the stamp of
the snapshot it was last sent (``data-console-shown``), as the page reports what it shows.
"""

from __future__ import annotations

import contextlib
import json
import re
import socket
import threading
import time
from typing import Any
from urllib.parse import urlsplit

import msgspec
import viser
import viser._messages as vm
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect
from websockets.typing import Subprotocol

from console.bench.browser import decode_frame
from console.ui.tabs import shown_time


def encode(message: vm.Message) -> bytes:
    return msgspec.msgpack.encode(message.as_serializable_dict())


WATCH_CONFIG = re.compile(r"const CONFIG = (\{.*?\});")
WATCH_EVERY_S = 0.1


class WatchWire:
    """What a tab's watch script does (``web_assets/watch.js``), from Python: its socket
    to the loop, its reports of what the tab shows (``shown()`` gives the stamp), and the
    emergency stop sent there."""

    def __init__(self, url: str, key: str, origin: str | None,
                 shown: Any, timeout_s: float = 10.0) -> None:
        self.url, self.key = url, key
        self._origin = origin
        self._shown = shown
        self.timeout_s = timeout_s
        self.loop: dict[str, Any] = {}  # the loop's newest word on the socket
        self.reports = 0
        self.refused = False  # closed with the dead-key code: it stops, as the page does
        self.paused = threading.Event()  # a tab that stops painting: no reports
        self._stop = threading.Event()
        self._ws: ClientConnection | None = None
        self._send_lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        backoff = 0.2
        while not self._stop.is_set() and not self.refused:
            try:
                ws = connect(f"{self.url}?key={self.key}", origin=self._origin,  # type: ignore[arg-type]
                             open_timeout=self.timeout_s, compression=None)
            except Exception:
                self._stop.wait(backoff)
                backoff = min(backoff * 2, 2.0)
                continue
            backoff = 0.2
            self._ws = ws
            reader = threading.Thread(target=self._read, args=(ws,), daemon=True)
            reader.start()
            try:
                while not self._stop.is_set() and reader.is_alive():
                    stamp = self._shown()
                    if stamp is not None and not self.paused.is_set():
                        with self._send_lock:
                            ws.send(json.dumps({"shown": stamp}))
                        self.reports += 1
                    self._stop.wait(WATCH_EVERY_S)
            except ConnectionClosed:
                pass
            finally:
                self._ws = None
                ws.close()
                reader.join(timeout=2)

    def _read(self, ws: ClientConnection) -> None:
        try:
            for data in ws:
                if isinstance(data, str):
                    with contextlib.suppress(ValueError):
                        self.loop = json.loads(data)
        except ConnectionClosed:
            pass
        if ws.close_code == 4001:  # the tab is gone, or its key never was one
            self.refused = True

    def estop(self) -> bool:
        """Send the emergency stop on the watch socket (False when it is not open)."""
        ws = self._ws
        if ws is None:
            return False
        try:
            with self._send_lock:
                ws.send(json.dumps({"estop": True}))
        except ConnectionClosed:
            return False
        return True

    def connected(self) -> bool:
        return self._ws is not None

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=3)


class ViserWire:
    """One connection to a viser server. ``origin``: the page it claims to be from
    ("auto": the server's own; None: none at all). ``source_address``: the local address
    to connect from (127.0.0.2, say: another machine, as far as the server can tell);
    ``headers``: more handshake headers (a browser's cookie, say)."""

    def __init__(self, url: str, origin: str | None = "auto", timeout_s: float = 10.0,
                 hello: bool = True, source_address: str | None = None,
                 headers: dict[str, str] | None = None, watch: bool = True) -> None:
        parts = urlsplit(url)
        if origin == "auto":
            origin = f"http://{parts.netloc}"
        self.origin = origin
        self._watch_on = watch
        self.watch: WatchWire | None = None  # the watch script's part, once it is sent
        ws_url = f"ws://{parts.netloc}/"
        sock = None
        if source_address is not None:
            sock = socket.create_connection((parts.hostname, parts.port), timeout=timeout_s,
                                            source_address=(source_address, 0))
        self.ws: ClientConnection = connect(
            ws_url, origin=origin, sock=sock,  # type: ignore[arg-type]
            additional_headers=headers,
            subprotocols=[Subprotocol(f"viser-v{viser.__version__}")],
            open_timeout=timeout_s, max_size=None, compression=None)
        self.timeout_s = timeout_s
        self._lock = threading.Lock()
        self.gui: dict[str, dict[str, Any]] = {}  # uuid -> {"type", "props"}
        self.commands: dict[str, dict[str, Any]] = {}  # uuid -> props
        self.theme: dict[str, Any] = {}  # the newest ThemeConfigurationMessage
        self.received = 0
        self.last: dict[str, dict[str, Any]] = {}  # the newest message of each type
        self.closed = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if hello:
            self.hello()

    def _read(self) -> None:
        try:
            for data in self.ws:
                if not isinstance(data, bytes):
                    continue
                try:
                    messages = decode_frame(data)
                except Exception:
                    continue
                with self._lock:
                    self.received += 1
                    for m in messages:
                        self._note(m)
        except ConnectionClosed:
            pass
        finally:
            self.closed.set()

    def _note(self, m: dict[str, Any]) -> None:
        kind = m.get("type", "")
        self.last[kind] = m
        if kind == "GuiRemoveMessage":
            self.gui.pop(m.get("uuid", ""), None)
        elif kind == "GuiUpdateMessage" and m.get("uuid") in self.gui:
            props = self.gui[m["uuid"]]["props"]
            props.update(m.get("updates", {}))
        elif kind == "RegisterCommandMessage":
            self.commands[m["uuid"]] = dict(m.get("props") or {})
        elif kind == "RemoveCommandMessage":
            self.commands.pop(m.get("uuid", ""), None)
        elif kind == "ThemeConfigurationMessage":
            self.theme = m
        elif kind == "ResetGuiMessage":
            self.gui.clear()
        elif kind == "RunJavascriptMessage" and self._watch_on:
            config = WATCH_CONFIG.search(str(m.get("source", "")))
            if config is not None:
                cfg = json.loads(config.group(1))
                if self.watch is not None:  # a newer script replaces the old
                    self.watch.stop()  # (not joined: its thread may wait for this lock)
                self.watch = WatchWire(cfg["url"], cfg["key"], self.origin,
                                       self.shown_stamp, self.timeout_s)
        elif kind.startswith("Gui") and "uuid" in m and isinstance(m.get("props"), dict):
            self.gui[m["uuid"]] = {"type": kind, "props": dict(m["props"]),
                                   "value": m.get("value")}

    # Sending -------------------------------------------------------------------------------

    def send(self, message: vm.Message) -> None:
        self.ws.send(encode(message))

    def send_raw(self, data: bytes | str) -> None:
        self.ws.send(data)

    def hello(self) -> None:
        """The first camera message: viser counts the tab as connected from it."""
        self.send(vm.ViewerCameraMessage(
            wxyz=(1.0, 0.0, 0.0, 0.0), position=(1.0, 1.0, 1.0), fov=1.0, near=0.01,
            far=100.0, image_height=720, image_width=1280, look_at=(0.0, 0.0, 0.0),
            up_direction=(0.0, 0.0, 1.0)))

    def find(self, label: str, timeout_s: float | None = None) -> str | None:
        """The uuid of the GUI element (or command) with this label, waiting for it."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            with self._lock:
                for uuid, el in self.gui.items():
                    if el["props"].get("label") == label:
                        return uuid
                for uuid, props in self.commands.items():
                    if props.get("label") == label:
                        return uuid
            if time.monotonic() >= deadline or self.closed.is_set():
                return None
            time.sleep(0.02)

    def labels(self) -> dict[str, str]:
        """label -> uuid of every GUI element this tab has been sent."""
        with self._lock:
            return {str(el["props"].get("label")): uuid for uuid, el in self.gui.items()
                    if el["props"].get("label")}

    def texts(self) -> list[str]:
        """The content of every markdown element this tab shows."""
        with self._lock:
            return [str(el["props"].get("_markdown", "")) for el in self.gui.values()
                    if el["type"] == "GuiMarkdownMessage"]

    def shown_stamp(self) -> float | None:
        """The stamp of the snapshot this tab was last sent (``data-console-shown``)."""
        with self._lock:
            for el in self.gui.values():
                shown = shown_time(str(el["props"].get("content", "")))
                if shown is not None:
                    return shown
        return None

    def click(self, label: str) -> bool:
        uuid = self.find(label)
        if uuid is None:
            return False
        self.send(vm.GuiUpdateMessage(uuid, {"value": True}))
        return True

    def set(self, label: str, value: Any) -> bool:
        uuid = self.find(label)
        if uuid is None:
            return False
        self.send(vm.GuiUpdateMessage(uuid, {"value": value}))
        return True

    def close(self) -> None:
        if self.watch is not None:
            self.watch.close()
        self.ws.close()
        self._reader.join(timeout=2)
