"""The hardware-link interface: ROS-style JointState in both directions."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class JointState:
    """As sensor_msgs/JointState: names, positions (rad or m), velocities."""

    stamp_s: float
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray


class HardwareLink(Protocol):
    def send(self, command: JointState) -> None:
        """Hand one command to the arm; must not block the control loop."""

    def measured(self) -> JointState | None:
        """The latest measured joint state, or None before the first one."""

    @property
    def connected(self) -> bool:
        """False while the arm is unreachable; the controller holds and re-locks."""

    def close(self) -> None: ...
