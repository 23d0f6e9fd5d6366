"""Wire a robot, an input, the simulated link and an optional recorder into a run."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from console.inputs.base import InputSource
from console.inputs.demo import ScriptedOperator
from console.inputs.leap_service import DEFAULT_URL as LEAP_URL
from console.inputs.leap_service import LeapServiceSource
from console.inputs.replay import ReplaySource, bundled_recordings, recording_path
from console.inputs.web_input import DEFAULT_PORT as WEB_PORT
from console.inputs.web_input import BrowserHandSource
from console.links.base import HardwareLink
from console.links.sim import SimulatedArm
from console.params import Params
from console.pipeline.controller import Controller
from console.pipeline.mapping import palm_offset_mm
from console.pipeline.states import State
from console.pipeline.trial import TrialSpec
from console.recording.mcap_recorder import McapRecorder
from console.recording.trial_results import TrialRecord, TrialResults
from console.robots.config import Robot
from console.runtime.loop import ControlLoop, Snapshot
from console.web.origin import is_loopback

if TYPE_CHECKING:
    from console.links.zenoh_link import ZenohOptions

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
    leap_url: str = LEAP_URL
    web_host: str = "127.0.0.1"
    web_port: int = WEB_PORT
    # The key a webcam or gamepad page must carry (a headless console's access token);
    # None: on loopback any page of the console's own origin drives the arm, elsewhere none.
    web_key: str | None = None
    allow_origins: tuple[str, ...] = ()  # more names the web pages are reached by
    zenoh: ZenohOptions | None = None  # the arm over Zenoh; None: the embedded simulated arm
    report: Path | None = None  # on exit, the run's counts as JSON


def run_report(loop: ControlLoop) -> dict[str, object]:
    """What a run did, for whoever drives it from outside (tests, benchmarks, a soak)."""
    snap = loop.snapshot()
    link = loop.link
    return {
        "ticks": loop.ticks,
        "late_ticks": snap.stats.late_ticks if snap else 0,
        "final_state": snap.tick.state.value if snap else None,
        "commands_sent": loop.commands_sent,
        "commands_withheld": loop.commands_withheld,
        "states_received": link.state_count,
        "states_refused": dict(getattr(link, "rejected", {})),
        "rejected_frames": dict(snap.stats.rejections) if snap else {},
    }


def demo_for_trial(robot: Robot, trial: TrialSpec, scale_m_per_mm: float) -> ScriptedOperator:
    """The scripted operator aiming its hand at this trial's buoys."""
    home = robot.initial_pose.translation
    axis_map = robot.settings.axis_map
    return ScriptedOperator(
        left_mm=palm_offset_mm(np.array(trial.left.centre_m) - home, axis_map, scale_m_per_mm),
        right_mm=palm_offset_mm(np.array(trial.right.centre_m) - home, axis_map,
                                scale_m_per_mm))


def make_source(spec: str, speed: float, demo: ScriptedOperator | None = None,
                leap_url: str = LEAP_URL, web_host: str = "127.0.0.1",
                web_port: int = WEB_PORT, web_key: str | None = None,
                web_open: bool = False, allow_origins: tuple[str, ...] = ()) -> InputSource:
    """``demo``, ``leap`` (the Leap service at leap_url), ``webcam`` or ``gamepad`` (the
    console's web pages, served on web_host:web_port: only a page with ``web_key`` drives
    the arm, or any page of their origin when ``web_open``) or ``replay:FILE`` (a Leap
    .json.gz recording or a console .mcap; a bundled recording by its name)."""
    if spec == "demo":
        return demo or ScriptedOperator()
    if spec == "leap":
        return LeapServiceSource(leap_url)
    if spec in ("webcam", "gamepad"):
        return BrowserHandSource(spec, web_host, web_port, accept_key=web_key,
                                 open_access=web_open, allow_origins=allow_origins)
    if spec.startswith("replay:"):
        path = recording_path(spec[len("replay:"):])
        if not path.is_file():
            raise ValueError(f"no such recording: {path} (the bundled ones: "
                             f"{', '.join(bundled_recordings())})")
        return ReplaySource.from_file(path, speed)
    raise ValueError(f"unknown input {spec!r}: use demo, leap, webcam, gamepad, gizmo or "
                     "replay:FILE")


def simulated_arm(controller: Controller) -> SimulatedArm:
    """The embedded link for a controller's robot, starting where the controller is."""
    robot = controller.robot
    return SimulatedArm(robot.joint_names, np.concatenate([controller.q_arm, controller.q_hand]),
                        np.concatenate([robot.kinematics.max_velocity, robot.hand_max_velocity]))


def make_link(controller: Controller, zenoh: ZenohOptions | None) -> HardwareLink:
    """The embedded simulated arm, or the arm at the far end of a Zenoh session."""
    if zenoh is None:
        return simulated_arm(controller)
    from console.links.zenoh_link import ZenohLink

    return ZenohLink(controller.robot.joint_names, zenoh)


def make_loop(robot: Robot, params: Params, options: RunOptions,
              source: InputSource | None) -> ControlLoop:
    controller = Controller(robot, params)
    link = make_link(controller, options.zenoh)
    recorder = None
    if options.record is not None:
        options.record.parent.mkdir(parents=True, exist_ok=True)
        recorder = McapRecorder(options.record, robot.kinematics.base_frame, metadata={
            "robot": robot.name, "input": options.input_spec, "rate_hz": str(options.rate_hz),
            "link": "zenoh" if options.zenoh else "sim",
            "params": json.dumps(params.to_dict()),
        })
    return ControlLoop(controller, source, link, rate_hz=options.rate_hz, recorder=recorder,
                       auto_start=options.auto_start)


