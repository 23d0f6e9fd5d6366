"""sensor_msgs/msg/JointState in CDR, byte for byte as ROS 2 puts it on the wire.

The serialiser is rosbags' (the console's one type store, ``console.ros.types``),
including the 4-byte CDR encapsulation header that rmw and zenoh-bridge-ros2dds carry, so
a ROS 2 driver behind the bridge reads what the console writes and the console reads what
the driver publishes.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from console.links.base import JointState
from console.ros.types import from_cdr, msg_type, to_cdr

JOINT_STATE = "sensor_msgs/msg/JointState"
_Msg = msg_type(JOINT_STATE)
_Header = msg_type("std_msgs/msg/Header")
_Time = msg_type("builtin_interfaces/msg/Time")


class BadMessage(ValueError):
    """A payload that is not a usable JointState (the reason is the message)."""


def encode_joint_state(js: JointState, stamp_wall_s: float | None = None) -> bytes:
    """CDR bytes of ``js``; the header stamp is wall time (ROS's convention), now unless
    given."""
    t = time.time() if stamp_wall_s is None else stamp_wall_s
    sec = math.floor(t)
    msg = _Msg(
        header=_Header(stamp=_Time(sec=sec, nanosec=min(int((t - sec) * 1e9), 999_999_999)),
                       frame_id=""),
        name=list(js.names),
        position=np.asarray(js.position, dtype=np.float64),
        velocity=np.asarray(js.velocity, dtype=np.float64),
        effort=np.zeros(0, dtype=np.float64),
    )
    return to_cdr(msg, JOINT_STATE)


def decode_joint_state(payload: bytes) -> JointState:
    """A JointState from CDR bytes; raises ``BadMessage`` with the reason when unusable
    (garbage, a length mismatch, NaN or inf)."""
    try:
        msg: Any = from_cdr(payload, JOINT_STATE)  # rosbags: untyped
    except Exception as exc:  # rosbags raises several types on truncated or foreign data
        raise BadMessage(f"not a CDR JointState ({type(exc).__name__})") from exc
    names = tuple(str(n) for n in msg.name)
    position = np.asarray(msg.position, dtype=float)
    velocity = np.asarray(msg.velocity, dtype=float)
    if len(position) != len(names):
        raise BadMessage(f"{len(names)} names but {len(position)} positions")
    if len(velocity) == 0:
        velocity = np.zeros(len(names))  # drivers may leave velocity out
    if len(velocity) != len(names):
        raise BadMessage(f"{len(names)} names but {len(velocity)} velocities")
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(velocity))):
        raise BadMessage("non-finite joint values")
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    return JointState(stamp, names, position, velocity)
