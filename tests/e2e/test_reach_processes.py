"""The console and a simulated Reach arm (``arm-sim --link reach``) as two processes: over
UDP on 127.0.0.1 and over a serial pseudo-terminal. What is checked comes from the
console's recording and report."""

from __future__ import annotations

import json
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from console.links.reach_link import serial_cycle_hz
from console.recording.recorded_run import RecordedRun
from console.web.ports import free_port
from tests.processes import Proc


def reach_arm(*args: str) -> Proc:
    p = Proc(["arm-sim", "--link", "reach", *args])
    p.wait_for("arm-sim ready", 30)
    return p


def console(tmp: Path, duration_s: float, *args: str) -> Proc:
    return Proc(["--headless", "--input", "demo", "--auto-start", "--quiet", "--link", "reach",
                 "--duration", str(duration_s), "--record", str(tmp / "run.mcap"),
                 "--report", str(tmp / "report.json"), *args])


def test_a_bravo_over_udp_follows_is_lost_when_killed_and_comes_back_through_the_lock(
        tmp_path):
    port = free_port()
    address = f"127.0.0.1:{port}"
    # The first arm also breaks a share of its answers' CRCs and reports over current on
    # its wrist bend after a second.
    arm = reach_arm("--robot", "reach_bravo7", "--reach-udp", address, "--corrupt", "0.02",
                    "--hardware-fault", "0x03:0,0x20,0,0", "--fault-after", "1")
    run = console(tmp_path, 300.0, "--robot", "reach_bravo7", "--reach-udp", address)
    try:
        started = run.wait_for("-> running", 30)
        time.sleep(max(0.0, started + 6.0 - time.monotonic()))  # the demo hand on its way
        arm.kill()
        run.wait_for("-> link_lost", 5)
        arm = reach_arm("--robot", "reach_bravo7", "--reach-udp", address)
        run.wait_for("locked -> running", 120)
        run.p.send_signal(signal.SIGINT)
        assert run.finish(60) == 0, "\n".join(run.lines)
    finally:
        arm.kill()
        run.kill()
    recorded = RecordedRun.load(tmp_path / "run.mcap")
    names = [state for state, _ in recorded.states.values]
    # (The first states may come after the link's timeout on a busy machine: the loss
    # that counts is the one after running.)
    lost = names.index("link_lost", names.index("running"))
    assert names[lost + 1] == "locked" and "running" in names[lost + 2:], names
    # The arm followed the demo hand: its measured joints moved, as commanded.
    measured = np.array(recorded.measured.values)
    assert np.ptp(measured[:, :6], axis=0).max() > 0.05
    commands = np.array(recorded.commands.values)
    t_lost = recorded.states.times_s[lost]
    t_back = recorded.states.times_s[lost + 1]
    sent = np.asarray(recorded.commands.times_s)
    assert not np.any((sent > t_lost) & (sent < t_back))  # nothing sent while lost
    assert len(commands) > 500
    # The fault recorded in words, and over once the fresh arm reports none; the bad CRCs
    # counted.
    faults = [e for e in recorded.events.values if e["event"] == "hardware_fault"]
    assert faults[0]["joint"] == "axis_c" and faults[0]["faults"] == ["over current"], faults
    assert faults[-1]["faults"] == [], faults
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["states_refused"].get("crc", 0) > 0, report


@pytest.mark.parametrize("rs485", [False, True], ids=["RS-232", "RS-485"])
def test_an_alpha_over_a_serial_pseudo_terminal_runs_at_the_lines_rate(tmp_path, rs485):
    arm = reach_arm("--robot", "reach_alpha5", "--reach-serial", "pty")
    device = re.search(r"serial (/dev/\S+);", "\n".join(arm.lines))
    assert device, arm.lines
    run = console(tmp_path, 6.0, "--robot", "reach_alpha5", "--reach-serial",
                  device.group(1), *(["--reach-rs485"] if rs485 else []))
    try:
        run.wait_for("-> running", 30)
        assert run.finish(60) == 0, "\n".join(run.lines)
    finally:
        arm.kill()
        run.kill()
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["final_state"] == "running", report
    # The cycle is as fast as the line carries for five devices (half duplex: both ways
    # share it): states at that rate, never faster, none refused.
    said = "\n".join(run.lines)
    line = "RS-485" if rs485 else "RS-232"
    rate = float(re.search(rf"serial \S+ \({line}\), (\d+) Hz", said).group(1))
    assert rate == pytest.approx(serial_cycle_hz(5, rs485), abs=1), said
    assert 3.0 * rate <= report["states_received"] <= 7.0 * rate, report
    assert report["states_refused"] == {}, report


def test_a_reach_link_to_an_arm_that_is_no_reach_arm_is_refused_at_start():
    for program in (["--headless", "--duration", "1"], ["arm-sim"]):
        p = Proc([*program, "--link", "reach", "--reach-udp", "127.0.0.1:9"])
        assert p.finish(60) == 2
        assert any("a Reach arm (--robot reach_alpha5 or reach_bravo7), not hdt_adroit"
                   in line for line in p.lines), p.lines
