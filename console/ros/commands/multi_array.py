"""``forward_position`` and ``float32_array``: a bare array of positions, in the
controller's joint order.

``forward_position``: ``std_msgs/msg/Float64MultiArray`` on
``forward_position_controller/commands``, as ros2_controllers' ``forward_command_controller``
(``position_controllers/JointGroupPositionController``) takes it: no names, no stamp, no
time-out; an array whose length is not the controller's joint count is refused.

``float32_array``: ``std_msgs/msg/Float32MultiArray`` on ``command/joint_positions``, as
Reach Robotics' ROS 2 node for its arms takes it.

The layout is left empty (no dimensions, offset 0), as ``ros2 topic pub`` sends it; the
controllers read ``data`` alone.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from console.ros.commands.base import BadCommand, CommandInterface, JointTarget, TargetPoint


class _ArrayCommand(CommandInterface):
    dtype: ClassVar[type[np.floating]]

    def encode(self, position: np.ndarray, velocity: np.ndarray, stamp_wall_s: float) -> bytes:
        self._check(position, velocity)
        layout = self._msg("std_msgs/msg/MultiArrayLayout")(dim=[], data_offset=0)
        msg = self._msg(self.typename)(layout=layout,
                                      data=np.asarray(position, dtype=self.dtype))
        return self._to_cdr(msg)

    def decode(self, payload: bytes) -> JointTarget:
        msg = self._from_cdr(payload)
        if msg.layout.data_offset:
            raise BadCommand(f"a layout with data_offset {msg.layout.data_offset}")
        position = self._values(msg.data, "values")
        return JointTarget(self.joints, (TargetPoint(0.0, position),))


class ForwardPositionCommand(_ArrayCommand):
    name = "forward_position"
    typename = "std_msgs/msg/Float64MultiArray"
    default_topic = "forward_position_controller/commands"
    dtype = np.float64


class Float32ArrayCommand(_ArrayCommand):
    name = "float32_array"
    typename = "std_msgs/msg/Float32MultiArray"
    default_topic = "command/joint_positions"
    dtype = np.float32
