"""The control loop in its own process: the inbox and snapshot protocol, a stalled UI, a
crashed loop and a crashed UI. Real processes throughout (marker ``process``)."""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import signal
import socket
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from console.bench.viser_wire import ViserWire
from console.params import Params
from console.pipeline.controller import Command
from console.pipeline.states import State
from console.recording.recorded_run import RecordedRun
from console.robots import load_robot
from console.runner import LoopSpec
from console.runtime import inbox
from console.runtime.loop_process import LoopProcess, LoopProcessError
from console.runtime.priority import LOOP_NICE
from console.runtime.snapshot_channel import (
    SnapshotReader,
    SnapshotTooLarge,
    SnapshotWriter,
    buffer_size,
)
from console.web.ports import free_port, spare_port_args
from tests.consoles import config, eventually, running_console, signed_in, state, tab
from tests.processes import Proc

pytestmark = pytest.mark.process


def _write_many(buffer, n: int) -> None:
    writer = SnapshotWriter(buffer)
    for i in range(1, n + 1):
        # Payloads of changing size, each all one byte: a torn read would mix two.
        writer.publish({"i": i, "payload": bytes([i % 251]) * (1000 + (i * 7919) % 150_000)})


def test_a_reader_never_sees_a_torn_snapshot_and_the_newest_wins():
    ctx = mp.get_context("spawn")
    buffer = ctx.RawArray("B", buffer_size())
    writer = ctx.Process(target=_write_many, args=(buffer, 20_000))
    writer.start()
    reader = SnapshotReader(buffer)
    seen = []
    try:
        while writer.is_alive() or not seen or seen[-1] < 20_000:
            snap = reader.read()
            if snap is not None:
                assert set(snap["payload"]) == {snap["i"] % 251}, "a torn snapshot"
                seen.append(snap["i"])
            if not writer.is_alive() and reader.read()["i"] == 20_000:
                break
    finally:
        writer.join(timeout=30)
    assert seen == sorted(seen)  # never an older one after a newer
    assert seen[-1] == 20_000
    assert len(set(seen)) < 20_000  # a reader slower than the writer skips to the newest


def test_a_snapshot_too_large_for_its_slot_is_refused():
    buffer = bytearray(buffer_size(1000))
    writer = SnapshotWriter(buffer, slot_bytes=1000)
    with pytest.raises(SnapshotTooLarge):
        writer.publish(b"x" * 2000)
    writer.publish("small")
    assert SnapshotReader(buffer, slot_bytes=1000).read() == "small"


@pytest.fixture()
def loop_process():
    robot = load_robot("hdt_adroit")
    lp = LoopProcess(LoopSpec(robot.settings, Params(), config(
        input_spec="gizmo")))
    try:
        yield lp
    finally:
        lp.stop()


def _newest(lp: LoopProcess):
    snap = lp.snapshot()
    assert snap is not None
    return snap


def test_inbox_messages_apply_in_order_and_bad_ones_are_refused(loop_process):
    lp = loop_process
    slow = dataclasses.replace(Params(), velocity_limit_rad_s=0.3)
    slower = dataclasses.replace(Params(), velocity_limit_rad_s=0.2)
    for p in (slow, slower):
        assert lp.post(inbox.SetParams(p)) is None
    eventually(lambda: _newest(lp).params == slower)
    # Refused here, before they are sent ...
    assert "not an inbox message" in lp.post("start")
    bad = dataclasses.replace(Params(), velocity_limit_rad_s=-1.0)
    assert lp.post(inbox.SetParams(bad)).startswith("bad params")
    assert "not a rotation" in lp.post(inbox.GizmoTarget((2.0,) * 9, (0.0, 0.0, 0.0)))
    assert "not the UI's" in lp.post(inbox.RecordEvent("/joint_commands", {}, 0.0))
    # ... and by the loop process, when something else reaches its pipe.
    lp._inbox.send("start")
    lp._inbox.send(inbox.SetParams(bad))
    lp._inbox.send(inbox.SendCommand("start"))
    eventually(lambda: sum(_newest(lp).refused.values()) == 3)
    snap = _newest(lp)
    assert snap.params == slower and snap.tick.state is State.WAITING
    assert set(snap.refused) == {"not an inbox message: str", "unknown command 'start'",
                                 next(r for r in snap.refused if r.startswith("bad params"))}
    # Commands still work after them, in order: start, then pause.
    lp.post(inbox.SendCommand(Command.START))
    lp.post(inbox.SendCommand(Command.TOGGLE_PAUSE))
    eventually(lambda: _newest(lp).tick.state is State.PAUSED)
    causes = [e.cause for e in _newest(lp).events]
    assert causes[-2:] == ["start", "pause"]


