"""The hardware-link interface: ROS-style JointState in both directions; and what some
links also do (``LinkFeatures``, each with a default): report what happened to the arm
(``LinkEvent`` values), carry the vehicle's camera, count the states they refused."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from console.camera.frames import CameraFrame

import numpy as np


@dataclass(frozen=True)
class JointState:
    """As sensor_msgs/JointState: names, positions (rad or m), velocities."""

    stamp_s: float
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray


def in_joint_order(js: JointState, names: tuple[str, ...]) -> JointState:
    """``js`` with the joints ``names`` picked by name, in that order: a driver may list
    joints in its own order, or carry more. ValueError naming the joints it lacks."""
    if js.names == names:
        return js
    where = {n: i for i, n in enumerate(js.names)}
    missing = [n for n in names if n not in where]
    if missing:
        raise ValueError(f"lacks {', '.join(missing)}")
    pick = np.array([where[n] for n in names], dtype=int)
    return JointState(js.stamp_s, names, np.asarray(js.position)[pick],
                      np.asarray(js.velocity)[pick])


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

    def describe(self) -> str:
        """What the link says of itself, for the operator (where the arm is, states seen)."""

    def close(self) -> None: ...


@dataclass(frozen=True)
class Contact:
    """An arm body began or stopped touching an obstacle (a simulated arm's physics)."""

    body: str
    with_body: str
    touching: bool
    force_n: float | None = None  # the normal force as it began (None as it ends)

    kind = "contact"

    def detail(self) -> dict[str, object]:
        """As recorded under ``/console/events``."""
        out: dict[str, object] = {"body": self.body, "with": self.with_body}
        if self.force_n is not None:
            out["force_n"] = self.force_n
        out["touching"] = self.touching
        return out


@dataclass(frozen=True)
class PhysicsReset:
    """The physics diverged and the simulator reset the arm (``resets`` so far)."""

    joint: str
    resets: int

    kind = "physics_reset"

    def detail(self) -> dict[str, object]:
        return {"joint": self.joint, "resets": self.resets}


@dataclass(frozen=True)
class HardwareFault:
    """A device of the arm reports other faults than before (none: cleared), in words."""

    joint: str
    device_id: int
    faults: tuple[str, ...]

    kind = "hardware_fault"

    def detail(self) -> dict[str, object]:
        return {"joint": self.joint, "device": self.device_id, "faults": list(self.faults)}


LinkEvent = Contact | PhysicsReset | HardwareFault


class LinkFeatures:
    """What a link may do beyond ``HardwareLink``, each with its default (none): a link
    class derives from it and overrides what it does; the control loop asks
    ``link_features_of(link)``."""

    def drain_events(self) -> list[LinkEvent]:
        """What happened since the last call (a simulated arm's contacts), oldest first."""
        return []

    def camera_frame(self) -> CameraFrame | None:
        """The newest camera frame, checked whole; None before the first (or without a
        camera)."""
        return None

    def camera_status(self) -> str:
        """What the camera says of itself (frames, age, what was dropped), or why none;
        "" without a camera."""
        return ""

    def refused_states(self) -> dict[str, int]:
        """Measured states refused, by reason."""
        return {}

    def emergency_stop(self, engaged: bool) -> None:
        """The operator's emergency stop engaged or reset. The control loop holds the
        command either way; a link whose arm can hold by itself tells it to."""


_NO_FEATURES = LinkFeatures()


def link_features_of(link: object) -> LinkFeatures:
    """What ``link`` does beyond ``HardwareLink`` (the defaults for a plain one)."""
    return link if isinstance(link, LinkFeatures) else _NO_FEATURES
