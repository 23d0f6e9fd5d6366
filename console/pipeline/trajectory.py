"""The command's way to its goal under speed, acceleration and jerk limits (the output
stage's last step before the collision guard).

The study's stage limits speed only: the command jumps from rest to full speed in one
tick (about 48 rad/s^2 at 120 Hz), which a real arm's driver turns into a jolt. Two
limiters here also bound the acceleration; each tick takes the goal (the IK solution,
which moves as the hand does) and returns the next command:

``AccelerationLimiter`` (written here). With the error e = goal - q, every joint's speed
is capped by what still lets it stop at the goal, v_stop = a dt (sqrt(1/4 + 2|e|/(a dt^2))
- 1/2) (the discrete form of sqrt(2 a |e|), which never overshoots a still goal), and by
its speed limit; the wanted velocity is e scaled as one vector to the tightest of those
caps, so the joints keep to a straight line and arrive together; the change of velocity
is then scaled, again as one vector, to a_i dt:

    v_want = e min_i( min(v_i, v_stop_i, |e_i| / dt) / |e_i| )
    v_new  = v + k (v_want - v),   k = min(1, min_i a_i dt / |v_want,i - v_i|)

``JerkLimiter`` (ruckig, Berscheid and Kroeger, RSS 2021): a time-optimal, jerk-limited
trajectory from the current position, velocity and acceleration to the goal at rest,
phase-synchronised where it can be (every joint on one profile) and else time-synchronised
(arriving together), recomputed each tick for the goal of the moment and followed for the
tick's duration; a tick ruckig cannot plan goes through ``AccelerationLimiter``, counted.

Both keep their own velocity (and acceleration) across ticks; the controller tells them
when the command moved otherwise (``sync``: the collision guard cut a step, a hold) so
the next tick starts from what was really sent.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


class JointLimiter(Protocol):
    def reset(self, q: np.ndarray) -> None:
        """At rest at q."""

    def sync(self, q: np.ndarray, velocity: np.ndarray) -> None:
        """The command is q, moving at velocity (not what this limiter sent)."""

    def follow(self, q: np.ndarray, dt_s: float) -> None:
        """The command sent was q: if it is not what this limiter gave, start from it."""

    def step(self, goal: np.ndarray, max_velocity: np.ndarray, max_acceleration: np.ndarray,
             max_jerk: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The next command towards goal: (position, velocity)."""


def stopping_speed(distance: np.ndarray, accel: np.ndarray, dt_s: float) -> np.ndarray:
    """The largest speed from which a discrete-time brake at ``accel`` stops within
    ``distance`` (sum over the remaining ticks of v - k a dt <= distance)."""
    a_dt = accel * dt_s
    with np.errstate(divide="ignore", invalid="ignore"):
        v = a_dt * (np.sqrt(0.25 + 2.0 * distance / (a_dt * dt_s)) - 0.5)
    return np.where(a_dt > 0, np.maximum(v, 0.0), 0.0)


class _Following:
    """``follow`` for both limiters: resynchronise only when the command sent differs."""

    _q: np.ndarray | None
    _last_sent: np.ndarray | None = None

    def sync(self, q: np.ndarray, velocity: np.ndarray) -> None:  # pragma: no cover
        raise NotImplementedError

    def follow(self, q: np.ndarray, dt_s: float) -> None:
        q = np.asarray(q, dtype=float)
        if self._q is None or (self._q.shape == q.shape and np.allclose(q, self._q,
                                                                       atol=1e-12)):
            return
        before = self._last_sent if self._last_sent is not None else q
        self.sync(q, (q - before) / dt_s if dt_s > 0 else np.zeros_like(q))


