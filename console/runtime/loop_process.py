"""The control loop in a process of its own, for the browser console.

The viser UI (its event loop, the drawing thread, scene serialisation) shares one
interpreter lock with whatever runs in its process; a UI thread holding it while the OS
runs the browser would keep a control thread in the same process waiting. So the loop
(input, pipeline, link, recording) runs in a child process and the UI talks to it the way
ros2_control's controller manager is talked to:

- in: ``console.runtime.inbox`` messages down a pipe, in order; the child's main thread
  checks each (a bad one is refused and counted, never applied) and queues it for the
  next tick;
- out: every tick's ``Snapshot`` into shared memory (``snapshot_channel``), the newest
  wins; the loop never waits for the UI, the UI never blocks the loop. Each new camera
  frame also goes, with its tick, into a channel of its own (``CameraPost``), read by the
  camera's relay process (``console.camera.relay``), not by the UI.

Failures, both ways: the UI sees a loop process that died or stopped publishing
(``down()``, judged by the loop's own clock in the snapshots' header, so that a UI back
from a stall of its own kills nothing); the child sees its UI gone (the pipe closed, or it
was re-parented) and pauses the arm (``Command.HOLD``), keeps recording the hold for
``ORPHAN_EXIT_S``, then stops cleanly: an arm is never left running unattended. A UI that
is there but frozen stops stamping its draws (``drawn()``, a shared double), and the
child's watch (``console.runtime.watch``) holds the arm; the child also serves the watch
socket (``console.web.watch_socket``), where each tab reports what it shows and may stop
the arm without the UI process.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing as mp
import os
import signal
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from console.camera.channel import CAMERA_SLOT_BYTES, CameraChannel, CameraPost
from console.camera.frames import CameraFrame
from console.inputs.web_input import BrowserHandSource
from console.pipeline.controller import Command
from console.runtime import inbox
from console.runtime.loop import LoopReport, Snapshot
from console.runtime.priority import freeze_startup_heap, raise_priority
from console.runtime.snapshot_channel import (
    SnapshotReader,
    SnapshotTooLarge,
    SnapshotWriter,
    buffer_size,
)
from console.runtime.watch import UiBeat, Watch

START_TIMEOUT_S = 90.0  # a cold machine: imports, the robot's models, the IK's compiled code
STALE_S = 0.4  # no new snapshot for this long: the loop is stuck (or gone)
ORPHAN_EXIT_S = 2.0
INBOX_POLL_S = 0.05
STOP_TIMEOUT_S = 10.0


# What a loop process imports before it can build its loop (seconds on this project's
# machines). Its processes come from a fork server that imported them once: a fresh
# interpreter of its own, started from nothing of the UI's (as a spawned child would be),
# that forks each loop already loaded, so a start, a switch or a restart skips the imports.
LOOP_MODULES = ["console.runtime.loop_process", "console.runner",
                "console.runtime.loop_preload"]


def process_context() -> mp.context.ForkServerContext:
    """The multiprocessing context loop processes are started from (the fork server)."""
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(LOOP_MODULES)
    return ctx


class LoopProcessError(RuntimeError):
    """The loop process could not start, or stopped by itself."""


def loop_view(snap: Snapshot | None) -> Any:
    """What the watch socket tells the tabs' pages of the loop (``LoopView``)."""
    from console.web.watch_socket import LoopView

    if snap is None:
        return None
    since = snap.events[-1].time_s if snap.events else 0.0
    return LoopView(snap.tick.state.value, snap.tick.message, snap.t0_perf + snap.tick.time_s,
                    snap.t0_perf + since)


def _start_watch(spec: Any, loop: Any) -> Any:
    """The loop's watch socket (``console.web.watch_socket``): the tabs report there what
    they show, and may stop the arm; OSError when it cannot be served."""
    from console.web.watch_socket import WatchSocket

    web = spec.config.web
    return WatchSocket(loop.watch, lambda: loop.post(inbox.SendCommand(Command.ESTOP)),
                       lambda: loop_view(loop.snapshot()), web.host, web.watch_port,
                       console_port=web.port, allow_origins=web.allow_origins,
                       tls=web.tls)


# The loop process's results, up a pipe of their own (snapshots go by shared memory).
@dataclass(frozen=True)
class PriorityTaken:
    said: str  # what the loop's process got of its priority, in words


@dataclass(frozen=True)
class StartFailed:
    reason: str  # the loop could not be built: said in one line


@dataclass(frozen=True)
class LoopStopped:
    report: LoopReport


LoopResult = PriorityTaken | StartFailed | LoopStopped


