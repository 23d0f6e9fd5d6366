"""The links' JointState to and from ROS 2 CDR (``console.ros.joint_states`` does the
bytes, with the checks on what comes in), so a ROS 2 driver behind the bridge or on
rmw_zenoh reads what the console writes and the console reads what the driver publishes.
"""

from __future__ import annotations

import time

from console.links.base import JointState
from console.ros import joint_states
from console.ros.joint_states import BadJointState as BadMessage

__all__ = ["BadMessage", "decode_joint_state", "encode_joint_state"]


def encode_joint_state(js: JointState, stamp_wall_s: float | None = None) -> bytes:
    """CDR bytes of ``js``; the header stamp is wall time (ROS's convention), now unless
    given."""
    t = time.time() if stamp_wall_s is None else stamp_wall_s
    return joint_states.encode_joint_state(js.names, js.position, js.velocity, t)


def decode_joint_state(payload: bytes) -> JointState:
    """A JointState from CDR bytes; raises ``BadMessage`` with the reason when unusable."""
    d = joint_states.decode_joint_state(payload)
    return JointState(d.stamp_s, d.names, d.position, d.velocity)
