import dataclasses
import math

import numpy as np
import pytest

from console.params import STUDY, Params
from console.pipeline.controller import Command, Controller
from console.pipeline.states import State
from tests.driver import DT, Driver
from tests.frames import frame


def test_waiting_holds_the_initial_pose(hdt):
    d = Driver(hdt)
    r = d.run(0.5, (30, 250, -20))
    assert r.state is State.WAITING
    assert np.allclose(r.q[:7], hdt.initial_joints)


def test_start_without_a_hand_says_why(hdt):
    d = Driver(hdt)
    d.c.command(Command.START)
    r = d.tick()
    assert r.state is State.WAITING and "No right hand" in r.message


def test_the_arm_follows_the_hand_in_the_mapped_direction(hdt):
    d = Driver(hdt).started()
    start = d.results[-1].ee_pose.translation.copy()
    # Hand 30 mm to the right (leap +x) -> robot +y by 0.15 m with the study's mapping.
    r = d.run(4.0, (30, 200, 0))
    assert r.state is State.RUNNING
    moved = r.ee_pose.translation - start
    assert moved[1] == pytest.approx(0.15, abs=0.01)
    assert abs(moved[0]) < 0.01 and abs(moved[2]) < 0.01


def test_tremor_inside_the_dead_band_leaves_the_arm_still(hdt):
    """The study's dead band: tremor within it never moves the arm."""
    d = Driver(hdt, STUDY).started()
    rng = np.random.default_rng(0)
    r = d.run(2.0, lambda t: (0.8 * math.sin(60 * t) + rng.normal(0, 0.2), 200, 0))
    assert r.state is State.RUNNING
    assert np.allclose(r.q[:7], hdt.initial_joints, atol=1e-9)


def test_a_still_hand_with_tremor_leaves_the_arm_still_by_default(hdt):
    """The default's One Euro filter, noise floor and play: after the first frames (the
    noise estimate's warm-up) the tool stands still, to within a tenth of a millimetre."""
    d = Driver(hdt).started()
    rng = np.random.default_rng(0)
    d.run(0.5, lambda t: (0.8 * math.sin(60 * t) + rng.normal(0, 0.2), 200, 0))
    settled = d.results[-1].ee_pose.translation.copy()
    r = d.run(3.0, lambda t: (0.8 * math.sin(60 * t) + rng.normal(0, 0.2), 200, 0))
    assert r.state is State.RUNNING
    travel = max(np.linalg.norm(x.ee_pose.translation - settled) for x in d.results[-360:])
    assert travel < 1e-4, travel


def test_pause_holds_resume_locks_and_the_sphere_unlocks(hdt):
    d = Driver(hdt).started()
    d.run(2.0, (20, 200, 0))
    d.press(Command.TOGGLE_PAUSE)
    paused = d.results[-1]
    assert paused.state is State.PAUSED and paused.message == "Program is paused"
    held = paused.q.copy()
    sphere = paused.last_valid_ee_m.copy()
    d.run(1.0, (-40, 220, 30))  # hand wanders while paused
    assert np.array_equal(d.results[-1].q, held)
    d.press(Command.TOGGLE_PAUSE)
    r = d.run(1.0, (-40, 220, 30))  # still far from the sphere
    assert r.state is State.LOCKED and "sphere" in r.message
    assert np.array_equal(r.q, held)
    assert np.allclose(r.last_valid_ee_m, sphere)
    r = d.run(0.5, (20, 200, 0))  # back where the arm is
    assert r.state is State.RUNNING


def test_unreachable_holds_the_last_valid_pose(hdt):
    """The study's behaviour (follow_nearest off): the arm freezes where it last was."""
    d = Driver(hdt, STUDY).started()
    r = d.run(1.0, (0, 200, -400))  # 2 m out of the workspace
    assert r.state is State.UNREACHABLE
    assert r.message.startswith("Position not reachable")
    q_hold = r.q.copy()
    r = d.run(0.5, (0, 200, -400))
    assert np.allclose(r.q, q_hold, atol=1e-3)
    r = d.run(1.0, (0, 200, 0))
    assert r.state is State.RUNNING


