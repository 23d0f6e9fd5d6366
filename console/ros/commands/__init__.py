"""How ROS 2 controllers take joint commands: one interface a file behind
``CommandInterface`` (``base``), and the ``CommandPlan`` that says which controller gets
which joints on which topic (``plan``).

- ``joint_state``: ``sensor_msgs/msg/JointState`` on ``joint_commands``
- ``forward_position``: ``std_msgs/msg/Float64MultiArray`` on
  ``forward_position_controller/commands``
- ``joint_trajectory``: ``trajectory_msgs/msg/JointTrajectory`` on
  ``joint_trajectory_controller/joint_trajectory``
- ``float32_array``: ``std_msgs/msg/Float32MultiArray`` on ``command/joint_positions``
"""

from console.ros.commands.base import BadCommand, CommandInterface, JointTarget, TargetPoint
from console.ros.commands.plan import (
    INTERFACES,
    NONE,
    CommandChoice,
    CommandPlan,
    CommandRoute,
    Ros2Choices,
    check_choices,
    command_plan,
    ros2_choices_from_table,
)

__all__ = ["INTERFACES", "NONE", "BadCommand", "CommandChoice", "CommandInterface",
           "CommandPlan", "CommandRoute", "JointTarget", "Ros2Choices", "TargetPoint",
           "check_choices", "command_plan", "ros2_choices_from_table"]
