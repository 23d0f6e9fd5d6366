"""The runner: a robot, an input, a link and an optional recorder wired into a control
loop (``LoopSpec`` -> ``build_loop``), and the console without a browser (``run_headless``,
``run_trial_headless``).

A ``LoopSpec`` is plain data, so the browser console's loop process builds its loop from
the very same one. The headless runner runs the loop in its own process, through the same
``LoopHandle`` interface (``console.runtime.handle``): with no UI in the process there is
nothing for the loop to share its interpreter with.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from console.config import ConsoleConfig, ReachOptions, TrialOptions
from console.inputs.base import InputSource
from console.inputs.demo import ScriptedOperator
from console.inputs.gizmo import GizmoOperator
from console.inputs.leap_service import DEFAULT_URL as LEAP_URL
from console.inputs.leap_service import LeapServiceSource
from console.inputs.replay import ReplaySource, bundled_recordings, recording_path
from console.inputs.web_input import DEFAULT_PORT as WEB_PORT
from console.inputs.web_input import BrowserHandSource
from console.links.base import HardwareLink
from console.links.sim import SimulatedArm
from console.params import Params
from console.pipeline.collision import KeepOutBox
from console.pipeline.controller import Controller, ResumePoint
from console.pipeline.mapping import palm_offset_mm
from console.pipeline.states import input_kind
from console.pipeline.trial import TrialSpec
from console.recording.mcap_recorder import McapRecorder
from console.recording.trial_results import TrialRecord, TrialResults
from console.robots.config import Robot, RobotSettings, build_robot
from console.runtime.inbox import GizmoTarget
from console.runtime.loop import ControlLoop, Snapshot
from console.runtime.priority import freeze_startup_heap
from console.runtime.signals import raise_if_stop_requested
from console.runtime.trials import TrialKeeper, operator_name
from console.runtime.watch import Watch
from console.web.origin import is_loopback
from console.web.tls import TlsFiles

if TYPE_CHECKING:
    from console.links.zenoh_link import ZenohOptions

# After a finite input ends, keep ticking this long so the hold (hand lost) is recorded.
DRAIN_S = 0.5


def demo_for_trial(robot: Robot, trial: TrialSpec, scale_m_per_mm: float) -> ScriptedOperator:
    """The scripted operator aiming its hand at this trial's buoys."""
    home = robot.initial_pose.translation
    axis_map = robot.settings.axis_map
    return ScriptedOperator(
        left_mm=palm_offset_mm(np.array(trial.left.centre_m) - home, axis_map, scale_m_per_mm),
        right_mm=palm_offset_mm(np.array(trial.right.centre_m) - home, axis_map,
                                scale_m_per_mm))


# The inputs a loop is built from by name (``loop_source``): besides these, ``replay:FILE``.
LIVE_INPUTS = ("gizmo", "demo", "leap", "webcam", "gamepad", "xr")


def input_names() -> list[str]:
    """Every input the console offers by name: the live ones, then each recording that
    comes with the console as ``replay:NAME``."""
    return [*LIVE_INPUTS, *(f"replay:{name}" for name in bundled_recordings())]


def make_source(spec: str, speed: float, demo: ScriptedOperator | None = None,
                leap_url: str = LEAP_URL, web_host: str = "127.0.0.1",
                web_port: int = WEB_PORT, web_key: str | None = None,
                web_open: bool = False, allow_origins: tuple[str, ...] = (),
                web_tls: TlsFiles | None = None) -> InputSource:
    """``demo``, ``leap`` (the Leap service at leap_url), ``webcam``, ``gamepad`` or
    ``xr`` (the console's web pages, served on web_host:web_port, over HTTPS with
    ``web_tls``: only a page with ``web_key`` drives
    the arm, or any page of their origin when ``web_open``) or ``replay:FILE`` (a Leap
    .json.gz recording or a console .mcap; a bundled recording by its name)."""
    if spec == "demo":
        return demo or ScriptedOperator()
    if spec == "leap":
        return LeapServiceSource(leap_url)
    if spec in ("webcam", "gamepad", "xr"):
        return BrowserHandSource(spec, web_host, web_port, accept_key=web_key,
                                 open_access=web_open, allow_origins=allow_origins,
                                 tls=web_tls)
    if spec.startswith("replay:"):
        path = recording_path(spec[len("replay:"):])
        if not path.is_file():
            raise ValueError(f"no such recording: {path} (the bundled ones: "
                             f"{', '.join(bundled_recordings())})")
        return ReplaySource.from_file(path, speed)
    raise ValueError(f"unknown input {spec!r}: use {', '.join(LIVE_INPUTS)} or replay:FILE")


