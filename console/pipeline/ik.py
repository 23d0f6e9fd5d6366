"""Inverse kinematics on Pinocchio's model: damped least squares with random restarts.

Each attempt iterates a Levenberg-Marquardt step on the pose error in the tip frame
(position R^T (p* - p) and rotation log3(R^T R*), or the position alone),

    dq = A^T (A A^T + lambda I)^-1 e,      lambda = lambda_0 + e^T e / 2   (Sugihara 2011)
    q <- clamp(q + dq, lower, upper)

with A the error's exact Jacobian, and stops when max |e_i| <= tolerance; the descent is
compiled (``ik_kernel``, which gives the maths) and each solution's error is checked
with Pinocchio's log6 before it is accepted. An attempt that stalls (a local minimum,
usually against a joint limit) restarts from a random configuration within the limits,
as TRAC-IK's KDL thread does, until a time budget runs out.

An arm that cannot take every orientation at a point (``ArmKinematics.position_first``)
meets the position, and the orientation as far as its joints allow (the kernel's
``POSITION_FIRST`` task); its error and its success are the position's.

Solve modes keep TRAC-IK's meanings: ``speed`` returns the first solution; ``distance``,
``manipulability1`` and ``manipulability2`` keep solving from fresh restarts for the whole
budget and return the solution closest to the current joints, or with the largest
sqrt(det(J J^T)), or with the largest sigma_min / sigma_max. Given a clearance function
(the collision checker's distance) and clearance levels (the stop and slow-down
distances), those modes rank solutions by how many levels their clearance reaches, then
by their own score: a solution clear of everything beats one inside the slow-down
distance, which beats one past the stop distance, whatever their scores.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from console.params import SolveMode
from console.pipeline.ik_kernel import POSE, POSITION, POSITION_FIRST, lm_search, serial_chain
from console.pipeline.kinematics import ArmKinematics

TWO_PI = 2 * math.pi
LAMBDA_0 = 1e-9
MAX_ITERS_PER_ATTEMPT = 60
# With the position met, the orientation's descent against joint limits can take longer
# (a sweep of 1000 random targets on the Alpha 5: p90 21 iterations, a few past 60).
MAX_ITERS_POSITION_FIRST = 200
# An attempt whose error shrinks by less than this factor over STALL_WINDOW iterations
# has stalled.
# (Chosen by a sweep on 3000-5000 random targets per robot: a quicker give-up buys more
# restarts within the budget.)
STALL_RATIO = 0.7
STALL_WINDOW = 4
# Random restarts drawn at once (one generator call) and handed to the compiled loop.
RESTART_BLOCK = 32
# Iterations the compiled loop may spend before the solver looks at the clock again.
MAX_ALLOWANCE = 200


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray | None  # joint angles, None when no solution was found
    error: float  # max |e_i| of the best configuration reached
    iterations: int
    attempts: int
    time_s: float
    # With no solution: where the descent from the seed ended, the nearest the arm comes
    # to the target from where it is (the arm may follow it, out of reach).
    nearest: np.ndarray | None = None

    @property
    def success(self) -> bool:
        return self.q is not None


def pose_error(current: pin.SE3, target: pin.SE3, position_only: bool = False) -> np.ndarray:
    """Error twist from current to target, in the current (tip) frame."""
    if position_only:
        local: np.ndarray = current.rotation.T @ (target.translation - current.translation)
        return local
    twist: np.ndarray = pin.log6(current.actInv(target)).vector
    return twist


class IKSolver:
    """Pose -> joint angles for one arm chain. Not thread-safe: one per control thread."""

    def __init__(self, kinematics: ArmKinematics, rng_seed: int = 0) -> None:
        self.kin = kinematics
        self._rng = np.random.default_rng(rng_seed)
        self._model = kinematics.model
        self._data = kinematics.data
        self._fid = kinematics.tip_frame_id
        self._root_M_base = kinematics.root_M_base
        self._chain = serial_chain(kinematics.model, kinematics.tip_frame_id)
        # Joints with a full turn of range or more wrap round rather than stop at a limit.
        # (Not those a hair short of one, as URDFs write +-3.14159: for a joint with real
        # end stops a wrapped solution is a full turn away for the arm.)
        self._wraps = kinematics.upper - kinematics.lower >= TWO_PI - 1e-6
        # Seconds per descent iteration, as measured: turns the time left into an allowance.
        self._s_per_iteration = 2e-6
        # Compile, or load the cached machine code, now rather than in the first tick.
        middle = kinematics.middle()
        self._search(self._root_target(kinematics.fk(middle)), middle[None, :], 1e-5, False, 1)

    def _root_target(self, target_base: pin.SE3) -> pin.SE3:
        return self._root_M_base * target_base

    def _search(
        self, target: pin.SE3, starts: np.ndarray, tol: float, position_only: bool,
        allowance: int,
    ) -> tuple[int, np.ndarray, float, int, int]:
        """Descents from the rows of ``starts`` (compiled, see ik_kernel.lm_search) until
        one converges or ``allowance`` iterations are spent. Returns (index of the
        converged start or -1, q, max|e|, iterations, descents run)."""
        c = self._chain
        task = POSITION if position_only else POSITION_FIRST if self.kin.position_first \
            else POSE
        idx, q, err, its, tried = lm_search(
            starts, self.kin.lower, self.kin.upper, self._wraps, c.kinds, c.axes, c.place_R,
            c.place_p, c.tip_R, c.tip_p, np.ascontiguousarray(target.rotation),
            np.ascontiguousarray(target.translation), task, tol,
            MAX_ITERS_POSITION_FIRST if task == POSITION_FIRST else MAX_ITERS_PER_ATTEMPT,
            STALL_RATIO, STALL_WINDOW, LAMBDA_0, allowance)
        if idx >= 0:
            # Pinocchio has the last word (log6's linear part and e_p agree to 2nd order).
            reached = self._root_M_base * self.kin.fk(q)
            err = float(np.abs(pose_error(reached, target, task != POSE)).max())
            if err > tol:
                idx = -1
        return int(idx), q, float(err), int(its), int(tried)

    def _score(self, q: np.ndarray, mode: SolveMode, current: np.ndarray) -> float:
        """Higher is better."""
        if mode is SolveMode.DISTANCE:
            return -float(np.sum((q - current) ** 2))
        J = pin.computeFrameJacobian(
            self._model, self._data, self.kin.to_config(q), self._fid, pin.LOCAL_WORLD_ALIGNED
        )
        if mode is SolveMode.MANIP1:
            return math.sqrt(max(0.0, float(np.linalg.det(J @ J.T))))
        s = np.linalg.svd(J, compute_uv=False)
        return float(s[-1] / s[0]) if s[0] > 0 else 0.0

    def random_configuration(self) -> np.ndarray:
        one: np.ndarray = self.random_configurations(1)[0]
        return one

    def random_configurations(self, count: int) -> np.ndarray:
        """``count`` joint vectors uniformly within the limits, one per row."""
        kin = self.kin
        qs: np.ndarray = kin.lower + (kin.upper - kin.lower) * self._rng.random((count, kin.n))
        return qs

    def solve(
        self,
        target_base: pin.SE3,
        seed: np.ndarray,
        *,
        mode: SolveMode = SolveMode.SPEED,
        budget_s: float = 0.005,
        tolerance: float = 1e-5,
        position_only: bool = False,
        current: np.ndarray | None = None,
        clearance: Callable[[np.ndarray], float] | None = None,
        clear_levels_m: tuple[float, ...] = (),
    ) -> IKResult:
        """Solve for the tip at ``target_base`` (a pose in the base frame).

        ``seed`` starts the first attempt; ``current`` (default: the seed) is what the
        distance mode stays close to.
        """
        t0 = time.perf_counter()
        deadline = t0 + budget_s
        target = self._root_target(target_base)
        current = seed if current is None else current
        q0 = np.minimum(np.maximum(np.asarray(seed, dtype=float), self.kin.lower), self.kin.upper)
        best_q: np.ndarray | None = None
        best_score = -math.inf
        best_tier = -1
        top_tier = len(clear_levels_m) if clearance is not None else 0
        best_err = math.inf  # the closest any attempt came
        chosen_err = math.inf  # the error of the solution picked
        iterations = 0
        attempts = 0
        nearest: np.ndarray | None = None
        starts = q0[None, :]
        while True:
            # No new descent once the time is up (the compiled loop cannot see the clock),
            # and a look at the clock at least every MAX_ALLOWANCE iterations.
            allowance = max(1, min(MAX_ALLOWANCE, int(
                (deadline - time.perf_counter()) / self._s_per_iteration)))
            t_call = time.perf_counter()
            idx, q, err, its, tried = self._search(target, starts, tolerance, position_only,
                                                   allowance)
            if its >= 50:
                self._s_per_iteration = 0.5 * self._s_per_iteration + 0.5 * (
                    (time.perf_counter() - t_call) / its)
            if nearest is None and idx < 0 and attempts == 0:
                nearest = q  # the descent from the seed, which came closest from here
            attempts += tried
            iterations += its
            best_err = min(best_err, err)
            if idx >= 0:
                if mode is SolveMode.SPEED:
                    return IKResult(q, err, iterations, attempts, time.perf_counter() - t0)
                score = self._score(q, mode, current)
                # Clearance costs a distance query: only ask when the answer could matter.
                if best_q is None or score > best_score or best_tier < top_tier:
                    tier = 0
                    if clearance is not None:
                        d = clearance(q)
                        tier = sum(d >= level for level in clear_levels_m)
                    if (tier, score) > (best_tier, best_score):
                        best_q, best_score, best_tier, chosen_err = q, score, tier, err
            if time.perf_counter() > deadline:
                break
            starts = starts[tried:]
            if len(starts) == 0:
                starts = self.random_configurations(RESTART_BLOCK)
        return IKResult(best_q, best_err if best_q is None else chosen_err, iterations,
                        attempts, time.perf_counter() - t0,
                        nearest=None if best_q is not None else nearest)
