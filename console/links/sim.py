"""The embedded simulated arm: tracks commands at the joints' own speed limits.

Each ``send`` advances the simulation by the time since the previous one. Each joint's
servo follows its command as a first-order lag (time constant ``response_time_s``, a
position loop's bandwidth), never faster than the joint's hardware speed limit:

    v = clip((q_cmd - q) / tau, -v_max, v_max),    q <- q + v dt   (dt < tau, else q_cmd)

so the measured state trails a moving command the way a real arm's does.
"""

from __future__ import annotations

import threading

import numpy as np

from console.links.base import JointState


class SimulatedArm:
    def __init__(self, names: tuple[str, ...], initial: np.ndarray,
                 max_velocity: np.ndarray, response_time_s: float = 0.08) -> None:
        if response_time_s < 0:
            raise ValueError("response_time_s must be >= 0")
        self.response_time_s = response_time_s
        self._names = names
        self._q = np.array(initial, dtype=float)
        self._v = np.zeros_like(self._q)
        self._vmax = np.array(max_velocity, dtype=float)
        self._t: float | None = None
        self._lock = threading.Lock()
        self.connected = True

    def send(self, command: JointState) -> None:
        if command.names != self._names:
            raise ValueError("command joint names do not match the simulated arm")
        with self._lock:
            dt = 0.0 if self._t is None else max(0.0, command.stamp_s - self._t)
            self._t = command.stamp_s
            error = command.position - self._q
            tau = self.response_time_s
            wanted = error if tau <= dt else error * (dt / tau)
            room = self._vmax * dt
            step = np.clip(wanted, -room, room)
            self._q = self._q + step
            self._v = step / dt if dt > 0 else np.zeros_like(step)

    def measured(self) -> JointState | None:
        with self._lock:
            if self._t is None:
                return JointState(0.0, self._names, self._q.copy(), self._v.copy())
            return JointState(self._t, self._names, self._q.copy(), self._v.copy())

    def close(self) -> None:
        pass