def test_hand_lost_after_the_timeout_then_locked_on_return(hdt):
    d = Driver(hdt).started()
    d.run(0.5)
    r = d.run(0.2, None)
    assert r.state is State.RUNNING  # 0.2 s < 0.25 s
    r = d.run(0.1, None)
    assert r.state is State.HAND_LOST
    held = r.q.copy()
    d.run(0.5, None)
    assert np.array_equal(d.results[-1].q, held)
    # Back, but away from the arm: locked until the hand reaches the sphere.
    assert d.hand((-60, 240, 40)).state is State.LOCKED
    assert np.array_equal(d.results[-1].q, held)


def test_the_other_hand_alone_counts_as_no_hand(hdt):
    d = Driver(hdt).started()
    r = d.run(0.5, (0, 200, 0), kind="left", hand_id=2)
    assert r.state is State.HAND_LOST
    assert d.c.rejections["no_right_hand"] > 0
    assert "right hand" in r.message


def test_estop_freezes_and_reset_waits(hdt):
    d = Driver(hdt).started()
    d.run(0.5, (20, 200, 0))
    r = d.press(Command.ESTOP)
    assert r.state is State.ESTOP
    held = r.q.copy()
    d.run(0.5, (40, 200, 0))
    assert np.array_equal(d.results[-1].q, held)
    d.press(Command.START)
    assert d.results[-1].state is State.ESTOP
    assert d.press(Command.RESET).state is State.WAITING


def test_home_returns_to_the_initial_pose_within_speed_limits(hdt):
    d = Driver(hdt).started()
    d.run(4.0, (30, 200, 0))
    assert not np.allclose(d.results[-1].q[:7], hdt.initial_joints, atol=1e-3)
    n0 = len(d.results)
    d.press(Command.HOME)
    r = d.run(10.0)
    assert r.state is State.WAITING
    assert np.allclose(r.q[:7], hdt.initial_joints)
    steps = np.abs(np.diff([x.q[:7] for x in d.results[n0 - 1:]], axis=0))
    assert np.all(steps <= 0.5 * DT + 1e-9)


def test_link_lost_holds_and_relocks(hdt):
    d = Driver(hdt).started()
    d.run(0.5, (10, 200, 0))
    r = d.tick(link=False)
    assert r.state is State.LINK_LOST
    held = r.q.copy()
    for _ in range(30):
        r = d.tick(link=False)
    assert np.array_equal(r.q, held)
    assert d.hand((10, 200, 0)).state in (State.LOCKED, State.RUNNING)


def test_params_change_takes_effect_on_the_next_tick(hdt):
    d = Driver(hdt).started()
    d.c.set_params(Params(scale_m_per_mm=0.0025))
    start = d.results[-1].ee_pose.translation.copy()
    r = d.run(4.0, (30, 200, 0))
    assert (r.ee_pose.translation - start)[1] == pytest.approx(0.075, abs=0.01)


def test_fingers_follow_a_grab(hdt):
    d = Driver(hdt).started()
    r = d.run(1.5, (0, 200, 0), grab=1.0)
    idx = hdt.joint_names.index("index_prox")
    assert r.q[idx] > 0.5


def test_gripper_robot_closes_on_grab(panda):
    d = Driver(panda).started()
    r = d.run(1.0, (0, 200, 0), grab=1.0)
    assert r.q[-1] == pytest.approx(0.0, abs=1e-6)


def test_the_controller_never_raises_on_garbage(hdt):
    c = Controller(hdt)
    for i, junk in enumerate(["", "null", "{}", "[]", '{"hands": 5, "timestamp": 1}', "\x00",
                              '{"hands": [{"type": "right"}], "timestamp": 2}']):
        c.tick(i * DT, DT, [junk])
    assert sum(c.rejections.values()) == 7


def test_a_tracker_that_restarts_its_clock_is_taken_back_after_hand_lost(hdt):
    """A Leap service restarted mid-run sends timestamps from zero again: once the hand has
    been lost, the new stream is accepted, and the arm locks on it."""
    d = Driver(hdt).started()
    d.run(0.5, (0, 200, 0))
    d.run(0.5, None)  # nothing comes: hand lost
    assert d.results[-1].state is State.HAND_LOST
    restarted = [frame(0.001 + k * 0.009, (0, 200, 0)) for k in range(10)]
    for f in restarted:
        d.tick([f])
    events = [(e.before, e.after) for e in d.c.states.events]
    assert events[-2:] == [(State.HAND_LOST, State.LOCKED), (State.LOCKED, State.RUNNING)]
    assert d.c.rejections["timestamp_not_increasing"] == 0
    # While the hand is still seen, time going back is refused as before.
    d.tick([frame(0.0005, (0, 200, 0))])
    assert d.c.rejections["timestamp_not_increasing"] == 1


