"""The watch socket: each signed-in tab's page tells the control loop what it shows, and
can stop the arm, on a socket served by the loop's own process (``--watch-port``, 8092).

Why a socket of the loop's: a tab's view and its emergency stop must not depend on the UI
process, which may be the part that froze. Each signed-in tab is sent a small script
(``web_assets/watch.js``, run in the console's page by viser); it reads, each time the
browser paints the page, the tick the page shows (the ``data-console-shown`` stamp the UI
draws with every snapshot: the tick's time on the machine's monotonic clock), and reports
it here; the loop holds the arm when the tab in control's report is older than a second
(``console.runtime.watch``). The same script sends the emergency stop here as well as
through viser: Escape anywhere on the page (text fields too) and the panel's E-stop button.

Messages, JSON text, at most ``MAX_MESSAGE_BYTES``:

    page -> loop:  {"shown": <perf s>}     the tick the page shows (a few times a second)
                   {"estop": true}         stop the arm
    loop -> page:  {"state": "running", "message": "...", "tick": <perf s>,
                    "since": <perf s>}      the loop's newest tick, a few times a second

Who may connect: a page of the console's own origin (its viser server's, checked as every
console server checks it: ``console.web.origin``), on this server's own Host, with the key
of a tab that is signed in (``Watch.knows``); keys are judged per address as sign-in tries
are (``console.web.limits.KeyTries``: three wrong, then a lockout that doubles, during
which no key is judged). A wrong key's socket is opened and closed at once with
``KEY_REFUSED``, as is a page whose key is dropped (its tab closed): the page stops trying
a dead key, rather than locking its own address out. Each connection may send
``MESSAGES_PER_S`` messages a second (bursts of ``MESSAGES_BURST``); more are dropped and
counted.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time
import weakref
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from http import HTTPStatus
from typing import Any
from urllib.parse import parse_qs, urlsplit

from websockets.asyncio.server import ServerConnection
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from console.runtime.watch import Watch
from console.web.limits import KeyTries, TokenBucket
from console.web.origin import OriginPolicy
from console.web.server_thread import ServerThread
from console.web.tls import TlsFiles

DEFAULT_PORT = 8092
SOCKET_PATH = "/watch"
MAX_MESSAGE_BYTES = 256
MESSAGES_BURST = 60
MESSAGES_PER_S = 30.0
STATE_EVERY_S = 0.25
PAGES_PER_KEY = 4  # a tab's script, re-sent after a switch, and its reconnects
KEY_REFUSED = 4001  # the close code for a key no signed-in tab has: the page stops trying
KEY_GRACE_S = 2.0  # how long an unknown key waits for its tab's sign-in to reach the loop


@dataclass(frozen=True)
class LoopView:
    """What a page is told of the loop (from its newest snapshot)."""

    state: str
    message: str
    tick_perf: float  # the newest tick's time (perf s)
    since_perf: float  # the newest state change's (perf s)


class WatchSocket:
    """``watch``: whose reports count (its keys) and where they go; ``estop()``: stop the
    arm (the loop's inbox); ``view()``: the loop now, for the pages (None before a tick).
    ``console_port``: the viser server's port, whose pages alone may connect."""

    def __init__(self, watch: Watch, estop: Callable[[], None],
                 view: Callable[[], LoopView | None], host: str = "127.0.0.1",
                 port: int = DEFAULT_PORT, *, console_port: int = 8080,
                 allow_origins: tuple[str, ...] = (), tls: TlsFiles | None = None) -> None:
        self.watch = watch
        self._estop = estop
        self._view = view
        self.host, self.port = host, port
        self.hosts = OriginPolicy.for_server(host, port, allow_origins)
        self.origins = OriginPolicy.for_server(host, console_port, allow_origins)
        self.keys = KeyTries()
        self._lock = threading.Lock()
        self.refused: Counter[str] = Counter()  # requests and messages refused, by reason
        self.estops = 0  # emergency stops taken from pages
        self._pages: Counter[str] = Counter()  # connected pages by key
        self._wrong_key: weakref.WeakSet[ServerConnection] = weakref.WeakSet()
        ssl_context = tls.context() if tls is not None else None
        self.scheme = "wss" if tls is not None else "ws"
        try:
            self._server = ServerThread("watch-socket", self._handler, host, port,
                                        ssl_context=ssl_context, process_request=self._http,
                                        max_size=MAX_MESSAGE_BYTES)
        except OSError as exc:
            raise OSError(f"cannot serve the watch socket on {host}:{port}: {exc}; stop "
                          "whatever uses it or pass --watch-port") from None

    def close(self) -> None:
        self._server.close()

    def counts(self) -> dict[str, int]:
        with self._lock:
            return {"estops": self.estops, **self.refused}

    def _refuse(self, reason: str) -> None:
        with self._lock:
            self.refused[reason] += 1

    # Handshake ------------------------------------------------------------------------------

    async def _http(self, connection: ServerConnection, request: Request) -> Response | None:
        if request.path.split("?", 1)[0] != SOCKET_PATH:
            return connection.respond(HTTPStatus.NOT_FOUND, "not found\n")
        try:
            reason = self.hosts.refuse_host(request.headers.get("Host")) \
                or self.origins.refuse_origin(request.headers.get("Origin"))
        except LookupError:  # a header given twice
            reason = "repeated Host or Origin headers"
        if reason is not None:
            self._refuse("refused_origin")
            return connection.respond(HTTPStatus.FORBIDDEN, f"refused: {reason}\n")
        key = _key_of(request.path)
        address = str(connection.remote_address[0]) if connection.remote_address else "?"
        wait = self.keys.locked_out_s(address)
        if wait > 0:
            self._refuse("locked_out")
            return connection.respond(HTTPStatus.TOO_MANY_REQUESTS, "refused: too many wrong "
                                      f"keys; try again in {wait:.0f} s\n")
        # A tab's script may be here before its key is: the UI sends the key down the
        # loop's inbox as it sends the script to the tab, and the two race. A moment's
        # grace, then the key is judged (a guess is kept waiting as long, no longer).
        deadline = time.monotonic() + KEY_GRACE_S
        while key and not self.watch.knows(key) and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        verdict = self.keys.judge(address, lambda: bool(key) and self.watch.knows(key))
        if verdict.locked_out:
            self._refuse("locked_out")
            return connection.respond(HTTPStatus.TOO_MANY_REQUESTS, "refused: too many wrong "
                                      f"keys; try again in {verdict.wait_s:.0f} s\n")
        if not verdict.right:
            # Opened, then closed with KEY_REFUSED: a page can tell a dead key (its tab
            # closed, the console restarted) from a network fault, and stop trying it.
            self._refuse("unknown_key")
            with self._lock:
                self._wrong_key.add(connection)
            return None
        with self._lock:
            if self._pages[key] >= PAGES_PER_KEY:
                self.refused["too_many_pages"] += 1
                return connection.respond(HTTPStatus.TOO_MANY_REQUESTS,
                                          "refused: too many pages with this key\n")
        return None

    # Connections ----------------------------------------------------------------------------

    async def _handler(self, ws: ServerConnection) -> None:
        key = _key_of(ws.request.path if ws.request else "")
        with self._lock:
            wrong = ws in self._wrong_key
        if wrong or not self.watch.knows(key):  # (or dropped since the handshake)
            await ws.close(KEY_REFUSED, "no signed-in tab has this key")
            return
        with self._lock:
            self._pages[key] += 1
        teller = asyncio.create_task(self._tell(ws, key))
        bucket = TokenBucket(MESSAGES_BURST, MESSAGES_PER_S)
        try:
            async for message in ws:
                if not bucket.take():
                    self._refuse("flood")
                    continue
                if not self.watch.knows(key):
                    break
                try:
                    self.receive(key, message)
                except Exception:  # a page must never take the server down
                    self._refuse("internal_error")
        except ConnectionClosed:
            pass
        finally:
            teller.cancel()
            with self._lock:
                self._pages[key] -= 1
                if self._pages[key] <= 0:
                    del self._pages[key]
            with contextlib.suppress(Exception):
                await ws.close(KEY_REFUSED, "the tab is gone")

    def receive(self, key: str, message: str | bytes) -> None:
        """One page message (also called by the tests)."""
        if not isinstance(message, str):
            self._refuse("binary")
            return
        try:
            msg: Any = json.loads(message)
        except (ValueError, RecursionError):
            self._refuse("malformed")
            return
        if not isinstance(msg, dict):
            self._refuse("malformed")
            return
        if msg.get("estop") is True:
            with self._lock:
                self.estops += 1
            self._estop()
        if "shown" in msg and not self.watch.shown(key, msg["shown"]):
            self._refuse("bad_report")

    async def _tell(self, ws: ServerConnection, key: str) -> None:
        """Keep one page told of the loop (its newest tick), and close it once its key is
        dropped."""
        try:
            while self.watch.knows(key):
                view = self._view()
                if view is not None:
                    await ws.send(json.dumps({"state": view.state, "message": view.message,
                                              "tick": round(view.tick_perf, 4),
                                              "since": round(view.since_perf, 4)}))
                await asyncio.sleep(STATE_EVERY_S)
            await ws.close(KEY_REFUSED, "the tab is gone")
        except ConnectionClosed:
            return


def _key_of(path: str) -> str:
    try:
        return parse_qs(urlsplit(path).query).get("key", [""])[0][:128]
    except ValueError:
        return ""
