import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from console.params import Params, SolveMode
from console.pipeline.ik import IKSolver, pose_error
from console.robots import load_robot


@pytest.fixture(scope="module", params=["hdt_adroit", "panda", "ur5", "kinova"])
def robot(request):
    return load_robot(request.param)


def test_solves_reachable_targets_inside_the_limits(robot):
    kin = robot.kinematics
    ik = IKSolver(kin, rng_seed=3)
    rng = np.random.default_rng(11)
    solved = 0
    for _ in range(60):
        target = kin.fk(rng.uniform(kin.lower, kin.upper))
        r = ik.solve(target, kin.middle(), budget_s=0.02)
        if r.success:
            solved += 1
            assert np.all(r.q >= kin.lower) and np.all(r.q <= kin.upper)
            assert np.max(np.abs(pose_error(kin.fk(r.q), target))) <= 1e-5
    assert solved >= 58


def test_unreachable_target_returns_none_within_the_budget(hdt):
    ik = IKSolver(hdt.kinematics)
    far = pin.SE3(np.eye(3), np.array([3.0, 0.0, 0.0]))
    results = [ik.solve(far, hdt.initial_joints, budget_s=0.004) for _ in range(5)]
    assert all(not r.success and r.q is None for r in results)
    # The solver stops at the budget (plus one iteration); the best of five runs keeps a
    # stall of this shared machine out of the comparison.
    assert min(r.time_s for r in results) < 0.004 + 0.002


def test_position_only_ignores_orientation(hdt):
    kin = hdt.kinematics
    ik = IKSolver(kin)
    start = kin.fk(hdt.initial_joints)
    target = pin.SE3(pin.rpy.rpyToMatrix(1.0, 0.5, 0.0) @ start.rotation,
                     start.translation + [0.05, 0.03, 0.02])
    r = ik.solve(target, hdt.initial_joints, position_only=True, budget_s=0.02)
    assert r.success
    reached = kin.fk(r.q)
    assert np.allclose(reached.translation, target.translation, atol=1e-5)


def test_distance_mode_stays_closest_to_the_current_joints(hdt):
    kin = hdt.kinematics
    q_now = hdt.initial_joints
    target = kin.fk(q_now + np.array([0.05, -0.05, 0.05, 0.05, -0.05, 0.05, 0.05]))
    speed = IKSolver(kin, 1).solve(target, kin.middle(), mode=SolveMode.SPEED, budget_s=0.02)
    dist = IKSolver(kin, 1).solve(target, q_now, mode=SolveMode.DISTANCE, budget_s=0.03,
                                  current=q_now)
    assert dist.success and dist.attempts > 1
    assert np.linalg.norm(dist.q - q_now) <= np.linalg.norm(speed.q - q_now) + 1e-9


@pytest.mark.parametrize("mode", [SolveMode.MANIP1, SolveMode.MANIP2])
def test_manipulability_modes_do_not_pick_a_worse_solution_than_the_first(hdt, mode):
    kin = hdt.kinematics
    target = kin.fk(hdt.initial_joints)
    solver = IKSolver(kin, 5)
    first = solver.solve(target, kin.middle(), mode=SolveMode.SPEED, budget_s=0.02)
    best = IKSolver(kin, 5).solve(target, kin.middle(), mode=mode, budget_s=0.03)
    assert best.success and best.attempts > 1

    def score(q):
        J = pin.computeFrameJacobian(kin.model, kin.data, q, kin.tip_frame_id,
                                     pin.LOCAL_WORLD_ALIGNED)
        if mode is SolveMode.MANIP1:
            return np.sqrt(max(0.0, np.linalg.det(J @ J.T)))
        s = np.linalg.svd(J, compute_uv=False)
        return s[-1] / s[0]

    assert score(best.q) >= score(first.q) - 1e-9


def test_tracking_from_the_last_solution_takes_few_iterations(hdt):
    kin = hdt.kinematics
    ik = IKSolver(kin)
    q = hdt.initial_joints.copy()
    iterations = []
    for k in range(100):
        target = kin.fk(hdt.initial_joints + 0.1 * np.sin(k / 120 * 2 * np.pi))
        r = ik.solve(target, q)
        assert r.success
        iterations.append(r.iterations)
        q = r.q
    assert np.median(iterations) <= 3


# An arm of four joints (the Reach Alpha 5): the position first, the orientation as far
# as the arm allows.

_ALPHA = load_robot("reach_alpha5")


def _turn_error(kin, q, rotation):
    return float(np.linalg.norm(pin.log3(kin.fk(q).rotation.T @ rotation)))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4),
       st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
def test_an_arm_of_four_joints_meets_any_reachable_position_at_any_orientation(where, turn):
    kin = _ALPHA.kinematics
    q_true = kin.lower + np.array(where) * (kin.upper - kin.lower)
    assume(kin.condition_number(q_true) < Params().singularity_slow_cond)  # as below
    rotation = pin.exp3(np.array(turn))
    target = pin.SE3(rotation, kin.fk(q_true).translation)
    r = IKSolver(kin, rng_seed=2).solve(target, _ALPHA.initial_joints, budget_s=0.05)
    # Never "out of reach" for an orientation the arm cannot take.
    assert r.success, r
    assert np.all(r.q >= kin.lower) and np.all(r.q <= kin.upper)
    assert np.abs(pose_error(kin.fk(r.q), target, position_only=True)).max() <= 1e-5
    # And the orientation as near as the arm comes from there: the one joint that turns
    # the tool without moving it (the wrist's roll) can do no better either way.
    best = _turn_error(kin, r.q, rotation)
    for step in (-0.01, 0.01):
        q = r.q.copy()
        q[3] = np.clip(q[3] + step, kin.lower[3], kin.upper[3])
        assert _turn_error(kin, q, rotation) >= best - 1e-3


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.1, 0.9), min_size=4, max_size=4))
def test_an_arm_of_four_joints_takes_a_pose_it_can_take_whole(where):
    kin = _ALPHA.kinematics
    q_true = kin.lower + np.array(where) * (kin.upper - kin.lower)
    # Where the console drives it: short of the singularity guard's slow-down (close to
    # a singularity the position tolerance leaves room for other elbows, other pitches).
    assume(kin.condition_number(q_true) < Params().singularity_slow_cond)
    target = kin.fk(q_true)
    seed = np.clip(q_true + 0.05, kin.lower, kin.upper)
    r = IKSolver(kin, rng_seed=2).solve(target, seed, budget_s=0.05)
    assert r.success
    # The position to the solver's tolerance; the orientation as near as that leaves it.
    assert np.abs(pose_error(kin.fk(r.q), target)).max() <= 1e-3
