"""One robot and one input, as the console runs them: the ``ConsoleSession`` value, and the
``LoopStarter`` that starts each session's loop process with the console's configuration."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import pinocchio as pin

from console.camera.relay import CameraRelay
from console.config import ConsoleConfig
from console.params import Params
from console.pipeline.collision import KeepOutBox
from console.pipeline.controller import ResumePoint
from console.pipeline.trial import TrialSpec
from console.robots.config import Robot
from console.runner import LoopSpec
from console.runtime import inbox
from console.runtime.loop_process import LoopProcess
from console.runtime.trials import TrialKeeper
from console.ui.gizmo_drive import GizmoDrive
from console.ui.scene import ConsoleScene


@dataclass(frozen=True)
class ConsoleSession:
    """What one robot and one input make: the loop process driving the arm, the scene
    drawn for it, its trials and (with the gizmo input) the gizmo. Built whole by the
    ``Supervisor`` and replaced whole on a switch or a restart, so a reader never meets one
    robot's scene over another's loop."""

    robot: Robot
    input_spec: str
    loop: LoopProcess
    scene: ConsoleScene
    trials: TrialKeeper
    trial_spec: TrialSpec | None  # the buoy trial this robot offers
    gizmo: GizmoDrive | None  # the gizmo, when it is the input
    web_page: str | None  # the webcam or gamepad page's address, if any

    @property
    def gizmo_target(self) -> pin.SE3 | None:
        """Where the gizmo input asks the tool to go (None with another input)."""
        return self.gizmo.target if self.gizmo is not None else None


@dataclass
class LoopStarter:
    """Starts a loop process for a robot and an input, with the console's configuration."""

    config: ConsoleConfig
    camera: CameraRelay | None
    record: Path | None  # the first loop's recording (it covers that robot and input only)
    trial_override: TrialSpec | None  # the command line's trial, until the first session

    def start(self, robot: Robot, input_spec: str, params: Params,
              keep_out: tuple[KeepOutBox, ...] | None = None,
              resume: ResumePoint | None = None,
              gizmo_target: pin.SE3 | None = None) -> LoopProcess:
        """LoopProcessError (with the reason) when it cannot start. A web page drives the
        arm only with the key of the tab in control (none yet)."""
        c = self.config
        trial = self.trial_override or robot.settings.trial
        config = replace(c, loop=replace(c.loop, input_spec=input_spec),
                         run=replace(c.run, record=self.record))
        loop = LoopProcess(LoopSpec(
            robot.settings, params, config,
            trial=trial if input_spec == "demo" else None, keep_out=keep_out, resume=resume,
            gizmo_target=inbox.GizmoTarget.of(gizmo_target.rotation, gizmo_target.translation)
            if input_spec == "gizmo" and gizmo_target is not None else None),
            camera=self.camera.channel if self.camera is not None else None)
        self.record = None
        return loop