def source_status(source: InputSource | None) -> str:
    """What a live source says of itself (its connection, its device), or ""."""
    describe = getattr(source, "describe", None)
    return describe() if callable(describe) else ""


class StatusPrinter:
    def __init__(self, out: TextIO, every_s: float, quiet: bool,
                 source: InputSource | None = None) -> None:
        self.out = out
        self.every_s = every_s
        self.quiet = quiet
        self._next = every_s
        self._source = source
        self._source_said = ""

    def __call__(self, snap: Snapshot) -> None:
        said = source_status(self._source)
        if said != self._source_said:
            self._source_said = said
            print(f"[{snap.tick.time_s:7.2f} s] input: {said}", file=self.out, flush=True)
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


def headless_source(options: RunOptions, demo: ScriptedOperator | None = None,
                    out: TextIO = sys.stdout) -> InputSource:
    """The input of a console without a browser UI (no tab to be in control): a web page
    needs the access token as its key, except on loopback without one."""
    source = make_source(options.input_spec, options.speed, demo, options.leap_url,
                         options.web_host, options.web_port, web_key=options.web_key,
                         web_open=options.web_key is None and is_loopback(options.web_host),
                         allow_origins=options.allow_origins)
    if isinstance(source, BrowserHandSource):
        key = f"?key={options.web_key}" if options.web_key else ""
        print(f"{source.kind} page: {source.page_url}{key}", file=out, flush=True)
    return source


def run_headless(robot: Robot, params: Params, options: RunOptions,
                 out: TextIO = sys.stdout) -> int:
    source = headless_source(options, out=out)
    loop = make_loop(robot, params, options, source)
    loop.on_tick = StatusPrinter(out, options.status_every_s, options.quiet, source)
    print(f"robot {robot.name}, input {options.input_spec}, loop {options.rate_hz:g} Hz, "
          f"link {loop.link.describe()}"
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
    if options.report is not None:
        options.report.write_text(json.dumps(run_report(loop)))
    snap = loop.snapshot()
    if snap is not None:
        s = snap.stats
        rejected = ", ".join(f"{k} {v}" for k, v in sorted(s.rejections.items())) or "none"
        print(f"done: {s.ticks} ticks, {s.late_ticks} late ({s.late_fraction:.2%}), "
              f"final state {snap.tick.state.value}, rejected frames: {rejected}",
              file=out, flush=True)
    return 0


@dataclass(frozen=True)
class TrialOptions:
    spec: TrialSpec
    operator: str = "anonymous"
    preset: str = "adaptive"
    sessions: Path | None = Path("sessions")  # None: do not keep the result


def _abort_and_wait(loop: ControlLoop, started: bool, timeout_s: float = 1.0) -> None:
    """Abort a running trial and wait until the loop has applied it."""
    if not started:
        return
    loop.abort_trial()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        snap = loop.snapshot()
        if snap is not None and snap.trial is not None and snap.trial.ended:
            return
        time.sleep(0.01)


def run_trial_headless(robot: Robot, params: Params, options: RunOptions, trial: TrialOptions,
                       out: TextIO = sys.stdout) -> tuple[int, dict]:
    """Run one buoy trial without a browser: start the arm when the hand is seen, start
    the trial when the arm runs, stop when the trial ends. Returns (exit code, result)."""
    demo = demo_for_trial(robot, trial.spec, params.scale_m_per_mm)
    source = headless_source(options, demo, out)
    loop = make_loop(robot, params, replace(options, auto_start=True), source)
    loop.on_tick = StatusPrinter(out, options.status_every_s, options.quiet, source)
    loop.start()
    started = False
    ended_at: float | None = None
    try:
        while loop.running:
            time.sleep(0.02)
            snap = loop.snapshot()
            if snap is None:
                continue
            if not started and snap.tick.state is State.RUNNING:
                loop.start_trial(trial.spec)
                started = True
            if snap.trial is not None and snap.trial.ended:
                break
            if source.finished:
                ended_at = loop.elapsed_s() if ended_at is None else ended_at
                if loop.elapsed_s() - ended_at >= DRAIN_S:
                    _abort_and_wait(loop, started)
                    break
    except KeyboardInterrupt:
        _abort_and_wait(loop, started)
    finally:
        loop.stop()
    snap = loop.snapshot()
    status = snap.trial if snap is not None else None
    if loop.error is not None:
        print(f"error: the control loop stopped: {loop.error!r}", file=sys.stderr)
        return 1, {}
    if status is None or not status.ended:
        reason = "the arm never started running" if not started else "the trial did not end"
        return 1, {"outcome": "failed", "left_buoy_s": None, "total_s": None,
                   "reason": reason}
    result = {"outcome": status.phase.value, "left_buoy_s": status.left_buoy_s,
              "right_buoy_s": status.right_buoy_s, "total_s": status.total_s,
              "reason": status.reason, "robot": robot.name, "input": options.input_spec}
    if trial.sessions is not None:
        store = TrialResults(trial.sessions)
        record = TrialRecord.of(status, operator=trial.operator, input_spec=options.input_spec,
                                robot=robot.name, preset=trial.preset,
                                params=params.to_dict())
        store.add(record)
        result["id"] = record.id
        result["saved_to"] = str(store.path)
    return 0, result
