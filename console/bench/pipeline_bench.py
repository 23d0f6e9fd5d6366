"""Time one frame from raw JSON text to the command handed to the link.

Real Leap frames (the roll-and-pitch recording from shared/data/leap if present, else the
scripted operator's sweep) are fed one per tick to a running controller; each sample times
``Controller.tick`` plus ``link.send``: parsing, validation, mapping, input filters, IK,
output filters, the velocity limit and the collision guard. The same frames run twice,
interleaved tick by tick, through one controller with the collision check and one without,
so the guard's cost is the difference of two figures taken under the same machine load;
the distance query on its own is timed at the commanded configurations too.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from console.app import simulated_arm
from console.inputs.demo import ScriptedOperator
from console.inputs.replay import load_leap_recording
from console.links.base import JointState
from console.params import Params
from console.pipeline.controller import Command, Controller
from console.robots.config import Robot
from console.robots.paths import REPO_ROOT

RECORDING = REPO_ROOT.parent / "shared" / "data" / "leap" / "rollAndPitchCropped.json.gz"


def bench_frames(n: int, recording: Path = RECORDING) -> list[str]:
    """n frame texts with increasing timestamps (a recording looped, or the demo)."""
    if recording.is_file():
        base = [json.loads(f.raw) for f in load_leap_recording(recording)]
        base = [f for f in base if any(h.get("type") == "right" for h in f.get("hands", []))]
    else:
        # The demo operator's sweep to the left buoy (from 3 s): a moving hand, so IK runs.
        demo = ScriptedOperator()
        base = [json.loads(demo.frame_at(3.0 + i / 110)) for i in range(440)]
    out: list[str] = []
    t_us = 0
    for i in range(n):
        f = dict(base[i % len(base)])
        t_us += 9000
        f["timestamp"] = t_us
        out.append(json.dumps(f))
    return out


def _summary(ms: np.ndarray, with_ik: np.ndarray) -> dict:
    out = {"p50_ms": round(float(np.median(ms)), 4),
           "p99_ms": round(float(np.percentile(ms, 99)), 4)}
    if with_ik.any():
        # The dead band holds most frames of a steady hand: the frames that reach the IK
        # are the expensive ones, reported on their own.
        out["with_ik_p50_ms"] = round(float(np.median(ms[with_ik])), 4)
        out["with_ik_p99_ms"] = round(float(np.percentile(ms[with_ik], 99)), 4)
    return out


def run_pipeline_bench(robot: Robot, n: int) -> dict:
    frames = bench_frames(n + 1)
    dt = 1 / 120
    runs = {}
    for check in (True, False):
        controller = Controller(robot, Params(collision_check=check))
        controller.tick(0.0, dt, [frames[0]])
        controller.command(Command.START)
        runs[check] = (controller, simulated_arm(controller), np.empty(n),
                       np.zeros(n, dtype=bool))
    queries = np.empty(n)
    for i in range(n):
        now = (i + 1) * dt
        for check, (controller, link, times, with_ik) in runs.items():
            t0 = time.perf_counter()
            tick = controller.tick(now, dt, [frames[i + 1]])
            link.send(JointState(now, robot.joint_names, tick.q, tick.velocity))
            times[i] = time.perf_counter() - t0
            with_ik[i] = tick.ik_time_s is not None
            if check:
                t0 = time.perf_counter()
                controller.collision.clearance(tick.q,
                                               controller.params.collision_slow_distance_m)
                queries[i] = time.perf_counter() - t0
    guarded, _, times, with_ik = runs[True]
    _, _, plain_times, plain_with_ik = runs[False]
    return {"robot": robot.name, "n": n, **_summary(times * 1e3, with_ik),
           "ik_ran_fraction": round(float(with_ik.mean()), 4),
           "final_state": guarded.states.state.value,
           "collision_pairs": len(guarded.collision.pairs),
           "collision_query_p50_ms": round(float(np.median(queries) * 1e3), 4),
           "without_collision_check": _summary(plain_times * 1e3, plain_with_ik)}
