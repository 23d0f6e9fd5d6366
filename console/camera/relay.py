"""The camera's socket in a process of its own: frames to the tabs without waiting for the
UI process's interpreter lock.

In the UI process a frame crossed three threads there (the feed reading the loop's
snapshot, the socket's event loop, and, between them, viser's drawing thread), all under
one interpreter lock; on a loaded machine a draw holding it (``ViserUrdf.update_cfg`` took
52 ms under contention) kept the frame waiting (docs/camera.md). Here the
camera's socket (``camera_socket.CameraSocket``, unchanged: who gets frames, what they
carry) runs in a child process of the UI's:

- frames: the loop process writes each new camera frame, with the tick it first went out
  with, into a shared-memory channel of its own (``CameraChannel``: the newest wins, and a
  byte down a pipe wakes this process); no frame goes to a tab through the UI process;
- in, down a pipe from the UI process, in order (``RelayCommand``): ``Serve`` (bind the
  port), ``SetRobot`` (for the arm drawn over the frames), each tab's key as it opens
  (``OpenTab``), its "arm over it" choice (``ShowArm``), its going (``DropTab``),
  ``StopRelay``;
- out (``RelayReply``): ``Ready`` or ``Failed`` (with the reason) for ``Serve``; on
  stopping, what it sent (``Stopped``: ``bench camera`` reads the frames' ages).

The UI is its parent: when the pipe closes or it is re-parented, it stops serving. It
never drives the arm: it reads frames and sends them, nothing else.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import signal
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

from console.camera.channel import (
    CAMERA_SLOT_BYTES,
    CameraChannel,
    CameraPost,
    camera_slot_size,
)
from console.camera.server import (
    CameraSocketError,
    TabCamera,
    new_stream,
    page_url_base,
)
from console.runtime.snapshot_channel import SnapshotReader
from console.web.origin import OriginPolicy

if TYPE_CHECKING:
    from console.config import WebConfig

WAKE_S = 0.5  # with nothing to do, how often it looks whether its UI is still there
START_TIMEOUT_S = 60.0  # a cold machine: imports, the robot's model
STOP_TIMEOUT_S = 5.0


# Down the pipe from the UI process, in order.
@dataclass(frozen=True)
class Serve:
    """Bind the camera's port (``Ready`` or ``Failed`` comes back)."""


@dataclass(frozen=True)
class SetRobot:
    settings: Any  # the robot's settings: its arm is drawn over the frames


@dataclass(frozen=True)
class OpenTab:
    key: str
    url: str
    show_arm: bool


@dataclass(frozen=True)
class ShowArm:
    key: str
    show_arm: bool


@dataclass(frozen=True)
class DropTab:
    key: str


@dataclass(frozen=True)
class StopRelay:
    pass


RelayCommand = Serve | SetRobot | OpenTab | ShowArm | DropTab | StopRelay


# Back up the pipe.
@dataclass(frozen=True)
class Ready:
    pass


@dataclass(frozen=True)
class Failed:
    reason: str


@dataclass(frozen=True)
class Stopped:
    stats: dict[str, Any]  # what it sent: the frames' ages, how many, what it refused


RelayReply = Ready | Failed | Stopped


