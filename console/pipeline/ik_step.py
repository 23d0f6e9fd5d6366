"""The IK step (pipeline stage 3's solve): joint goals for the hand's target.

A tick solves only when the target moved (the offset differs from the one solved for);
the joint goal it leaves, ``q``, is what the output stage smooths towards. An answer
too close to a singularity,

    cond(J(q)) >= singularity_stop_cond,

is no answer. With no answer and ``follow_nearest``, the goal is the nearest pose the
descent reached (unless it is itself singular), still said to be unreachable; out of
reach, the next solve starts from there and keeps to the shorter budget
``min(ik_budget_s, ik_budget_unreachable_s)``, since a target past the arm's reach has
no solution to find.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from console.params import Params
from console.pipeline.ik import IKSolver
from console.pipeline.joint_limits import clamp_to_limits
from console.pipeline.kinematics import ArmKinematics
from console.pipeline.singularity import assess


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    return a is not None and b is not None and bool(np.array_equal(a, b))


@dataclass(frozen=True)
class IkOutcome:
    time_s: float
    ok: bool
    detail: str  # why the goal is not the target's pose ("" when it is)
    reached_m: np.ndarray | None  # the goal's tool position (the lock sphere's new centre)


class IkStep:
    def __init__(self, kin: ArmKinematics, solver: IKSolver, q_arm: np.ndarray) -> None:
        self._kin = kin
        self.solver = solver
        self.q = q_arm.copy()  # the joint goal (arm joints), within the limits
        self._solved_offset: np.ndarray | None = None
        self.unreachable = False  # the last solve found no solution

    def hold_goal(self, q_arm: np.ndarray) -> None:
        """The goal is where the command is (the output filters started there again);
        a target already solved for is not solved again."""
        self.q = q_arm.copy()

    def solve_again(self) -> None:
        """Solve for the hand's target at the next chance, moved or not."""
        self._solved_offset = None

    def solved_for(self, offset: np.ndarray | None) -> None:
        """Count ``offset`` as solved (a re-base: the target did not move)."""
        self._solved_offset = None if offset is None else offset.copy()

    def reachable_again(self) -> None:
        self.unreachable = False

    def due(self, offset: np.ndarray | None) -> bool:
        """The target moved since the last solve."""
        return not _same(offset, self._solved_offset)

    def singular(self, q_arm: np.ndarray, p: Params) -> bool:
        return assess(self._kin.condition_number(q_arm, p.position_only),
                      p.singularity_slow_cond, p.singularity_stop_cond).refuse

    def solve(self, target: pin.SE3, offset: np.ndarray | None, q_arm: np.ndarray,
              q_hand: np.ndarray, p: Params,
              clearance_m: Callable[[np.ndarray], float]) -> IkOutcome:
        """Solve for ``target`` (asked for by ``offset``) from the command ``q_arm`` with
        the hand at ``q_hand``; ``clearance_m``: the arm's distance to the nearest
        obstacle at an arm pose, used when the collision check is on."""
        self.solved_for(offset)
        kin = self._kin
        budget = min(p.ik_budget_s, p.ik_budget_unreachable_s) if self.unreachable \
            else p.ik_budget_s
        result = self.solver.solve(
            target, self.q, mode=p.solve_mode, budget_s=budget,
            tolerance=p.ik_tolerance, position_only=p.position_only, current=q_arm,
            clearance=clearance_m if p.collision_check else None,
            clear_levels_m=(p.collision_stop_distance_m, p.collision_slow_distance_m),
        )
        ok = result.q is not None
        detail = ""
        if result.q is not None and self.singular(result.q, p):
            ok, detail = False, "too close to a singularity"
        self.unreachable = not ok
        reached: np.ndarray | None = None
        if ok and result.q is not None:
            self.q = clamp_to_limits(result.q, kin.lower, kin.upper)
            reached = kin.fk(self.q).translation.copy()
        elif p.follow_nearest and result.nearest is not None:
            nearest = clamp_to_limits(result.nearest, kin.lower, kin.upper)
            if not self.singular(nearest, p):
                # Follow the nearest pose the arm reaches, still saying it is not the one
                # asked for.
                self.q = nearest
                reached = kin.fk(nearest).translation.copy()
                detail = detail or "following the nearest pose the arm reaches"
            else:  # stretched out towards it: as near as the arm may go
                detail = detail or "holding short of a singularity, as near as it goes"
        return IkOutcome(result.time_s, ok, detail, reached)
