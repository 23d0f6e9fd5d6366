"""Joint velocity limit with controlled moves through large jumps (pipeline stage 5).

Each tick the command moves from where it is towards the goal, scaled down as one vector
so that no joint exceeds its speed limit:

    d = goal - q,   k = min(1, min_i (v_i dt / |d_i|)),   q <- q + k d

Scaling the whole vector (rather than clipping joints one by one) keeps the arm on a
straight line in joint space: every joint arrives together and the path is predictable.
When the goal is a large jump away (an IK branch flip, a return from lock), the move uses
a reduced speed, the study's "slow down and move in a controlled way".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LimitedStep:
    q: np.ndarray
    velocity: np.ndarray
    large_jump: bool


def limit_step(
    q: np.ndarray,
    goal: np.ndarray,
    max_speed_rad_s: np.ndarray,
    dt_s: float,
    jump_threshold_rad: float,
    jump_speed_fraction: float,
    speed_scale: float = 1.0,
) -> LimitedStep:
    d = goal - q
    large = bool(np.max(np.abs(d), initial=0.0) > jump_threshold_rad)
    speed = max_speed_rad_s * (jump_speed_fraction if large else 1.0) * max(0.0, speed_scale)
    room = speed * dt_s
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(np.abs(d) > 0, room / np.abs(d), np.inf)
    k = float(min(1.0, np.min(ratios, initial=np.inf)))
    step = d * k
    return LimitedStep(q + step, step / dt_s if dt_s > 0 else np.zeros_like(step), large)
