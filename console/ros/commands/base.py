"""The small base every command interface derives from, and what they all raise.

A *command interface* is how one ROS 2 controller takes joint positions: one message type
on one topic, the values in the controller's own joint order. Both ends use it: the
console encodes (``encode``), and a controller, or ``arm-sim`` playing one, decodes
(``decode``) into a ``JointTarget``: the points the controller is asked to pass through.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from console.ros.types import from_cdr, msg_type, to_cdr


class BadCommand(ValueError):
    """A command message a controller would refuse (the reason is the message)."""


@dataclass(frozen=True)
class TargetPoint:
    """Where the joints should be ``time_from_start_s`` after the command arrives (0: at
    once), and how fast they should move there (None: not said)."""

    time_from_start_s: float
    position: np.ndarray
    velocity: np.ndarray | None = None


@dataclass(frozen=True)
class JointTarget:
    """What one command asks of a controller: ``points`` for ``names`` (the controller's
    joints in its order), in time order."""

    names: tuple[str, ...]
    points: tuple[TargetPoint, ...]
    start_wall_s: float = 0.0  # when the points' times count from (0: as it arrives)


def check_joints(joints: Sequence[str], what: str) -> tuple[str, ...]:
    """``joints`` as a tuple if non-empty, each named once; ValueError otherwise."""
    out = tuple(joints)
    if not out:
        raise ValueError(f"{what}: no joints")
    twice = sorted({j for j in out if out.count(j) > 1})
    if twice:
        raise ValueError(f"{what}: {', '.join(twice)} named twice")
    return out


class CommandInterface(ABC):
    """One controller's command message for ``joints`` (its order).

    Subclasses set ``name`` (as ``--command-interface`` spells it), ``typename`` (the
    ROS 2 message type) and ``default_topic`` (relative: the namespace goes in front), and
    write ``encode`` and ``decode``.
    """

    name: ClassVar[str]
    typename: ClassVar[str]
    default_topic: ClassVar[str]

    def __init__(self, joints: Sequence[str]) -> None:
        self.joints = check_joints(joints, f"the {self.name} interface")

    @abstractmethod
    def encode(self, position: np.ndarray, velocity: np.ndarray, stamp_wall_s: float) -> bytes:
        """The CDR message commanding ``position`` (rad or m, one per joint of
        ``joints``, in that order), moving at ``velocity`` now."""

    @abstractmethod
    def decode(self, payload: bytes) -> JointTarget:
        """What a controller reads in ``payload``; ``BadCommand`` with the reason a
        controller would give for refusing it."""

    def describe(self) -> str:
        n = len(self.joints)
        return f"{self.name} ({self.typename}, {n} joint{'' if n == 1 else 's'})"

    # Shared by the subclasses ------------------------------------------------------------

    def _msg(self, typename: str) -> Any:
        return msg_type(typename)

    def _to_cdr(self, msg: Any) -> bytes:
        return to_cdr(msg, self.typename)

    def _from_cdr(self, payload: bytes) -> Any:
        try:
            return from_cdr(payload, self.typename)
        except Exception as exc:  # rosbags raises several types on truncated or foreign data
            short = self.typename.rsplit("/", 1)[-1]
            raise BadCommand(f"not a CDR {short} ({type(exc).__name__})") from exc

    def _values(self, values: Any, what: str) -> np.ndarray:
        """``values`` as floats, one per joint and finite; BadCommand otherwise."""
        out = np.asarray(values, dtype=float)
        if out.shape != (len(self.joints),):
            raise BadCommand(f"{len(out)} {what} for the {len(self.joints)} joints "
                             f"{', '.join(self.joints)}")
        if not np.all(np.isfinite(out)):
            raise BadCommand(f"non-finite {what}")
        return out

    def _check(self, position: np.ndarray, velocity: np.ndarray) -> None:
        """The console's side: what it encodes is one finite value per joint."""
        for values, what in ((position, "positions"), (velocity, "velocities")):
            try:
                self._values(values, what)
            except BadCommand as exc:
                raise ValueError(str(exc)) from None
