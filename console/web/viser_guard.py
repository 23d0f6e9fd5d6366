"""The console's checks put into viser's WebSocket server, which has no hooks for them.

viser (1.1.1) serves its page and its WebSocket from ``websockets.asyncio.server.serve``
called inside ``viser.infra._infra``, and reads each client's messages in that module's
``_message_consumer``. Both are replaced here, in that module only (the rest of the
process, the console's own web-input server included, keeps the real ``websockets``):

- the handshake: every HTTP request must name this server in ``Host``, and every
  WebSocket must come from one of its own origins (``console.web.origin``); new WebSockets
  are limited per address. A refused request gets 403 before any GUI or scene is sent.
  The page carries the browser's signed cookie (``console.web.browser_id``), and each
  WebSocket's handshake is read for it: which browser a client is in. With an SSL
  context (``--tls``) the server speaks HTTPS and WSS only (viser's page connects back with
  ``wss://`` when it was loaded over ``https://``).
- each message: a token bucket per connection (a flood is dropped, then the connection
  closed), malformed messages close the connection, message types the console never
  accepts are dropped for everyone (``ShareUrlRequest``: the console must never open a
  public tunnel to itself; file uploads), and the rest pass the application's gate (a
  signed-out tab may only sign in).

Why here and not a proxy in front: a proxy would leave viser's own port open to the same
pages on loopback. Why not upstream: viser has no such hook yet; this is the patch one
would propose, kept small and checked by ``tests/test_viser_guard.py`` against the
installed viser, and ``install`` refuses to run on a viser whose internals it does not
know.
"""

from __future__ import annotations

import logging
import ssl
import threading
import warnings
import weakref
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from http import HTTPStatus
from typing import Any, Protocol
from urllib.parse import urlsplit

import viser
import websockets
import websockets.exceptions
from websockets.asyncio.server import ServerConnection
from websockets.http11 import Request, Response

from console.web import viser_threads
from console.web.browser_id import BrowserIds
from console.web.limits import TokenBucket
from console.web.origin import OriginPolicy

log = logging.getLogger("console.web")

KNOWN_VISER = ("1.1.1",)
# Never accepted from any client: the public share tunnel, and file uploads (the console
# has no upload control; a signed-out client must not make it buffer files).
REFUSED_TYPES = frozenset({"ShareUrlRequest", "ShareUrlDisconnect", "FileTransferStartUpload",
                           "FileTransferPart", "FileTransferPartAck"})
MESSAGES_BURST = 400  # a tab's messages: orbiting, dragging and typing stay far below
MESSAGES_PER_S = 200.0
DROPS_BEFORE_CLOSE = 2000
CONNECTIONS_BURST = 20  # new WebSockets per address
CONNECTIONS_PER_S = 0.5
MAX_MESSAGE_BYTES = 1 << 20  # viser's own limit is 50 MB


class Gate(Protocol):
    def allow(self, client_id: int, message: Any) -> bool:
        """Whether this client's message may reach viser's handlers."""


