"""A client of the Leap Motion service's WebSocket (protocol v6): ``--input leap``.

The classic service (and Ultraleap's UltraleapTrackingWebSocket bridge for Gemini, which
sends a subset of the fields) serves ``ws://127.0.0.1:6437/v6.json``: on connecting it
sends a greeting ``{"version": 6}`` (the classic service adds ``serviceVersion``), then
device events and frames. The client asks for frames in the background and says it is
focused, as compact JSON: the bridge compares these strings exactly, so no spaces.

A thread runs the connection (asyncio + websockets); the control thread only drains a
bounded queue in ``poll``. When the service goes away the client says so and reconnects
with exponential backoff (0.25 s doubling to 4 s). Greetings and events are consumed
here; each frame is parsed here too, on the connection's thread (``ParsedFrame``: the
pipeline picks the operating hand and counts every bad frame by its reason), so that a
frame's cost never lands on the control thread. A service that stops sending makes the
console go to hand-lost after its timeout; frames that come back (a reconnect) make it
lock, not jump, through the same state machine.

A hostile or broken service cannot slow the loop or stop the input: a frame larger than a
real one is dropped unread (``leap.MAX_FRAME_BYTES``; over ``MAX_MESSAGE_BYTES`` the
connection is dropped, and made again), more than ``FRAMES_PER_S`` frames a second are
dropped unread (and the socket read no faster, so that a flood waits in it), each counted
by reason (``counts``) and said; anything a message makes the
client raise is counted and said, and the client goes on (and reconnects, when it was the
connection's).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

from websockets.asyncio.client import connect
from websockets.exceptions import (
    ConnectionClosed,
    InvalidHandshake,
    InvalidURI,
    WebSocketException,
)
from websockets.frames import CloseCode

from console.inputs.base import FrameQueue, SourceFeatures
from console.pipeline.leap import MAX_FRAME_BYTES, ParsedFrame
from console.web.limits import TokenBucket

DEFAULT_URL = "ws://127.0.0.1:6437/v6.json"
# The exact strings the Ultraleap bridge matches.
BACKGROUND = json.dumps({"background": True}, separators=(",", ":"))
FOCUSED = json.dumps({"focused": True}, separators=(",", ":"))
PROTOCOL_VERSION = 6
BACKOFF_START_S = 0.25
BACKOFF_MAX_S = 4.0
GREETING_TIMEOUT_S = 2.0
# The newest frames a tick takes (about 0.13 s of a Leap's; older ones go first when the
# loop stalls): a tick's work stays that of a few frames whatever comes.
QUEUE_FRAMES = 16
MAX_MESSAGE_BYTES = 1 << 20  # larger: the connection is dropped before the message is read
FRAMES_PER_S = 250.0  # a Leap streams 90-200 frames a second
FRAMES_BURST = 60


@dataclass(frozen=True)
class LeapStatus:
    connected: bool
    device: str  # "attached", "not attached", "unknown" (the bridge sends no device events)
    frames: int  # frames received over all connections
    connects: int  # successful connections (1 + reconnects)
    message: str  # for the operator


class LeapServiceSource(SourceFeatures):
    """An input source fed by a Leap service over its WebSocket."""

    def __init__(self, url: str = DEFAULT_URL) -> None:
        if not url.startswith(("ws://", "wss://")):
            raise ValueError(f"a Leap service address starts with ws:// or wss://, not {url!r}")
        self.url = url
        self.queue = FrameQueue(QUEUE_FRAMES)
        self._lock = threading.Lock()
        self._connected = False
        self._device = "unknown"
        self._frames = 0
        self._connects = 0
        self._message = f"connecting to the Leap service at {url}"
        self.dropped: Counter[str] = Counter()  # messages dropped unread, by reason
        self._bucket = TokenBucket(FRAMES_BURST, FRAMES_PER_S)
        self._stop = threading.Event()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._task: asyncio.Task[None] | None = None
        self._thread = threading.Thread(target=self._run, name="leap-client", daemon=True)
        self._thread.start()

    # InputSource -------------------------------------------------------------------------

    def poll(self, now_s: float) -> list[ParsedFrame]:
        return self.queue.drain()  # type: ignore[return-value]

    @property
    def finished(self) -> bool:
        return False  # a live source: silence is "hand lost", not the end

    def close(self) -> None:
        self._stop.set()
        loop, task = self._loop, self._task
        if loop is not None and task is not None:
            with contextlib.suppress(RuntimeError):  # its loop has closed already
                loop.call_soon_threadsafe(task.cancel)
        self._thread.join(timeout=3)

    def counts(self) -> dict[str, int]:
        """Frames received, and messages dropped unread by reason (and frames a stalled
        loop never took, the oldest first)."""
        with self._lock:
            out = {"frames": self._frames, **self.dropped}
        if self.queue.dropped:
            out["queue_overflow"] = self.queue.dropped
        return out

    @property
    def status(self) -> LeapStatus:
        with self._lock:
            return LeapStatus(self._connected, self._device, self._frames, self._connects,
                              self._message)

    def describe(self) -> str:
        with self._lock:
            dropped = sum(self.dropped.values())
            why = ", ".join(f"{k} {v}" for k, v in sorted(self.dropped.items()))
        note = f" ({dropped} messages dropped: {why})" if dropped else ""
        return self.status.message + note

    def _drop(self, reason: str) -> None:
        with self._lock:
            self.dropped[reason] += 1

    # The connection thread -----------------------------------------------------------------

    def _set(self, **changes: object) -> None:
        with self._lock:
            for k, v in changes.items():
                setattr(self, f"_{k}", v)

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            self._task = loop.create_task(self._main())
            loop.run_until_complete(self._task)
        except asyncio.CancelledError:
            pass
        except BaseException as exc:  # never silently: the operator is told
            self._drop("client_error")
            self._set(connected=False, message=f"the Leap client stopped: "
                      f"{type(exc).__name__}: {exc}"[:200])
        finally:
            loop.close()

    async def _main(self) -> None:
        backoff = BACKOFF_START_S
        while not self._stop.is_set():
            try:
                async with connect(self.url, open_timeout=GREETING_TIMEOUT_S,
                                   max_size=MAX_MESSAGE_BYTES) as ws:
                    greeting = await asyncio.wait_for(ws.recv(), GREETING_TIMEOUT_S)
                    version = _version(greeting)
                    if version != PROTOCOL_VERSION:
                        raise _ProtocolError(f"the service speaks protocol {version}, "
                                             f"not {PROTOCOL_VERSION}")
                    await ws.send(BACKGROUND)
                    await ws.send(FOCUSED)
                    self._set(connected=True, connects=self._connects + 1,
                              message="connected to the Leap service; waiting for frames")
                    backoff = BACKOFF_START_S
                    async for message in ws:
                        if not self._bucket.take():
                            # Over the rate: dropped, and nothing more is read for a
                            # token's time, so a flood waits in the socket (the sender
                            # is slowed by TCP itself) rather than costing this thread,
                            # and the control thread beside it, every message.
                            self._drop("flood")
                            await asyncio.sleep(1.0 / FRAMES_PER_S)
                            continue
                        try:
                            self._receive(message)
                        except Exception as exc:  # one message's fault: counted, said
                            self._drop("internal_error")
                            self._set(message=f"a Leap message the client could not read "
                                      f"({type(exc).__name__}); going on")
                reason = "the Leap service closed the connection"
            except asyncio.CancelledError:
                raise
            except _ProtocolError as exc:
                reason = str(exc)
            except ConnectionClosed as exc:
                if exc.sent is not None and exc.sent.code == CloseCode.MESSAGE_TOO_BIG:
                    self._drop("frame_too_large")
                    reason = (f"the Leap service sent a message over {MAX_MESSAGE_BYTES} "
                              "bytes (a frame is a few kilobytes)")
                else:
                    reason = f"the Leap service's connection ended ({type(exc).__name__})"
            except (OSError, TimeoutError, InvalidURI, InvalidHandshake,
                    WebSocketException) as exc:
                reason = f"no Leap service at {self.url} ({type(exc).__name__})"
            except Exception as exc:  # whatever else a hostile service causes: reconnect
                self._drop("client_error")
                reason = f"the Leap connection failed ({type(exc).__name__})"
            self._set(connected=False, device="unknown",
                      message=f"{reason}; retrying in {backoff:.2g} s")
            # Sleep in short steps so close() is prompt.
            end = time.monotonic() + backoff
            while time.monotonic() < end and not self._stop.is_set():
                await asyncio.sleep(0.05)
            backoff = min(backoff * 2, BACKOFF_MAX_S)

    def _receive(self, message: str | bytes) -> None:
        # Bounded before anything is read (the rate was, by the connection's loop).
        if len(message) > MAX_FRAME_BYTES:
            self._drop("frame_too_large")
            return
        text = message if isinstance(message, str) else message.decode("utf-8", "replace")
        kind, detail = _classify(text)
        if kind == "event":
            attached = bool(detail.get("attached", False))
            self._set(device="attached" if attached else "not attached",
                      message="Leap device attached" if attached else
                      "the Leap service has no device: plug the Leap Motion in")
            return
        if kind == "greeting":
            return
        self.queue.push(ParsedFrame.of(text))  # type: ignore[arg-type]
        with self._lock:
            self._frames += 1
            if self._frames == 1 or not self._message.startswith("receiving"):
                device = "" if self._device == "unknown" else f", device {self._device}"
                self._message = f"receiving frames from the Leap service{device}"


class _ProtocolError(Exception):
    pass


def _version(text: str | bytes) -> object:
    try:
        data = json.loads(text)
    except (ValueError, TypeError, RecursionError):
        return None
    return data.get("version") if isinstance(data, dict) else None


def _classify(text: str) -> tuple[str, dict[str, Any]]:
    """("event", device state) for device events, ("greeting", {}) for a repeated
    greeting, else ("frame", {}): frames (and anything unreadable) go to the pipeline,
    which validates them and counts what it refuses."""
    if '"event"' not in text and '"version"' not in text:
        return "frame", {}
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):  # RecursionError: nested too deep
        return "frame", {}
    if isinstance(data, dict):
        event = data.get("event")
        if isinstance(event, dict):
            state = event.get("state")
            return "event", state if isinstance(state, dict) else {}
        if "version" in data and "hands" not in data:
            return "greeting", {}
    return "frame", {}
