"""A WebSocket (and small HTTP) server of websockets' on a thread of its own, for the
console's own servers (the web pages' input, the camera's frames): started and known to
be listening, or an error saying why, before the constructor returns; stopped on close."""

from __future__ import annotations

import asyncio
import contextlib
import ssl
import threading
from collections.abc import Awaitable, Callable
from http import HTTPStatus
from typing import Any

from websockets.asyncio.server import ServerConnection, serve
from websockets.http11 import Request, Response

from console.web.origin import OriginPolicy

START_TIMEOUT_S = 10.0


class ServerThread:
    def __init__(self, name: str, handler: Callable[[ServerConnection], Awaitable[None]],
                 host: str, port: int, *, ssl_context: ssl.SSLContext | None,
                 process_request: Callable[[ServerConnection, Request],
                                           Response | Awaitable[Response | None] | None],
                 max_size: int, **serve_options: Any) -> None:
        """``serve_options``: more of ``websockets.asyncio.server.serve``'s (subprotocols,
        compression)."""
        self._serve_args: dict[str, Any] = dict(
            handler=handler, host=host, port=port, ssl=ssl_context,
            process_request=process_request, max_size=max_size, **serve_options)
        self.loop: asyncio.AbstractEventLoop | None = None  # the server's, once it runs
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()
        self._ready.wait(START_TIMEOUT_S)
        if self._error is not None:
            raise OSError(f"{self._error}") from self._error
        if not self._ready.is_set():
            raise OSError(f"not listening after {START_TIMEOUT_S:.0f} s")

    def close(self) -> None:
        if self.loop is not None and self._stop is not None:
            with contextlib.suppress(RuntimeError):  # its loop has ended already
                self.loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout=3)

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # reported by the constructor
            self._error = exc
            self._ready.set()

    async def _main(self) -> None:
        self.loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        async with serve(**self._serve_args):
            self._ready.set()
            await self._stop.wait()


def refusal(policy: OriginPolicy, connection: ServerConnection, request: Request,
            websocket: bool, count: Callable[[str], None]) -> Response | None:
    """A 403 for a request whose Host (or, for a WebSocket, Origin) is not the server's,
    counted by ``count``; None when it may go on."""
    try:
        refused = policy.refuse(request.headers, websocket)
    except LookupError:  # the header given twice
        refused = "repeated Host or Origin headers"
    if refused is None:
        return None
    count("refused_origin" if websocket else "refused_host")
    return connection.respond(HTTPStatus.FORBIDDEN, f"refused: {refused}\n")