@dataclass
class ServerGuard:
    """The checks of one viser server (one port), and what they refused."""

    policy: OriginPolicy
    browsers: BrowserIds | None = None
    tls: ssl.SSLContext | None = None
    gate: Gate | None = None
    server: viser.ViserServer | None = None
    refused_requests: Counter[str] = field(default_factory=Counter)
    dropped_messages: Counter[str] = field(default_factory=Counter)
    closed_connections: int = 0
    _connections: dict[str, TokenBucket] = field(default_factory=dict)
    _browser_of: weakref.WeakKeyDictionary[ServerConnection, str] = field(
        default_factory=weakref.WeakKeyDictionary)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def attach(self, server: viser.ViserServer, gate: Gate | None) -> None:
        """The application's gate, once its server exists (until then: viser's own
        messages only, nothing of the application's)."""
        self.server, self.gate = server, gate

    def client_id_of(self, connection: ServerConnection) -> int | None:
        if self.server is None:
            return None
        live = self.server._websock_server._live_connections  # viser's own table
        for cid, conn in list(live.items()):
            if conn is connection:
                return int(cid)
        return None

    def _connection(self, client_id: int) -> ServerConnection | None:
        """A connected client's WebSocket (viser's own table), None when it is gone."""
        if self.server is None:
            return None
        return self.server._websock_server._live_connections.get(client_id)

    def address_of(self, client_id: int) -> str:
        """The remote address of a connected client, "?" when it is gone."""
        conn = self._connection(client_id)
        address = conn.remote_address if conn is not None else None
        return str(address[0]) if address else "?"

    def host_of(self, client_id: int) -> str | None:
        """The host name a connected client reached the console by (its handshake's
        ``Host``, already checked to be one of the console's names), None when gone."""
        conn = self._connection(client_id)
        request = conn.request if conn is not None else None
        if request is None:
            return None
        try:
            return urlsplit(f"//{request.headers.get('Host', '')}").hostname
        except ValueError:
            return None

    def browser_of(self, client_id: int) -> str | None:
        """The browser a connected client is in (its handshake's signed cookie), or None
        (no cookie of ours: a client that is not a browser, cookies off, or gone)."""
        conn = self._connection(client_id)
        if conn is None:
            return None
        with self._lock:
            return self._browser_of.get(conn)

    def note_browser(self, connection: ServerConnection, request: Request) -> None:
        """Remember which browser a WebSocket's handshake proved it is in."""
        if self.browsers is None:
            return
        browser = self.browsers.browser_of(request.headers.get_all("Cookie"))
        if browser is not None:
            with self._lock:
                self._browser_of[connection] = browser

    def mark_page(self, request: Request, response: Any) -> None:
        """Every response: no Referer leaves the console's pages (a page's address may
        carry a key). A browser without our cookie gets one, with the page (HTML only: not
        every script and image)."""
        if isinstance(response, Response) and "Referrer-Policy" not in response.headers:
            response.headers["Referrer-Policy"] = "no-referrer"
        if self.browsers is None or not isinstance(response, Response) \
                or response.status_code != HTTPStatus.OK \
                or not response.headers.get("Content-Type", "").startswith("text/html"):
            return
        if self.browsers.browser_of(request.headers.get_all("Cookie")) is None:
            header = self.browsers.set_cookie(self.browsers.new_cookie())
            response.headers["Set-Cookie"] = header + ("; Secure" if self.tls else "")

    def _count(self, table: Counter[str], key: str) -> None:
        with self._lock:
            table[key] += 1

    def check_request(self, connection: ServerConnection, request: Request) -> Response | None:
        websocket = (request.headers.get("Upgrade") or "").lower() == "websocket"
        try:
            reason = self.policy.refuse(request.headers, websocket)
        except LookupError:  # websockets' MultipleValuesError: a header given twice
            reason = "repeated Host or Origin headers"
        if reason is None and websocket:
            address = str(connection.remote_address[0]) if connection.remote_address else "?"
            with self._lock:
                bucket = self._connections.setdefault(
                    address, TokenBucket(CONNECTIONS_BURST, CONNECTIONS_PER_S))
                if len(self._connections) > 4096:
                    self._connections.clear()
                allowed = bucket.take()
            if not allowed:
                reason = f"too many new connections from {address}"
        if reason is None:
            return None
        self._count(self.refused_requests, reason.split(" '", 1)[0])
        log.warning("refused %s %s: %s", "WebSocket" if websocket else "request",
                    request.path[:80], reason)
        return connection.respond(HTTPStatus.FORBIDDEN, f"refused: {reason}\n")


_guards: dict[int, ServerGuard] = {}
_guards_lock = threading.Lock()
_installed = False


def protect(host: str, port: int, extra_names: tuple[str, ...] = (),
            tls: ssl.SSLContext | None = None) -> ServerGuard:
    """The guard of the viser server about to be started on ``host:port`` (call before
    ``viser.ViserServer``), serving HTTPS with ``tls``. A server started without one gets
    the strict default: its own origins, no gate, plain HTTP."""
    install()
    guard = ServerGuard(OriginPolicy.for_server(host, port, extra_names), BrowserIds(port),
                        tls)
    with _guards_lock:
        _guards[port] = guard
    return guard


def release(guard: ServerGuard) -> None:
    """Forget a stopped server's guard (its port may serve another server later)."""
    with _guards_lock:
        if _guards.get(guard.policy.port) is guard:
            del _guards[guard.policy.port]


def guard_for(host: str, port: int) -> ServerGuard:
    with _guards_lock:
        guard = _guards.get(port)
        if guard is None:
            guard = _guards[port] = ServerGuard(OriginPolicy.for_server(host, port))
        return guard


