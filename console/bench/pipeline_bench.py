"""Time one frame from raw JSON text to the command handed to the link.

Real Leap frames (a recording from shared/data/leap if present, else the scripted
operator's) are fed one per tick to a running controller; each sample times
``Controller.tick`` plus ``link.send``: parsing, validation, mapping, input filters, IK,
output filters and the velocity limit.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from console.inputs.demo import ScriptedOperator
from console.inputs.replay import load_leap_recording
from console.links.base import JointState
from console.links.sim import SimulatedArm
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
        demo = ScriptedOperator()
        base = [json.loads(demo.frame_at(i / 110)) for i in range(1000)]
    out: list[str] = []
    t_us = 0
    for i in range(n):
        f = dict(base[i % len(base)])
        t_us += 9000
        f["timestamp"] = t_us
        out.append(json.dumps(f))
    return out


def run_pipeline_bench(robot: Robot, n: int) -> dict:
    frames = bench_frames(n + 1)
    controller = Controller(robot, Params())
    link = SimulatedArm(robot.joint_names, np.concatenate([controller.q_arm, controller.q_hand]),
                        np.concatenate([robot.kinematics.max_velocity, robot.hand_max_velocity]))
    dt = 1 / 120
    controller.tick(0.0, dt, [frames[0]])
    controller.command(Command.START)
    times = np.empty(n)
    ik_ran = 0
    for i in range(n):
        now = (i + 1) * dt
        t0 = time.perf_counter()
        tick = controller.tick(now, dt, [frames[i + 1]])
        link.send(JointState(now, robot.joint_names, tick.q, tick.velocity))
        times[i] = time.perf_counter() - t0
        ik_ran += tick.ik_time_s is not None
    ms = times * 1e3
    return {"robot": robot.name, "n": n, "p50_ms": round(float(np.median(ms)), 4),
            "p99_ms": round(float(np.percentile(ms, 99)), 4), "ik_ran_fraction":
            round(ik_ran / n, 4), "final_state": controller.states.state.value}