@pytest.mark.slow
def test_out_of_reach_the_arm_follows_the_nearest_pose_and_says_so(hdt):
    """The default: not frozen, the arm goes as far towards the target as it reaches, and
    each such tick's IK keeps to the short budget, starting from the last nearest pose."""
    ends = {}
    budgets: list[tuple[bool, float]] = []  # (the last solve failed, this solve's budget)
    for preset in ("adaptive", "study"):
        d = Driver(hdt, Params() if preset == "adaptive" else STUDY).started()
        if preset == "adaptive":
            solve = d.c.ik.solve

            def spy(*args, _solve=solve, _d=d, **kw):
                budgets.append((_d.c.ik_step.unreachable, kw["budget_s"]))
                return _solve(*args, **kw)

            d.c.ik.solve = spy
        t0 = d.t
        # The hand reaches away from the operator, on and on: 2 m out of the workspace.
        r = d.run(3.0, lambda t, t0=t0: (0, 200, -min(400.0, 150.0 * (t - t0))))
        assert r.state is State.UNREACHABLE and r.message.startswith("Position not reachable")
        ends[preset] = (d, r)
    d, r = ends["adaptive"]
    # It followed the nearest pose, until stretched out short of a singularity.
    assert any("nearest pose" in x.message for x in d.results)
    assert "singularity" in r.message
    target = r.target_pose.translation
    follow = np.linalg.norm(r.ee_pose.translation - target)
    frozen = np.linalg.norm(ends["study"][1].ee_pose.translation - target)
    assert follow < frozen - 0.05, (follow, frozen)
    # Each solve after an unreachable one gets the short budget. (A target that stays put
    # is not solved again at all.)
    after_failure = [b for failed, b in budgets if failed]
    assert after_failure and set(after_failure) == {d.c.params.ik_budget_unreachable_s}
    assert {b for failed, b in budgets if not failed} == {d.c.params.ik_budget_s}
    assert all(np.all(np.isfinite(x.q)) for x in d.results)
    r = d.run(2.0, (0, 200, 0))  # back within reach: following again
    assert r.state is State.RUNNING


@pytest.mark.parametrize("params", [Params(), STUDY])
def test_a_new_scale_moves_nothing_and_maps_motion_from_there(hdt, params):
    """The hand held 30 mm right, the arm there; the scale halves: the target stays, and
    the next 30 mm move the tool half as far as the first."""
    d = Driver(hdt, params).started()
    start = d.results[-1].ee_pose.translation.copy()
    d.run(4.0, (30, 200, 0))
    before = d.results[-1]
    d.c.set_params(dataclasses.replace(params, scale_m_per_mm=params.scale_m_per_mm / 2))
    after = d.run(2.0, (30, 200, 0))
    assert np.allclose(after.target_pose.translation, before.target_pose.translation,
                       atol=1e-6)
    assert np.allclose(after.q, before.q, atol=1e-3)  # nothing moved
    assert after.state is State.RUNNING
    r = d.run(4.0, (60, 200, 0))
    first = (before.ee_pose.translation - start)[1]
    second = (r.ee_pose.translation - before.ee_pose.translation)[1]
    assert second == pytest.approx(first / 2, abs=0.01)


def test_a_new_scale_before_start_just_applies(hdt):
    d = Driver(hdt)
    d.run(0.1)
    d.c.set_params(Params(scale_m_per_mm=0.0025))
    d.press(Command.START)
    start = d.results[-1].ee_pose.translation.copy()
    r = d.run(4.0, (30, 200, 0))
    assert (r.ee_pose.translation - start)[1] == pytest.approx(0.075, abs=0.01)


def test_a_restarted_loop_goes_on_from_the_rebased_target(hdt):
    d = Driver(hdt).started()
    d.run(3.0, (30, 200, 0))
    d.c.set_params(Params(scale_m_per_mm=0.0025))
    held = d.run(1.0, (30, 200, 0))
    point = d.c.resume_point()
    again = Driver(hdt)
    assert again.c.resume(point).after is State.LOCKED
    r = again.run(1.0, (30, 200, 0))  # the same hand: on the sphere, the same target
    assert r.state is State.RUNNING
    assert np.allclose(r.target_pose.translation, held.target_pose.translation, atol=1e-6)
