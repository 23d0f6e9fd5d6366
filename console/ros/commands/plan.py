"""Which controllers the console commands, on which topics: a ``CommandPlan``, resolved
from what a robot's ``robot.toml`` (its ``[ros2]`` table) and the command line say.

The arm's joints go to one controller (``arm``); a gripper or hand with a controller of
its own gets a second command (``gripper``), or none. Every arm joint must be commanded,
each joint by one controller only, and a controller's joints are the robot's. Topics are
ROS 2 names: one starting with ``/`` is absolute, any other goes under the namespace.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from console.ros.commands.base import CommandInterface, check_joints
from console.ros.commands.joint_state import JointStateCommand
from console.ros.commands.joint_trajectory import (
    DEFAULT_TIME_FROM_START_S,
    JointTrajectoryCommand,
)
from console.ros.commands.multi_array import Float32ArrayCommand, ForwardPositionCommand

INTERFACES: dict[str, type[CommandInterface]] = {c.name: c for c in (
    JointStateCommand, ForwardPositionCommand, JointTrajectoryCommand, Float32ArrayCommand)}
NONE = "none"  # a gripper commanded by nobody
DEFAULT_STATE_TOPIC = "joint_states"
# A ROS 2 name: tokens of letters, digits and underscores (not starting with a digit)
# joined by "/"; "~" and substitutions are not taken.
_NAME = re.compile(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


@dataclass(frozen=True)
class CommandChoice:
    """What was said of one controller (None: not said, the default applies)."""

    interface: str | None = None  # a key of INTERFACES ("none" for the gripper)
    topic: str | None = None
    joints: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Ros2Choices:
    """What a robot's ``[ros2]`` table or the command line said; ``over`` puts one on
    top of another."""

    arm: CommandChoice = CommandChoice()
    gripper: CommandChoice = CommandChoice()
    state_topic: str | None = None
    namespace: str | None = None
    trajectory_time_s: float | None = None  # joint_trajectory's time_from_start
    trajectory_velocity: bool | None = None  # joint_trajectory's points carry velocities

    def over(self, under: Ros2Choices) -> Ros2Choices:
        """These choices, with ``under``'s where these said nothing."""
        def pick(a: Any, b: Any) -> Any:
            if dataclasses.is_dataclass(a) and not isinstance(a, type):
                return type(a)(**{f.name: pick(getattr(a, f.name), getattr(b, f.name))
                                  for f in dataclasses.fields(a)})
            return b if a is None else a
        merged: Ros2Choices = pick(self, under)
        return merged


@dataclass(frozen=True)
class CommandRoute:
    """One controller's command: ``interface`` on ``topic`` (a ROS 2 name, absolute)."""

    interface: CommandInterface
    topic: str

    @property
    def key(self) -> str:
        """The topic as a Zenoh key (zenoh-bridge-ros2dds's: no leading slash)."""
        return self.topic.lstrip("/")

    def describe(self) -> str:
        return f"{self.interface.describe()} on {self.topic}"


@dataclass(frozen=True)
class CommandPlan:
    arm: CommandRoute
    gripper: CommandRoute | None
    state_topic: str

    @property
    def routes(self) -> tuple[CommandRoute, ...]:
        return (self.arm,) if self.gripper is None else (self.arm, self.gripper)

    @property
    def state_key(self) -> str:
        return self.state_topic.lstrip("/")

    @property
    def commanded(self) -> tuple[str, ...]:
        """Every joint some controller is commanded, the arm's first."""
        return tuple(j for r in self.routes for j in r.interface.joints)

    def describe(self) -> str:
        said = f"arm: {self.arm.describe()}"
        if self.gripper is not None:
            said += f"; gripper: {self.gripper.describe()}"
        return said + f"; states from {self.state_topic}"


def topic_name(topic: str, namespace: str, what: str) -> str:
    """``topic`` resolved as ROS 2 resolves a name: absolute as it is, relative under
    ``namespace``. ValueError naming ``what`` for a name ROS 2 would not take."""
    if not _NAME.fullmatch(topic):
        raise ValueError(f"{what}: {topic!r} is not a ROS 2 topic name (letters, digits, "
                         "'_' and '/')")
    if topic.startswith("/"):
        return topic
    return f"{namespace}/{topic}" if namespace else f"/{topic}"


