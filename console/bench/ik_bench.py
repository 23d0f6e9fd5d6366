"""The TRAC-IK benchmark protocol, run on this project's solver and on TRAC-IK itself.

Targets: random joint vectors uniformly within the limits -> forward kinematics. Every
solver gets the same targets, starts from the middle of the limits, solves for the full
6-D pose and succeeds when the pose error (max |log6| component of the returned
configuration's FK against the target) is within 1e-5, with a 5 ms budget. Mean times
count failures. The tracking case follows a smooth joint-space trajectory sampled at
120 Hz, each solve seeded from the previous solution.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from console.params import SolveMode
from console.pipeline.ik import IKSolver, pose_error
from console.pipeline.kinematics import ArmKinematics
from console.robots.config import Robot

SUCCESS_TOLERANCE = 1e-5
TRACKING_RATE_HZ = 120.0

# solve(target, seed) -> joint angles or None
SolveFn = Callable[[pin.SE3, np.ndarray], np.ndarray | None]


@dataclass(frozen=True)
class Figures:
    solve_rate: float
    mean_ms: float
    median_ms: float
    p99_ms: float

    def as_dict(self, with_mean: bool = True) -> dict[str, float]:
        d = {"solve_rate": self.solve_rate, "mean_ms": self.mean_ms,
             "median_ms": self.median_ms, "p99_ms": self.p99_ms}
        if not with_mean:
            d.pop("mean_ms")
        return {k: round(v, 6) for k, v in d.items()}


def random_targets(kin: ArmKinematics, n: int, seed: int) -> list[pin.SE3]:
    rng = np.random.default_rng(seed)
    return [kin.fk(rng.uniform(kin.lower, kin.upper)) for _ in range(n)]


def tracking_targets(kin: ArmKinematics, n: int, seed: int) -> tuple[list[pin.SE3], np.ndarray]:
    """A smooth trajectory: each joint oscillates gently about a random configuration
    inside its limits (amplitude 0.3 rad, 0.1-0.4 Hz), sampled at 120 Hz."""
    rng = np.random.default_rng(seed + 1)
    margin = np.minimum(0.35, (kin.upper - kin.lower) / 4)
    centre = rng.uniform(kin.lower + margin, kin.upper - margin)
    amp = np.minimum(0.3, margin * 0.9)
    freq = rng.uniform(0.1, 0.4, kin.n)
    phase = rng.uniform(0, 2 * math.pi, kin.n)
    t = np.arange(n) / TRACKING_RATE_HZ
    qs = centre + amp * np.sin(2 * math.pi * freq * t[:, None] + phase)
    return [kin.fk(q) for q in qs], qs[0]


def any_orientation_targets(kin: ArmKinematics, n: int, seed: int) -> list[pin.SE3]:
    """Positions the arm reaches, each with an orientation drawn uniformly: what a hand
    asks of an arm that cannot take every orientation."""
    rng = np.random.default_rng(seed + 2)
    out = []
    for _ in range(n):
        quat = rng.normal(size=4)
        rotation = pin.Quaternion(*(quat / np.linalg.norm(quat))).toRotationMatrix()
        out.append(pin.SE3(rotation, kin.fk(rng.uniform(kin.lower, kin.upper)).translation))
    return out


def measure(kin: ArmKinematics, solve: SolveFn, targets: list[pin.SE3],
            seed: np.ndarray | None, chain: bool = False) -> Figures:
    """A solve succeeds when it meets the target within the tolerance: the pose, or for
    an arm that puts position first (``ArmKinematics.position_first``) the position."""
    times = np.empty(len(targets))
    ok = 0
    current = kin.middle() if seed is None else seed.copy()
    for i, target in enumerate(targets):
        start_seed = current if chain else (kin.middle() if seed is None else seed)
        t0 = time.perf_counter()
        q = solve(target, start_seed)
        times[i] = time.perf_counter() - t0
        if q is not None and np.all(np.isfinite(q)) \
                and np.all(q >= kin.lower - 1e-9) and np.all(q <= kin.upper + 1e-9) \
                and float(np.max(np.abs(pose_error(kin.fk(q), target, kin.position_first)))) \
                <= SUCCESS_TOLERANCE:
            ok += 1
            current = q
    ms = times * 1e3
    return Figures(ok / len(targets), float(ms.mean()), float(np.median(ms)),
                   float(np.percentile(ms, 99)))


def console_solver(kin: ArmKinematics, budget_s: float) -> SolveFn:
    solver = IKSolver(kin, rng_seed=1)

    def solve(target: pin.SE3, seed: np.ndarray) -> np.ndarray | None:
        return solver.solve(target, seed, mode=SolveMode.SPEED, budget_s=budget_s,
                            tolerance=SUCCESS_TOLERANCE).q

    return solve


def trac_ik_solver(robot: Robot, budget_s: float) -> SolveFn:
    import pytracik  # optional bench extra

    kin = robot.kinematics
    urdf = robot.settings.urdf.read_text()
    with _stdout_silenced():  # KDL prints a root-inertia warning on stdout (harmless)
        solver = pytracik.TRAC_IK(kin.base_frame, kin.tip_frame, urdf, budget_s,
                                  SUCCESS_TOLERANCE, pytracik.SolveType.Speed)
    if pytracik.get_num_joints(solver) != kin.n:
        raise RuntimeError(f"TRAC-IK sees {pytracik.get_num_joints(solver)} joints, "
                           f"the model {kin.n}")
    # pytracik 0.0.3 reads zero limits from some URDFs (panda's): set them from the model.
    pytracik.set_joint_limits(solver, kin.lower, kin.upper)

    def solve(target: pin.SE3, seed: np.ndarray) -> np.ndarray | None:
        quat = pin.Quaternion(target.rotation)
        p = target.translation
        r = pytracik.ik(solver, seed, p[0], p[1], p[2], quat.x, quat.y, quat.z, quat.w)
        return np.asarray(r[1:], dtype=float) if r[0] >= 0 else None

    return solve


@contextlib.contextmanager
def _stdout_silenced() -> Iterator[None]:
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(devnull)
        os.close(saved)


def run_ik_bench(robot: Robot, n: int, seed: int = 0, budget_s: float = 0.005,
                 with_trac_ik: bool = True) -> dict:
    kin = robot.kinematics
    targets = random_targets(kin, n, seed)
    track, track_start = tracking_targets(kin, n, seed)
    solvers: dict[str, SolveFn] = {"console": console_solver(kin, budget_s)}
    if with_trac_ik:
        solvers["trac_ik"] = trac_ik_solver(robot, budget_s)
    out: dict = {"robot": robot.name, "n": n, "budget_ms": budget_s * 1e3,
                 "solvers": {}, "tracking": {}}
    # Interleave the solvers per phase so that machine noise hits both alike.
    for name, fn in solvers.items():
        out["solvers"][name] = measure(kin, fn, targets, None).as_dict()
    for name, fn in solvers.items():
        out["tracking"][name] = measure(kin, fn, track, track_start, chain=True) \
            .as_dict(with_mean=False)
    if kin.position_first:
        # TRAC-IK solves for the whole pose, which these targets seldom allow.
        loose = any_orientation_targets(kin, n, seed)
        out["any_orientation"] = {name: measure(kin, fn, loose, None).as_dict()
                                  for name, fn in solvers.items()}
    return out
