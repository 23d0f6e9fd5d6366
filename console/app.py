"""Wire a robot, an input, the simulated link and an optional recorder into a run."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from console.inputs.base import InputSource
from console.inputs.demo import ScriptedOperator
from console.inputs.replay import ReplaySource
from console.links.sim import SimulatedArm
from console.params import Params
from console.pipeline.controller import Controller
from console.recording.mcap_recorder import McapRecorder
from console.robots.config import Robot
from console.runtime.loop import ControlLoop, Snapshot

# After a finite input ends, keep ticking this long so the hold (hand lost) is recorded.
DRAIN_S = 0.5


@dataclass(frozen=True)
class RunOptions:
    input_spec: str = "demo"
    speed: float = 1.0
    auto_start: bool = False
    duration_s: float | None = None
    record: Path | None = None
    rate_hz: float = 120.0
    status_every_s: float = 5.0
    quiet: bool = False


def make_source(spec: str, speed: float) -> InputSource:
    """``demo`` or ``replay:FILE`` (a Leap .json.gz recording or a console .mcap)."""
    if spec == "demo":
        return ScriptedOperator()
    if spec.startswith("replay:"):
        path = Path(spec[len("replay:"):])
        if not path.is_file():
            raise ValueError(f"no such recording: {path}")
        return ReplaySource.from_file(path, speed)
    raise ValueError(f"unknown input {spec!r}: use demo or replay:FILE")


def simulated_arm(controller: Controller) -> SimulatedArm:
    """The embedded link for a controller's robot, starting where the controller is."""
    robot = controller.robot
    return SimulatedArm(robot.joint_names, np.concatenate([controller.q_arm, controller.q_hand]),
                        np.concatenate([robot.kinematics.max_velocity, robot.hand_max_velocity]))


def make_loop(robot: Robot, params: Params, options: RunOptions,
              source: InputSource | None) -> ControlLoop:
    controller = Controller(robot, params)
    link = simulated_arm(controller)
    recorder = None
    if options.record is not None:
        recorder = McapRecorder(options.record, robot.kinematics.base_frame, metadata={
            "robot": robot.name, "input": options.input_spec, "rate_hz": str(options.rate_hz),
        })
    return ControlLoop(controller, source, link, rate_hz=options.rate_hz, recorder=recorder,
                       auto_start=options.auto_start)


class StatusPrinter:
    def __init__(self, out: TextIO, every_s: float, quiet: bool) -> None:
        self.out = out
        self.every_s = every_s
        self.quiet = quiet
        self._next = every_s

    def __call__(self, snap: Snapshot) -> None:
        for t in snap.tick.transitions:
            print(f"[{t.time_s:7.2f} s] {t.before.value} -> {t.after.value}: {t.message}",
                  file=self.out, flush=True)
        if not self.quiet and snap.tick.time_s >= self._next:
            self._next += self.every_s
            s = snap.stats
            ee = snap.tick.ee_pose.translation
            print(f"[{snap.tick.time_s:7.2f} s] {snap.tick.state.value}: loop {s.loop_hz:5.1f} Hz,"
                  f" input {s.input_hz:5.1f} Hz, IK p50 {s.ik_ms_p50:.2f} ms, tool at "
                  f"({ee[0]:+.3f}, {ee[1]:+.3f}, {ee[2]:+.3f}) m, rejected "
                  f"{sum(s.rejections.values())}", file=self.out, flush=True)


def run_headless(robot: Robot, params: Params, options: RunOptions,
                 out: TextIO = sys.stdout) -> int:
    source = make_source(options.input_spec, options.speed)
    loop = make_loop(robot, params, options, source)
    loop.on_tick = StatusPrinter(out, options.status_every_s, options.quiet)
    print(f"robot {robot.name}, input {options.input_spec}, loop {options.rate_hz:g} Hz"
          + (f", recording to {options.record}" if options.record else ""), file=out, flush=True)
    loop.start()
    ended_at: float | None = None
    try:
        while loop.running:
            time.sleep(0.02)
            elapsed = loop.elapsed_s()
            if options.duration_s is not None and elapsed >= options.duration_s:
                break
            if source.finished:
                ended_at = elapsed if ended_at is None else ended_at
                if elapsed - ended_at >= DRAIN_S:
                    break
    except KeyboardInterrupt:
        print("interrupted", file=out)
    finally:
        loop.stop()
    if loop.error is not None:
        print(f"error: the control loop stopped: {loop.error!r}", file=sys.stderr)
        return 1
    snap = loop.snapshot()
    if snap is not None:
        s = snap.stats
        rejected = ", ".join(f"{k} {v}" for k, v in sorted(s.rejections.items())) or "none"
        print(f"done: {s.ticks} ticks, {s.late_ticks} late ({s.late_fraction:.2%}), "
              f"final state {snap.tick.state.value}, rejected frames: {rejected}",
              file=out, flush=True)
    return 0
