"""``sensor_msgs/msg/JointState`` in CDR, byte for byte as ROS 2 puts it on the wire.

Used both ways: the measured states a driver's ``joint_state_broadcaster`` publishes, and
the ``joint_state`` command interface. What comes in is checked whole before anything
reads it: every name once, as many positions as names, velocities as many or none (a
driver may publish positions only), every value finite. A zero stamp is kept as it is
(some drivers stamp nothing); efforts are not read.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from console.ros.types import from_cdr, msg_type, to_cdr

JOINT_STATE = "sensor_msgs/msg/JointState"
_Msg = msg_type(JOINT_STATE)
_Header = msg_type("std_msgs/msg/Header")
_Time = msg_type("builtin_interfaces/msg/Time")


class BadJointState(ValueError):
    """A payload that is not a usable JointState (the reason is the message)."""


@dataclass(frozen=True)
class DecodedJointState:
    stamp_s: float  # the header's, wall time (0 from a driver that stamps nothing)
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray  # zeros when the message had none
    has_velocity: bool


def encode_joint_state(names: Sequence[str], position: np.ndarray, velocity: np.ndarray,
                       stamp_wall_s: float) -> bytes:
    """CDR bytes of a JointState (no efforts), stamped ``stamp_wall_s`` (ROS's wall time)."""
    sec = math.floor(stamp_wall_s)
    msg = _Msg(
        header=_Header(stamp=_Time(sec=sec, nanosec=min(int((stamp_wall_s - sec) * 1e9),
                                                        999_999_999)), frame_id=""),
        name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=np.asarray(velocity, dtype=np.float64),
        effort=np.zeros(0, dtype=np.float64),
    )
    return to_cdr(msg, JOINT_STATE)


def decode_joint_state(payload: bytes) -> DecodedJointState:
    """The JointState in ``payload``; ``BadJointState`` with the reason when unusable
    (garbage, a name twice, a length mismatch, NaN or inf)."""
    try:
        msg: Any = from_cdr(payload, JOINT_STATE)  # rosbags: untyped
    except Exception as exc:  # rosbags raises several types on truncated or foreign data
        raise BadJointState(f"not a CDR JointState ({type(exc).__name__})") from exc
    names = tuple(str(n) for n in msg.name)
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise BadJointState(f"names {', '.join(twice[:5])[:120]} twice")
    position = np.asarray(msg.position, dtype=float)
    velocity = np.asarray(msg.velocity, dtype=float)
    if len(position) != len(names):
        raise BadJointState(f"{len(names)} names but {len(position)} positions")
    has_velocity = len(velocity) > 0
    if not has_velocity:
        velocity = np.zeros(len(names))  # drivers may leave velocity out
    if len(velocity) != len(names):
        raise BadJointState(f"{len(names)} names but {len(velocity)} velocities")
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(velocity))):
        raise BadJointState("non-finite joint values")
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    return DecodedJointState(stamp, names, position, velocity, has_velocity)
