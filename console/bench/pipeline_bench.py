"""Time one frame from raw JSON text to the command handed to the link.

Real Leap frames (the bundled roll-and-pitch recording) are fed one per tick to a running
controller; each sample times
``Controller.tick`` plus ``link.send``: parsing, validation, mapping, input filters, IK,
output filters, the velocity limit and the collision guard. The same frames run twice,
interleaved tick by tick, through one controller with the collision check and one without,
so the guard's cost is the difference of two figures taken under the same machine load;
the distance query on its own is timed at the commanded configurations too.

Out of reach: a synthetic hand reaching 2 m past the arm's workspace and sweeping side
to side there (so every frame asks for a new unreachable pose), through the default and
the study preset tick by tick in one run: the tick times while unreachable. The study's
freeze spends the whole IK budget failing again on every such frame; the default starts
from the last nearest pose with its shorter budget.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from console.inputs.leap_json import direction_and_normal, frame_json, hand_json
from console.inputs.replay import load_leap_recording, recording_path
from console.links.base import JointState
from console.params import PRESETS, Params
from console.pipeline.controller import Command, Controller
from console.robots.config import Robot
from console.runner import simulated_arm

RECORDING = recording_path("rollAndPitchCropped")


def bench_frames(n: int, recording: Path = RECORDING) -> list[str]:
    """n frame texts with increasing timestamps (a recording looped)."""
    base = [json.loads(f.raw) for f in load_leap_recording(recording)]
    base = [f for f in base if any(h.get("type") == "right" for h in f.get("hands", []))]
    out: list[str] = []
    t_us = 0
    for i in range(n):
        f = dict(base[i % len(base)])
        t_us += 9000
        f["timestamp"] = t_us
        out.append(json.dumps(f))
    return out


def out_of_reach_frames(n: int) -> list[str]:
    """A hand that reaches away (2 m of tool past the workspace) over 1 s, then sweeps
    +-30 mm side to side at 0.5 Hz there."""
    direction, normal = direction_and_normal(0.0, 0.0, 0.0)
    out = []
    for k in range(n):
        t = k / 110.0
        reach = -400.0 * min(1.0, t)
        side = 30.0 * np.sin(2 * np.pi * 0.5 * max(0.0, t - 1.0))
        palm = np.array([side, 200.0, reach])
        out.append(json.dumps(frame_json(t, k + 1, [hand_json(palm, direction, normal)])))
    return out


def run_out_of_reach(robot: Robot, n: int) -> dict:
    frames = out_of_reach_frames(n + 1)
    dt = 1 / 110
    runs: dict[str, tuple[Controller, Any, list[float]]] = {}
    for name in ("adaptive", "study"):
        controller = Controller(robot, PRESETS[name])
        controller.tick(0.0, dt, [frames[0]])
        controller.command(Command.START)
        runs[name] = (controller, simulated_arm(controller), [])
    for i in range(n):
        now = (i + 1) * dt
        for controller, link, times in runs.values():
            t0 = time.perf_counter()
            tick = controller.tick(now, dt, [frames[i + 1]])
            link.send(JointState(now, robot.joint_names, tick.q, tick.velocity))
            elapsed = time.perf_counter() - t0
            if tick.state.value == "unreachable":
                times.append(elapsed)
    out = {}
    for name, (_, _, times) in runs.items():
        ms = np.array(times) * 1e3
        out[name] = {"unreachable_ticks": len(times),
                     "p50_ms": round(float(np.median(ms)), 4) if len(ms) else None,
                     "p99_ms": round(float(np.percentile(ms, 99)), 4) if len(ms) else None}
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
    runs: dict[str, tuple[Controller, Any, np.ndarray, np.ndarray]] = {}
    # The default with and without the collision guard, and the study's preset, tick by
    # tick under the same machine load.
    for key, params in (("guarded", Params()), ("plain", Params(collision_check=False)),
                        ("study", PRESETS["study"])):
        controller = Controller(robot, params)
        controller.tick(0.0, dt, [frames[0]])
        controller.command(Command.START)
        runs[key] = (controller, simulated_arm(controller), np.empty(n),
                     np.zeros(n, dtype=bool))
    queries = np.empty(n)
    for i in range(n):
        now = (i + 1) * dt
        for key, (controller, link, times, with_ik) in runs.items():
            t0 = time.perf_counter()
            tick = controller.tick(now, dt, [frames[i + 1]])
            link.send(JointState(now, robot.joint_names, tick.q, tick.velocity))
            times[i] = time.perf_counter() - t0
            with_ik[i] = tick.ik_time_s is not None
            if key == "guarded":
                t0 = time.perf_counter()
                controller.collision.clearance(tick.q,
                                               controller.params.collision_slow_distance_m)
                queries[i] = time.perf_counter() - t0
    guarded, _, times, with_ik = runs["guarded"]
    _, _, plain_times, plain_with_ik = runs["plain"]
    _, _, study_times, study_with_ik = runs["study"]
    return {"robot": robot.name, "n": n, **_summary(times * 1e3, with_ik),
           "ik_ran_fraction": round(float(with_ik.mean()), 4),
           "final_state": guarded.states.state.value,
           "collision_pairs": len(guarded.collision.pairs),
           "collision_query_p50_ms": round(float(np.median(queries) * 1e3), 4),
           "without_collision_check": _summary(plain_times * 1e3, plain_with_ik),
           "study_preset": _summary(study_times * 1e3, study_with_ik),
           "out_of_reach": run_out_of_reach(robot, n)}
