"""Slow down near singular configurations and stop short of them (pipeline stage 5).

With kappa the Jacobian's condition number at the commanded configuration, the speed
scale falls linearly from 1 at ``slow_cond`` to ``MIN_SCALE`` at ``stop_cond``; a solution
whose own kappa is past ``stop_cond`` is refused, so the arm halts before the joints would
have to whip round.
"""

from __future__ import annotations

from dataclasses import dataclass

MIN_SCALE = 0.1


@dataclass(frozen=True)
class SingularityCheck:
    condition: float
    speed_scale: float
    near: bool  # slowing down
    refuse: bool  # past the stop threshold


def assess(condition: float, slow_cond: float, stop_cond: float) -> SingularityCheck:
    if condition >= stop_cond:
        return SingularityCheck(condition, MIN_SCALE, True, True)
    if condition <= slow_cond:
        return SingularityCheck(condition, 1.0, False, False)
    frac = (stop_cond - condition) / (stop_cond - slow_cond)
    return SingularityCheck(condition, MIN_SCALE + (1 - MIN_SCALE) * frac, True, False)
