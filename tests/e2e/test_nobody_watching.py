"""The arm never moves while nobody can see it: a frozen UI process, a tab that stops
showing the arm, a demo before any tab. The console runs as a user starts it
(``python -m console``); its UI process is stopped with SIGSTOP as a fault (or a probe)
would, its loop process running on."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np

from console.bench.viser_wire import ViserWire
from console.pipeline.states import State
from console.recording.recorded_run import RecordedRun
from console.web.ports import free_port, spare_port_args
from tests.consoles import eventually
from tests.processes import Proc


def _console(tmp: Path, *extra: str) -> tuple[Proc, str]:
    port = free_port()
    proc = Proc(["--input", "demo", "--port", str(port), *spare_port_args(),
                 "--sessions", str(tmp / "sessions"), "--record", str(tmp / "run.mcap"),
                 *extra])
    proc.wait_for("console at http://", 120)
    return proc, f"http://127.0.0.1:{port}"


def _loop_state(tab: ViserWire) -> str | None:
    """The loop's own word, on the tab's watch socket (not through the UI process)."""
    return tab.watch.loop.get("state") if tab.watch is not None else None


def _stop(proc: Proc) -> None:
    with_sigcont = proc.p.poll() is None
    if with_sigcont:
        os.kill(proc.p.pid, signal.SIGCONT)
        proc.p.send_signal(signal.SIGINT)
        proc.finish(30)


def test_a_frozen_ui_process_holds_the_arm_and_its_return_kills_nothing(tmp_path):
    proc, url = _console(tmp_path)
    tab = None
    try:
        tab = ViserWire(url)
        eventually(lambda: _loop_state(tab) == "running", 60)  # the demo, now watched
        time.sleep(1.0)  # moving
        os.kill(proc.p.pid, signal.SIGSTOP)
        stopped_wall = time.time()
        eventually(lambda: _loop_state(tab) == "display_stopped", 10)
        time.sleep(3.0)  # the UI process stays stopped: the arm must stay where it is
        held_wall = time.time()
        os.kill(proc.p.pid, signal.SIGCONT)
        # Back: the arm is locked (the hand finds the sphere), and the loop was not killed.
        eventually(lambda: _loop_state(tab) in ("locked", "running"), 10)
        time.sleep(1.5)  # two UI checks' worth and more
        assert not any("published nothing" in line or "control loop down" in line
                       for line in proc.lines), proc.lines
        assert _loop_state(tab) in ("locked", "running")
    finally:
        if tab is not None:
            tab.close()
        _stop(proc)
    run = RecordedRun.load(tmp_path / "run.mcap")
    causes = [e for _, e in zip(run.states.times_s, run.states.values, strict=True)]
    states = [state for state, _ in causes]
    assert State.DISPLAY_STOPPED.value in states
    i = states.index(State.DISPLAY_STOPPED.value)
    assert "display stopped" in causes[i][1]
    # (then perhaps still held while the tab catches up: the display stopped, then the
    # tab's view went stale) and back only through the lock sphere.
    after = [s for s in states[i:] if s != State.DISPLAY_STOPPED.value]
    assert after[0] == State.LOCKED.value
    # While it was held the commands stood still (the loop still sent them, at its rate).
    t_held = run.states.times_s[i]
    t0 = t_held + 0.05
    t1 = t0 + (held_wall - stopped_wall) - 1.0
    times = run.commands.times_s
    window = [q for t, q in zip(times, run.commands.values, strict=True) if t0 <= t <= t1]
    assert len(window) > 100
    assert np.max(np.abs(np.array(window) - window[0])) == 0.0


def test_the_demo_waits_for_a_tab_in_control_and_a_hidden_tab_holds_it(tmp_path):
    proc, url = _console(tmp_path)
    tab = None
    try:
        time.sleep(3.0)  # no tab: the demo's hand is there, but nobody sees the arm
        tab = ViserWire(url)
        eventually(lambda: _loop_state(tab) is not None, 30)
        assert tab.watch is not None
        eventually(lambda: _loop_state(tab) == "running", 30)
        # The tab stops showing anything new (hidden, its browser frozen): it stops
        # reporting what it shows, as the page does when the browser stops painting it.
        tab.watch.paused.set()
        eventually(lambda: _loop_state(tab) == "display_stopped", 5)
        tab.watch.paused.clear()
        eventually(lambda: _loop_state(tab) in ("locked", "running"), 10)
    finally:
        if tab is not None:
            tab.close()
        _stop(proc)
    run = RecordedRun.load(tmp_path / "run.mcap")
    states = [s for s, _ in run.states.values]
    first_running = states.index(State.RUNNING.value)
    # Started only once a tab was in control (the control hand-over is recorded first).
    handed = [t for t, e in zip(run.events.times_s, run.events.values, strict=True)
              if e.get("event") == "control" and e.get("after") is not None]
    assert handed and run.states.times_s[first_running] > handed[0]
    assert run.states.times_s[first_running] > 3.0
    hold = states.index(State.DISPLAY_STOPPED.value)
    assert "stopped showing the arm" in run.states.values[hold][1]
