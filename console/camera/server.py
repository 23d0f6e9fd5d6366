"""The camera's frames to each signed-in tab over a socket of their own, drawn by a worker.

Why not through viser: a frame sent as a GUI message is applied by the page's main thread,
which on a computer without a GPU is busy most of each frame reading the 3D view back
(software compositing): there a frame waited some 75 ms in the browser
(docs/camera.md). Here each tab's panel holds an ``<iframe>`` of ``camera.html``, whose
worker takes the frames on this socket, decodes them (``createImageBitmap``) and draws them
on an ``OffscreenCanvas``, none of which waits for the page's main thread.

One message a frame, binary::

    u32 n (little endian) | n bytes of UTF-8 JSON header | the JPEG

    header: {"seq": n, "stamp": s (wall time taken), "width": px, "height": px,
             "arm": [[[u, v], ...], ...] | null, "joints": [[u, v], ...],
             "target": [u, v] | null}

``arm`` (the commanded arm, runs of image points), ``joints`` and ``target`` only for a tab
that shows the arm over the image; all in the image's pixels.

Who gets frames: a page of this server's own origin (``console.web.origin``) holding the
key of a tab that is open and signed in (``stream_for``; a key is dropped with its tab).
A slow page is sent the newest frame when it is ready for one, never a queue of old ones.
Pages send nothing: whatever they send is read and dropped.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import json
import mimetypes
import secrets
import struct
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from http import HTTPStatus
from typing import Any
from urllib.parse import parse_qs, urlsplit

from websockets.asyncio.server import ServerConnection
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from console.camera.frames import CameraFrame
from console.camera.overlay import CameraOverlay
from console.pipeline.controller import TickResult
from console.robots.paths import REPO_ROOT
from console.web.limits import KeyTries
from console.web.origin import OriginPolicy
from console.web.ports import CAMERA_PORT
from console.web.server_thread import ServerThread, refusal
from console.web.tls import TlsFiles

PAGE = "camera.html"
FILES = {"/camera.html": "camera.html", "/camera.js": "camera.js",
         "/camera_worker.js": "camera_worker.js"}
SOCKET_PATH = "/frames"
PAGES_PER_KEY = 4  # a tab's iframe, reloaded; more from one key is not a tab
SENT_AGES_KEPT = 5000


class CameraSocketError(RuntimeError):
    """The camera's socket cannot be served (the port is taken, say)."""


@dataclass
class TabCamera:
    """One tab's: the key its iframe carries, and whether it draws the arm over frames."""

    key: str
    url: str
    show_arm: bool = True
    pages: int = 0  # the pages connected with this key now
    # Told of a change (the camera's relay process, which serves the frames elsewhere).
    changed: Callable[[TabCamera], None] | None = field(default=None, repr=False,
                                                          compare=False)

    def set_show_arm(self, show: bool) -> None:
        self.show_arm = bool(show)
        if self.changed is not None:
            self.changed(self)


def page_url_base(policy: OriginPolicy, scheme: str, host: str, port: int,
                  page_host: str | None = None) -> str:
    """The camera's server's address as a tab that reached the console by ``page_host`` can
    reach it too (a console on 0.0.0.0 is reached by some name of the machine's); the
    bound address when that name is not one of the server's."""
    name = page_host.lower() if page_host else ""
    if name not in policy.names:
        name = host
    return f"{scheme}://{'[' + name + ']' if ':' in name else name}:{port}"


def new_stream(url_base: str) -> TabCamera:
    """A new key, for one tab, and the page it opens."""
    key = secrets.token_urlsafe(18)
    return TabCamera(key, f"{url_base}/{PAGE}?key={key}")


@dataclass
class _Frame:
    seq: int
    stamp_s: float
    jpeg: bytes
    header: dict[str, Any]
    with_arm: dict[str, Any]  # the header with the arm drawn over the frame