def simulated_arm(controller: Controller) -> SimulatedArm:
    """The embedded link for a controller's robot, starting where the controller is."""
    robot = controller.robot
    return SimulatedArm(robot.joint_names, np.concatenate([controller.q_arm, controller.q_hand]),
                        np.concatenate([robot.kinematics.max_velocity, robot.hand_max_velocity]))


def make_link(controller: Controller, zenoh: ZenohOptions | None,
              sim: str = "servo", camera: bool = True,
              reach: ReachOptions | None = None) -> HardwareLink:
    """The embedded simulated arm (the servo model, or MuJoCo), the arm at the far end
    of a Zenoh session, or a Reach arm over its own protocol."""
    if reach is not None:
        from console.links.reach_link import open_reach_link
        from console.reach import ARMS

        robot = controller.robot
        if robot.name not in ARMS:
            raise ValueError(f"--link reach drives a Reach arm (--robot "
                             f"{' or '.join(ARMS)}), not {robot.name}")
        return open_reach_link(ARMS[robot.name], robot.joint_names, reach.udp, reach.serial,
                               reach.rs485)
    if zenoh is None and sim == "mujoco":
        from console.links.mujoco_arm import MujocoLink, arm_in_scene

        return MujocoLink(arm_in_scene(controller.robot, np.concatenate(
            [controller.q_arm, controller.q_hand])), camera=camera)
    if zenoh is None:
        return simulated_arm(controller)
    from console.links.zenoh_link import ZenohLink, robot_plan

    robot = controller.robot
    # A hand no controller takes stays where it starts, if the driver's states omit it.
    hold = dict(zip(robot.hand_names, robot.hand_initial.tolist(), strict=True))
    return ZenohLink(robot.joint_names, zenoh, robot_plan(zenoh, robot), hold)


@dataclass(frozen=True)
class LoopSpec:
    """Everything a control loop is built from: plain data (a loop process is given it)."""

    robot: RobotSettings
    params: Params
    config: ConsoleConfig
    trial: TrialSpec | None = None  # the demo operator aims at these buoys
    keep_out: tuple[KeepOutBox, ...] | None = None  # None: the robot's own
    resume: ResumePoint | None = None  # go on from an earlier loop's arm
    gizmo_target: GizmoTarget | None = None  # the gizmo input's pose at start (else home)


def loop_source(robot: Robot, spec: LoopSpec, out: TextIO | None = None) -> InputSource:
    """The input a loop spec names: the gizmo, the demo (at the trial's buoys when there
    is a trial), or whatever ``make_source`` makes of it."""
    loop, web = spec.config.loop, spec.config.web
    if loop.input_spec == "gizmo":
        gizmo = GizmoOperator(robot.initial_pose, robot.settings.axis_map,
                              spec.params.scale_m_per_mm)
        if spec.gizmo_target is not None:
            gizmo.set_target(spec.gizmo_target.pose())
        return gizmo
    demo = demo_for_trial(robot, spec.trial, spec.params.scale_m_per_mm) \
        if loop.input_spec == "demo" and spec.trial is not None else None
    source = make_source(loop.input_spec, loop.speed, demo, loop.leap_url, web.host,
                         web.web_port, web_key=web.page_key, web_open=web.pages_open,
                         allow_origins=web.allow_origins, web_tls=web.tls)
    if out is not None and isinstance(source, BrowserHandSource):
        key = f"?key={web.page_key}" if web.page_key else ""
        print(f"{source.kind} page: {source.page_url}{key}", file=out, flush=True)
    return source


