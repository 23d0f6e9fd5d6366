"""Hands from the browser: the webcam page (MediaPipe), the gamepad page and the headset
page (WebXR hands).

viser serves no custom routes, so this is a small server of its own on another port
(default 8090): it serves ``web_assets/`` (the pages, MediaPipe's wasm files and the
hand-landmarker model, all local: nothing comes from the internet at run time) and takes
the pages' messages on ``/hand``:

    {"kind": "landmarks", "t": ms, "width": px, "height": px, "mirrored": false,
     "hands": [{"world": [[x, y, z] x 21], "image": [[x, y, z] x 21],
                "handedness": "Left", "score": 0.97}]}
    {"kind": "gamepad", "t": ms, "axes": [...], "buttons": [...]}
    {"kind": "xrhands", "t": ms, "origin": [x, y, z], "yaw": rad,
     "hands": [{"handedness": "right", "operating": true,
                "joints": [[x, y, z, qx, qy, qz, qw] x 25]}]}

and turns them into Leap v6 frames (``inputs.landmarks``, ``inputs.gamepad``,
``inputs.xr_hands``). Each connection may send ``MESSAGES_PER_S`` messages a second
(bursts of ``MESSAGES_BURST``; a headset sends one per displayed frame, 72-120 Hz); the
rest are dropped and counted as a flood. Only the
kind the console was started with drives the arm; the other kind, and anything malformed,
is dropped and counted by reason. A page that stops sending, or closes, is a hand lost.

Each page is told, on its socket, whether it is driving and why not, and (a page that
drives only: the others learn nothing of the arm) the arm's state, whenever that changes
(``page_status``):

    {"kind": "status", "driving": true, "why": "", "input": "webcam", "hand": "right",
     "state": "running", "message": "Running: the arm follows your right hand",
     "lock": null}

``lock``, while the arm is locked: where the operator's hand must go to unlock it, from
where it is now, in the tracker's axes, {"offset_mm": [x, y, z], "radius_mm": r} (the
headset page draws the sphere there).

Who may drive the arm: only pages of this server's own origin (``console.web.origin``:
a page on any other site is refused at the handshake), and, unless the source is open
(a headless console on loopback), only a page opened with the key in force
(``accept_key``: the browser console sets it to the key of the tab in control, None while
nobody is; a headless console on another address, to a key of its own, printed with the
page's address; never the access token).

A page's key is judged once, at its handshake, as a sign-in try is (``KeyTries``: per
address, three wrong keys, then a lockout that doubles from 2 s to 5 min, during which no
key is judged). A key that is no signed-in tab's (``known_keys``) gets one status saying
so, and its socket is closed with ``KEY_REFUSED``; the page stops trying it.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import json
import math
import mimetypes
import threading
import time
import weakref
from collections import Counter
from http import HTTPStatus
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from websockets.asyncio.server import ServerConnection
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from console.inputs.base import FrameQueue, SourceFeatures
from console.inputs.gamepad import GamepadJog
from console.inputs.landmarks import CameraModel, landmarks_to_frame
from console.inputs.xr_hands import xr_frame
from console.robots.paths import REPO_ROOT
from console.web.limits import KeyTries, TokenBucket, key_matches
from console.web.origin import OriginPolicy
from console.web.server_thread import ServerThread, refusal
from console.web.tls import TlsFiles

WEB_ASSETS = REPO_ROOT / "web_assets"
DEFAULT_PORT = 8090
PAGES = {"webcam": "webcam.html", "gamepad": "gamepad.html", "xr": "xr.html"}
MESSAGE_KIND = {"webcam": "landmarks", "gamepad": "gamepad", "xr": "xrhands"}
SERVED = {".html", ".js", ".mjs", ".wasm", ".task", ".css", ".png"}
QUEUE_FRAMES = 256
MESSAGES_BURST = 480
MESSAGES_PER_S = 240.0
STATUS_EVERY_S = 0.25  # how often each page's status is looked at (sent when it changed)
KEY_REFUSED = 4001  # the close code for a key no signed-in tab has: the page stops trying
WRONG_KEY = ("this page's key is not one of this console's (its tab is gone, or the console "
             "restarted): open the page again from the link under Control in the console's "
             "tab")
mimetypes.add_type("text/javascript", ".mjs")
mimetypes.add_type("application/wasm", ".wasm")


def _key_of(path: str) -> str:
    try:
        return parse_qs(urlsplit(path).query).get("key", [""])[0][:128]
    except ValueError:
        return ""


def static_file(root: Path, url_path: str) -> Path | None:
    """The file under root a URL path names, or None (outside root, hidden, other types)."""
    rel = url_path.split("?", 1)[0].lstrip("/") or "index.html"
    if any(part.startswith(".") or part == "" for part in rel.split("/")):
        return None
    path = (root / rel).resolve()
    if root.resolve() not in path.parents or path.suffix not in SERVED or not path.is_file():
        return None
    return path


class BrowserHandSource(SourceFeatures):
    """An input source fed by one of the console's web pages."""

    def __init__(self, kind: str, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 assets: Path = WEB_ASSETS, camera: CameraModel | None = None, *,
                 accept_key: str | None = None, open_access: bool = False,
                 allow_origins: tuple[str, ...] = (), tls: TlsFiles | None = None) -> None:
        if kind not in PAGES:
            raise ValueError(f"unknown browser input {kind!r}: {', '.join(PAGES)}")
        self.kind = kind
        self.host, self.port = host, port
        self.assets = assets
        self.camera = camera
        # HTTPS with tls (WebXR needs a secure context off this machine); the context is
        # made here so that a bad certificate is said before anything is served.
        self._ssl = tls.context() if tls is not None else None
        scheme = "https" if tls is not None else "http"
        self.page_url = f"{scheme}://{host}:{port}/{PAGES[kind]}"
        self.policy = OriginPolicy.for_server(host, port, allow_origins)
        self.rejections: Counter[str] = Counter()
        # Only a page opened with ?key=<accept_key> drives the arm; None: no page does.
        # open_access (a headless console on loopback): any page of this origin does.
        self.accept_key = accept_key
        # Every signed-in tab's page key (the browser console's), besides ``accept_key``:
        # a page with one of them is a page of this console, driving or not.
        self.known_keys: tuple[str, ...] = ()
        self.open_access = open_access
        self.keys = KeyTries()
        self._wrong_key: weakref.WeakSet[ServerConnection] = weakref.WeakSet()
        self.queue = FrameQueue(QUEUE_FRAMES)
        self._lock = threading.Lock()
        self._jog = GamepadJog()
        self._frame_id = 1
        self.last_error = ""
        self._clients = 0
        self._frames = 0
        # When the page in control last sent a frame (perf s): the headset page makes one
        # for each frame it shows in the headset, where it shows the console's state too.
        self.frame_perf: float | None = None
        self._state = ("", "")  # the arm's state and its message (``tell_state``)
        self._lock_hint: dict[str, Any] | None = None  # where the lock sphere is, if locked
        try:
            self._server = ServerThread(f"web-{kind}", self._handler, host, port,
                                        ssl_context=self._ssl, process_request=self._http,
                                        max_size=2**20)
        except OSError as exc:
            raise OSError(f"cannot serve the {kind} page on {host}:{port}: {exc}") from None

    @property
    def hand_type(self) -> str:
        """The gamepad's virtual hand is the operating hand (the webcam's are as seen)."""
        return self._jog.hand_type

    @hand_type.setter
    def hand_type(self, value: str) -> None:
        self._jog.hand_type = value

    # InputSource -------------------------------------------------------------------------

    def poll(self, now_s: float) -> list[str]:
        return self.queue.drain()

    @property
    def finished(self) -> bool:
        return False

    def close(self) -> None:
        self._server.close()

    @property
    def frames(self) -> int:
        """Frames made from the pages' messages so far."""
        with self._lock:
            return self._frames

    def set_operating_hand(self, side: str) -> None:
        self.hand_type = side

    def set_page_keys(self, accept: str | None, known: tuple[str, ...]) -> None:
        # (read by the page server's thread: the known keys first, then the one taken)
        self.known_keys = known
        self.accept_key = accept

    def counts(self) -> dict[str, int]:
        """Frames taken, and messages refused by reason (a loop's snapshot carries them)."""
        return {"frames": self.frames, **self.rejections}

    def describe(self) -> str:
        with self._lock:
            clients, frames = self._clients, self._frames
        dropped = sum(self.rejections.values())
        note = f", {dropped} messages dropped ({self.last_error or 'see counts'})" \
            if dropped else ""
        if clients == 0:
            if self.open_access:
                return f"open {self.page_url} in a browser{note}"
            # The bare address drives nothing: the link that works carries a key.
            return f"open your {self.kind} page (the link under Control){note}"
        if self.kind == "gamepad":
            return f"gamepad page connected ({frames} frames{note}); hold LB to move the arm"
        if self.kind == "xr":
            return f"headset page connected ({frames} frames{note})"
        return f"webcam page connected ({frames} frames{note})"

    # Server ---------------------------------------------------------------------------------

    def key_known(self, key: str) -> bool:
        """Whether a page's key is one of this console's (the tab in control's or another
        signed-in tab's)."""
        accept = self.accept_key
        return bool(key) and key_matches(key, (*self.known_keys,
                                               *((accept,) if accept else ())))

    def _http(self, connection: ServerConnection, request: Request) -> Response | None:
        websocket = request.path.split("?", 1)[0] == "/hand"
        refused = refusal(self.policy, connection, request, websocket, self._count_refusal)
        if refused is not None:
            return refused
        if websocket:
            key = _key_of(request.path)
            if self.open_access or not key:
                return None  # (no key: no guess; the page is told it has none)
            address = str(connection.remote_address[0]) if connection.remote_address \
                else "?"
            verdict = self.keys.judge(address, lambda: self.key_known(key))
            if verdict.locked_out:
                self._count_refusal("locked_out")
                return connection.respond(HTTPStatus.TOO_MANY_REQUESTS, "refused: too many "
                                          f"wrong keys; try again in {verdict.wait_s:.0f} s\n")
            if not verdict.right:
                self._count_refusal("wrong_key")
                self._wrong_key.add(connection)
            return None
        path = static_file(self.assets, request.path)
        if path is None:
            return connection.respond(HTTPStatus.NOT_FOUND, "not found\n")
        body = path.read_bytes()
        ctype = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        # No Referer leaves a page (its address carries the tab's key).
        headers = Headers([("Content-Type", ctype), ("Content-Length", str(len(body))),
                           ("Cache-Control", "no-cache"), ("Referrer-Policy", "no-referrer")])
        return Response(HTTPStatus.OK.value, "OK", headers, body)

    def _count_refusal(self, reason: str) -> None:
        with self._lock:
            self.rejections[reason] += 1

    def tell_state(self, state: str, message: str,
                   lock: dict[str, Any] | None = None) -> None:
        """The arm's state, for the pages, and while locked where the hand must go (the
        control loop calls this a few times a second)."""
        self._state = (state, message)
        self._lock_hint = lock

    def page_status(self, key: str) -> dict[str, Any]:
        """What a page opened with ``key`` is told: whether its hands drive the arm now,
        and if not, why (one sentence an operator can act on)."""
        if self.key_accepted(key):
            why = ""
        elif not key:
            why = ("this page has no key: open it from the link under Control in the "
                   "console's tab")
        elif self.accept_key is None:
            why = "nobody is in control: take control in the console's tab"
        else:
            why = ("the console tab this page was opened from is not in control (another "
                   "tab is, or the key is old): take control there and reload this page")
        state, message = self._state if not why else ("", "")
        return {"kind": "status", "driving": not why, "why": why, "input": self.kind,
                "hand": self.hand_type, "state": state, "message": message,
                "lock": self._lock_hint if not why else None}

    async def _tell(self, ws: ServerConnection, key: str) -> None:
        """Keep one page told of its status (sent when it changes)."""
        said: dict[str, Any] | None = None
        try:
            while True:
                status = self.page_status(key)
                if status != said:
                    await ws.send(json.dumps(status))
                    said = status
                await asyncio.sleep(STATUS_EVERY_S)
        except ConnectionClosed:
            return

    async def _handler(self, ws: ServerConnection) -> None:
        key = _key_of(ws.request.path if ws.request else "")
        if ws in self._wrong_key:
            with contextlib.suppress(ConnectionClosed):
                await ws.send(json.dumps({"kind": "status", "driving": False, "why": WRONG_KEY,
                                          "input": self.kind, "hand": self.hand_type,
                                          "state": "", "message": "", "lock": None}))
                await ws.close(KEY_REFUSED, "not one of this console's keys")
            return
        with self._lock:
            self._clients += 1
        teller = asyncio.create_task(self._tell(ws, key))
        bucket = TokenBucket(MESSAGES_BURST, MESSAGES_PER_S)
        try:
            async for message in ws:
                if not bucket.take():
                    self.rejections["flood"] += 1
                    continue
                try:
                    self.receive(message, key)
                except Exception as exc:  # a page must never take the server down
                    self.rejections["internal_error"] += 1
                    self.last_error = f"internal error on a message: {exc!r}"[:200]
        except ConnectionClosed:
            pass
        finally:
            teller.cancel()
            with self._lock:
                self._clients -= 1

    # Messages -------------------------------------------------------------------------------

    def key_accepted(self, key: str) -> bool:
        """Whether a page opened with this key may drive the arm now."""
        if self.open_access:
            return True
        accept = self.accept_key
        return accept is not None and bool(key) and hmac.compare_digest(key.encode(),
                                                                         accept.encode())

    def receive(self, message: str | bytes, key: str = "") -> None:
        """Turn one page message into frames, or count why not (also called by tests)."""
        if not self.key_accepted(key):
            self.rejections["not_in_control"] += 1
            self.last_error = ("no tab is in control" if self.accept_key is None
                               and not self.open_access else
                               "a page without the key of the tab in control")
            return
        try:
            text = message if isinstance(message, str) else message.decode("utf-8")
            msg = json.loads(text)
        except UnicodeDecodeError:
            self.rejections["not_utf8"] += 1
            self.last_error = "a message that is not UTF-8 text"
            return
        except (ValueError, RecursionError):  # RecursionError: nested too deep
            self.rejections["malformed_json"] += 1
            self.last_error = "a message that is not JSON"
            return
        if not isinstance(msg, dict) or not isinstance(msg.get("t"), int | float) \
                or not math.isfinite(msg["t"]):
            self.rejections["bad_message"] += 1
            return
        kind = msg.get("kind")
        if kind != MESSAGE_KIND[self.kind]:
            known = kind in MESSAGE_KIND.values()
            self.rejections[f"ignored_{kind}" if known else "bad_message"] += 1
            self.last_error = f"{kind} messages, this console takes {MESSAGE_KIND[self.kind]}"
            return
        t_s = float(msg["t"]) / 1000.0
        try:
            if self.kind == "gamepad":
                frame = self._gamepad(msg, t_s)
            elif self.kind == "xr":
                frame = xr_frame(msg, t_s, self._frame_id)
                self._frame_id += 1
            else:
                frame = self._webcam(msg, t_s)
        except (ValueError, TypeError, KeyError, IndexError, AttributeError,
                RecursionError) as exc:
            self.rejections[f"bad_{self.kind}"] += 1
            self.last_error = str(exc)
            return
        if frame is None:
            return
        self.queue.push(json.dumps(frame))
        with self._lock:
            self._frames += 1
            self.frame_perf = time.perf_counter()

    def _gamepad(self, msg: dict[str, Any], t_s: float) -> dict[str, Any] | None:
        axes = [float(a) for a in msg["axes"]]
        buttons = [float(b) for b in msg["buttons"]]
        return self._jog.update(axes, buttons, t_s)

    def _webcam(self, msg: dict[str, Any], t_s: float) -> dict[str, Any]:
        width, height = float(msg["width"]), float(msg["height"])
        if not (width > 0 and height > 0):
            raise ValueError("the image size must be positive")
        camera = self.camera or CameraModel(aspect=width / height)
        hands = msg["hands"]
        if not isinstance(hands, list):
            raise ValueError("hands must be a list")
        frame: dict[str, Any] = {"id": self._frame_id, "timestamp": round(t_s * 1e6),
                                 "hands": [], "pointables": []}
        for k, h in enumerate(hands):
            one = landmarks_to_frame(h["world"], h["image"], str(h["handedness"]),
                                     float(h["score"]), t_s, self._frame_id, camera,
                                     mirrored=bool(msg.get("mirrored", False)), hand_id=k + 1)
            frame["hands"] += one["hands"]
            frame["pointables"] += one["pointables"]
        self._frame_id += 1
        return frame
