"""The console's session, built and replaced whole; the loop process watched.

A switch to another robot or input stops the loop (never two loops on one arm), starts the
new one and rebuilds the scene and every tab's panels; one that cannot start is said, and
the console goes on with what it had, locked. A loop that exits or stops publishing is
down: it is killed, every tab says so, and a restart comes back from its last snapshot.
Everything here runs under the console's lock (the caller's).
"""

from __future__ import annotations

import logging

import pinocchio as pin
import viser

from console.camera.relay import CameraRelay
from console.config import TrialOptions
from console.foxglove_live import FoxgloveLive
from console.params import Params
from console.pipeline.collision import KeepOutBox
from console.recording.trial_results import TrialResults
from console.robots.config import Robot, load_robot
from console.runtime.loop import LoopReport, Snapshot
from console.runtime.loop_process import LoopProcess, LoopProcessError
from console.runtime.trials import TrialKeeper, operator_name
from console.ui.gizmo_drive import GizmoDrive
from console.ui.scene import ConsoleScene, operator_view
from console.ui.session import ConsoleSession, LoopStarter
from console.ui.tab_registry import TabRegistry

log = logging.getLogger("console.ui")


class Supervisor:
    def __init__(self, starter: LoopStarter, params: Params, server: viser.ViserServer,
                 tabs: TabRegistry, camera: CameraRelay | None, results: TrialResults,
                 auto_trial: TrialOptions | None) -> None:
        self._starter = starter
        self.params = params  # in force: a new loop starts with them
        self._server = server
        self._tabs = tabs
        self._camera = camera
        self._results = results
        self._auto_trial = auto_trial  # the command line's trial runs once
        self.foxglove: FoxgloveLive | None = None  # told of each new robot
        self.keep_out: tuple[KeepOutBox, ...] = ()
        self.loop_down: str | None = None  # why the control loop is not running
        self.loop_report: LoopReport | None = None  # the last loop's, once it stopped
        self.loop_restarts = 0
        self._page_said: str | None = None  # the web page last told on the console's log
        self._session: ConsoleSession | None = None

    @property
    def session(self) -> ConsoleSession:
        assert self._session is not None, "no session yet"
        return self._session

    def start_loop(self, robot: Robot, input_spec: str, last: Snapshot | None = None,
                   gizmo_target: pin.SE3 | None = None) -> LoopProcess:
        """A loop process for this robot and input, going on from the ``last`` snapshot's
        arm and volumes when given; LoopProcessError when it cannot start."""
        return self._starter.start(
            robot, input_spec, self.params,
            keep_out=last.keep_out if last is not None else None,
            resume=last.resume if last is not None else None, gizmo_target=gizmo_target)

    def build(self, robot: Robot, input_spec: str, loop: LoopProcess,
              gizmo_target: pin.SE3 | None = None, rebuilt: bool = False) -> None:
        """A session over a loop that runs: the scene, then every signed-in tab's panels."""
        if self._camera is not None:
            self._camera.set_robot(robot.settings)
        if self.foxglove is not None and self.foxglove.robot is not robot:
            self.foxglove.set_robot(robot)
        trial_spec = self._starter.trial_override or robot.settings.trial
        self._starter.trial_override = None  # for the robot it started with
        first = loop.snapshot()
        assert first is not None
        self.keep_out = first.keep_out
        if first.web_page is not None and first.web_page != self._page_said:
            print(f"{input_spec} page: {first.web_page} (open it from the link under Control "
                  "in the tab in control: that link carries the browser's key)", flush=True)
        self._page_said = first.web_page
        position, look_at = operator_view(robot)
        self._server.initial_camera.position = position
        self._server.initial_camera.look_at = look_at
        scene = ConsoleScene(self._server, robot, gizmo_is_input=input_spec == "gizmo")
        scene.show_buoys(trial_spec)
        scene.show_keep_out(self.keep_out)
        gizmo = GizmoDrive(scene.gizmo, gizmo_target or robot.initial_pose, loop.post,
                           self._tabs.lease.is_holder) if input_spec == "gizmo" else None
        if gizmo is not None and gizmo_target is not None:
            gizmo.move(gizmo_target)  # on screen where the operator left it
        auto, self._auto_trial = self._auto_trial, None
        trials = TrialKeeper(loop, robot.name, input_spec, self._results,
                             auto_start=auto.spec if auto and trial_spec else None,
                             operator=operator_name(auto.operator) if auto else "anonymous")
        self._session = ConsoleSession(robot, input_spec, loop, scene, trials, trial_spec,
                                       gizmo, first.web_page)  # the scene takes snapshots now
        self.loop_down = None
        self._tabs.use(self._session, rebuilt)

    def _rebuild(self, robot: Robot, input_spec: str, loop: LoopProcess,
                 gizmo_target: pin.SE3 | None) -> None:
        self._server.scene.reset()  # everything in the scene is this robot's
        self.build(robot, input_spec, loop, gizmo_target, rebuilt=True)

    def stop_loop(self) -> None:
        loop = self.session.loop
        snap = loop.snapshot()
        self.loop_report = loop.stop() or self.loop_report
        if snap is not None and snap.recording is not None:
            print(f"recording {snap.recording} ended", flush=True)

    def switch(self, robot_name: str, input_spec: str) -> None:
        """Reload with another robot or input (the arm holds while the scene is rebuilt).
        One that cannot start is said, and the console goes on with what it had (locked,
        from where the arm is)."""
        last = self.session
        robot = last.robot if robot_name == last.robot.name else load_robot(robot_name)
        snap = last.loop.snapshot()
        self.stop_loop()  # never two loops driving one arm
        gizmo = None
        try:
            loop = self.start_loop(robot, input_spec)
        except LoopProcessError as exc:
            log.error("switch to %s / %s failed: %s", robot_name, input_spec, exc)
            self._tabs.tell_everyone("Switch failed", f"{robot_name}, {input_spec}: {exc}. "
                                     "Back to what was running, locked.")
            robot, input_spec, gizmo = last.robot, last.input_spec, last.gizmo_target
            try:
                loop = self.start_loop(robot, input_spec, snap, gizmo)
            except LoopProcessError as again:
                self._failed(f"the control loop could not start again: {again}")
                return
        self._rebuild(robot, input_spec, loop, gizmo)

    def restart(self, cid: int | None = None) -> None:
        """After the loop process failed: a new one, going on from the last snapshot's arm
        (locked, if it had been started), with the same volumes and tuning."""
        if self.loop_down is None:
            return
        holder = self._tabs.lease.holder
        if cid is not None and holder not in (None, cid):
            self._tabs.note(cid, "**Cannot restart:** another tab is in control")
            return
        last = self.session
        snap = last.loop.snapshot()
        last.loop.kill()
        try:
            loop = self.start_loop(last.robot, last.input_spec, snap, last.gizmo_target)
        except LoopProcessError as exc:
            self._failed(f"the restart failed: {exc}")
            return
        self.loop_restarts += 1
        self._rebuild(last.robot, last.input_spec, loop, last.gizmo_target)
        log.warning("control loop restarted (%d)", self.loop_restarts)

    def show_keep_out(self, volumes: tuple[KeepOutBox, ...]) -> None:
        """Volumes the loop took: in force, in the scene and in every tab's panel."""
        self.keep_out = volumes
        self.session.scene.show_keep_out(volumes)
        for console in self._tabs:
            console.panel.show_keep_out(volumes)

    def _failed(self, reason: str) -> None:
        self.loop_down = reason
        log.error("%s", reason)
        self._tabs.show_loop_down(reason, alert=False)

    def watch(self) -> None:
        """Called by the UI thread: a loop that exited or stopped publishing is down. A
        stuck one is killed, so that nothing more reaches the arm from it."""
        if self.loop_down is not None:
            return
        loop = self.session.loop
        reason = loop.down()
        if reason is None:
            return
        self.loop_down = reason
        loop.kill()
        log.error("control loop down: %s", reason)
        print(f"error: {reason}; the arm holds (restart from the console)", flush=True)
        self._tabs.show_loop_down(reason, alert=True)
