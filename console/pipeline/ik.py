"""Inverse kinematics on Pinocchio: damped least squares with random restarts.

Each attempt iterates a Levenberg-Marquardt step on the pose error in the tip frame,

    e  = log6(M(q)^-1 M*)                  (6-vector, or the 3-vector R^T (p* - p))
    A  = Jlog6(M(q)^-1 M*) J(q)            (the error's exact Jacobian)
    dq = A^T (A A^T + lambda I)^-1 e,      lambda = lambda_0 + e^T e / 2   (Sugihara 2011)
    q <- clamp(q + dq, lower, upper)

and stops when max |e_i| <= tolerance. An attempt that stalls (a local minimum, usually
against a joint limit) restarts from a random configuration within the limits, as
TRAC-IK's KDL thread does, until a time budget runs out.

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
from scipy.linalg.lapack import dposv

from console.params import SolveMode
from console.pipeline.kinematics import ArmKinematics

TWO_PI = 2 * math.pi
LAMBDA_0 = 1e-9
MAX_ITERS_PER_ATTEMPT = 60
# An attempt whose error shrinks by less than this factor over STALL_WINDOW iterations
# has stalled.
# (Chosen by a sweep on 3000-5000 random targets per robot: a quicker give-up buys more
# restarts within the budget.)
STALL_RATIO = 0.7
STALL_WINDOW = 4


def _spd_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve a x = b for symmetric positive-definite a (LAPACK dposv: a fraction of the
    overhead of numpy.linalg.solve at this size, which matters at ~50 solves per IK)."""
    _, x, info = dposv(a, b)
    if info != 0:
        return np.linalg.lstsq(a, b, rcond=None)[0]
    return x


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray | None  # joint angles, None when no solution was found
    error: float  # max |e_i| of the best configuration reached
    iterations: int
    attempts: int
    time_s: float

    @property
    def success(self) -> bool:
        return self.q is not None


def pose_error(current: pin.SE3, target: pin.SE3, position_only: bool = False) -> np.ndarray:
    """Error twist from current to target, in the current (tip) frame."""
    if position_only:
        return current.rotation.T @ (target.translation - current.translation)
    return pin.log6(current.actInv(target)).vector


class IKSolver:
    """Pose -> joint angles for one arm chain. Not thread-safe: one per control thread."""

    def __init__(self, kinematics: ArmKinematics, rng_seed: int = 0) -> None:
        self.kin = kinematics
        self._rng = np.random.default_rng(rng_seed)
        self._model = kinematics.model
        self._data = kinematics.data
        self._fid = kinematics.tip_frame_id
        self._root_M_base = kinematics.root_M_base
        self._eye6 = np.eye(6)
        self._eye3 = np.eye(3)
        wraps = kinematics.upper - kinematics.lower >= TWO_PI - 1e-6
        self._wraps: np.ndarray | None = wraps if wraps.any() else None

    def _root_target(self, target_base: pin.SE3) -> pin.SE3:
        return self._root_M_base * target_base

    def _attempt(
        self, target: pin.SE3, q0: np.ndarray, tol: float, position_only: bool, deadline: float
    ) -> tuple[np.ndarray, float, int]:
        """One LM descent from q0. Returns (q, max|e|, iterations)."""
        kin = self.kin
        model, data, fid = self._model, self._data, self._fid
        lower, upper = kin.lower, kin.upper
        wraps = self._wraps
        eye = self._eye3 if position_only else self._eye6
        n_err = 3 if position_only else 6
        stall_sq = STALL_RATIO * STALL_RATIO
        q = q0.copy()
        history: list[float] = []
        e = np.full(n_err, math.inf)
        it = 0
        for it in range(1, MAX_ITERS_PER_ATTEMPT + 1):
            # computeJointJacobians also runs the forward kinematics (computeFrameJacobian
            # does not leave the placements in data).
            pin.computeJointJacobians(model, data, kin.to_config(q))
            pin.updateFramePlacement(model, data, fid)
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            M = data.oMf[fid]
            if position_only:
                e = M.rotation.T @ (target.translation - M.translation)
                A = J[:3]
            else:
                M_err = M.actInv(target)
                e = pin.log6(M_err).vector
                A = pin.Jlog6(M_err) @ J
            ee = float(e @ e)
            # max|e_i| <= tol needs |e|_2 <= sqrt(n) tol: the exact test only near the end.
            if ee <= n_err * tol * tol:
                err_inf = float(np.abs(e).max())
                if err_inf <= tol:
                    return q, err_inf, it - 1
            if not math.isfinite(ee):
                break
            history.append(ee)
            if len(history) > STALL_WINDOW and ee > stall_sq * history[-STALL_WINDOW - 1]:
                break
            if time.perf_counter() > deadline:
                break
            lam = LAMBDA_0 + 0.5 * ee
            H = A @ A.T
            H.flat[:: n_err + 1] += lam
            q_new = q + A.T @ _spd_solve(H, e)
            out = (q_new > upper) | (q_new < lower)
            if out.any():  # rare: most steps stay inside the limits
                if wraps is not None and (wraps & out).any():
                    # A revolute joint with 2 pi of range or more reaches the same place
                    # one turn round: wrap rather than stall at the limit.
                    turn = wraps & out
                    q_new = np.where(turn, q_new - np.sign(q_new) * TWO_PI, q_new)
                    out = (q_new > upper) | (q_new < lower)
                if out.any():
                    # Bounded step: drop the joints that would cross a limit and let the
                    # others take up their share of the motion.
                    A_free = A * ~out
                    q_new = q + A_free.T @ _spd_solve(A_free @ A_free.T + lam * eye, e)
                q_new = np.minimum(np.maximum(q_new, lower), upper)
            q = q_new
        return q, float(np.abs(e).max()), it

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
        return self._rng.uniform(self.kin.lower, self.kin.upper)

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
        while True:
            attempts += 1
            q, err, its = self._attempt(target, q0, tolerance, position_only, deadline)
            iterations += its
            best_err = min(best_err, err)
            if err <= tolerance:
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
            q0 = self.random_configuration()
        return IKResult(best_q, best_err if best_q is None else chosen_err, iterations,
                        attempts, time.perf_counter() - t0)
