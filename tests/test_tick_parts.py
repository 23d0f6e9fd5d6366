"""The tick's named parts, each on its own: the target tracking, the link supervision and
the IK step (``Controller`` runs them in that order)."""

import dataclasses

import numpy as np
import pinocchio as pin

from console.params import Params
from console.pipeline.ik import IKSolver
from console.pipeline.ik_step import IkStep
from console.pipeline.link_supervision import LinkSupervision
from console.pipeline.target_tracking import TargetTracking
from tests.frames import frame

P = Params()


def _tracking(robot) -> TargetTracking:
    return TargetTracking(robot.initial_pose, robot.settings.axis_map)


def _take(tracking: TargetTracking, t_s: float, palm_mm, params: Params = P) -> None:
    hand = tracking.accept(frame(t_s, palm_mm), t_s, params)
    assert hand is not None
    tracking.seen(hand, t_s)
    tracking.stabilise(hand, params)


def test_no_target_before_start_and_the_initial_pose_at_start(hdt):
    tracking = _tracking(hdt)
    _take(tracking, 0.0, (0, 200, 0))
    assert tracking.target() is None and tracking.offset is None
    tracking.start(P)
    _take(tracking, 0.01, (0, 200, 0))
    target = tracking.target()
    assert target is not None
    assert np.allclose(target.translation, hdt.initial_pose.translation, atol=1e-9)


def test_refused_frames_are_counted_by_reason(hdt):
    tracking = _tracking(hdt)
    assert tracking.accept("{not json", 0.0, P) is None
    assert tracking.accept(frame(0.0, confidence=0.01), 0.0, P) is None
    assert tracking.rejections["low_confidence"] == 1
    assert sum(tracking.rejections.values()) == 2


def test_a_rebase_leaves_the_target_where_it_was(hdt):
    """A new scale re-bases: the target of the moment is the new anchor, the offset is
    zero again, and the same hand now asks for the same target."""
    tracking = _tracking(hdt)
    _take(tracking, 0.0, (0, 200, 0))
    tracking.start(P)
    t = 0.0
    for _ in range(240):  # the hand 30 mm to the right, long enough for the filters
        t += 1 / 120
        _take(tracking, t, (30, 200, 0))
    before = tracking.target()
    assert before is not None
    assert not np.allclose(before.translation, hdt.initial_pose.translation, atol=1e-3)
    assert tracking.rebase()
    assert tracking.offset is not None and not tracking.offset.any()
    after = tracking.target()
    assert after is not None and np.allclose(after.translation, before.translation)
    doubled = dataclasses.replace(P, scale_m_per_mm=2 * P.scale_m_per_mm)
    _take(tracking, t + 1 / 120, (30, 200, 0), doubled)
    still = tracking.target()
    assert still is not None
    assert np.allclose(still.translation, before.translation, atol=1e-4)


def test_nothing_to_rebase_before_a_start(hdt):
    tracking = _tracking(hdt)
    _take(tracking, 0.0, (0, 200, 0))
    assert not tracking.rebase()
    assert tracking.baseline is None


def test_the_link_arrives_once_and_remembers_it_was_up():
    link = LinkSupervision(("a", "b"))
    assert link.observe(False) is None
    first = link.observe(True)
    assert first is not None and not first.before
    assert link.observe(True) is None  # still up: no arrival
    assert link.observe(False) is None
    again = link.observe(True)
    assert again is not None and again.before


def test_a_pose_past_the_mismatch_is_named_by_its_worst_joint():
    link = LinkSupervision(("shoulder", "elbow"))
    q = np.zeros(2)
    limit = P.pose_mismatch_rad
    assert link.far_from(q, np.array([limit, -limit]), P) is None
    said = link.far_from(q, np.array([0.1, -(limit + 0.2)]), P)
    assert said is not None and said.startswith("elbow")
    assert link.far_from(q, np.array([np.nan, 9.0]), P) is None  # unusable: no verdict


def test_states_far_off_that_keep_coming_refuse_the_pose():
    link = LinkSupervision(("a", "b"))
    q = np.zeros(2)
    far = np.array([0.0, P.pose_mismatch_rad + 0.5])
    t, fault = 0.0, None
    while fault is None and t < 10 * P.tracking_fault_s:
        fault = link.tracking_fault(t, q, far, True, P)
        t += 1 / 120
    assert fault is not None and fault.error_rad > P.pose_mismatch_rad
    assert link.pose_refused
    # Refused, the tracking is not judged again until a pose is accepted.
    assert link.tracking_fault(t, q, far, True, P) is None


def test_an_arm_not_driven_is_not_judged():
    link = LinkSupervision(("a",))
    off = np.array([P.tracking_tolerance_rad * 2])
    for k in range(int(10 * P.tracking_fault_s * 120)):
        assert link.tracking_fault(k / 120, np.zeros(1), off, False, P) is None


def test_the_ik_solves_only_a_target_that_moved(hdt):
    kin = hdt.kinematics
    step = IkStep(kin, IKSolver(kin), hdt.initial_joints)
    offset = np.zeros(6)
    assert step.due(offset)
    target = hdt.initial_pose
    outcome = step.solve(target, offset, hdt.initial_joints, hdt.hand_initial, P,
                         lambda _q: 1.0)
    assert outcome.ok and outcome.reached_m is not None
    assert np.allclose(outcome.reached_m, target.translation, atol=1e-3)
    assert not step.due(offset)
    assert step.due(offset + 1e-6)
    step.solve_again()
    assert step.due(offset)
    step.solved_for(offset)
    assert not step.due(offset)


def test_out_of_reach_the_goal_is_the_nearest_pose_and_the_budget_shorter(hdt):
    kin = hdt.kinematics
    solver = IKSolver(kin)
    budgets: list[float] = []
    solve = solver.solve

    def spy(*args, **kw):
        budgets.append(kw["budget_s"])
        return solve(*args, **kw)

    solver.solve = spy  # type: ignore[method-assign]
    step = IkStep(kin, solver, hdt.initial_joints)
    far = pin.SE3(hdt.initial_pose.rotation, hdt.initial_pose.translation + [5.0, 0, 0])
    for k in range(2):
        outcome = step.solve(far, np.full(6, k + 1.0), hdt.initial_joints, hdt.hand_initial,
                             P, lambda _q: 1.0)
        assert not outcome.ok and step.unreachable
        assert outcome.detail == "following the nearest pose the arm reaches"
        assert np.all(step.q >= kin.lower) and np.all(step.q <= kin.upper)
    assert budgets == [P.ik_budget_s, min(P.ik_budget_s, P.ik_budget_unreachable_s)]
    step.reachable_again()
    assert not step.unreachable


def test_out_of_reach_without_following_the_goal_stays(hdt):
    kin = hdt.kinematics
    step = IkStep(kin, IKSolver(kin), hdt.initial_joints)
    far = pin.SE3(hdt.initial_pose.rotation, hdt.initial_pose.translation + [5.0, 0, 0])
    params = dataclasses.replace(P, follow_nearest=False)
    outcome = step.solve(far, np.ones(6), hdt.initial_joints, hdt.hand_initial, params,
                         lambda _q: 1.0)
    assert not outcome.ok and outcome.reached_m is None
    assert np.array_equal(step.q, hdt.initial_joints)