def test_a_late_reader_gets_the_newest_snapshot(loop_process):
    lp = loop_process
    first = _newest(lp).tick.time_s
    time.sleep(0.5)
    later = _newest(lp)
    assert later.tick.time_s - first >= 0.4
    assert later.tick.time_s == pytest.approx(lp.elapsed_s(), abs=0.1)


@pytest.mark.skipif(os.geteuid() != 0, reason="lowering a nice value needs root here")
def test_every_thread_of_the_loop_process_runs_at_the_raised_priority(loop_process):
    # /proc/PID/task/TID/stat: the nice value is field 19 (after the parenthesised name).
    tasks = Path(f"/proc/{loop_process.pid}/task")
    nice = [int((t / "stat").read_text().rsplit(")", 1)[1].split()[16]) for t in tasks.iterdir()]
    assert len(nice) >= 2 and set(nice) == {LOOP_NICE}, nice  # the control thread among them
    # Told to the UI (which prints it), not printed by the loop: stdout may be a --json's.
    assert loop_process.priority == f"the control loop runs at raised priority (nice {LOOP_NICE})"


def test_the_gizmo_drives_the_arm_in_the_loop_process(loop_process):
    lp = loop_process
    robot = load_robot("hdt_adroit")
    lp.post(inbox.SendCommand(Command.START))
    eventually(lambda: _newest(lp).tick.state is State.RUNNING)
    goal = robot.initial_pose.translation + np.array([0.0, 0.05, 0.0])
    lp.post(inbox.GizmoTarget.of(robot.initial_pose.rotation, goal))
    eventually(lambda: np.linalg.norm(_newest(lp).tick.ee_pose.translation - goal) < 0.01, 20)


def test_a_loop_that_cannot_start_says_why(tmp_path):
    robot = load_robot("hdt_adroit")
    with pytest.raises(LoopProcessError, match="no such recording"):
        LoopProcess(LoopSpec(robot.settings, Params(), config(
            input_spec="replay:nope")))


def test_a_stalled_ui_costs_the_loop_no_tick_and_catches_up(tmp_path):
    with running_console(tmp_path, "gizmo") as app:
        eventually(lambda: app.probe.draw_count > 5)
        before = app.probe.snapshot().tick.time_s
        with app._lock:  # the UI thread waits; this one holds the interpreter
            end = time.perf_counter() + 0.3
            while time.perf_counter() < end:
                pass
            during = app.probe.snapshot().tick.time_s
        assert during - before >= 0.25  # the loop ran on through the stall
        newest = app.probe.snapshot().tick.time_s
        eventually(lambda: app.probe.drawn_tick_s >= newest, 2)  # and the UI drew the newest


def _visible(wire, label: str) -> bool:
    uuid = wire.find(label, timeout_s=5)
    return uuid is not None and wire.gui[uuid]["props"].get("visible", True) is not False


def test_a_crashed_loop_is_shown_and_restarts_locked_from_where_the_arm_was(tmp_path):
    with running_console(tmp_path, "gizmo", auto_start=True) as app:
        operator = tab(app)
        assert signed_in(app, operator)
        eventually(lambda: state(app) is State.RUNNING)
        here = app.probe.gizmo_target
        moved = pin.SE3(here.rotation, here.translation + np.array([0.0, 0.04, 0.0]))
        app.actions.move_gizmo(moved)
        eventually(lambda: np.linalg.norm(app.probe.snapshot().tick.ee_pose.translation
                                          - moved.translation) < 0.002, 20)
        q_before = app.probe.snapshot().tick.q.copy()
        old_pid = app.probe.loop_pid
        assert not _visible(operator, "Restart the control loop")

        os.kill(old_pid, signal.SIGKILL)
        killed = time.monotonic()
        eventually(lambda: app.probe.loop_down is not None, 5)
        seen_after_s = time.monotonic() - killed
        assert "exited" in app.probe.loop_down
        assert seen_after_s < 2.0  # the target is 0.5 s: the UI looks at 30 Hz
        cid = app.probe.holder
        eventually(lambda: "CONTROL LOOP DOWN" in app.probe.tab(cid).loop_banner.content)
        eventually(lambda: _visible(operator, "Restart the control loop"))

        assert operator.click("Restart the control loop")
        eventually(lambda: app.probe.loop_pid != old_pid and app.probe.loop_down is None, 60)
        assert signed_in(app, operator)
        snap = app.probe.snapshot()
        assert any(e.cause == "loop_restarted" and e.after is State.LOCKED
                   for e in snap.events)
        # From the arm's last command, not from home; the hand on the sphere unlocks it.
        assert np.allclose(snap.tick.q[:6], q_before[:6], atol=0.02)
        eventually(lambda: state(app) is State.RUNNING, 10)
        assert np.linalg.norm(app.probe.snapshot().tick.ee_pose.translation
                              - moved.translation) < 0.003


