"""The simulated arm: tracks commands at the joints' own speed limits.

Each joint's servo follows its command as a first-order lag (time constant
``response_time_s``, a position loop's bandwidth), never faster than the joint's hardware
speed limit:

    v = clip((q_cmd - q) / tau, -v_max, v_max),    q <- q + v dt   (dt < tau, else q_cmd)

so the measured state trails a moving command the way a real arm's does. The same
``ArmModel`` runs embedded (``SimulatedArm``: each ``send`` advances it by the command's
time step) and as its own process at the far end of a network link (``console.links.arm_sim``:
commands arrive when they arrive, a timer advances it).
"""

from __future__ import annotations

import threading

import numpy as np

from console.links.base import JointState, LinkFeatures, in_joint_order


class ArmModel:
    """The servo model, driven by whoever owns it (not thread-safe on its own)."""

    def __init__(self, names: tuple[str, ...], initial: np.ndarray,
                 max_velocity: np.ndarray, response_time_s: float = 0.08) -> None:
        if response_time_s < 0:
            raise ValueError("response_time_s must be >= 0")
        if len(initial) != len(names) or len(max_velocity) != len(names):
            raise ValueError("initial and max_velocity need one value per joint")
        self.response_time_s = response_time_s
        self.names = names
        self.q = np.array(initial, dtype=float)
        self.v = np.zeros_like(self.q)
        self.goal = self.q.copy()
        self.vmax = np.array(max_velocity, dtype=float)
        self.t_s: float | None = None

    def command(self, command: JointState) -> None:
        """Take a new goal; joints are matched by name (a driver's order may differ)."""
        try:
            ordered = in_joint_order(command, self.names)
        except ValueError as exc:
            raise ValueError(f"command {exc}") from exc
        goal = np.asarray(ordered.position, dtype=float)
        if goal.shape != self.q.shape or not np.all(np.isfinite(goal)):
            raise ValueError("command positions must be finite, one per joint")
        self.goal = goal

    def set_goal(self, index: np.ndarray, positions: np.ndarray) -> None:
        """A new goal for the joints at ``index`` (of ``names``); the others keep theirs
        (a gripper's controller commands the hand alone)."""
        goal = np.asarray(positions, dtype=float)
        if goal.shape != np.shape(index) or not np.all(np.isfinite(goal)):
            raise ValueError("goal positions must be finite, one per joint named")
        self.goal = self.goal.copy()
        self.goal[index] = goal

    def advance(self, now_s: float) -> None:
        """Move the joints towards the goal over the time since the last call."""
        dt = 0.0 if self.t_s is None else max(0.0, now_s - self.t_s)
        self.t_s = now_s
        error = self.goal - self.q
        tau = self.response_time_s
        wanted = error if tau <= dt else error * (dt / tau)
        room = self.vmax * dt
        step = np.clip(wanted, -room, room)
        self.q = self.q + step
        self.v = step / dt if dt > 0 else np.zeros_like(step)

    def state(self) -> JointState:
        return JointState(self.t_s or 0.0, self.names, self.q.copy(), self.v.copy())


class SimulatedArm(LinkFeatures):
    """The embedded default link: the arm model in the console's own process."""

    def __init__(self, names: tuple[str, ...], initial: np.ndarray,
                 max_velocity: np.ndarray, response_time_s: float = 0.08) -> None:
        self._model = ArmModel(names, initial, max_velocity, response_time_s)
        self._lock = threading.Lock()
        self._latest = self._model.state()
        self.connected = True
        # The arm reports its state from the outset (a driver publishes before any command).
        self.state_count = 1

    @property
    def response_time_s(self) -> float:
        return self._model.response_time_s

    def send(self, command: JointState) -> None:
        if command.names != self._model.names:
            raise ValueError("command joint names do not match the simulated arm")
        with self._lock:
            self._model.command(command)
            self._model.advance(command.stamp_s)
            self._latest = self._model.state()
            self.state_count += 1

    def measured(self) -> JointState | None:
        return self._latest

    def describe(self) -> str:
        return "simulated arm (in this process)"

    def close(self) -> None:
        pass