class CameraSocket:
    def __init__(self, host: str = "127.0.0.1", port: int = CAMERA_PORT,
                 overlay: CameraOverlay | None = None, *, console_port: int = 8080,
                 allow_origins: tuple[str, ...] = (), tls: TlsFiles | None = None) -> None:
        self.host, self.port = host, port
        self.overlay = overlay
        self._ssl = tls.context() if tls is not None else None
        self._scheme = "https" if tls is not None else "http"
        self.policy = OriginPolicy.for_server(host, port, allow_origins)
        # The pages that may embed camera.html: the console's own.
        embedders = OriginPolicy.for_server(host, console_port, allow_origins).origins()
        self._frame_ancestors = " ".join(
            embedders + [o.replace("http://", "https://", 1) for o in embedders])
        self._streams: dict[str, TabCamera] = {}
        self._lock = threading.Lock()
        self._frame: _Frame | None = None
        self.refused: Counter[str] = Counter()  # requests refused, by reason
        self.keys = KeyTries()
        self.sent_ages_ms: list[float] = []  # each frame's age when sent (bench camera)
        self.frames_sent = 0
        self._frame_ready: asyncio.Condition | None = None  # made on the server's loop
        try:
            self._server = ServerThread("camera-socket", self._handler, host, port,
                                        ssl_context=self._ssl, process_request=self._http,
                                        max_size=1024)
        except OSError as exc:
            raise CameraSocketError(f"cannot serve the camera on {host}:{port}: {exc}") \
                from None

    # The UI's side ---------------------------------------------------------------------

    def url_base(self, page_host: str | None = None) -> str:
        """This server's address for a tab that reached the console by ``page_host``."""
        return page_url_base(self.policy, self._scheme, self.host, self.port, page_host)

    def stream_for(self, page_host: str | None = None) -> TabCamera:
        """A new key, for one tab (which reached the console by ``page_host``)."""
        stream = new_stream(self.url_base(page_host))
        self.add(stream)
        return stream

    def add(self, stream: TabCamera) -> None:
        """A tab's key (made elsewhere: the camera's relay process is told of it)."""
        with self._lock:
            self._streams[stream.key] = stream

    def show_arm(self, key: str, show: bool) -> None:
        with self._lock:
            stream = self._streams.get(key)
            if stream is not None:
                stream.show_arm = bool(show)

    def drop(self, stream: TabCamera) -> None:
        """The tab is gone: its key opens nothing more, and its pages are closed."""
        self.drop_key(stream.key)

    def drop_key(self, key: str) -> None:
        with self._lock:
            self._streams.pop(key, None)
        self._wake()

    def publish(self, frame: CameraFrame, tick: TickResult | None) -> None:
        """A new frame for every page (the same seq again is no new frame)."""
        with self._lock:
            if self._frame is not None and self._frame.seq == frame.seq:
                return
        header: dict[str, Any] = {"seq": int(frame.seq), "stamp": float(frame.stamp_s),
                  "width": int(frame.width), "height": int(frame.height),
                  "arm": None, "joints": [], "target": None}
        with_arm = dict(header)
        overlay = self.overlay  # (the relay process replaces it from another thread)
        if overlay is not None and tick is not None and overlay.fits(frame.width, frame.height):
            shapes = overlay.shapes(tick, frame.width, frame.height)
            with_arm.update(arm=shapes.runs, joints=shapes.joints, target=shapes.target)
        with self._lock:
            self._frame = _Frame(frame.seq, frame.stamp_s, frame.jpeg, header, with_arm)
        self._wake()

    def close(self) -> None:
        self._server.close()

    # Server -----------------------------------------------------------------------------

    def _wake(self) -> None:
        loop = self._server.loop
        if loop is None:
            return

        async def notify() -> None:
            async with self._condition():
                self._condition().notify_all()
        with contextlib.suppress(RuntimeError):  # the loop has closed
            asyncio.run_coroutine_threadsafe(notify(), loop)

    def _condition(self) -> asyncio.Condition:
        """The new-frame condition, made on the server's loop the first time it is used."""
        if self._frame_ready is None:
            self._frame_ready = asyncio.Condition()
        return self._frame_ready

    def _refuse(self, reason: str) -> None:
        with self._lock:
            self.refused[reason] += 1

    def _stream(self, key: str) -> TabCamera | None:
        with self._lock:
            for k, stream in self._streams.items():
                if hmac.compare_digest(k.encode(), key.encode()):
                    return stream
        return None

    def _http(self, connection: ServerConnection, request: Request) -> Response | None:
        path = request.path.split("?", 1)[0]
        websocket = path == SOCKET_PATH
        refused = refusal(self.policy, connection, request, websocket, self._refuse)
        if refused is not None:
            return refused
        if websocket:
            key = parse_qs(urlsplit(request.path).query).get("key", [""])[0]
            address = str(connection.remote_address[0]) if connection.remote_address \
                else "?"
            # Judged as a sign-in try is: three wrong keys, then a lockout that doubles.
            found: list[TabCamera | None] = [None]

            def right() -> bool:
                found[0] = self._stream(key) if key else None
                return found[0] is not None

            verdict = self.keys.judge(address, right)
            if verdict.locked_out:
                self._refuse("locked_out")
                return connection.respond(HTTPStatus.TOO_MANY_REQUESTS, "refused: too many "
                                          f"wrong keys; try again in {verdict.wait_s:.0f} s\n")
            stream = found[0]
            if stream is None:
                self._refuse("unknown_key")
                return connection.respond(HTTPStatus.FORBIDDEN,
                                          "refused: no open tab has this key\n")
            if stream.pages >= PAGES_PER_KEY:
                self._refuse("too_many_pages")
                return connection.respond(HTTPStatus.TOO_MANY_REQUESTS,
                                          "refused: too many pages with this key\n")
            return None
        name = FILES.get(path)
        if name is None:
            return connection.respond(HTTPStatus.NOT_FOUND, "not found\n")
        body = (REPO_ROOT / "web_assets" / name).read_bytes()
        ctype = mimetypes.guess_type(name)[0] or "application/octet-stream"
        # Only the console's own pages may embed it, and it runs nothing from elsewhere.
        headers = Headers([
            ("Content-Type", ctype), ("Content-Length", str(len(body))),
            ("Cache-Control", "no-cache"), ("X-Content-Type-Options", "nosniff"),
            ("Referrer-Policy", "no-referrer"),
            ("Content-Security-Policy",
             "default-src 'none'; script-src 'self'; worker-src 'self'; connect-src 'self'; "
             f"style-src 'unsafe-inline'; frame-ancestors {self._frame_ancestors}")])
        return Response(HTTPStatus.OK.value, "OK", headers, body)

    async def _handler(self, ws: ServerConnection) -> None:
        key = parse_qs(urlsplit(ws.request.path if ws.request else "").query).get("key",
                                                                                   [""])[0]
        stream = self._stream(key)
        if stream is None:  # dropped between the handshake and now
            await ws.close(1008, "no open tab has this key")
            return
        with self._lock:
            stream.pages += 1
        reader = asyncio.create_task(self._drain(ws))
        try:
            await self._send_frames(ws, stream, reader)
        finally:
            reader.cancel()
            with self._lock:
                stream.pages -= 1

    @staticmethod
    async def _drain(ws: ServerConnection) -> None:
        try:
            async for _ in ws:  # pages send nothing this server reads
                pass
        except ConnectionClosed:
            pass

    async def _send_frames(self, ws: ServerConnection, stream: TabCamera,
                           reader: asyncio.Task[None]) -> None:
        ready = self._condition()
        sent = -1
        while not reader.done():
            async with ready:  # looked at and waited for with nothing run between
                with self._lock:
                    frame = self._frame
                    open_tab = self._streams.get(stream.key) is stream
                if open_tab and (frame is None or frame.seq == sent):
                    with contextlib.suppress(TimeoutError):
                        await asyncio.wait_for(ready.wait(), 1.0)
                    continue
            if not open_tab:
                await ws.close(1008, "the tab is gone")
                return
            assert frame is not None
            header = json.dumps(frame.with_arm if stream.show_arm else frame.header)
            head = header.encode()
            try:
                await ws.send(struct.pack("<I", len(head)) + head + frame.jpeg)
            except ConnectionClosed:
                return
            sent = frame.seq
            with self._lock:
                self.frames_sent += 1
                self.sent_ages_ms.append((time.time() - frame.stamp_s) * 1e3)
                del self.sent_ages_ms[:-SENT_AGES_KEPT]
