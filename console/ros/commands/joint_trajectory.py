"""``joint_trajectory``: ``trajectory_msgs/msg/JointTrajectory`` on
``joint_trajectory_controller/joint_trajectory``, one point a command.

What ros2_controllers' ``joint_trajectory_controller`` takes (and the drivers built on it:
Universal Robots' ``scaled_joint_trajectory_controller``, Kinova's ros2_kortex). The
controller replaces its trajectory with each message and splines from where the arm is
to the point, reached ``time_from_start`` after the stamp (zero: on arrival): linearly when
the point has positions only, by a cubic when it has velocities too. So what the console
fills in shapes the motion: ``time_from_start_s`` is how long the controller takes to
reach each command (a lag it adds), and ``with_velocity`` asks for the cubic, whose
velocity matches the command's at the point.

A controller refuses a trajectory that names a joint it does not have, names one twice or
leaves one out (partial goals are off by default), has no points, a point whose lengths
do not match the names, or points whose times do not increase.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from console.ros.commands.base import BadCommand, CommandInterface, JointTarget, TargetPoint

DEFAULT_TIME_FROM_START_S = 0.05


class JointTrajectoryCommand(CommandInterface):
    name = "joint_trajectory"
    typename = "trajectory_msgs/msg/JointTrajectory"
    default_topic = "joint_trajectory_controller/joint_trajectory"

    def __init__(self, joints: Sequence[str], *,
                 time_from_start_s: float = DEFAULT_TIME_FROM_START_S,
                 with_velocity: bool = True) -> None:
        super().__init__(joints)
        if not 0.0 < time_from_start_s <= 10.0:
            raise ValueError("a trajectory point's time_from_start is in (0, 10] s, not "
                             f"{time_from_start_s:g}")
        self.time_from_start_s = time_from_start_s
        self.with_velocity = with_velocity

    def describe(self) -> str:
        fill = "positions and velocities" if self.with_velocity else "positions"
        return (f"{super().describe()}, one point of {fill} "
                f"{self.time_from_start_s * 1e3:g} ms ahead")

    def encode(self, position: np.ndarray, velocity: np.ndarray, stamp_wall_s: float) -> bytes:
        self._check(position, velocity)
        time_ = self._msg("builtin_interfaces/msg/Time")
        duration = self._msg("builtin_interfaces/msg/Duration")
        sec = int(self.time_from_start_s)
        point = self._msg("trajectory_msgs/msg/JointTrajectoryPoint")(
            positions=np.asarray(position, dtype=np.float64),
            velocities=np.asarray(velocity if self.with_velocity else [], dtype=np.float64),
            accelerations=np.zeros(0), effort=np.zeros(0),
            time_from_start=duration(sec=sec, nanosec=round(
                (self.time_from_start_s - sec) * 1e9)))
        # A zero stamp: the controller starts the trajectory as it arrives (no clock shared).
        header = self._msg("std_msgs/msg/Header")(stamp=time_(sec=0, nanosec=0), frame_id="")
        msg = self._msg(self.typename)(header=header, joint_names=list(self.joints),
                                      points=[point])
        return self._to_cdr(msg)

    def decode(self, payload: bytes) -> JointTarget:
        msg = self._from_cdr(payload)
        names = [str(n) for n in msg.joint_names]
        unknown = [n for n in names if n not in self.joints]
        if unknown:
            raise BadCommand(f"names joints the controller does not have: "
                             f"{', '.join(unknown[:5])}")
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise BadCommand(f"names {', '.join(twice)} twice")
        missing = [j for j in self.joints if j not in names]
        if missing:
            raise BadCommand(f"leaves out {', '.join(missing)} (partial goals are off)")
        if not msg.points:
            raise BadCommand("no points")
        pick = np.array([names.index(j) for j in self.joints], dtype=int)
        points = []
        last_s = -1.0
        for i, p in enumerate(msg.points):
            at_s = p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
            if at_s <= last_s:
                raise BadCommand(f"point {i}'s time does not increase ({at_s:g} s)")
            last_s = at_s
            position = self._values(np.asarray(p.positions)[pick] if len(p.positions)
                                    == len(names) else p.positions, f"positions in point {i}")
            velocity = None
            if len(p.velocities):
                velocity = self._values(np.asarray(p.velocities)[pick]
                                        if len(p.velocities) == len(names) else p.velocities,
                                        f"velocities in point {i}")
            points.append(TargetPoint(at_s, position, velocity))
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        return JointTarget(self.joints, tuple(points), start_wall_s=stamp)
