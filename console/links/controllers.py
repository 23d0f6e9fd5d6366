"""The controllers ``arm-sim`` plays at the far end: what each ROS 2 controller does with
the commands it takes, before the arm's own servos (``sim.ArmModel``, or MuJoCo's drives)
follow its setpoint.

``ForwardController`` (``forward_command_controller``, ``topic_based_hardware_interfaces``,
Reach's node): each command's positions are the new setpoint, at once.

``TrajectoryController`` (``joint_trajectory_controller``, its default ``spline``
interpolation): each trajectory replaces the last. From the state the arm is in when it
arrives (position and velocity, as the controller reads them with ``open_loop_control``
off) to each point in turn, the setpoint is

    linear, when a point has positions only:  q(s) = q_a + (q_b - q_a) s / T
    cubic, when both ends have velocities:    q(s) = q_a + v_a s + c s^2 + d s^3,
        c = (3 (q_b - q_a) - (2 v_a + v_b) T) / T^2,  d = (2 (q_a - q_b) + (v_a + v_b) T) / T^3

over the segment's duration T (s from its start), then held at the last point. With
``open_loop_control`` on, a new trajectory starts from the setpoint (position and velocity)
instead of the measured state.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from console.links.base import JointState, LinkFeatures
from console.links.sim import ArmModel
from console.ros.commands import CommandRoute, JointTarget


class ForwardController:
    """Each command's (last) positions are the setpoint."""

    def __init__(self) -> None:
        self._setpoint: np.ndarray | None = None

    def take(self, target: JointTarget, now_s: float, q: np.ndarray, v: np.ndarray) -> None:
        self._setpoint = np.array(target.points[-1].position, dtype=float)

    def setpoint(self, now_s: float) -> np.ndarray | None:
        """The joints' setpoint now; None before the first command."""
        return self._setpoint


@dataclass(frozen=True)
class _Knot:
    t_s: float
    q: np.ndarray
    v: np.ndarray | None