def _child_main(spec: Any, inbox_in: Connection, results_out: Connection, buffer: Any,
                camera: CameraChannel | None = None, ui_beat: Any = None) -> None:
    """The loop process: build the loop from its spec, run it, relay the inbox.
    ``ui_beat``: the UI's draw stamp (a shared double), watched with the tabs' views when
    the spec names a watch port."""
    # Ctrl-C in a terminal reaches the whole process group: the UI decides when to stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    terminated = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: terminated.set())
    parent = os.getppid()
    # Before any thread starts (they inherit it): the control loop ahead of the browser.
    # Told to the UI, which says it with its own start line (stdout may be a --json's).
    try:
        results_out.send(PriorityTaken(raise_priority(spec.config.loop.loop_nice)))
    except OSError:  # the UI went while this loop was starting (stopped, killed): nothing
        return  # was built, nothing moved
    from console.runner import build_loop

    watch = None
    if spec.config.web.watch_port is not None:
        watch = Watch(UiBeat(ui_beat).last if ui_beat is not None else None)
    watch_socket = None
    try:
        loop = build_loop(spec, watch=watch)
        source = loop.source
        if watch is not None and isinstance(source, BrowserHandSource) and source.kind == "xr":
            # The headset's page is the operator's view while they are in it.
            watch.headset_shown = lambda: source.frame_perf
        try:
            watch_socket = _start_watch(spec, loop) if watch is not None else None
        except BaseException:
            loop.stop()
            raise
    except BaseException as exc:  # told to the UI, which shows it
        # A bad input, robot or port says what is wrong itself; anything else names its kind.
        said = str(exc) if isinstance(exc, ValueError | OSError) and str(exc) \
            else f"{type(exc).__name__}: {exc}"
        with contextlib.suppress(OSError):  # (the UI gone meanwhile: nobody to tell)
            results_out.send(StartFailed(said))
        return
    writer = SnapshotWriter(buffer)
    camera_writer = None if camera is None else SnapshotWriter(camera.slot, CAMERA_SLOT_BYTES)
    if camera is not None:
        os.set_blocking(camera.ready.fileno(), False)
    posted: list[CameraFrame | None] = [None]  # the newest frame on the camera's channel

    def publish(snap: Snapshot) -> None:
        try:
            writer.publish(snap)
        except SnapshotTooLarge:  # the camera's frame: the tick goes through without it
            snap = dataclasses.replace(snap, camera=None, camera_status="camera frame too large")
            writer.publish(snap)
        if camera_writer is not None and snap.camera is not None \
                and snap.camera is not posted[0]:
            posted[0] = snap.camera
            assert camera is not None
            with contextlib.suppress(SnapshotTooLarge):  # (it fitted the snapshot)
                camera_writer.publish(CameraPost(snap.camera, snap.tick))
                # A full pipe (the reader stopped) or a closed one: the frame waits there.
                with contextlib.suppress(OSError):
                    os.write(camera.ready.fileno(), b"\0")

    loop.on_tick = publish
    freeze_startup_heap()
    loop.start()
    orphaned_at: float | None = None
    try:
        while loop.running and not terminated.is_set():
            if orphaned_at is None:
                gone = os.getppid() != parent
                try:
                    if not gone and inbox_in.poll(INBOX_POLL_S):
                        message = inbox_in.recv()
                        if isinstance(message, inbox.Stop):
                            break
                        loop.post(message)
                except (EOFError, OSError):
                    gone = True
                except Exception as exc:  # an unreadable message
                    loop.refused[f"unreadable message: {type(exc).__name__}"] += 1
                if gone:
                    # Nobody can see the arm or stop it any more: pause it.
                    loop.command(Command.HOLD)
                    loop.post(inbox.RecordEvent("ui", {"event": "ui_gone"},
                                                loop.elapsed_s()))
                    orphaned_at = time.monotonic()
            else:
                time.sleep(INBOX_POLL_S)
                if time.monotonic() - orphaned_at >= ORPHAN_EXIT_S:
                    break
    finally:
        report = loop.stop()
        with contextlib.suppress(OSError):  # the UI is gone: the recording says what happened
            results_out.send(LoopStopped(report))
        if watch_socket is not None:
            with contextlib.suppress(Exception):  # (the report is out already)
                watch_socket.close()