@dataclass
class AccelerationLimiter(_Following):
    _q: np.ndarray | None = field(default=None, repr=False)
    _v: np.ndarray | None = field(default=None, repr=False)
    _last_sent: np.ndarray | None = field(default=None, repr=False)

    def reset(self, q: np.ndarray) -> None:
        self._q = np.array(q, dtype=float)
        self._v = np.zeros_like(self._q)

    def sync(self, q: np.ndarray, velocity: np.ndarray) -> None:
        self._q = np.array(q, dtype=float)
        self._v = np.array(velocity, dtype=float)

    def step(self, goal: np.ndarray, max_velocity: np.ndarray, max_acceleration: np.ndarray,
             max_jerk: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        if self._q is None or self._v is None or self._q.shape != np.shape(goal):
            self.reset(goal)
        assert self._q is not None and self._v is not None
        if dt_s <= 0:
            return self._q.copy(), self._v.copy()
        e = np.asarray(goal, dtype=float) - self._q
        dist = np.abs(e)
        cap = np.minimum(np.minimum(max_velocity, stopping_speed(dist, max_acceleration, dt_s)),
                         dist / dt_s)
        moving = dist > 1e-12
        scale = float(np.min(cap[moving] / dist[moving])) if np.any(moving) else 0.0
        want = e * scale
        change = want - self._v
        # A change far below the step's room overflows to inf: no limit, as meant.
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            room = np.where(np.abs(change) > 0, max_acceleration * dt_s / np.abs(change),
                            np.inf)
        k = float(min(1.0, np.min(room, initial=np.inf)))
        self._last_sent = self._q.copy()
        self._v = self._v + k * change
        self._q = self._q + self._v * dt_s
        return self._q.copy(), self._v.copy()


@dataclass
class JerkLimiter(_Following):
    """ruckig's online trajectory, one tick at a time (created when first used)."""

    _last_sent: np.ndarray | None = field(default=None, repr=False)
    _q: np.ndarray | None = field(default=None, repr=False)
    _v: np.ndarray | None = field(default=None, repr=False)
    _a: np.ndarray | None = field(default=None, repr=False)
    _otg: object | None = field(default=None, repr=False)
    failures: int = 0  # ticks ruckig could not plan (the hand-written limit took them)
    _fallback: AccelerationLimiter = field(default_factory=AccelerationLimiter, repr=False)

    def reset(self, q: np.ndarray) -> None:
        self._q = np.array(q, dtype=float)
        self._v = np.zeros_like(self._q)
        self._a = np.zeros_like(self._q)

    def sync(self, q: np.ndarray, velocity: np.ndarray) -> None:
        self._q = np.array(q, dtype=float)
        self._v = np.array(velocity, dtype=float)
        self._a = np.zeros_like(self._q)

    def step(self, goal: np.ndarray, max_velocity: np.ndarray, max_acceleration: np.ndarray,
             max_jerk: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        from ruckig import (
            InputParameter,
            Result,
            Ruckig,
            RuckigError,
            Synchronization,
            Trajectory,
        )

        if self._q is None or self._v is None or self._a is None \
                or self._q.shape != np.shape(goal):
            self.reset(goal)
        assert self._q is not None and self._v is not None and self._a is not None
        if dt_s <= 0:
            return self._q.copy(), self._v.copy()
        self._last_sent = self._q.copy()
        n = len(self._q)
        if self._otg is None or self._otg.degrees_of_freedom != n:  # type: ignore[attr-defined]
            self._otg = Ruckig(n)
        inp = InputParameter(n)
        inp.current_position = self._q.tolist()
        inp.current_velocity = self._v.tolist()
        inp.current_acceleration = self._a.tolist()
        inp.target_position = np.asarray(goal, dtype=float).tolist()
        inp.target_velocity = [0.0] * n
        inp.target_acceleration = [0.0] * n
        inp.max_velocity = np.asarray(max_velocity, dtype=float).tolist()
        inp.max_acceleration = np.asarray(max_acceleration, dtype=float).tolist()
        inp.max_jerk = np.asarray(max_jerk, dtype=float).tolist()
        trajectory = Trajectory(n)
        result = None
        # Phase-synchronised where ruckig can (one profile: a straight line in joint
        # space), else time-synchronised (every joint arrives together).
        for sync in (Synchronization.Phase, Synchronization.Time):
            inp.synchronization = sync
            try:
                result = self._otg.calculate(inp, trajectory)  # type: ignore[attr-defined]
            except RuckigError:  # no profile for this input
                result = None
            if result in (Result.Working, Result.Finished):
                break
        if result not in (Result.Working, Result.Finished):
            self.failures += 1
            self._fallback.sync(self._q, self._v)
            q, v = self._fallback.step(goal, max_velocity, max_acceleration, max_jerk, dt_s)
            self._q, self._v, self._a = q, v, np.zeros(n)
            return q.copy(), v.copy()
        if trajectory.duration <= dt_s:
            q, v, a = np.asarray(goal, dtype=float), np.zeros(n), np.zeros(n)
        else:
            p, vel, acc = trajectory.at_time(dt_s)
            q, v, a = np.array(p), np.array(vel), np.array(acc)
        self._q, self._v, self._a = q, v, a
        return q.copy(), v.copy()
