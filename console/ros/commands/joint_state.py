"""``joint_state``: ``sensor_msgs/msg/JointState`` on ``joint_commands``, joints by name.

What ``topic_based_hardware_interfaces`` (a ros2_control stack over topics, such as a
MuJoCo or Isaac simulation) and the console's own ``arm-sim`` take. Each joint is named,
so the order does not matter; a joint named twice, a missing joint or a length that does
not match the names is refused; joints the controller does not have are ignored.
"""

from __future__ import annotations

import numpy as np

from console.ros.commands.base import BadCommand, CommandInterface, JointTarget, TargetPoint
from console.ros.joint_states import BadJointState, decode_joint_state, encode_joint_state


class JointStateCommand(CommandInterface):
    name = "joint_state"
    typename = "sensor_msgs/msg/JointState"
    default_topic = "joint_commands"

    def encode(self, position: np.ndarray, velocity: np.ndarray, stamp_wall_s: float) -> bytes:
        self._check(position, velocity)
        return encode_joint_state(self.joints, position, velocity, stamp_wall_s)

    def decode(self, payload: bytes) -> JointTarget:
        try:
            state = decode_joint_state(payload)
        except BadJointState as exc:
            raise BadCommand(str(exc)) from exc
        where = {n: i for i, n in enumerate(state.names)}
        missing = [j for j in self.joints if j not in where]
        if missing:
            raise BadCommand(f"lacks {', '.join(missing)}")
        pick = np.array([where[j] for j in self.joints], dtype=int)
        velocity = state.velocity[pick] if state.has_velocity else None
        return JointTarget(self.joints, (TargetPoint(0.0, state.position[pick], velocity),))
