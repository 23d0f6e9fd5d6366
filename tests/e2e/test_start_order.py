"""Either end first, and a router restarted mid-run: the console and the arm-sim as
processes, each waiting for the other (or for the router between them) and saying so,
connecting when it comes, and coming back through the lock after the router restarts."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest

from console.web.ports import free_port
from tests.processes import Proc, stop_router, zenoh_router

LATE_S = 10.0  # how long the second program comes after the first
NOBODY_YET = "nobody there yet (retrying)"


def headless(tmp: Path, *zenoh: str) -> Proc:
    return Proc(["--headless", "--input", "demo", "--auto-start", "--link", "zenoh",
                 *zenoh, "--duration", "300", "--report", str(tmp / "report.json")])


def stop(console: Proc, tmp: Path) -> dict:
    """The console stopped as an operator stops it (Ctrl-C), and its report."""
    console.p.send_signal(signal.SIGINT)
    assert console.finish(60) == 0, "\n".join(console.lines)
    return dict(json.loads((tmp / "report.json").read_text()))


def later(since: float) -> None:
    """The second program comes ``LATE_S`` after the first started (the scenario itself,
    not a wait for an event: the first must keep retrying that long)."""
    time.sleep(max(0.0, since + LATE_S - time.monotonic()))


@pytest.mark.parametrize("first", ["console", "arm"])
def test_either_end_may_start_ten_seconds_before_the_other(tmp_path, first):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    # The one that starts first connects (nobody listens yet); the other listens.
    console_role, arm_role = (("--zenoh-connect", "--zenoh-listen") if first == "console"
                              else ("--zenoh-listen", "--zenoh-connect"))
    console = arm = None
    try:
        started = time.monotonic()
        if first == "console":
            console = headless(tmp_path, console_role, endpoint)
            console.wait_for(f"connecting to {endpoint}, {NOBODY_YET}", 60)
            later(started)
            arm = Proc(["arm-sim", arm_role, endpoint])
        else:
            arm = Proc(["arm-sim", arm_role, endpoint])
            arm.wait_for(f"arm-sim: connecting to {endpoint}, {NOBODY_YET}", 60)
            later(started)
            console = headless(tmp_path, console_role, endpoint)
        console.wait_for("-> running", 90)
        if first == "arm":
            arm.wait_for("arm-sim: connected", 10)
        report = stop(console, tmp_path)
    finally:
        for p in (console, arm):
            if p is not None:
                p.kill()
    assert report["states_received"] > 0 and report["commands_sent"] > 0
    assert report["final_state"] == "running"


def test_both_before_their_router_and_back_through_the_lock_after_it_restarts(tmp_path):
    router = f"tcp/127.0.0.1:{free_port()}"
    arm = Proc(["arm-sim", "--zenoh-connect", router])
    console = headless(tmp_path, "--zenoh-connect", router)
    routed = None
    try:
        started = time.monotonic()
        arm.wait_for(f"arm-sim: connecting to {router}, {NOBODY_YET}", 60)
        console.wait_for(f"connecting to {router}, {NOBODY_YET}", 60)
        later(started)
        routed = zenoh_router(router)
        console.wait_for("-> running", 90)
        arm.wait_for("arm-sim: connected", 10)
        # The router dies: the arm is lost to the console, which holds; both retry.
        stop_router(routed, kill=True)
        console.wait_for("running -> link_lost", 10)
        arm.wait_for("arm-sim: connection lost; retrying", 10)
        routed = zenoh_router(router)
        # Back, locked (never straight to running); the demo hand takes the lock sphere.
        console.wait_for("link_lost -> locked", 30)
        console.wait_for("locked -> running", 120)
        arm.wait_for("arm-sim: connected again", 10)
        report = stop(console, tmp_path)
    finally:
        console.kill()
        arm.kill()
        if routed is not None:
            stop_router(routed, kill=True)
    assert report["states_received"] > 0 and report["final_state"] == "running"