def _relay_main(config: WebConfig, slot: Any, ready: Connection, commands: Connection,
                replies: Connection) -> None:
    """The relay process: wait for ``serve``, then feed the socket each new frame."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the UI decides when to stop
    parent = os.getppid()
    from console.camera.overlay import camera_overlay
    from console.camera.server import CameraSocket
    from console.robots.config import build_robot

    overlay_lock = threading.Lock()
    robots_told = [0]  # only the robot told last is drawn, however the builds end

    def set_overlay(socket: CameraSocket, settings: Any, told: int) -> None:
        with overlay_lock:
            try:
                overlay = camera_overlay(build_robot(settings))
            except Exception:  # the frames go on, without the arm drawn over them
                overlay = None
            if told == robots_told[0]:
                socket.overlay = overlay

    reader = SnapshotReader(slot, CAMERA_SLOT_BYTES)
    socket: CameraSocket | None = None
    fed: object | None = None  # the last post fed to the socket
    os.set_blocking(ready.fileno(), False)
    message: RelayCommand | None = None
    try:
        while os.getppid() == parent:
            woken = mpc.wait([commands, ready], timeout=WAKE_S)
            if ready in woken:
                try:
                    while os.read(ready.fileno(), 4096):
                        pass
                    break  # read nothing at all: every loop and the UI are gone
                except BlockingIOError:
                    pass  # all read
            try:
                message = commands.recv() if commands in woken else None
            except (EOFError, OSError):
                break  # the UI is gone
            if isinstance(message, StopRelay):
                break
            if isinstance(message, Serve):
                try:
                    socket = CameraSocket(config.host, config.camera_port, None,
                                          console_port=config.port,
                                          allow_origins=config.allow_origins,
                                          tls=config.tls)
                except CameraSocketError as exc:
                    replies.send(Failed(str(exc)))
                    return
                replies.send(Ready())
            elif message is None or socket is None:
                pass  # nothing is served yet: there is no tab to tell
            elif isinstance(message, SetRobot):
                # Built aside (a URDF to load): meanwhile tabs open and frames go on.
                robots_told[0] += 1
                threading.Thread(target=set_overlay,
                                 args=(socket, message.settings, robots_told[0]),
                                 name="overlay", daemon=True).start()
            elif isinstance(message, OpenTab):
                socket.add(TabCamera(message.key, message.url, message.show_arm))
            elif isinstance(message, ShowArm):
                socket.show_arm(message.key, message.show_arm)
            elif isinstance(message, DropTab):
                socket.drop_key(message.key)
            if socket is not None:
                # The newest whole post (the same object when none came since): a frame
                # written while this one was read is read at its own wake.
                post = reader.read()
                if post is not fed and isinstance(post, CameraPost):
                    fed = post
                    socket.publish(post.frame, post.tick)
    finally:
        stats: dict[str, Any] = {}
        if socket is not None:
            socket.close()
            stats = {"sent_ages_ms": list(socket.sent_ages_ms),
                     "frames_sent": socket.frames_sent, "refused": dict(socket.refused)}
        with contextlib.suppress(OSError, ValueError):
            replies.send(Stopped(stats))


class CameraRelay:
    """The UI's handle on the camera's relay process (the ``CameraSocket`` side the UI
    uses: ``stream_for``, ``drop``; a tab's "arm over it" goes through its stream)."""

    def __init__(self, config: WebConfig) -> None:
        """``config``: its host, camera port (served), console port (whose pages may embed
        its frames), other origins and TLS."""
        self.config = config
        ctx = mp.get_context("spawn")
        # Made before any loop process, which is given it whole at its start.
        self.slot = ctx.RawArray("B", camera_slot_size())
        ready_in, ready_out = ctx.Pipe(duplex=False)
        self.channel = CameraChannel(self.slot, ready_out)
        self._policy = OriginPolicy.for_server(config.host, config.camera_port,
                                               config.allow_origins)
        self._scheme = "https" if config.tls is not None else "http"
        commands_in, self._commands = ctx.Pipe(duplex=False)
        self._replies, replies_out = ctx.Pipe(duplex=False)
        self._send_lock = threading.Lock()
        self.process = ctx.Process(target=_relay_main, name="camera-relay",
                                   args=(config, self.slot, ready_in, commands_in,
                                         replies_out),
                                   daemon=True)
        self.process.start()
        commands_in.close()
        replies_out.close()
        ready_in.close()
        self.serving = False
        self.stats: dict[str, Any] = {}  # what it sent, once stopped

    @property
    def sent_ages_ms(self) -> list[float]:
        return list(self.stats.get("sent_ages_ms", []))

    def _send(self, message: RelayCommand) -> None:
        with self._send_lock, contextlib.suppress(OSError, ValueError):  # gone: down()
            self._commands.send(message)

    def serve(self, timeout_s: float = START_TIMEOUT_S) -> None:
        """Bind the camera's port; CameraSocketError with the reason when it cannot."""
        self._send(Serve())
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                if self._replies.poll(0.05):
                    reply: RelayReply = self._replies.recv()
                    if isinstance(reply, Ready):
                        self.serving = True
                        return
                    raise CameraSocketError(reply.reason if isinstance(reply, Failed)
                                            else f"unexpected reply {reply!r}")
            except (EOFError, OSError):
                break
            if not self.process.is_alive():
                break
        self.kill()
        raise CameraSocketError("the camera's relay process did not start "
                                f"(exit code {self.process.exitcode})")

    def set_robot(self, settings: Any) -> None:
        """The robot whose commanded arm is drawn over the frames (its camera's pose)."""
        self._send(SetRobot(settings))

    def stream_for(self, page_host: str | None = None) -> TabCamera:
        """A new key for one tab (which reached the console by ``page_host``)."""
        stream = new_stream(page_url_base(self._policy, self._scheme, self.config.host,
                                          self.config.camera_port, page_host))
        stream.changed = self._changed
        self._send(OpenTab(stream.key, stream.url, stream.show_arm))
        return stream

    def _changed(self, stream: TabCamera) -> None:
        self._send(ShowArm(stream.key, stream.show_arm))

    def drop(self, stream: TabCamera) -> None:
        self._send(DropTab(stream.key))

    def down(self) -> str | None:
        """Why the relay is not serving (its process exited), or None."""
        if self.serving and not self.process.is_alive():
            return f"the camera's relay process exited (code {self.process.exitcode})"
        return None

    def close(self, timeout_s: float = STOP_TIMEOUT_S) -> None:
        """Stop it (its port closed); what it sent, in ``stats``."""
        if self.process.is_alive():
            self._send(StopRelay())
            deadline = time.monotonic() + timeout_s
            with contextlib.suppress(EOFError, OSError):
                while time.monotonic() < deadline and self._replies.poll(
                        max(0.0, deadline - time.monotonic())):
                    reply = self._replies.recv()
                    if isinstance(reply, Stopped):
                        self.stats = dict(reply.stats)
                        break
            self.process.join(timeout=max(0.1, deadline - time.monotonic()))
        self.kill()
        self._commands.close()
        self.channel.ready.close()

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=5)