def test_a_crashed_ui_leaves_the_arm_paused(tmp_path):
    recording = tmp_path / "run.mcap"
    port = free_port()
    console = Proc(["--input", "demo", "--port", str(port), "--record", str(recording),
                    "--sessions", str(tmp_path / "sessions"), *spare_port_args()])
    operator = None
    try:
        console.wait_for("console at", 90)
        line = next(x for x in console.lines if x.startswith("console at"))
        loop_pid = int(line.split("control loop process ")[1].split(")")[0])
        operator = ViserWire(f"http://127.0.0.1:{port}")  # the demo runs once it is seen
        eventually(lambda: operator.watch is not None
                   and operator.watch.loop.get("state") == "running", 60)
        console.p.send_signal(signal.SIGKILL)  # the UI goes, without a word
        deadline = time.monotonic() + 20
        while Path(f"/proc/{loop_pid}").exists() and time.monotonic() < deadline:
            status = Path(f"/proc/{loop_pid}/status").read_text()
            if "State:\tZ" in status:
                break
            time.sleep(0.1)
        assert time.monotonic() < deadline, "the loop process outlived its UI"
    finally:
        if operator is not None:
            operator.close()
        console.kill()
    eventually(lambda: recording.is_file() and recording.stat().st_size > 0, 10)
    run = RecordedRun.load(recording)
    states = [name for name, _message in run.states.values]
    assert "running" in states
    assert states[-1] == "paused"
    assert any(e.get("event") == "ui_gone" for e in run.events.values)
    assert not run.cut  # the loop process finished the recording itself


def test_a_switch_that_cannot_start_says_so_and_goes_on_with_what_ran(tmp_path):
    blocker = socket.socket()  # the webcam page's port, taken
    blocker.bind(("127.0.0.1", 0))
    blocker.listen()
    try:
        with running_console(tmp_path, "gizmo", web_port=blocker.getsockname()[1]) as app:
            operator = tab(app)
            assert signed_in(app, operator)
            old_pid = app.probe.loop_pid
            app.actions.switch("hdt_adroit", "webcam")
            assert app.probe.session.input_spec == "gizmo" and app.probe.loop_down is None
            assert app.probe.loop_pid != old_pid  # a new loop, with what ran before
            assert signed_in(app, operator)  # the tab's panel is back
            assert state(app) is State.WAITING
    finally:
        blocker.close()


def test_each_new_camera_frame_is_posted_and_a_reader_that_stopped_costs_the_loop_nothing():
    """With MuJoCo's camera, each new frame goes to the camera's channel with its tick, and
    a byte down its pipe; with the pipe full (its reader stopped) the loop goes on and the
    newest frame is still there to read."""
    from console.camera.channel import (
        CAMERA_SLOT_BYTES,
        CameraChannel,
        CameraPost,
        camera_slot_size,
    )

    ctx = mp.get_context("spawn")
    ready_in, ready_out = ctx.Pipe(duplex=False)
    os.set_blocking(ready_out.fileno(), False)
    with pytest.raises(BlockingIOError):  # the reader stopped: nothing more fits
        while True:
            os.write(ready_out.fileno(), b"\0" * 4096)
    os.set_blocking(ready_out.fileno(), True)  # as the loop is given it
    channel = CameraChannel(ctx.RawArray("B", camera_slot_size()), ready_out)
    robot = load_robot("hdt_adroit")
    lp = LoopProcess(LoopSpec(robot.settings, Params(),
                              config(input_spec="demo", sim="mujoco", camera=True)),
                     camera=channel)
    try:
        reader = SnapshotReader(channel.slot, CAMERA_SLOT_BYTES)
        eventually(lambda: reader.seq >= 10, 30)  # 10 frames posted into a full pipe
        start = SnapshotReader(lp._buffer).seq
        time.sleep(1.0)
        assert SnapshotReader(lp._buffer).seq - start > 60  # ticking on at 120 Hz
        assert lp.down() is None
        post = reader.read()
        assert isinstance(post, CameraPost) and post.tick is not None
        assert post.frame.jpeg[:2] == b"\xff\xd8" and (post.frame.width, post.frame.height) \
            == (robot.settings.camera.width, robot.settings.camera.height)
    finally:
        lp.stop()
        ready_in.close()
