"""The console with a real headless browser connected: does the loop keep its rate, and
how long does a command take to reach the browser's scene?

The console runs as a user runs it, in its own process (``python -m console``, demo
operator driving the arm); Chromium connects through Playwright from this process. With
every draw the console's UI thread sends each tab its stamp of what it shows (the drawn
tick's time, last in the draw, after the scene's and the panel's updates; the tab's watch
reads it); for every stamp the browser receives, latency = arrival time - that tick's
time, both on the machine's monotonic clock. (No scene node of its own: any scene update
makes a tab draw its 3D view again.) Arrivals come
through Playwright's relay from the browser, so they are upper bounds. The loop's own
tick log (written on exit) gives its rate and late ticks over the same window. First, a
bare Python loop reads the clock for a few seconds to count the machine's own stalls, and
the console runs as long again with no browser connected, so late ticks can be read side
by side against what the machine does to any program and to the console on its own.

The control loop runs in its own process (``console.runtime.loop_process``), so the
browser's work in the UI process cannot hold it up. Two faults are injected: the UI
process stopped (SIGSTOP) for 300 ms while the browser watches (late ticks over the
stall, and how long until the browser is shown the newest tick again), and the loop
process killed (how long until the browser is sent the red banner).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from console.bench.browser import WsRecorder, launch
from console.robots.config import Robot
from console.runtime.loop import LATE_FRACTION
from console.ui.tabs import shown_time
from console.web.ports import free_port, spare_port_args

START_TIMEOUT_S = 60.0
BENCH_VIEW_TIMEOUT_S = 5.0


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


def _start_console(robot: Robot, port: int, rate_hz: float, report: Path,
                   extra: list[str] | None = None) -> tuple[subprocess.Popen, int]:
    """The console process, and its control loop's process id."""
    # The tab counts as unseen only after 5 s (as in the browser tests): this machine
    # draws it in software, a busy one shows state up to about a second old, and the arm
    # would hold: the windows would time a still scene.
    cmd = [sys.executable, "-m", "console", "--robot", robot.name, "--input", "demo",
           "--port", str(port), "--rate", str(rate_hz), "--report", str(report),
           "--set", f"view_timeout_s={BENCH_VIEW_TIMEOUT_S:g}", *spare_port_args(),
           *(extra or [])]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + START_TIMEOUT_S
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        if line.startswith("console at "):
            return proc, int(line.split("control loop process ")[1].split(")")[0])
    proc.kill()
    raise RuntimeError("the console did not start")


def _late_in(data: dict, w0: float, w1: float) -> tuple[int, int]:
    ticks = np.array(data["tick_times_s"])
    late = np.array(data["late_tick_times_s"])
    return (int(np.count_nonzero((ticks >= w0) & (ticks <= w1))),
            int(np.count_nonzero((late >= w0) & (late <= w1))))


def _shown(recorder: WsRecorder) -> list[tuple[float, float]]:
    """The stamp of what the tab is shown, redrawn with every draw whether or not the arm
    moved: (arrival, the tick's time on the machine's monotonic clock)."""
    out = []
    for arrival, messages in recorder.take():
        for m in messages:
            content = (m.get("updates") or {}).get("content") \
                if m.get("type") == "GuiUpdateMessage" else None
            shown = shown_time(content) if isinstance(content, str) else None
            if shown is not None:
                out.append((arrival, shown))
    return out


def _until_shown(page, recorder: WsRecorder, timeout_s: float = START_TIMEOUT_S,
                 settle_s: float = 1.0, since: float = -np.inf) -> None:
    """Until the tab is shown the console's draws (its first stamp, of a tick from
    ``since`` on: the page is loaded and connected, or a new loop runs), then ``settle_s``
    more; what came is dropped. A busy machine takes longer to get there, not a shorter
    window."""
    end = time.perf_counter() + timeout_s
    while time.perf_counter() < end:
        page.wait_for_timeout(250)
        if any(shown >= since for _arrival, shown in _shown(recorder)):
            page.wait_for_timeout(settle_s * 1e3)
            recorder.take()
            return
    raise RuntimeError(f"the browser's tab was shown no draw within {timeout_s:g} s")


def _watch(page, recorder: WsRecorder, seconds: float) -> list[tuple[float, float]]:
    draws: list[tuple[float, float]] = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        page.wait_for_timeout(250)
        draws += _shown(recorder)
    return draws


