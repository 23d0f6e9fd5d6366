"""The arm in MuJoCo: free, it follows as the servo model does; against a buoy it stops
short, the contact is reported, and the console's tracking check finds it and holds."""

from __future__ import annotations

import numpy as np
import pytest

from console.links.base import JointState
from console.links.mujoco_arm import MujocoLink, MujocoUnavailable, arm_in_scene, build_model
from console.links.sim import ArmModel
from console.params import Params
from console.pipeline.states import State
from console.robots.config import load_robot
from tests.driver import DT, Driver
from tests.frames import frame


@pytest.fixture(scope="module")
def hdt():
    return load_robot("hdt_adroit")


def initial(robot) -> np.ndarray:
    return np.concatenate([robot.initial_joints, robot.hand_initial])


def drive(arm, goal: np.ndarray, seconds: float, t0: float = 0.0) -> float:
    t = t0
    for _ in range(round(seconds / DT)):
        t += DT
        arm.command(JointState(t, arm.names, goal, np.zeros(len(goal))))
        arm.advance(t)
    return t


def test_free_it_follows_as_the_servo_model_does(hdt):
    q0 = initial(hdt)
    vmax = np.concatenate([hdt.kinematics.max_velocity, hdt.hand_max_velocity])
    arm = arm_in_scene(hdt, q0)
    servo = ArmModel(hdt.joint_names, q0, vmax)
    servo.advance(0.0)
    arm.advance(0.0)
    goal = q0.copy()
    goal[3] += 0.3  # the elbow, away from everything
    worst = 0.0
    t = 0.0
    for _ in range(round(1.5 / DT)):
        t += DT
        js = JointState(t, hdt.joint_names, goal, np.zeros(len(goal)))
        arm.command(js)
        servo.command(js)
        arm.advance(t)
        servo.advance(t)
        worst = max(worst, float(np.max(np.abs(arm.q[:7] - servo.q[:7]))))
    assert worst < 0.03  # a physical arm with its drives' own dynamics, not the model
    assert np.max(np.abs(arm.q[:7] - goal[:7])) < 0.01  # and it gets there
    assert arm.drain_events() == []  # touching nothing


def test_held_still_gravity_does_not_sag_it(hdt):
    arm = arm_in_scene(hdt, initial(hdt))
    drive(arm, initial(hdt), 2.0)
    assert np.max(np.abs(arm.q - initial(hdt))) < 1e-3


def test_against_a_buoy_it_stops_short_and_the_contact_is_reported(hdt):
    arm = arm_in_scene(hdt, initial(hdt))
    goal = initial(hdt)
    goal[0] += 0.5  # the shoulder swings the hand into the left buoy
    t = drive(arm, goal, 3.0)
    assert np.abs(arm.q[0] - goal[0]) > 0.2  # stopped short
    events = arm.drain_events()
    touching = [e for e in events if e["touching"]]
    assert touching and all(e["with"] == "buoy_left" and e["force_n"] > 0 for e in touching)
    assert {e["body"] for e in touching} <= set(hdt.full_model.names) | {
        "palm", "index_prox_link", "middle_prox_link", "thumb_base_link", "thumb_prox_link"}
    assert arm.touching
    drive(arm, initial(hdt), 2.0, t)  # back off: the contact ends, once
    ended = [e for e in arm.drain_events() if not e["touching"]]
    assert ended and not arm.touching


def test_the_console_sees_the_arm_stopped_by_a_buoy_and_holds(hdt):
    """The tracking-fault path against a real obstacle: the hand moves on into the right
    buoy, the arm does not; the console holds where the arm is. (A buoy 10 cm across
    stops the arm some 0.15 rad short, under the default tolerance of 0.3 rad: an
    operator who wants contact caught sooner sets a tighter one, as here.)"""
    d = Driver(hdt, Params(tracking_tolerance_rad=0.08)).started()
    link = MujocoLink(arm_in_scene(hdt, initial(hdt)), camera=False)
    measured = None
    r = d.results[-1]
    for k in range(round(6.0 / DT)):
        palm_x = 45.0 * min(1.0, k * DT / 3.0)  # the hand to the right, into the buoy
        given = measured
        r = d.tick([frame(d.t + DT, (palm_x, 200, 0))], measured=given)
        if r.state is State.TRACKING_FAULT:
            break
        link.send(JointState(d.t, hdt.joint_names, r.q, r.velocity))
        measured = link.measured().position
    assert r.state is State.TRACKING_FAULT, r.message
    assert "not following" in r.message
    assert np.allclose(r.q, given)  # holding where the arm is, not pushing on
    assert "touching" in link.describe() and "buoy_right" in link.describe()
    assert any(e["with"] == "buoy_right" for e in link.drain_events())


def test_a_urdf_mujoco_cannot_load_says_why(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="x"><link name="a"><collision><geometry><mesh '
                   'filename="missing.stl"/></geometry></collision></link></robot>')
    with pytest.raises(MujocoUnavailable, match="MuJoCo cannot"):
        build_model(bad, (), (), ())


def test_a_joint_mujoco_does_not_have_is_refused(hdt):
    with pytest.raises(MujocoUnavailable, match="no joint 'nope'"):
        build_model(hdt.settings.urdf, ("nope",), (), ())
