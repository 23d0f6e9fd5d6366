"""The arm in MuJoCo: free, it follows as the servo model does; against a buoy it stops
short, the contact is reported, and the console's tracking check finds it and holds; the
hand closes on a buoy in it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from console.links.base import Contact, JointState, PhysicsReset
from console.links.mujoco_arm import (
    MujocoArm,
    MujocoLink,
    MujocoUnavailable,
    arm_in_scene,
    build_model,
    scene_obstacles,
)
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


def test_calls_shorter_than_a_time_step_add_up_as_a_controllers_cycles_do(hdt):
    """A controller at 500 Hz advances the arm every 1.7 ms, under the physics' 2 ms step:
    the time owed is kept, so the arm moves as when advanced once a tick."""
    q0 = initial(hdt)
    goal = q0.copy()
    goal[3] += 0.3
    arm = arm_in_scene(hdt, q0)
    arm.advance(0.0)
    t = 0.0
    for _ in range(round(1.5 / DT)):
        arm.command(JointState(t, arm.names, goal, np.zeros(len(goal))))
        for _ in range(5):  # five cycles a tick
            t += DT / 5
            arm.advance(t)
    assert np.max(np.abs(arm.q[:7] - goal[:7])) < 0.01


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
    touching = [e for e in events if isinstance(e, Contact) and e.touching]
    assert touching and all(e.with_body == "buoy_left" and (e.force_n or 0) > 0
                            for e in touching)
    assert {e.body for e in touching} <= set(hdt.full_model.names) | {
        "palm", "index_prox_link", "middle_prox_link", "thumb_base_link", "thumb_prox_link"}
    assert arm.touching
    drive(arm, initial(hdt), 2.0, t)  # back off: the contact ends, once
    ended = [e for e in arm.drain_events() if isinstance(e, Contact) and not e.touching]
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
    assert any(isinstance(e, Contact) and e.with_body == "buoy_right"
               for e in link.drain_events())


def test_the_hand_closes_on_a_buoy_in_it_a_three_finger_grasp(hdt):
    """A buoy in the open hand (on the fingers' side of the palm, between them and the
    thumb): closed, the thumb and both fingers stop on it, each short of its command, and
    each contact is reported. (Moored buoys: the grasp holds one, it cannot carry it.)"""
    q0 = initial(hdt)
    m = hdt.full_model
    data = m.createData()
    pin.framesForwardKinematics(m, data, q0)
    palm = data.oMf[m.getFrameId("palm")]
    base = data.oMf[m.getFrameId(hdt.settings.base_frame)]
    centre = (base.inverse() * palm).act(np.array([0.09, -0.15, 0.0]))
    arm = MujocoArm(hdt.settings.urdf, hdt.joint_names, q0,
                    np.concatenate([hdt.kinematics.max_velocity, hdt.hand_max_velocity]),
                    finger_names=hdt.hand_names,
                    obstacles=scene_obstacles(hdt.settings.keep_out,
                                              [("buoy_held", centre, 0.05)]))
    t = drive(arm, q0, 0.25)
    assert not arm.touching and arm.drain_events() == []  # open, the hand is clear of it
    closed = q0.copy()
    closed[7:] = [-1.0, 2.1, 2.3, 2.3]  # thumb swung across, thumb and fingers curled
    drive(arm, closed, 2.0, t)
    fingers = {"thumb_prox_link", "index_prox_link", "middle_prox_link"}
    assert fingers <= {body for body, with_ in arm.touching if with_ == "buoy_held"}
    assert np.all(arm.q[8:] < closed[8:] - 0.5)  # each stopped on the buoy, well short
    assert fingers <= {e.body for e in arm.drain_events() if isinstance(e, Contact) and e.touching}
    forces = {body: f for (body, _), f in arm.contacts().items()}
    assert all(forces[b] > 1.0 for b in fingers)  # pressing on it: held, not grazed


def test_a_urdf_mujoco_cannot_load_says_why(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="x"><link name="a"><collision><geometry><mesh '
                   'filename="missing.stl"/></geometry></collision></link></robot>')
    with pytest.raises(MujocoUnavailable, match="MuJoCo cannot"):
        build_model(bad, (), (), ())


def test_a_joint_mujoco_does_not_have_is_refused(hdt):
    with pytest.raises(MujocoUnavailable, match="no joint 'nope'"):
        build_model(hdt.settings.urdf, ("nope",), (), ())


def test_the_scene_is_placed_from_the_base_frame_into_the_urdfs_root(hdt):
    """robot.toml gives buoys, hulls and the camera in the base frame; MuJoCo's world is the
    URDF's root. With the base turned and moved in the root, each lands where the base
    frame puts it (a box turned with it, the camera looking where it was told)."""
    from console.robots.config import CameraMount

    M = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, 1.2), np.array([0.3, -0.2, 0.1]))
    mount = CameraMount((0.35, -0.03, -0.08), (-0.28, -0.03, -0.62))
    obstacles = scene_obstacles(hdt.settings.keep_out, [("buoy_a", (-0.3, 0.1, -0.6), 0.05)])
    model = build_model(hdt.settings.urdf, hdt.joint_names, hdt.hand_names, obstacles,
                        mount, root_M_base=M)
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert np.allclose(data.body("buoy_a").xpos, M.act(np.array([-0.3, 0.1, -0.6])))
    hull = hdt.settings.keep_out[0]
    assert np.allclose(data.body(f"hull_{hull.name}").xpos, M.act(np.array(hull.centre_m)))
    assert np.allclose(data.body(f"hull_{hull.name}").xmat.reshape(3, 3), M.rotation)
    cam = data.camera("vehicle_camera")
    assert np.allclose(cam.xpos, M.act(np.array(mount.position_m)))
    forward = M.rotation @ np.subtract(mount.look_at_m, mount.position_m)
    # MuJoCo's camera looks along its -z.
    assert np.allclose(-cam.xmat.reshape(3, 3)[:, 2], forward / np.linalg.norm(forward))


@pytest.mark.parametrize("name", ["panda", "ur5", "kinova"])
def test_each_robot_loads_holds_still_and_stops_short_only_against_something(name):
    """Every robot, not only the HDT arm: held still it does not sag (nor wobble), and each
    joint moved 0.2 rad alone gets there unless a contact with the scene is reported (the
    model stays stable however small a link is; Kinova's COLLADA meshes are read)."""
    robot = load_robot(name)
    q0 = initial(robot)
    arm = arm_in_scene(robot, q0)
    t = drive(arm, q0, 1.0)
    assert np.max(np.abs(arm.q - q0)) < 1e-3
    for j in range(len(robot.initial_joints)):
        arm.drain_events()
        goal = q0.copy()
        goal[j] += 0.2
        t = drive(arm, goal, 1.5, t)
        error = float(np.max(np.abs(arm.q - goal)))
        touched = any(isinstance(e, Contact) and e.touching for e in arm.drain_events())
        assert error < 0.01 or touched, (j, error)
        t = drive(arm, q0, 1.5, t)
        assert np.all(np.isfinite(arm.q))


@pytest.fixture
def diverging_ur5(monkeypatch):
    """The UR5 at the armature it had before 0.02, too small for its light last wrist link
    (MuJoCo resets it), with a goal that moves that joint: (robot, link, goal)."""
    import console.links.mujoco_arm as mujoco_arm

    monkeypatch.setattr(mujoco_arm, "ARMATURE", 0.01)
    ur5 = load_robot("ur5")
    q0 = initial(ur5)
    goal = q0.copy()
    goal[5] += 0.2
    link = MujocoLink(arm_in_scene(ur5, q0), camera=False)
    yield ur5, link, goal
    link.close()


def test_physics_that_diverges_says_so_and_writes_no_log_file(diverging_ur5, monkeypatch,
                                                                tmp_path):
    """The reset is an event and the Link line says where; MuJoCo's own note goes to the
    log, not to a MUJOCO_LOG.TXT where it ran."""
    monkeypatch.chdir(tmp_path)
    ur5, link, goal = diverging_ur5
    assert "diverged" not in link.describe()
    t = 0.0
    for _ in range(round(0.5 / DT)):
        t += DT
        link.send(JointState(t, ur5.joint_names, goal, np.zeros(len(goal))))
    resets = [e for e in link.drain_events() if isinstance(e, PhysicsReset)]
    assert resets and resets[0].joint == ur5.joint_names[5]
    assert len(resets) <= round(0.5 / DT)  # one a tick at most, not one a physics step
    counts = [e.resets for e in resets]
    assert counts == sorted(counts) and counts[-1] >= len(resets)
    assert f"diverged at {ur5.joint_names[5]}" in link.describe()  # the first, the cause
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_every_reset_is_counted_however_many_fall_in_one_tick(diverging_ur5):
    """Ticks of 0.1 s (50 physics steps each, a console stalled): the model diverges several
    times in one; each reset is counted, still one event a tick."""
    ur5, link, goal = diverging_ur5
    ticks = 5
    for k in range(1, ticks + 1):
        link.send(JointState(0.1 * k, ur5.joint_names, goal, np.zeros(len(goal))))
    resets = [e for e in link.drain_events() if isinstance(e, PhysicsReset)]
    assert 0 < len(resets) <= ticks
    assert resets[-1].resets > ticks  # more resets than ticks: several in one counted
    assert f"({resets[-1].resets} times)" in link.describe()