def _read_report(path: Path) -> dict:
    """The console's report (``--report``), with its control loop's tick log; a clear
    RuntimeError when the console left none (it did not stop cleanly, or its loop did not
    report back)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise RuntimeError(f"the console wrote no readable report ({exc})") from None
    if "t0_perf" not in data:
        raise RuntimeError("the console's report has no tick log: its control loop did not "
                           "report back when it stopped")
    return dict(data)


def _stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()


def run_ui_bench(robot: Robot, seconds: float = 20.0, rate_hz: float = 120.0, runs: int = 3,
                 stall_s: float = 0.3, crashes: int = 3) -> dict:
    """``runs`` windows of ``seconds`` each without and with the browser, side by side in
    one console; then the stall; then, in a second console, ``crashes`` loop kills."""
    from playwright.sync_api import sync_playwright


    period = 1.0 / rate_hz
    baseline = machine_stalls(min(5.0, seconds), LATE_FRACTION * period)
    port = free_port()
    report = Path(tempfile.mkdtemp()) / "report.json"
    proc, _loop_pid = _start_console(robot, port, rate_hz, report)
    windows: list[tuple[str, float, float]] = []  # (phase, perf start, perf end)
    draws: list[tuple[float, float]] = []  # (arrival, the drawn tick's time), perf clock
    stall: dict[str, Any] = {}  # stopped, resumed (perf times); after: the draws
    try:
        time.sleep(2.0)  # the console settles (robot loaded, loop and UI thread running)
        with sync_playwright() as pw:
            browser = launch(pw)
            for _ in range(runs):
                t = time.perf_counter()
                time.sleep(seconds)  # no browser: the console's own late ticks
                windows.append(("alone", t, time.perf_counter()))
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                recorder = WsRecorder(page)
                page.goto(f"http://127.0.0.1:{port}")
                _until_shown(page, recorder)  # connected, the scene in, draws arriving
                t = time.perf_counter()
                draws += _watch(page, recorder, seconds)
                windows.append(("browser", t, time.perf_counter()))
                if len(windows) == 2 * runs:  # the last run: the UI process stalls
                    os.kill(proc.pid, signal.SIGSTOP)
                    stopped = time.perf_counter()
                    time.sleep(stall_s)
                    os.kill(proc.pid, signal.SIGCONT)
                    resumed = time.perf_counter()
                    after = _watch(page, recorder, 2.0)
                    stall = {"stopped": stopped, "resumed": resumed, "after": after}
                page.close()
            browser.close()
    finally:
        _stop(proc)
    data = _read_report(report)
    os.unlink(report)
    if not draws:
        raise RuntimeError("the browser received no draws")
    t0 = data["t0_perf"]
    per_run = []
    for phase, a, b in windows:
        n, late = _late_in(data, a - t0, b - t0)
        per_run.append({"phase": phase, "seconds": round(b - a, 2), "ticks": n,
                        "loop_hz": round(n / (b - a), 2),
                        "late_tick_fraction": round(late / n, 5) if n else None})
    lat = np.array([arrival - shown for arrival, shown in draws]) * 1e3
    result: dict = {
        "robot": robot.name, "window_s": seconds, "runs": per_run,
        "late_tick_fraction_with_browser": [r["late_tick_fraction"] for r in per_run
                                            if r["phase"] == "browser"],
        "late_tick_fraction_without_browser": [r["late_tick_fraction"] for r in per_run
                                               if r["phase"] == "alone"],
        "scene_latency_ms_median": round(float(np.median(lat)), 2),
        "scene_latency_ms_p90": round(float(np.percentile(lat, 90)), 2),
        "scene_updates": int(lat.size),
        "scheduling": data["scheduling"],
        "machine_stalls_without_console": baseline,
    }
    if stall:
        n, late = _late_in(data, stall["stopped"] - t0, stall["resumed"] - t0 + 0.1)
        # Caught up: the first stamp after the stall showing a tick from after it.
        fresh = [a for a, shown in stall["after"] if shown >= stall["resumed"]]
        result["ui_stall"] = {
            "stall_ms": round((stall["resumed"] - stall["stopped"]) * 1e3, 1),
            "ticks": n, "late_ticks": late,
            "caught_up_ms": round((min(fresh) - stall["resumed"]) * 1e3, 1) if fresh
            else None}
    if crashes:
        result["loop_crash"] = _crash_detection(robot, rate_hz, crashes)
    return result


def _crash_detection(robot: Robot, rate_hz: float, crashes: int) -> dict:
    """Kill the loop process with a browser watching: time until the banner reaches the
    browser; restart from the page (which comes back locked) and again."""
    from playwright.sync_api import sync_playwright


    port = free_port()
    report = Path(tempfile.mkdtemp()) / "report.json"
    proc, loop_pid = _start_console(robot, port, rate_hz, report)
    seen_ms: list[float] = []
    try:
        with sync_playwright() as pw:
            browser = launch(pw)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            recorder = WsRecorder(page)
            page.goto(f"http://127.0.0.1:{port}")
            _until_shown(page, recorder)
            for _ in range(crashes):
                recorder.take()
                killed = time.perf_counter()
                os.kill(loop_pid, signal.SIGKILL)
                deadline = killed + 5.0
                banner = None
                while banner is None and time.perf_counter() < deadline:
                    page.wait_for_timeout(20)
                    for arrival, messages in recorder.take():
                        if any("CONTROL LOOP DOWN" in json.dumps(m, default=str)
                               for m in messages):
                            banner = arrival
                            break
                if banner is None:
                    raise RuntimeError("the browser was not told the loop was down")
                seen_ms.append(round((banner - killed) * 1e3, 1))
                restarted = time.perf_counter()
                page.get_by_role("button", name="Restart the control loop").first.click()
                loop_pid = _loop_pid_now(proc.pid, loop_pid)
                _until_shown(page, recorder, settle_s=0.0, since=restarted)  # the new loop's
            browser.close()
    finally:
        _stop(proc)
    return {"kills": crashes, "banner_in_browser_ms": seen_ms,
            "banner_in_browser_ms_median": float(np.median(seen_ms))}


def _loop_pid_now(ui_pid: int, old: int) -> int:
    """The console's new loop process: a child of the console's fork server (the console's
    child that runs ``multiprocessing.forkserver``), other than the old one."""
    for _ in range(100):
        parents: dict[int, int] = {}
        for d in Path("/proc").iterdir():
            if not d.name.isdigit():
                continue
            try:
                parents[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
        servers = set()
        for pid, parent in parents.items():
            if parent == ui_pid:
                with contextlib.suppress(OSError):
                    if "forkserver" in Path(f"/proc/{pid}/cmdline").read_text():
                        servers.add(pid)
        for pid, parent in parents.items():
            if parent in servers and pid != old:
                return pid
        time.sleep(0.1)
    raise RuntimeError("no new loop process")