def namespace_name(namespace: str) -> str:
    """``namespace`` as ``/a/b`` ("" for none); ValueError if ROS 2 would not take it."""
    ns = namespace.strip().rstrip("/")
    if not ns or ns == "/":
        return ""
    if not _NAME.fullmatch(ns):
        raise ValueError(f"the ROS namespace {namespace!r} is not a ROS 2 name")
    return ns if ns.startswith("/") else "/" + ns


def _interface(name: str, joints: Sequence[str], choices: Ros2Choices) -> CommandInterface:
    if name == JointTrajectoryCommand.name:
        return JointTrajectoryCommand(
            joints, time_from_start_s=choices.trajectory_time_s or DEFAULT_TIME_FROM_START_S,
            with_velocity=True if choices.trajectory_velocity is None
            else choices.trajectory_velocity)
    return INTERFACES[name](joints)


def _known(name: str | None, what: str, allow_none: bool = False) -> None:
    names = [*INTERFACES, *([NONE] if allow_none else [])]
    if name is not None and name not in names:
        raise ValueError(f"{what}: {name!r} is not a command interface ({', '.join(names)})")


def check_choices(choices: Ros2Choices) -> None:
    """What can be checked of ``choices`` before the robot is known (names, topics, the
    trajectory's time); ValueError with the reason."""
    _known(choices.arm.interface, "the arm's command interface")
    _known(choices.gripper.interface, "the gripper's command interface", allow_none=True)
    namespace = namespace_name(choices.namespace or "")
    for topic, what in ((choices.arm.topic, "the command topic"),
                        (choices.gripper.topic, "the gripper's command topic"),
                        (choices.state_topic, "the state topic")):
        if topic is not None:
            topic_name(topic, namespace, what)
    for joints, what in ((choices.arm.joints, "the controller's joints"),
                         (choices.gripper.joints, "the gripper's joints")):
        if joints is not None:
            check_joints(joints, what)
    if choices.trajectory_time_s is not None:
        JointTrajectoryCommand(("_",), time_from_start_s=choices.trajectory_time_s)


def command_plan(choices: Ros2Choices, arm_joints: Sequence[str],
                 hand_joints: Sequence[str] = ()) -> CommandPlan:
    """The plan ``choices`` make for a robot of ``arm_joints`` and ``hand_joints``;
    ValueError with the reason when they do not make one.

    Defaults: the arm's controller takes ``joint_state`` on ``joint_commands`` (or the
    interface's own topic); with ``joint_state`` and no gripper controller, the hand's
    joints ride in the arm's message (as one JointState names them all), otherwise the
    arm's controller takes the arm joints alone. The gripper's controller takes the hand
    joints the arm's does not, on the topic given (drivers name their own)."""
    arm_joints, hand_joints = tuple(arm_joints), tuple(hand_joints)
    robot_joints = arm_joints + hand_joints
    _known(choices.arm.interface, "the arm's command interface")
    _known(choices.gripper.interface, "the gripper's command interface", allow_none=True)
    namespace = namespace_name(choices.namespace or "")
    arm_name = choices.arm.interface or JointStateCommand.name
    gripper_name = choices.gripper.interface or NONE
    if choices.arm.joints is not None:
        arm_commanded = check_joints(choices.arm.joints, "the controller's joints")
    elif arm_name == JointStateCommand.name and gripper_name == NONE:
        arm_commanded = robot_joints
    else:
        arm_commanded = arm_joints
    for j in arm_commanded:
        if j not in robot_joints:
            raise ValueError(f"the controller's joints: {j!r} is not a joint of the robot "
                             f"({', '.join(robot_joints)})")
    left_out = [j for j in arm_joints if j not in arm_commanded]
    if left_out:
        raise ValueError(f"the controller's joints leave out {', '.join(left_out)}: the arm "
                         "would not follow the hand")
    arm = CommandRoute(_interface(arm_name, arm_commanded, choices), topic_name(
        choices.arm.topic or INTERFACES[arm_name].default_topic, namespace,
        "the command topic"))
    gripper = None
    if gripper_name != NONE:
        if choices.gripper.joints is not None:
            grip_joints = check_joints(choices.gripper.joints, "the gripper's joints")
        else:
            grip_joints = tuple(j for j in hand_joints if j not in arm_commanded)
            if not grip_joints:
                raise ValueError("a gripper controller, but the robot has no hand joints "
                                 "the arm's controller does not take")
        for j in grip_joints:
            if j not in hand_joints:
                raise ValueError(f"the gripper's joints: {j!r} is not a joint of the "
                                 f"robot's hand ({', '.join(hand_joints) or 'none'})")
            if j in arm_commanded:
                raise ValueError(f"the gripper's joints: {j!r} is the arm controller's too")
        if not choices.gripper.topic:  # no convention to default to: each driver names its own
            raise ValueError("a gripper controller needs its command topic "
                             "(--gripper-topic, or command_topic in [ros2.gripper])")
        gripper = CommandRoute(_interface(gripper_name, grip_joints, choices), topic_name(
            choices.gripper.topic, namespace, "the gripper's command topic"))
        if gripper.topic == arm.topic:
            raise ValueError(f"the arm and the gripper are both commanded on {arm.topic}")
    state_topic = topic_name(choices.state_topic or DEFAULT_STATE_TOPIC, namespace,
                             "the state topic")
    if state_topic in (r.topic for r in ((arm,) if gripper is None else (arm, gripper))):
        raise ValueError(f"commands and states both on {state_topic}")
    return CommandPlan(arm, gripper, state_topic)


