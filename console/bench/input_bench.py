"""The control loop's rate against hostile Leap services: ``python -m console bench input``.

Side by side in one run, the same control loop (the HDT-style arm, the adaptive preset, the
servo model, ``--input leap`` through the real service client, its start-up heap frozen as
a headless console's is) for ``seconds`` against each of these services, each a process of
its own on loopback:

- ``quiet``: a bundled recording (``rollAndPitchCropped``) at its recorded rate (~115 Hz);
- ``hands_10000``: frames of 10 000 hands (1.9 MB each) at 10 Hz (the issue's probe);
- ``hands_300``: frames of 300 hands (~50 kB: under the size bound, refused by their count)
  at 100 Hz;
- ``deep``: 30 000-deep JSON (~60 kB) at 100 Hz, and 200 000-deep (400 kB) at 10 Hz;
- ``flood``: real frames as fast as the service can send them.

The quiet windows alternate with the hostile ones (quiet, hostile, quiet, ...), so that a
slower machine for a while shows in both. Late ticks: ticks that started more than half a
period after their slot (the loop's own count). Target: each hostile service's median late
fraction (over ``runs`` windows) within 0.5 points of the quiet windows' median; a single
window on a shared VM varies by more than that (quiet windows alone: 0 to 3.9 % here).
"""

from __future__ import annotations

import asyncio
import json
import multiprocessing as mp
import time
from typing import Any

import numpy as np

from console.config import ConsoleConfig, LoopConfig
from console.inputs.leap_service import LeapServiceSource
from console.inputs.replay import load_leap_recording, recording_path
from console.params import Params
from console.robots.config import Robot
from console.runner import make_loop
from console.runtime.priority import freeze_startup_heap
from console.web.ports import free_port

HOSTILE = ("hands_10000", "hands_300", "deep", "flood")


def _messages(kind: str) -> tuple[list[str], float]:
    """What one service sends over and over, and the pause between messages."""
    good = [t.raw for t in load_leap_recording(recording_path("rollAndPitchCropped"))]
    if kind == "quiet":
        return good, 1 / 115
    if kind == "flood":
        return good, 0.0
    hand = {"id": 1, "type": "right", "palmPosition": [0, 200, 0], "palmNormal": [0, -1, 0],
            "direction": [0, 0, -1], "confidence": 1}

    def hands(n: int) -> str:
        return json.dumps({"id": 1, "timestamp": 1,
                           "hands": [dict(hand, id=k) for k in range(n)], "pointables": []})

    if kind == "hands_10000":
        return [hands(10_000)], 0.1
    if kind == "hands_300":
        return [hands(300)], 0.01
    if kind == "deep":
        small = '{"event": ' + "[" * 30_000 + "]" * 30_000 + "}"
        big = '{"event": ' + "[" * 200_000 + "]" * 200_000 + "}"
        return [*[small] * 9, big], 0.01
    raise ValueError(f"unknown service {kind!r}")


def _serve(kind: str, port: int, ready: Any) -> None:
    from websockets.asyncio.server import serve

    messages, pause = _messages(kind)

    async def handler(ws: Any) -> None:
        await ws.send('{"serviceVersion":"2.3.1","version":6}')
        try:
            while True:
                for message in messages:
                    await ws.send(message)
                    await asyncio.sleep(pause)
        except Exception:  # the client dropped the connection (a message too big)
            return

    async def main() -> None:
        async with serve(handler, "127.0.0.1", port, max_size=None, compression=None):
            ready.set()
            await asyncio.Future()

    asyncio.run(main())


def _window(robot: Robot, kind: str, seconds: float) -> dict[str, Any]:
    ctx = mp.get_context("spawn")
    port = free_port()
    ready = ctx.Event()
    service = ctx.Process(target=_serve, args=(kind, port, ready), daemon=True)
    service.start()
    try:
        if not ready.wait(60):
            raise RuntimeError(f"the {kind} service did not start")
        source = LeapServiceSource(f"ws://127.0.0.1:{port}/v6.json")
        loop = make_loop(robot, Params(), ConsoleConfig(
            loop=LoopConfig(input_spec="leap", auto_start=True)), source)
        freeze_startup_heap()  # as the headless console and the loop process do
        loop.start()
        time.sleep(1.0)  # connected, settled
        ticks0, late0 = loop.ticks, len(loop.late_log)
        time.sleep(seconds)
        ticks, late = loop.ticks - ticks0, len(loop.late_log) - late0
        snap = loop.snapshot()
        report = loop.stop()
        if report.error is not None:
            raise RuntimeError(f"the loop stopped: {report.error}")
        return {"service": kind, "seconds": seconds, "ticks": ticks,
                "loop_hz": round(ticks / seconds, 2),
                "late_tick_fraction": round(late / ticks, 5) if ticks else None,
                "rejected_frames": dict(report.rejected_frames),
                "dropped_unread": {k: v for k, v in (snap.input_counts if snap else {}).items()
                                   if k != "frames"},
                "final_state": report.final_state}
    finally:
        service.kill()
        service.join(5)


def run_input_bench(robot: Robot, seconds: float = 10.0, runs: int = 1,
                    services: tuple[str, ...] = HOSTILE) -> dict[str, Any]:
    windows = []
    for _ in range(runs):
        for kind in services:
            windows.append(_window(robot, "quiet", seconds))
            windows.append(_window(robot, kind, seconds))
    windows.append(_window(robot, "quiet", seconds))
    def late(kind: str) -> list[float]:
        return [w["late_tick_fraction"] for w in windows if w["service"] == kind]

    quiet_median = float(np.median(late("quiet")))
    medians = {kind: round(float(np.median(late(kind))), 5) for kind in services}
    return {"robot": robot.name, "window_s": seconds, "windows": windows,
            "quiet_late_fraction_median": round(quiet_median, 5),
            "quiet_late_fraction_max": round(max(late("quiet")), 5),
            "late_fraction_median": medians,
            "worst_late_fraction": {kind: max(late(kind)) for kind in services},
            "target": "each hostile service's median within 0.5 points of the quiet median",
            "target_holds": all(v - quiet_median <= 0.005 for v in medians.values())}
