"""The output stage: from the IK's joint goal to the next command (pipeline stages 4-5).

    goal -> clamp -> alpha-beta -> median -> clamp           (``smooth``)
         -> speed limit, or acceleration / jerk limited      (``way_to``)

The study's alpha-beta and median filters, then the way to the smoothed goal: a speed
limit on the whole vector (the study's; every joint arrives together, a large jump goes at
a fraction of the speed), or an acceleration- or jerk-limited trajectory (ruckig) within
the same speed limit, which stays a hard one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from console.params import OutputLimit, Params
from console.pipeline.alpha_beta import AlphaBetaFilter
from console.pipeline.joint_limits import clamp_to_limits
from console.pipeline.median_filter import MedianFilter
from console.pipeline.trajectory import AccelerationLimiter, JerkLimiter, JointLimiter
from console.pipeline.velocity_limit import limit_step


def _limiter(kind: OutputLimit) -> JointLimiter | None:
    if kind is OutputLimit.JERK:
        return JerkLimiter()
    if kind is OutputLimit.ACCELERATION:
        return AccelerationLimiter()
    return None


@dataclass
class OutputStage:
    """The arm joints' output filters and limiter, for joints within ``lower``..``upper``
    that may accelerate at most ``max_acceleration`` (rad/s^2, per joint) with at most
    ``max_jerk`` (rad/s^3)."""

    lower: np.ndarray
    upper: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray
    alpha_beta: AlphaBetaFilter = field(default_factory=AlphaBetaFilter)
    median: MedianFilter = field(default_factory=MedianFilter)
    limiter: JointLimiter | None = None
    limiter_kind: OutputLimit | None = None

    def reset(self, q: np.ndarray) -> None:
        """Start again at rest at q (after a hold, a lock, a restart)."""
        self.alpha_beta.reset(q)
        self.median.reset(q)
        if self.limiter is not None:
            self.limiter.reset(q)

    def smooth(self, goal: np.ndarray, p: Params) -> np.ndarray:
        goal = clamp_to_limits(goal, self.lower, self.upper)
        smoothed = self.alpha_beta.step(goal, p.alpha, p.beta, p.sample_time_s)
        smoothed = self.median.step(smoothed, p.median_window)
        return clamp_to_limits(smoothed, self.lower, self.upper)

    def way_to(self, q: np.ndarray, goal: np.ndarray, speeds: np.ndarray, dt_s: float,
               p: Params, speed_scale: float = 1.0) -> tuple[np.ndarray, bool]:
        """The next command from q towards goal, within the joint limits and at most
        ``speeds`` (times ``speed_scale``, and the large-jump fraction when the goal is a
        large jump away); acceleration and jerk limited as the parameters say. Returns
        (command, whether the goal was a large jump)."""
        if p.output_limit is OutputLimit.VELOCITY:
            self.limiter = None
            self.limiter_kind = None
            step = limit_step(q, goal, speeds, dt_s, p.jump_threshold_rad,
                              p.jump_speed_fraction, speed_scale)
            return clamp_to_limits(step.q, self.lower, self.upper), step.large_jump
        if self.limiter is None or self.limiter_kind is not p.output_limit:
            self.limiter = _limiter(p.output_limit)
            self.limiter_kind = p.output_limit
            assert self.limiter is not None
            self.limiter.reset(q)
        large = bool(np.max(np.abs(goal - q), initial=0.0) > p.jump_threshold_rad)
        scale = (p.jump_speed_fraction if large else 1.0) * max(0.0, speed_scale)
        q_next, _ = self.limiter.step(goal, speeds * scale,
                                      np.minimum(p.acceleration_limit_rad_s2,
                                                 self.max_acceleration),
                                      np.minimum(p.jerk_limit_rad_s3, self.max_jerk), dt_s)
        # The speed limit is a hard one: a new setting applies at once, acceleration or
        # not. The slow-downs for a large jump or near a singularity are the limiter's to
        # brake into, within the acceleration limit.
        if np.any(np.abs(q_next - q) > speeds * dt_s):
            q_next = limit_step(q, q_next, speeds, dt_s, math.inf, 1.0).q
        return clamp_to_limits(q_next, self.lower, self.upper), large

    def sent(self, q: np.ndarray, moved: bool, dt_s: float) -> None:
        """The command as sent (the guard or a limit may have cut the step): the next tick
        starts from it; holding, the limiter is at rest there."""
        if self.limiter is None:
            return
        if moved:
            self.limiter.follow(q, dt_s)
        else:
            self.limiter.reset(q)