def ros2_choices_from_table(table: Mapping[str, Any], where: str) -> Ros2Choices:
    """The choices a robot's ``[ros2]`` table makes (see docs/robots.md); ValueError
    naming ``where`` and the key for anything else."""
    known = {"command_interface", "command_topic", "state_topic", "controller_joints",
             "namespace", "trajectory_time_from_start_s", "trajectory_velocities", "gripper"}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ValueError(f"{where}: unknown keys {', '.join(unknown)}")

    def text(t: Mapping[str, Any], key: str) -> str | None:
        v = t.get(key)
        if v is not None and not isinstance(v, str):
            raise ValueError(f"{where}: {key} must be a string")
        return v

    def joints(t: Mapping[str, Any], key: str) -> tuple[str, ...] | None:
        v = t.get(key)
        if v is None:
            return None
        if not isinstance(v, list) or not all(isinstance(j, str) for j in v):
            raise ValueError(f"{where}: {key} must be a list of joint names")
        return tuple(v)

    grip = table.get("gripper", {})
    if not isinstance(grip, dict):
        raise ValueError(f"{where}: gripper must be a table ([ros2.gripper])")
    bad = sorted(set(grip) - {"command_interface", "command_topic", "joints"})
    if bad:
        raise ValueError(f"{where}: unknown keys in [ros2.gripper]: {', '.join(bad)}")
    time_s = table.get("trajectory_time_from_start_s")
    if time_s is not None and (isinstance(time_s, bool) or not isinstance(time_s, int | float)):
        raise ValueError(f"{where}: trajectory_time_from_start_s must be a number")
    velocities = table.get("trajectory_velocities")
    if velocities is not None and not isinstance(velocities, bool):
        raise ValueError(f"{where}: trajectory_velocities must be true or false")
    choices = Ros2Choices(
        arm=CommandChoice(text(table, "command_interface"), text(table, "command_topic"),
                          joints(table, "controller_joints")),
        gripper=CommandChoice(text(grip, "command_interface"), text(grip, "command_topic"),
                              joints(grip, "joints")),
        state_topic=text(table, "state_topic"), namespace=text(table, "namespace"),
        trajectory_time_s=None if time_s is None else float(time_s),
        trajectory_velocity=velocities)
    _known(choices.arm.interface, f"{where}: command_interface")
    _known(choices.gripper.interface, f"{where}: [ros2.gripper] command_interface",
           allow_none=True)
    return choices