def build_loop(spec: LoopSpec, robot: Robot | None = None,
               out: TextIO | None = None, watch: Watch | None = None) -> ControlLoop:
    """The loop a spec describes (the robot built from its settings unless given);
    ``watch``: who watches its arm (the browser console's loop process), None: nobody."""
    robot = robot if robot is not None else build_robot(spec.robot)
    source = loop_source(robot, spec, out)
    try:
        return make_loop(robot, spec.params, spec.config, source, keep_out=spec.keep_out,
                         resume=spec.resume, watch=watch)
    except BaseException:
        source.close()
        raise


def make_loop(robot: Robot, params: Params, config: ConsoleConfig, source: InputSource | None,
              *, keep_out: tuple[KeepOutBox, ...] | None = None,
              resume: ResumePoint | None = None, watch: Watch | None = None) -> ControlLoop:
    loop, link_config, record = config.loop, config.link, config.run.record
    controller = Controller(robot, params)
    controller.states.set_input(input_kind(loop.input_spec))
    if keep_out is not None:
        controller.set_keep_out(keep_out)
    if resume is not None:
        controller.resume(resume)  # before the link: the simulated arm starts there
    link = make_link(controller, link_config.zenoh, link_config.sim, link_config.camera,
                     link_config.reach)
    recorder = None
    if record is not None:
        record.parent.mkdir(parents=True, exist_ok=True)
        recorder = McapRecorder(record, robot.kinematics.base_frame, metadata={
            "robot": robot.name, "input": loop.input_spec, "rate_hz": str(loop.rate_hz),
            "link": "zenoh" if link_config.zenoh else "reach" if link_config.reach
            else f"sim ({link_config.sim})",
            "params": json.dumps(params.to_dict()),
        })
    return ControlLoop(controller, source, link, rate_hz=loop.rate_hz, recorder=recorder,
                       auto_start=loop.auto_start, watch=watch)


class StatusPrinter:
    """A headless console's terminal: state changes as they come, figures now and then.
    It reads only what the snapshot carries."""

    def __init__(self, out: TextIO, every_s: float, quiet: bool) -> None:
        self.out = out
        self.every_s = every_s
        self.quiet = quiet
        self._next = every_s
        self._source_said = ""

    def __call__(self, snap: Snapshot) -> None:
        said = snap.input_status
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


def headless_loop(robot: Robot, params: Params, config: ConsoleConfig, out: TextIO,
                  trial: TrialSpec | None = None) -> ControlLoop:
    """The loop of a console without a browser UI (no tab to be in control): a web page
    needs the run's page key, except on loopback without one."""
    web = config.web
    config = replace(config, web=replace(
        web, pages_open=web.page_key is None and is_loopback(web.host)))
    loop = build_loop(LoopSpec(robot.settings, params, config, trial=trial), robot, out)
    loop.on_tick = StatusPrinter(out, config.run.status_every_s, config.run.quiet)
    return loop


def _finished(loop: ControlLoop) -> bool:
    return loop.source is not None and loop.source.finished


