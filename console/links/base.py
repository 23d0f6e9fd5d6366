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
    def state_count(self) -> int:
        """How many measured states have come so far: the watchdog's heartbeat."""

    @property
    def connected(self) -> bool:
        """False once the link itself is down (closed); the watchdog on ``state_count``
        decides whether the arm is there."""

    def close(self) -> None: ...
