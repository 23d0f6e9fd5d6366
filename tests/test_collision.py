"""Collision safety: geometry, the guard's invariant, and the arm stopping short of the
vehicle, of its own links and of volumes the operator adds (issue 6)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from console.params import Params, SolveMode
from console.pipeline.collision import KEEP_OUT_PREFIX, KeepOutBox
from console.pipeline.ik import IKSolver
from console.pipeline.states import State
from console.robots import load_robot
from tests.budget import examples
from tests.driver import DT, Driver

STOP_M = Params().collision_stop_distance_m
SLOW_M = Params().collision_slow_distance_m
VEHICLE = KEEP_OUT_PREFIX + "vehicle"
# The IK's restarts are seeded but its budget is wall-clock: a budget no stall on this VM
# reaches makes each run take the same branches.
STEADY = Params(ik_budget_s=0.05)


def full_q(robot, q_arm):
    return np.concatenate([q_arm, robot.hand_initial])


def vehicle_distance(robot, q) -> float:
    """Distance from the arm to the vehicle box alone, by its own query."""
    c = robot.collision.clearance(q, report_within_m=np.inf)
    return min((d for a, b, d in c.close if VEHICLE in (a, b)), default=np.inf)


@pytest.mark.parametrize("name", ["hdt_adroit", "panda", "ur5", "kinova"])
def test_every_robot_starts_clear_with_pairs_to_check(name):
    robot = load_robot(name)
    c = robot.collision
    assert len(c.pairs) > 10
    # Bodies joined by a joint always touch; they are never checked.
    model = robot.full_model
    for a, b in c.pairs:
        if a.startswith(KEEP_OUT_PREFIX) or b.startswith(KEEP_OUT_PREFIX):
            continue
        ja = model.frames[model.getFrameId(a)].parentJoint
        jb = model.frames[model.getFrameId(b)].parentJoint
        assert ja != jb and model.parents[ja] != jb and model.parents[jb] != ja, (a, b)
    assert c.clearance(full_q(robot, robot.initial_joints)).distance_m > STOP_M


def test_the_hdt_arm_checks_the_vehicle_and_its_upper_links_but_not_its_fingers(hdt):
    pairs = {frozenset(p) for p in hdt.collision.pairs}
    assert frozenset(("palm", VEHICLE)) in pairs
    assert frozenset(("link3", "index_prox_link")) in pairs
    assert frozenset(("link4", "palm")) in pairs
    # Fingers close on each other and on the palm; the pedestal and shoulder yaw housing
    # are bolted into the vehicle.
    assert frozenset(("index_prox_link", "middle_prox_link")) not in pairs
    assert frozenset(("palm", "thumb_prox_link")) not in pairs
    assert frozenset(("link1", VEHICLE)) not in pairs
    assert frozenset(("base_link", VEHICLE)) not in pairs


def test_the_vehicle_box_is_the_space_above_the_base(hdt):
    (box,) = hdt.settings.keep_out
    lo = np.array(box.centre_m) - np.array(box.size_m) / 2
    hi = np.array(box.centre_m) + np.array(box.size_m) / 2
    assert lo[2] <= -0.05 + 1e-9 and hi[2] > 0.5
    assert np.all(lo[:2] <= -0.6) and np.all(hi[:2] >= 0.6)


def test_penetration_is_a_negative_distance_naming_the_parts(hdt):
    ee = hdt.initial_pose.translation
    boxed = hdt.collision.with_keep_out(
        [KeepOutBox("rock", tuple(ee), (0.1, 0.1, 0.1), added_by_operator=True)])
    c = boxed.clearance(full_q(hdt, hdt.initial_joints), report_within_m=0.0)
    assert c.distance_m < -0.01
    assert KEEP_OUT_PREFIX + "rock" in c.pair
    assert {"index_prox_link", "middle_prox_link"} <= c.close_links
    assert "rock" in c.describe() and "mm" in c.describe()


def test_bad_keep_out_volumes_are_refused():
    with pytest.raises(ValueError, match="> 0"):
        KeepOutBox("flat", (0, 0, 0), (1, 0, 1))
    with pytest.raises(ValueError, match="finite"):
        KeepOutBox("nan", (0, float("nan"), 0), (1, 1, 1))
    with pytest.raises(ValueError, match="name"):
        KeepOutBox("", (0, 0, 0), (1, 1, 1))


@st.composite
def step_near_something(draw, robot):
    lower, upper = robot.kinematics.lower, robot.kinematics.upper
    q = np.array([draw(st.floats(lo, hi)) for lo, hi in zip(lower, upper, strict=True)])
    step = np.array([draw(st.floats(-0.3, 0.3)) for _ in lower])
    return q, np.clip(q + step, lower, upper)


HDT = load_robot("hdt_adroit")


@settings(max_examples=examples(300), deadline=None)
@given(step_near_something(HDT), st.floats(0.001, 0.03))
def test_no_guarded_step_closes_below_the_stop_distance(qs, stop_m):
    q_arm, next_arm = qs
    c = HDT.collision
    q_now, q_next = full_q(HDT, q_arm), full_q(HDT, next_arm)
    now = c.clearance(q_now, SLOW_M)
    g = c.guard(q_now, now, q_next, DT, SLOW_M, stop_m)
    after = c.clearance(g.q).distance_m
    # (10 micrometres of slack: GJK and EPA stop at a tolerance of 1e-6 m, and start from
    # the previous query's guess, so two queries of one configuration differ by about that.)
    assert after >= min(now.distance_m, stop_m) - 1e-5
    # The result lies on the proposed step, and moving away is never shortened.
    assert np.allclose(g.q, q_now + g.scale * (q_next - q_now))
    if c.clearance(q_next).distance_m >= now.distance_m + 1e-5:
        assert g.scale == 1.0 and not g.held


def test_steps_that_keep_their_distance_go_at_full_speed(hdt):
    """Near something but not approaching it: no slowing (the wrist at the start pose sits
    inside the slow-down distance of its own links)."""
    d = Driver(hdt).started()
    start = d.results[-1].ee_pose.translation.copy()
    assert d.results[-1].clearance.distance_m < SLOW_M
    r = d.run(4.0, (30, 200, 0))
    assert r.ee_pose.translation - start == pytest.approx([0, 0.15, 0], abs=0.01)


@pytest.mark.slow
def test_raising_the_hand_into_the_vehicle_stops_short_and_recovers(hdt):
    d = Driver(hdt, STEADY).started()
    up = d.run(10.0, (0, 350, 0))  # asks for 0.75 m up: into the vehicle box
    assert up.state is State.RUNNING and up.collision_held
    assert "vehicle" in up.notice and "move the hand away" in up.notice
    distances = [vehicle_distance(hdt, r.q) for r in d.results]
    assert min(distances) >= STOP_M - 1e-9
    assert distances[-1] < STOP_M + 0.002  # it went as close as allowed, not further
    held_at, held_at_z = up.q.copy(), up.ee_pose.translation[2]
    assert np.array_equal(d.run(0.5, (0, 350, 0)).q, held_at)
    # Hand back down: the arm comes away from the vehicle, all the way back.
    away = d.run(0.5, (0, 200, 0))
    assert not away.collision_held and away.state is State.RUNNING
    assert away.ee_pose.translation[2] < held_at_z - 0.02
    # (Which branch it comes back on depends on how many IK restarts the out-of-reach
    # targets on the way used up, so allow the longest way round.)
    back = d.run(20.0, (0, 200, 0))
    assert back.ee_pose.translation == pytest.approx(hdt.initial_pose.translation, abs=0.01)


def test_without_the_check_the_same_move_enters_the_vehicle(hdt):
    """The control: it is the guard, not the IK or the limits, that stops the arm."""
    d = Driver(hdt, STEADY.replace(collision_check=False)).started()
    r = d.run(10.0, (0, 350, 0))
    assert r.clearance is None
    assert vehicle_distance(hdt, r.q) < 0


@pytest.mark.slow
def test_folding_the_hand_onto_the_arm_stops_short(hdt):
    # Position only, the target just below the elbow: the wrist folds the palm back.
    d = Driver(hdt, STEADY.replace(position_only=True)).started()
    r = d.run(6.0, (6, 250, 30))
    assert r.collision_held
    a, b = r.clearance.pair
    assert not a.startswith(KEEP_OUT_PREFIX) and not b.startswith(KEEP_OUT_PREFIX)
    assert min(hdt.collision.clearance(x.q).distance_m for x in d.results) >= STOP_M - 1e-9
    back = d.run(6.0, (0, 200, 0))
    assert not back.collision_held
    assert back.ee_pose.translation == pytest.approx(hdt.initial_pose.translation, abs=0.02)


def test_a_scripted_path_into_the_upper_arm_stops_short_and_backs_out(hdt):
    """Joint steps (velocity-limited, as the controller makes them) along a path whose end
    puts the index finger inside the upper arm."""
    c = hdt.collision
    q0 = full_q(hdt, hdt.initial_joints)
    q1 = full_q(hdt, np.array([0.0, 1.46, -0.79, 1.09, 1.29, 0.79, 2.12]))
    assert c.clearance(q1).distance_m < 0
    q, now = q0.copy(), c.clearance(q0, SLOW_M)
    max_step = 0.4 * DT
    for _ in range(2000):
        d = q1 - q
        proposal = q + d * min(1.0, max_step / max(np.abs(d).max(), 1e-12))
        g = c.guard(q, now, proposal, DT, SLOW_M, STOP_M)
        q, now = g.q, g.clearance
        assert c.clearance(q).distance_m >= STOP_M - 1e-9
        if g.held:
            break
    assert g.held and "link3" in g.clearance.pair
    # Backing out along the same path is allowed at once.
    back = c.guard(q, now, q + (q0 - q) * 0.01, DT, SLOW_M, STOP_M)
    assert back.scale == 1.0 and not back.held


def test_a_volume_the_operator_adds_stops_the_arm_and_removing_it_frees_it(hdt):
    d = Driver(hdt, STEADY).started()
    ee = hdt.initial_pose.translation
    # A wall 0.1 m to the arm's +y side; the hand asks to go 0.15 m that way.
    wall = KeepOutBox("wall", (ee[0], ee[1] + 0.1 + 0.05, ee[2]), (0.6, 0.1, 0.6),
                      added_by_operator=True)
    d.c.set_keep_out([*hdt.settings.keep_out, wall])
    assert [b.name for b in d.c.keep_out] == ["vehicle", "wall"]
    r = d.run(6.0, (30, 200, 0))
    assert r.collision_held and "wall" in r.notice
    assert r.ee_pose.translation[1] < ee[1] + 0.1
    d.c.set_keep_out(hdt.settings.keep_out)
    r = d.run(4.0, (30, 200, 0))
    assert not r.collision_held
    assert r.ee_pose.translation[1] == pytest.approx(ee[1] + 0.15, abs=0.01)


def test_distance_mode_prefers_a_solution_that_keeps_clear(hdt):
    """Two IK branches reach the target; a keep-out box covers the one nearest the current
    joints. Without clearance the distance mode takes it; with clearance, the other."""
    kin = hdt.kinematics
    ik = IKSolver(kin, rng_seed=1)
    target = hdt.initial_pose
    found = []
    for _ in range(200):
        r = ik.solve(target, ik.random_configuration(), budget_s=0.05, tolerance=1e-6)
        if r.q is not None and all(np.abs(r.q - f).max() > 0.5 for f in found):
            found.append(r.q)
    assert len(found) >= 2
    data = kin.model.createData()

    def elbow(q):
        pin.forwardKinematics(kin.model, data, kin.to_config(q))
        return data.oMi[kin.model.getJointId("joint4")].translation

    def rock_on(q):
        return hdt.collision.with_keep_out([KeepOutBox("rock", tuple(elbow(q)),
                                                       (0.04, 0.04, 0.04))])

    def clearance_with(checker, q):
        return checker.clearance(full_q(hdt, q)).distance_m

    # Two branches such that a rock on the first's elbow leaves the second clear.
    near, boxed = next(
        (a, rock_on(a)) for a in found for b in found
        if clearance_with(rock_on(a), a) < 0 and clearance_with(rock_on(a), b) > STOP_M)

    def clearance(q):
        return clearance_with(boxed, q)

    plain = IKSolver(kin, rng_seed=2).solve(target, near, mode=SolveMode.DISTANCE,
                                            budget_s=0.2, current=near)
    assert plain.q is not None and np.abs(plain.q - near).max() < 1e-3
    clear = IKSolver(kin, rng_seed=2).solve(target, near, mode=SolveMode.DISTANCE,
                                            budget_s=0.2, current=near, clearance=clearance,
                                            clear_levels_m=(STOP_M, SLOW_M))
    assert clear.q is not None and clearance(clear.q) >= STOP_M


def test_a_volume_added_around_the_arm_lets_it_move_out(hdt):
    """A box dropped onto the hand: the arm may only move out of it, and does."""
    d = Driver(hdt, STEADY).started()
    d.run(0.5, (0, 200, 0))
    ee = d.results[-1].ee_pose.translation
    rock = KeepOutBox("rock", (ee[0], ee[1] - 0.05, ee[2]), (0.3, 0.12, 0.3),
                      added_by_operator=True)
    d.c.set_keep_out([*hdt.settings.keep_out, rock])
    inside = d.tick([])
    assert inside.clearance.distance_m < 0
    # The hand asks to go +y, out of the box: allowed, and the gap opens.
    r = d.run(4.0, (30, 200, 0))
    assert r.clearance.distance_m > inside.clearance.distance_m + 0.05
    assert not r.collision_held
