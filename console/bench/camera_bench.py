"""``bench camera``: the vehicle's camera as an operator gets it, and what it costs.

The browser console runs as a user runs it (``python -m console --sim mujoco``), the demo
operator driving the arm, with headless Chromium connected. The camera renders in the
control loop's process, on a thread of its own. Each frame carries the wall time it was
taken; the panel's camera iframe (its worker) logs the browser's clock at the first
animation frame after it drew one, when the canvas has gone to the compositor: latency =
shown - taken, on this one machine's clock, render, JPEG, snapshot, the camera's relay
process and its socket, the JPEG's decoding and the drawing included; beside it, each
frame's age when the relay sent it to the tab (the render's, the loop's and the relay's
share).
Frames a second = frames drawn / window. The
same console with ``--no-camera``, side by side in one run (alternating windows of
``seconds``), gives the loop's late ticks with the camera off against on.

Where the time goes, per frame (medians and p95 over a window's run, ms since the image
was taken): accepted (rendered, JPEG-encoded and checked), first carried by the loop's
snapshot, sent to the tab by the camera's relay, shown by the browser. ``fixed_dpr``: windows
with the camera on again, the 3D view drawn at that device pixel ratio (viser's
``?fixedDpr=`` page option): how much of the browser's share is its drawing of the scene.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from console.bench.browser import launch
from console.bench.ui_bench import _late_in, _read_report, _start_console, _stop
from console.robots.config import Robot
from console.web.ports import free_port

WATCH = """() => {
  window.__raf = 0;
  const tick = () => { window.__raf += 1; requestAnimationFrame(tick); };
  requestAnimationFrame(tick);
}"""


def _drawn(page) -> list[list[float]]:
    """[seq, taken, drawn, ...] of the frames the panel's camera iframe drew (its log)."""
    for frame in page.frames:
        if "/camera.html?key=" in frame.url:
            return list(frame.evaluate("() => window.cameraLog()"))
    return []


def _stat(values: list[float]) -> dict[str, float] | None:
    a = np.asarray(values, float)
    if not a.size:
        return None
    return {"median": round(float(np.median(a)), 1), "p95": round(float(np.percentile(a, 95)), 1)}


def _window(robot: Robot, camera: bool, seconds: float, rate_hz: float,
            browser, fixed_dpr: float | None = None) -> dict:

    port = free_port()
    report = Path(tempfile.mkdtemp()) / "report.json"
    extra = ["--sim", "mujoco"]
    if not camera:
        extra.append("--no-camera")
    proc, _ = _start_console(robot, port, rate_hz, report, extra)
    shown: list[tuple[float, float]] = []
    try:
        time.sleep(2.0)
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(f"http://127.0.0.1:{port}"
                  + (f"/?fixedDpr={fixed_dpr:g}" if fixed_dpr is not None else ""))
        page.wait_for_timeout(4000)  # connect, load the scene, settle
        page.evaluate(WATCH)
        t, t_wall = time.perf_counter(), time.time()
        page.wait_for_timeout(seconds * 1000)
        w = (t, time.perf_counter())
        raf = page.evaluate("() => window.__raf")
        # The frames drawn in the window: (drawn, taken), on this one machine's clock.
        shown = [(e[2], e[1]) for e in _drawn(page) if e[2] >= t_wall]
        page.close()
    finally:
        _stop(proc)
    data = _read_report(report)
    n, late = _late_in(data, w[0] - data["t0_perf"], w[1] - data["t0_perf"])
    out: dict = {"camera": camera, "fixed_dpr": fixed_dpr,
                 "seconds": round(w[1] - w[0], 2), "ticks": n,
                 "late_tick_fraction": round(late / n, 5) if n else None,
                 # The page's own animation frames: how often it could draw at all.
                 "page_frames_per_s": round(raf / (w[1] - w[0]), 2)}
    if camera:
        sent = data.get("camera_sent_ages_ms", [])
        shown_ms = _stat([(a - b) * 1e3 for a, b in shown])
        sent_ms = _stat(sent)
        out.update(frames_shown=len(shown), frames_per_s=round(len(shown) / (w[1] - w[0]), 2),
                   latency_ms_median=shown_ms and shown_ms["median"],
                   latency_ms_p95=shown_ms and shown_ms["p95"],
                   # The same frames' age when the camera's relay process sent them to the
                   # tab: the render, the loop and the relay's share; the rest is the browser's.
                   frames_sent=len(sent),
                   sent_age_ms_median=sent_ms and sent_ms["median"],
                   sent_age_ms_p95=sent_ms and sent_ms["p95"],
                   stages_ms={"accepted": _stat(data.get("camera_accepted_ages_ms", [])),
                              "in_snapshot": _stat(data.get("camera_loop_ages_ms", [])),
                              "sent_to_tab": sent_ms, "shown": shown_ms})
    return out


def run_camera_bench(robot: Robot, seconds: float = 15.0, runs: int = 2,
                     rate_hz: float = 120.0, fixed_dpr: float | None = None) -> dict:
    from playwright.sync_api import sync_playwright

    if robot.settings.camera is None:
        raise ValueError(f"robot {robot.name} has no camera (robot.toml [camera])")
    windows = []
    with sync_playwright() as pw:
        browser = launch(pw)
        for _ in range(runs):
            windows.append(_window(robot, False, seconds, rate_hz, browser))
            windows.append(_window(robot, True, seconds, rate_hz, browser))
            if fixed_dpr is not None:
                windows.append(_window(robot, True, seconds, rate_hz, browser, fixed_dpr))
        browser.close()
    on = [w for w in windows if w["camera"] and w["fixed_dpr"] is None]
    out = {
        "robot": robot.name, "window_s": seconds, "windows": windows,
        "camera": {"width": robot.settings.camera.width,
                   "height": robot.settings.camera.height},
        "latency_ms_median": [w["latency_ms_median"] for w in on],
        "latency_ms_p95": [w["latency_ms_p95"] for w in on],
        "frames_per_s": [w["frames_per_s"] for w in on],
        "sent_age_ms_median": [w["sent_age_ms_median"] for w in on],
        "sent_age_ms_p95": [w["sent_age_ms_p95"] for w in on],
        "late_tick_fraction_camera_on": [w["late_tick_fraction"] for w in on],
        "late_tick_fraction_camera_off": [w["late_tick_fraction"] for w in windows
                                          if not w["camera"]],
    }
    if fixed_dpr is not None:
        at_dpr = [w for w in windows if w["fixed_dpr"] is not None]
        out["fixed_dpr"] = {"dpr": fixed_dpr,
                            "latency_ms_median": [w["latency_ms_median"] for w in at_dpr],
                            "latency_ms_p95": [w["latency_ms_p95"] for w in at_dpr],
                            "frames_per_s": [w["frames_per_s"] for w in at_dpr],
                            "page_frames_per_s": [w["page_frames_per_s"] for w in at_dpr]}
    return out