def run_headless(robot: Robot, params: Params, config: ConsoleConfig,
                 out: TextIO = sys.stdout) -> int:
    from console.foxglove_live import FoxgloveLive, live_frame
    from console.web.ports import ensure_port_free

    web, run = config.web, config.run
    if web.foxglove_port is not None:
        ensure_port_free("127.0.0.1", web.foxglove_port)
    loop = headless_loop(robot, params, config, out)
    print(f"robot {robot.name}, input {config.loop.input_spec}, loop "
          f"{config.loop.rate_hz:g} Hz, link {loop.link.describe()}"
          + (f", recording to {run.record}" if run.record else ""), file=out, flush=True)
    foxglove = None
    if web.foxglove_port is not None:
        foxglove = FoxgloveLive(robot, lambda: live_frame(loop.snapshot()),
                                web.foxglove_port, allow_origins=web.allow_origins)
        print(f"foxglove at {foxglove.url}", file=out, flush=True)
    freeze_startup_heap()
    loop.start()
    ended_at: float | None = None
    try:
        while loop.running:
            time.sleep(0.02)
            raise_if_stop_requested()  # a signal whose interrupt was swallowed on its way
            elapsed = loop.elapsed_s()
            if config.loop.duration_s is not None and elapsed >= config.loop.duration_s:
                break
            if _finished(loop):
                ended_at = elapsed if ended_at is None else ended_at
                if elapsed - ended_at >= DRAIN_S:
                    break
    except KeyboardInterrupt:
        print("interrupted", file=out)
    finally:
        if foxglove is not None:
            foxglove.close()
        report = loop.stop()
    if loop.error is not None:
        print(f"error: the control loop stopped: {loop.error!r}", file=sys.stderr)
        return 1
    if run.report is not None:
        run.report.write_text(json.dumps(report.as_dict()))
    snap = loop.snapshot()
    if snap is not None:
        rejected = ", ".join(f"{k} {v}" for k, v in sorted(report.rejected_frames.items())) \
            or "none"
        late = report.late_ticks / report.ticks if report.ticks else 0.0
        print(f"done: {report.ticks} ticks, {report.late_ticks} late ({late:.2%}), "
              f"final state {snap.tick.state.value}, rejected frames: {rejected}",
              file=out, flush=True)
    return 0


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


def run_trial_headless(robot: Robot, params: Params, config: ConsoleConfig,
                       trial: TrialOptions, out: TextIO = sys.stdout
                       ) -> tuple[int, dict[str, Any]]:
    """Run one buoy trial without a browser: start the arm when the hand is seen, start
    the trial when the arm runs, stop when the trial ends. Returns (exit code, result)."""
    loop = headless_loop(robot, params, replace(
        config, loop=replace(config.loop, auto_start=True)), out, trial.spec)
    keeper = TrialKeeper(loop, robot.name, config.loop.input_spec,
                         TrialResults(trial.sessions) if trial.sessions is not None else None,
                         auto_start=trial.spec, operator=operator_name(trial.operator))
    freeze_startup_heap()
    loop.start()
    record: TrialRecord | None = None
    ended_at: float | None = None
    try:
        while loop.running and record is None:
            time.sleep(0.02)
            raise_if_stop_requested()
            snap = loop.snapshot()
            if snap is None:
                continue
            record = keeper.observe(snap)
            if record is None and _finished(loop):
                ended_at = loop.elapsed_s() if ended_at is None else ended_at
                if loop.elapsed_s() - ended_at >= DRAIN_S:
                    _abort_and_wait(loop, keeper.started)
                    snap = loop.snapshot()
                    record = keeper.observe(snap) if snap is not None else None
                    break
    except KeyboardInterrupt:
        _abort_and_wait(loop, keeper.started)
        snap = loop.snapshot()
        record = keeper.observe(snap) if snap is not None else None
    finally:
        loop.stop()
    if loop.error is not None:
        print(f"error: the control loop stopped: {loop.error!r}", file=sys.stderr)
        return 1, {}
    if record is None:
        reason = "the arm never started running" if not keeper.started \
            else "the trial did not end"
        return 1, {"outcome": "failed", "left_buoy_s": None, "total_s": None,
                   "reason": reason}
    result = {"outcome": record.outcome, "left_buoy_s": record.left_buoy_s,
              "right_buoy_s": record.right_buoy_s, "total_s": record.total_s,
              "reason": record.reason, "robot": robot.name, "input": config.loop.input_spec,
              "preset": record.preset}
    if trial.sessions is not None:
        result["id"] = record.id
        result["saved_to"] = str(TrialResults(trial.sessions).path)
    return 0, result