def _guarded_serve(real_serve: Callable[..., Any]) -> Callable[..., Any]:
    def serve(handler: Any, host: str, port: int, *args: Any, **kwargs: Any) -> Any:
        guard = guard_for(host, port)
        inner = kwargs.get("process_request")

        def process_request(connection: ServerConnection, request: Request) -> Any:
            refused = guard.check_request(connection, request)
            if refused is not None:
                return refused
            if (request.headers.get("Upgrade") or "").lower() == "websocket":
                guard.note_browser(connection, request)
            response = inner(connection, request) if inner is not None else None
            guard.mark_page(request, response)
            return response

        kwargs["process_request"] = process_request
        if guard.tls is not None:
            kwargs["ssl"] = guard.tls
        kwargs["max_size"] = min(int(kwargs.get("max_size") or MAX_MESSAGE_BYTES),
                                 MAX_MESSAGE_BYTES)
        return real_serve(handler, host, port, *args, **kwargs)

    return serve


async def _close(websocket: ServerConnection, code: int, reason: str) -> None:
    """Close, and end the consumer as a closed connection does (viser then tears the
    connection down; messages already buffered are not read)."""
    await websocket.close(code, reason)
    raise websocket.protocol.close_exc


async def _guarded_consumer(websocket: ServerConnection,
                            handle_message: Callable[[Any], None],
                            message_class: Any) -> None:
    """viser's ``_message_consumer``, with the guard's checks before each message."""
    port = int(websocket.local_address[1])
    with _guards_lock:
        guard = _guards.get(port)
    bucket = TokenBucket(MESSAGES_BURST, MESSAGES_PER_S)
    client_id: int | None = None
    drops = 0
    while True:
        raw = await websocket.recv()
        if not isinstance(raw, bytes) or not bucket.take():
            drops += 1
            if guard is not None:
                guard._count(guard.dropped_messages, "flood" if isinstance(raw, bytes)
                             else "text frame")
            if drops >= DROPS_BEFORE_CLOSE:
                if guard is not None:
                    guard.closed_connections += 1
                log.warning("closed a connection to port %d: %d messages over its limit",
                            port, drops)
                await _close(websocket, 1008, "too many messages")
            continue
        try:
            message = message_class.deserialize(raw)
        except Exception:  # anything a hostile client can make the decoder raise
            if guard is not None:
                guard._count(guard.dropped_messages, "malformed")
                guard.closed_connections += 1
            await _close(websocket, 1007, "malformed message")
        kind = type(message).__name__
        if kind in REFUSED_TYPES:
            if guard is not None:
                guard._count(guard.dropped_messages, kind)
            log.warning("refused %s from a client on port %d", kind, port)
            continue
        if guard is not None and guard.gate is not None:
            if client_id is None:
                client_id = guard.client_id_of(websocket)
            if client_id is None or not guard.gate.allow(client_id, message):
                guard._count(guard.dropped_messages, f"gate:{kind}")
                continue
        handle_message(message)


class _Redirect:
    """An object standing in for a module, with some attributes (at any depth) replaced."""

    def __init__(self, target: Any, overrides: dict[str, Any]) -> None:
        self._target = target
        self._overrides = overrides

    def __getattr__(self, name: str) -> Any:
        if name in self._overrides:
            value = self._overrides[name]
            if isinstance(value, dict):
                return _Redirect(getattr(self._target, name), value)
            return value
        return getattr(self._target, name)


def install() -> None:
    """Put the guard into viser (once per process). RuntimeError on a viser this was not
    written for: the console must not run unguarded without saying so."""
    global _installed
    if _installed:
        return
    from viser.infra import _infra

    if viser.__version__ not in KNOWN_VISER or not hasattr(_infra, "_message_consumer") \
            or getattr(_infra, "websockets", None) is not websockets:
        raise RuntimeError(f"viser {viser.__version__}: the console's WebSocket guard knows "
                           f"viser {', '.join(KNOWN_VISER)} only; pin that version")
    import websockets.asyncio.server as ws_server

    _infra.websockets = _Redirect(websockets, {  # type: ignore[attr-defined,assignment]
        "asyncio": {"server": {"serve": _guarded_serve(ws_server.serve)}}})
    _infra._message_consumer = _guarded_consumer
    viser_threads.install()  # and its message buffers safe to queue to from any thread
    # A tab that closes while the UI updates its panel: viser drops what was queued for it,
    # with a warning; the UI forgets the tab at its disconnect a moment later. Expected.
    warnings.filterwarnings("ignore", message=CLOSED_CONNECTION_WARNING, category=UserWarning)
    _installed = True


CLOSED_CONNECTION_WARNING = r"Queued a \w+ on a closed connection"

