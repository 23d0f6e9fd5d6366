"""``LoopActions``: the console's ``ConsoleActions``, each request into the loop's inbox.

The session they act on is the supervisor's (replaced whole on a switch or a restart), so
every request reads it afresh. The loop checks each request again on its own tick; what a
tab shows of a request (the keep-out volumes, a switch, a restart) changes under the
console's lock, as everything the UI thread draws does.
"""

from __future__ import annotations

from typing import Any

import pinocchio as pin

from console.params import Params
from console.pipeline.collision import KeepOutBox
from console.pipeline.controller import Command
from console.runtime import inbox
from console.ui.gizmo_drive import put
from console.ui.session import ConsoleSession
from console.ui.supervisor import Supervisor


class LoopActions:
    """What the panels ask (on viser's threads), for the supervisor's session.

    Built before the supervisor (the tabs' panels hold it), then ``bind``-ed to it: no
    panel exists to ask anything before the first session is built."""

    def __init__(self, lock: Any) -> None:
        self._lock = lock
        self._supervisor: Supervisor | None = None

    def bind(self, supervisor: Supervisor) -> None:
        self._supervisor = supervisor

    @property
    def supervisor(self) -> Supervisor:
        assert self._supervisor is not None, "LoopActions used before bind()"
        return self._supervisor

    @property
    def session(self) -> ConsoleSession:
        return self.supervisor.session

    @property
    def params(self) -> Params:
        return self.supervisor.params

    @property
    def keep_out(self) -> tuple[KeepOutBox, ...]:
        return self.supervisor.keep_out

    def command(self, cmd: Command) -> None:
        self.session.loop.post(inbox.SendCommand(cmd))

    def emergency_stop(self) -> None:
        """From any signed-in tab, on viser's event loop: straight into the loop's inbox."""
        self.session.loop.post(inbox.SendCommand(Command.ESTOP))

    def set_params(self, params: Params) -> None:
        if self.session.loop.post(inbox.SetParams(params)) is None:
            self.supervisor.params = params

    def set_keep_out(self, volumes: tuple[KeepOutBox, ...]) -> None:
        """Replace the keep-out volumes: to the control loop, then on screen."""
        with self._lock:
            volumes = tuple(volumes)
            if self.session.loop.post(inbox.SetKeepOut(volumes)) is None:
                self.supervisor.show_keep_out(volumes)

    def switch(self, robot_name: str, input_spec: str) -> None:
        with self._lock:
            self.supervisor.switch(robot_name, input_spec)

    def restart_loop(self, cid: int | None = None) -> None:
        with self._lock:
            self.supervisor.restart(cid)

    def start_trial(self, operator: str) -> None:
        session = self.session
        if session.trial_spec is not None:
            session.trials.start(session.trial_spec, operator)

    def abort_trial(self) -> None:
        self.session.loop.post(inbox.AbortTrial())

    def move_gizmo(self, pose: pin.SE3) -> None:
        """Put the target gizmo somewhere, as if the operator had dragged it there."""
        session = self.session
        if session.gizmo is not None:
            session.gizmo.move(pose)
        else:
            put(session.scene.gizmo, pose)
