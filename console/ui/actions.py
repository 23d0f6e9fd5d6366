"""What a tab's panels may ask of the console: one typed interface, not callbacks.

``LoopActions`` (``ui.loop_actions``) implements it; a panel holds it with a ``may_act``
check of its own tab (only the tab in control acts; the emergency stop is for any
signed-in tab). Every request goes to the control loop's inbox, where it is checked again.
"""

from __future__ import annotations

from typing import Protocol

from console.params import Params
from console.pipeline.collision import KeepOutBox
from console.pipeline.controller import Command


class ConsoleActions(Protocol):
    @property
    def params(self) -> Params:
        """The parameters in force."""

    @property
    def keep_out(self) -> tuple[KeepOutBox, ...]:
        """The keep-out volumes in force."""

    def command(self, cmd: Command) -> None:
        """An operator command (start, pause, home, reset ...) for the next tick."""

    def emergency_stop(self) -> None:
        """Stop the arm now (from any signed-in tab)."""

    def set_params(self, params: Params) -> None:
        """A whole new set of parameters."""

    def set_keep_out(self, volumes: tuple[KeepOutBox, ...]) -> None:
        """Replace the keep-out volumes."""

    def switch(self, robot_name: str, input_spec: str) -> None:
        """Reload with another robot or input (the arm holds meanwhile)."""

    def start_trial(self, operator: str) -> None:
        """Start the robot's buoy trial for ``operator``."""

    def abort_trial(self) -> None: ...