class TrajectoryController:
    """joint_trajectory_controller's spline through a trajectory's points. ``open_loop``:
    its ``open_loop_control`` parameter (off by default): each new trajectory starts from
    the last setpoint rather than from the state the arm is measured in."""

    def __init__(self, open_loop: bool = False) -> None:
        self.open_loop = open_loop
        self._knots: list[_Knot] = []

    def take(self, target: JointTarget, now_s: float, q: np.ndarray, v: np.ndarray) -> None:
        start_s = now_s
        if target.start_wall_s:  # a stamped trajectory starts at its stamp (wall time)
            start_s = now_s + (target.start_wall_s - time.time())
        start = _Knot(now_s, np.array(q, float), np.array(v, float))
        if self.open_loop and self._knots:
            start = _Knot(now_s, *self._sample(now_s))
        knots = [start]
        knots += [_Knot(start_s + p.time_from_start_s, np.asarray(p.position, float),
                        None if p.velocity is None else np.asarray(p.velocity, float))
                  for p in target.points]
        self._knots = knots

    def setpoint(self, now_s: float) -> np.ndarray | None:
        return self._sample(now_s)[0] if self._knots else None

    def _sample(self, now_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The setpoint's position and velocity at ``now_s`` (there are knots)."""
        knots = self._knots
        for a, b in itertools.pairwise(knots):
            if now_s < b.t_s:
                return _between(a, b, max(now_s, a.t_s))
        last = knots[-1]  # held after the last point
        return last.q, (np.zeros_like(last.q) if last.v is None else last.v)


def _between(a: _Knot, b: _Knot, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity between knots ``a`` and ``b`` at ``t_s``."""
    span = b.t_s - a.t_s
    if span <= 0:
        return b.q, np.zeros_like(b.q) if b.v is None else b.v
    s = t_s - a.t_s
    if a.v is None or b.v is None:
        slope = (b.q - a.q) / span
        return np.asarray(a.q + slope * s, dtype=float), np.asarray(slope, dtype=float)
    c = (3 * (b.q - a.q) - (2 * a.v + b.v) * span) / span**2
    d = (2 * (a.q - b.q) + (a.v + b.v) * span) / span**3
    return (np.asarray(a.q + a.v * s + c * s**2 + d * s**3, dtype=float),
            np.asarray(a.v + 2 * c * s + 3 * d * s**2, dtype=float))


Controller = ForwardController | TrajectoryController
# How often the controllers' setpoints are sampled: a controller_manager's update rate (500
# Hz is common, UR's driver among them), faster than commands come. Sampled only as often
# as the commands (120 Hz), a trajectory controller would restart its spline at every
# sample and hold the arm where it is.
CONTROLLER_RATE_HZ = 500.0
MAX_SUBSTEPS = 50


def controller_for(interface_name: str, open_loop: bool = False) -> Controller:
    """What a driver behind ``interface_name`` does with its commands (``open_loop``: a
    trajectory controller's ``open_loop_control``)."""
    return TrajectoryController(open_loop) if interface_name == "joint_trajectory" \
        else ForwardController()


class ServoModel(Protocol):
    def state(self) -> JointState: ...
    def set_goal(self, index: np.ndarray, positions: np.ndarray) -> None: ...
    def advance(self, now_s: float) -> None: ...


class ControllerDrive:
    """The controllers of ``routes`` driving a servo model (``sim.ArmModel`` or MuJoCo's),
    their setpoints sampled at ``CONTROLLER_RATE_HZ``."""

    def __init__(self, routes: tuple[CommandRoute, ...], names: tuple[str, ...],
                 open_loop: bool = False) -> None:
        self.index = tuple(np.array([names.index(j) for j in r.interface.joints])
                           for r in routes)
        self.controllers = tuple(controller_for(r.interface.name, open_loop) for r in routes)
        self._t_s: float | None = None

    def advance(self, model: ServoModel, arrived: list[tuple[int, JointTarget]],
                now_s: float, frozen: bool = False) -> None:
        """The commands that ``arrived`` (route, target) taken, then ``model`` advanced to
        ``now_s`` in controller cycles; ``frozen``: the controllers do nothing (a stalled
        driver), the servos hold their last goal."""
        last = now_s if self._t_s is None else self._t_s
        self._t_s = now_s
        steps = int(min(MAX_SUBSTEPS, max(1, np.ceil((now_s - last) * CONTROLLER_RATE_HZ))))
        for k in range(1, steps + 1):
            t_s = last + (now_s - last) * k / steps
            if k == 1 and arrived:
                state = model.state()
                for route, target in arrived:
                    index = self.index[route]
                    self.controllers[route].take(target, t_s, state.position[index],
                                                 state.velocity[index])
            if not frozen:
                for controller, index in zip(self.controllers, self.index, strict=True):
                    setpoint = controller.setpoint(t_s)
                    if setpoint is not None:
                        model.set_goal(index, setpoint)
            model.advance(t_s)


class ControlledArm(LinkFeatures):
    """An embedded link whose commands go through ``route``'s message and the controller
    a driver runs behind it, then the servo model: what the wire and ``arm-sim`` do, at the
    command's own clock (each ``send`` advances the arm to its stamp), so that a benchmark
    measures the controller's cost without a network. The controller's setpoint is
    sampled at ``CONTROLLER_RATE_HZ`` in between."""

    def __init__(self, route: CommandRoute, names: tuple[str, ...], initial: np.ndarray,
                 max_velocity: np.ndarray, response_time_s: float = 0.08,
                 open_loop: bool = False) -> None:
        self._route = route
        self._model = ArmModel(names, initial, max_velocity, response_time_s)
        self._pick = np.array([names.index(j) for j in route.interface.joints])
        self._drive = ControllerDrive((route,), names, open_loop)
        self._latest = self._model.state()
        self.connected = True
        self.state_count = 1

    def send(self, command: JointState) -> None:
        now = command.stamp_s
        payload = self._route.interface.encode(np.asarray(command.position)[self._pick],
                                               np.asarray(command.velocity)[self._pick], now)
        # Up to now on the last command; this one taken from now on (as it arrives).
        self._drive.advance(self._model, [], now)
        self._drive.advance(self._model, [(0, self._route.interface.decode(payload))], now)
        self._latest = self._model.state()
        self.state_count += 1

    def measured(self) -> JointState | None:
        return self._latest

    def describe(self) -> str:
        return f"simulated arm behind {self._route.describe()}"

    def close(self) -> None:
        pass