class LoopProcess:
    """The UI's handle on a loop process (``LoopHandle``)."""

    def __init__(self, spec: Any, start_timeout_s: float = START_TIMEOUT_S,
                 camera: CameraChannel | None = None) -> None:
        """``camera``: where each new camera frame is posted besides the snapshot (for the
        camera's relay process), or None."""
        ctx = process_context()
        self._buffer = ctx.RawArray("B", buffer_size())
        self._reader = SnapshotReader(self._buffer)
        inbox_in, self._inbox = ctx.Pipe(duplex=False)
        self._results, results_out = ctx.Pipe(duplex=False)
        self._send_lock = threading.Lock()
        # The UI's draw stamp, read by the loop's watch: stamped now (the UI is here).
        beat = ctx.RawValue("d", time.perf_counter())
        self._beat = UiBeat(beat)
        self.process = ctx.Process(target=_child_main, name="control-loop",
                                   args=(spec, inbox_in, results_out, self._buffer,
                                         camera, beat),
                                   daemon=True)
        self.process.start()
        # Only the child holds these ends now: when it dies, our reads see it.
        inbox_in.close()
        results_out.close()
        self.report: LoopReport | None = None
        self.failure: str | None = None
        self.priority = ""  # what the loop's process got of its priority, in words
        deadline = time.monotonic() + start_timeout_s
        try:
            while self.snapshot() is None:
                self._collect()
                if self.failure is not None or not self.process.is_alive():
                    self.process.join(timeout=5)
                    raise LoopProcessError(self.failure or "the control loop process exited "
                                           f"at start (code {self.process.exitcode})")
                if time.monotonic() > deadline:
                    raise LoopProcessError("the control loop process did not start in "
                                           f"{start_timeout_s:g} s")
                time.sleep(0.01)
        except BaseException:  # (a signal while it starts, too): no loop left behind
            self.kill()
            raise

    @property
    def pid(self) -> int | None:
        return self.process.pid

    def drawn(self) -> None:
        """The UI drew a snapshot now (its thread calls this each draw): while it does not
        for ``watch.UI_TIMEOUT_S``, the loop holds the arm."""
        self._beat.beat()

    # In ----------------------------------------------------------------------------------

    def post(self, message: object) -> str | None:
        """Send an inbox message (checked here too: a bad one is never sent). Returns why
        it was refused, or None; a loop that is down takes nothing."""
        reason = inbox.refusal(message)
        if reason is not None:
            return reason
        with self._send_lock:
            try:
                self._inbox.send(message)
            except (OSError, ValueError):
                return "the control loop is not running"
        return None

    # Out ---------------------------------------------------------------------------------

    def snapshot(self) -> Snapshot | None:
        snap = self._reader.read()
        return snap if isinstance(snap, Snapshot) else None

    @property
    def t0_perf(self) -> float:
        """The loop's clock origin (time.perf_counter is the machine's monotonic clock, the
        same in both processes)."""
        snap = self.snapshot()
        return 0.0 if snap is None else snap.t0_perf

    def elapsed_s(self) -> float:
        snap = self.snapshot()
        return 0.0 if snap is None else time.perf_counter() - snap.t0_perf

    def down(self) -> str | None:
        """Why the loop is not running (it exited, or stopped publishing), or None.

        Judged by when the loop itself last published, on its own clock: a UI that was
        stalled (stopped, swapped out) and looks again sees the loop's newest snapshot,
        written while it was away, and never takes its own stall for the loop's."""
        self._collect()
        if self.failure is not None:
            return self.failure
        if not self.process.is_alive():
            return f"the control loop process exited (code {self.process.exitcode})"
        silent_s = time.perf_counter() - self._reader.published_perf
        if silent_s > STALE_S:
            return f"the control loop has published nothing for {silent_s:.1f} s"
        return None

    def _collect(self) -> None:
        try:
            while self._results.poll():
                result: LoopResult = self._results.recv()
                if isinstance(result, PriorityTaken):
                    self.priority = result.said
                elif isinstance(result, StartFailed):
                    self.failure = result.reason
                elif isinstance(result, LoopStopped):
                    self.report = result.report
                    if result.report.error is not None:
                        self.failure = f"the control loop stopped: {result.report.error}"
        except (EOFError, OSError):
            pass

    # Lifecycle ---------------------------------------------------------------------------

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> LoopReport | None:
        """Stop the loop cleanly (the recording finished); what it did, if it could say."""
        if self.process.is_alive():
            self.post(inbox.Stop())
            deadline = time.monotonic() + timeout_s
            while self.report is None and self.process.is_alive() \
                    and time.monotonic() < deadline:
                self._collect()
                time.sleep(0.01)
            self.process.join(timeout=max(0.0, deadline - time.monotonic()))
            if self.process.is_alive():
                self.kill()
        self._collect()
        self._inbox.close()
        return self.report

    def kill(self) -> None:
        """Stop a stuck loop at once: nothing more reaches the arm from it."""
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=5)
