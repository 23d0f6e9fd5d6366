"""The console with a real headless browser connected: does the loop keep its rate, and
how long does a command take to reach the browser's scene?

The console runs as a user runs it, in its own process (``python -m console``, demo
operator driving the arm); Chromium connects through Playwright from this process. The
console's UI thread stamps each drawn tick's loop time onto a hidden scene node
(``/latency_probe``); for every update of that node the browser receives, latency =
arrival time - that tick's time, both on the machine's monotonic clock. Arrivals come
through Playwright's relay from the browser, so they are upper bounds. The loop's own
tick log (written on exit) gives its rate and late ticks over the same window. First, a
bare Python loop reads the clock for a few seconds to count the machine's own stalls, and
the console runs as long again with no browser connected, so late ticks can be read side
by side against what the machine does to any program and to the console on its own.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from console.bench.browser import WsRecorder, launch
from console.robots.config import Robot
from console.runtime.loop import LATE_FRACTION

PROBE = "/latency_probe"
START_TIMEOUT_S = 60.0


def machine_stalls(seconds: float, threshold_s: float) -> dict[str, float]:
    """Pauses longer than threshold_s seen by a loop that only reads the clock."""
    gaps = []
    last = start = time.perf_counter()
    while last - start < seconds:
        now = time.perf_counter()
        if now - last > threshold_s:
            gaps.append(now - last)
        last = now
    return {"seconds": seconds, "threshold_ms": round(threshold_s * 1e3, 2),
            "stalls": len(gaps), "longest_ms": round(max(gaps, default=0.0) * 1e3, 2)}


def _start_console(robot: Robot, port: int, rate_hz: float, report: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "console", "--robot", robot.name, "--input", "demo",
           "--port", str(port), "--rate", str(rate_hz), "--report", str(report)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + START_TIMEOUT_S
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if line.startswith("console at "):
            return proc
    proc.kill()
    raise RuntimeError("the console did not start")


def run_ui_bench(robot: Robot, seconds: float = 20.0, rate_hz: float = 120.0) -> dict:
    from playwright.sync_api import sync_playwright

    from console.ui.ports import free_port

    period = 1.0 / rate_hz
    baseline = machine_stalls(5.0, LATE_FRACTION * period)
    port = free_port()
    report = Path(tempfile.mkdtemp()) / "report.json"
    proc = _start_console(robot, port, rate_hz, report)
    probes: list[tuple[float, float]] = []  # (arrival perf time, tick loop time)
    try:
        time.sleep(2.0)  # the console settles (robot loaded, loop and UI thread running)
        alone = (time.perf_counter(), time.perf_counter() + seconds)
        time.sleep(seconds)  # no browser: the console's own late ticks, for comparison
        with sync_playwright() as pw:
            browser = launch(pw)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            recorder = WsRecorder(page)
            page.goto(f"http://127.0.0.1:{port}")
            page.wait_for_timeout(4000)  # connect, load the scene, settle
            recorder.take()
            end = time.perf_counter() + seconds
            while time.perf_counter() < end:
                page.wait_for_timeout(250)
                for arrival, messages in recorder.take():
                    for m in messages:
                        if m.get("type") == "SetPositionMessage" and m.get("name") == PROBE:
                            probes.append((arrival, float(m["position"][0])))
            browser.close()
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
    data = json.loads(report.read_text())
    os.unlink(report)
    if not probes:
        raise RuntimeError("the browser received no scene updates")
    w0, w1 = probes[0][1], probes[-1][1]
    ticks = np.array(data["tick_times_s"])
    late = np.array(data["late_tick_times_s"])
    n_ticks = int(np.count_nonzero((ticks >= w0) & (ticks <= w1)))
    n_late = int(np.count_nonzero((late >= w0) & (late <= w1)))
    a0, a1 = (t - data["t0_perf"] for t in alone)
    n_alone = int(np.count_nonzero((ticks >= a0) & (ticks <= a1)))
    late_alone = int(np.count_nonzero((late >= a0) & (late <= a1)))
    lat = np.array([arrival - (data["t0_perf"] + t) for arrival, t in probes]) * 1e3
    return {
        "robot": robot.name, "seconds": round(w1 - w0, 2),
        "loop_hz": round(n_ticks / (w1 - w0), 2),
        "late_tick_fraction": round(n_late / n_ticks, 5) if n_ticks else None,
        "without_browser": {
            "seconds": round(a1 - a0, 2), "loop_hz": round(n_alone / (a1 - a0), 2),
            "late_tick_fraction": round(late_alone / n_alone, 5) if n_alone else None},
        "scene_latency_ms_median": round(float(np.median(lat)), 2),
        "scene_latency_ms_p90": round(float(np.percentile(lat, 90)), 2),
        "scene_updates": int(lat.size),
        "scheduling": data["scheduling"],
        "machine_stalls_without_console": baseline,
    }
