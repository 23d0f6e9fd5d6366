"""The Foxglove server's public port: the console's Origin and Host rules in front of
foxglove-sdk's server, which has no hook for them.

foxglove-sdk (Rust, behind PyO3) accepts any WebSocket: any web page the operator's
browser visits could open ``ws://127.0.0.1:8765`` and read the camera, the URDF and the
arm's states (and start a replay's playback). So the SDK's server listens on an ephemeral
loopback port over TLS, with a certificate made in memory for this run that only this
front trusts: a browser refuses that certificate, so no web page can reach the SDK's port
directly, however it finds it (and a page cannot ask for an exception to be made). This
front listens on the public port and, before anything is sent:

- refuses a ``Host`` that does not name it (a DNS name pointed at 127.0.0.1);
- takes a WebSocket with no ``Origin`` (Foxglove's desktop app and other native clients
  send none), or whose origin's host was allowed with ``--allow-origin`` (a Foxglove web
  app at a known address); refuses every other origin, ``null`` included (a sandboxed
  frame's);
- offers both names of the protocol, ``foxglove.sdk.v1`` (foxglove_bridge 3.x, the SDK)
  and ``foxglove.websocket.v1`` (Lichtblick, older Foxglove and ``@foxglove/ws-protocol``):
  the messages are the same, so a client of either is served;

then relays each message both ways unchanged. A client may send ``CLIENT_PER_S`` messages a
second (bursts of ``CLIENT_BURST``, each at most ``CLIENT_MAX_BYTES``); past that it is
closed. New connections are limited per address.
"""

from __future__ import annotations

import asyncio
import contextlib
import ssl
import threading
from collections import Counter
from http import HTTPStatus
from urllib.parse import urlsplit

from websockets.asyncio.client import connect
from websockets.asyncio.server import ServerConnection
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response
from websockets.typing import Subprotocol

from console.web.limits import TokenBucket
from console.web.origin import OriginPolicy
from console.web.server_thread import ServerThread
from console.web.tls import self_signed_pem

SUBPROTOCOLS = [Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1")]
UPSTREAM_SUBPROTOCOL = Subprotocol("foxglove.sdk.v1")
CLIENT_MAX_BYTES = 1 << 20
CLIENT_BURST = 400
CLIENT_PER_S = 200.0
CONNECTIONS_BURST = 20
CONNECTIONS_PER_S = 1.0
MAX_ADDRESSES = 4096


class PrivateTls:
    """A certificate for 127.0.0.1 made for this run (a day's validity), its key, and a
    client context that trusts it and nothing else."""

    def __init__(self) -> None:
        self.cert_pem, self.key_pem = self_signed_pem(("127.0.0.1",), days=1)
        self.client = ssl.create_default_context(cadata=self.cert_pem.decode())
        self.client.check_hostname = True


class FoxgloveFront:
    """Serve ``port`` on loopback in front of the SDK's server at ``upstream_port`` (TLS,
    trusted through ``tls``). ``allow_origins``: the hosts whose web pages may connect."""

    def __init__(self, port: int, upstream_port: int, tls: PrivateTls,
                 allow_origins: tuple[str, ...] = ()) -> None:
        self.port = port
        self.hosts = OriginPolicy.for_server("127.0.0.1", port)
        self.web_origins = frozenset(o.strip().lower() for o in allow_origins if o.strip())
        self._upstream = f"wss://127.0.0.1:{upstream_port}"
        self._tls = tls
        self._lock = threading.Lock()
        self.refused: Counter[str] = Counter()  # by reason
        self.relayed = 0  # connections relayed so far
        self._connections: dict[str, TokenBucket] = {}
        self._server = ServerThread(
            "foxglove-front", self._handler, "127.0.0.1", port, ssl_context=None,
            process_request=self._check, max_size=CLIENT_MAX_BYTES,
            subprotocols=SUBPROTOCOLS, compression=None)

    def close(self) -> None:
        self._server.close()

    def _refuse(self, connection: ServerConnection, reason: str,
                status: HTTPStatus = HTTPStatus.FORBIDDEN) -> Response:
        with self._lock:
            self.refused[reason.split(" ", 1)[0]] += 1
        return connection.respond(status, f"refused: {reason}\n")

    def refuse_origin(self, origin: str | None) -> str | None:
        """Why a WebSocket's Origin is refused, or None: none at all (a native client), or
        a page of an allowed host."""
        if origin is None:
            return None
        try:
            parts = urlsplit(origin)
            host = (parts.hostname or "").lower()
        except ValueError:
            return "origin malformed"
        if parts.scheme in ("http", "https") and host in self.web_origins:
            return None
        return f"origin {origin[:80]!r} (a web page; allow its host with --allow-origin)"

    def _check(self, connection: ServerConnection, request: Request) -> Response | None:
        try:
            reason = self.hosts.refuse_host(request.headers.get("Host"))
            origin = request.headers.get("Origin")
        except LookupError:  # a header given twice
            return self._refuse(connection, "repeated Host or Origin headers")
        if reason is not None:
            return self._refuse(connection, f"host: {reason}")
        reason = self.refuse_origin(origin)
        if reason is not None:
            return self._refuse(connection, reason)
        address = str(connection.remote_address[0]) if connection.remote_address else "?"
        with self._lock:
            if len(self._connections) > MAX_ADDRESSES:
                self._connections.clear()
            bucket = self._connections.setdefault(
                address, TokenBucket(CONNECTIONS_BURST, CONNECTIONS_PER_S))
            allowed = bucket.take()
        if not allowed:
            return self._refuse(connection, f"flood: too many connections from {address}",
                                HTTPStatus.TOO_MANY_REQUESTS)
        return None

    async def _handler(self, client: ServerConnection) -> None:
        try:
            upstream = await connect(self._upstream, ssl=self._tls.client,
                                     subprotocols=[UPSTREAM_SUBPROTOCOL], max_size=None,
                                     compression=None, open_timeout=10)
        except Exception as exc:  # the SDK's server is gone: say so to the client
            with self._lock:
                self.refused["upstream"] += 1
            await client.close(1011, f"the Foxglove server is not running ({exc})"[:120])
            return
        with self._lock:
            self.relayed += 1
        tasks = [asyncio.create_task(self._to_upstream(client, upstream)),
                 asyncio.create_task(_pump(upstream, client))]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in tasks:
                task.cancel()
            with contextlib.suppress(Exception):
                await upstream.close()
            with contextlib.suppress(Exception):
                await client.close()

    async def _to_upstream(self, client: ServerConnection, upstream: object) -> None:
        bucket = TokenBucket(CLIENT_BURST, CLIENT_PER_S)
        try:
            async for message in client:
                if not bucket.take():
                    with self._lock:
                        self.refused["flood"] += 1
                    await client.close(1008, "too many messages")
                    return
                await upstream.send(message)  # type: ignore[attr-defined]
        except ConnectionClosed:
            return


async def _pump(source: object, sink: ServerConnection) -> None:
    try:
        async for message in source:  # type: ignore[attr-defined]
            await sink.send(message)
    except ConnectionClosed:
        return
