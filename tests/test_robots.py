import runpy

import numpy as np
import pinocchio as pin
import pytest

from console.pipeline.hand import HandFrame
from console.pipeline.mapping import LEAP_AXES, Baseline, hand_offset, target_pose
from console.reach import ARMS
from console.robots import available_robots, load_robot
from console.robots.config import settings_for_bare_urdf
from console.robots.paths import ROBOT_DESCRIPTION_DIR, example_robot_data_dir

HDT_DIR = ROBOT_DESCRIPTION_DIR / "hdt_adroit"


def test_committed_urdf_is_what_the_generator_writes():
    generator = runpy.run_path(str(HDT_DIR / "make_urdf.py"), run_name="make_urdf")
    assert (HDT_DIR / "hdt_adroit.urdf").read_text() == generator["urdf_text"]()


def test_hdt_has_seven_arm_joints_and_the_four_hand_joints(hdt):
    assert hdt.kinematics.names == tuple(f"joint{i}" for i in range(1, 8))
    assert hdt.hand_names == ("thumb_base", "thumb_prox", "index_prox", "middle_prox")
    j7 = hdt.kinematics.joints[6]
    assert j7.lower_rad == pytest.approx(-1.57)
    assert np.allclose(hdt.kinematics.max_velocity[:4], 0.4)
    assert np.allclose(hdt.kinematics.max_velocity[4:], 2.094)
    assert np.allclose(hdt.hand_max_velocity, 4.19)


def test_hdt_zero_pose_hangs_straight_down(hdt):
    kin = hdt.kinematics
    data = kin.model.createData()
    pin.framesForwardKinematics(kin.model, data, pin.neutral(kin.model))
    for frame in ("link2", "link4", "link6", "palm", "tool_frame"):
        p = data.oMf[kin.model.getFrameId(frame)].translation
        assert abs(p[0]) < 1e-9 and abs(p[1]) < 1e-9 and p[2] < 0, frame
    tip = data.oMf[kin.tip_frame_id].translation
    # Upper arm ~0.24 m, forearm ~0.26 m, palm to fingertip ~0.23 m.
    assert 0.7 < -tip[2] < 0.9


def test_hdt_reaches_the_studys_initial_pose_with_orientation(hdt):
    target = pin.SE3(pin.rpy.rpyToMatrix(3.136, -1.343, -3.134),
                     np.array([-0.268, -0.070, -0.614]))
    reached = hdt.kinematics.fk(hdt.initial_joints)
    assert np.allclose(reached.translation, target.translation, atol=1e-5)
    assert np.linalg.norm(pin.log3(reached.rotation.T @ target.rotation)) < 1e-5
    q = hdt.initial_joints
    assert np.all(q >= hdt.kinematics.lower) and np.all(q <= hdt.kinematics.upper)


@pytest.mark.parametrize("name", ["hdt_adroit", "panda", "ur5", "kinova", "reach_alpha5",
                                  "reach_bravo7"])
def test_every_shipped_robot_loads_with_its_initial_pose_inside_limits(name):
    assert name in available_robots()
    r = load_robot(name)
    kin = r.kinematics
    assert np.all(r.initial_joints >= kin.lower) and np.all(r.initial_joints <= kin.upper)
    assert len(r.joint_names) == kin.n + len(r.hand_names)
    assert kin.condition_number(r.initial_joints) < 60


def test_kinova_continuous_joints_are_plain_angles():
    kin = load_robot("kinova").kinematics
    assert [j.continuous for j in kin.joints] == [True, False, False, True, False, True]
    q = np.array([0.5, 2.9, 1.3, -2.07, 1.4, 3.5])
    q_wrapped = q.copy()
    q_wrapped[5] -= 2 * np.pi
    assert kin.fk(q).isApprox(kin.fk(q_wrapped), 1e-9)


def test_unknown_robot_names_the_known_ones():
    with pytest.raises(ValueError, match="hdt_adroit"):
        load_robot("no_such_arm")


def test_a_bare_urdf_works_with_inferred_settings():
    urdf = example_robot_data_dir() / "robots" / "xarm_description" / "urdf" / "xarm7.urdf"
    if not urdf.is_file():
        pytest.skip("xarm not in this example-robot-data")
    s = settings_for_bare_urdf(urdf)
    assert len(s.arm_joints) >= 6
    r = load_robot(urdf=urdf)
    assert r.kinematics.n == len(s.arm_joints)


def test_a_settings_file_with_a_missing_key_is_a_clear_error(tmp_path):
    bad = tmp_path / "robot.toml"
    bad.write_text('name = "x"\nurdf = "x.urdf"\n')
    with pytest.raises(ValueError, match="missing setting"):
        load_robot(settings_file=bad)


# The Reach arms --------------------------------------------------------------------------

REACH = runpy.run_path(str(ROBOT_DESCRIPTION_DIR / "make_reach_urdfs.py"),
                       run_name="make_reach_urdfs")


@pytest.mark.parametrize("arm", REACH["ARMS"], ids=lambda a: a.name)
def test_committed_reach_urdfs_are_what_the_generator_writes(arm):
    assert REACH["urdf_path"](arm).read_text() == REACH["urdf_text"](arm)


@pytest.mark.parametrize("name", ["reach_alpha5", "reach_bravo7"])
def test_each_reach_joint_is_a_device_of_the_arm_in_its_unit(name):
    robot = load_robot(name)
    arm = ARMS[name]
    # Every device moves a joint of the model, the arm's from the base out, then the jaws.
    assert tuple(a.joint for a in arm.axes) == robot.joint_names
    assert arm.axes[-1].joint == "axis_a" and arm.axes[-1].to_wire == 1000.0
    assert robot.hand_names == ("axis_a",)
    # At zero every joint sits at its lower limit, as on the arm (the arm folded).
    assert np.all(robot.kinematics.lower == 0.0) and robot.hand_lower[0] == 0.0


def test_the_alpha_puts_position_first_and_the_bravo_takes_any_pose():
    assert load_robot("reach_alpha5").kinematics.position_first
    assert not load_robot("reach_bravo7").kinematics.position_first
    # Said in robot.toml or left to the joint count: six or more take a pose.
    assert not load_robot("ur5").kinematics.position_first


def test_a_bad_ik_priority_is_a_clear_error(tmp_path):
    settings = (ROBOT_DESCRIPTION_DIR / "reach_alpha5" / "robot.toml").read_text()
    bad = tmp_path / "robot.toml"
    bad.write_text(settings.replace('priority = "position"', 'priority = "roll"')
                   .replace('urdf = "reach_alpha5.urdf"',
                            f'urdf = "{ROBOT_DESCRIPTION_DIR}/reach_alpha5/reach_alpha5.urdf"'))
    with pytest.raises(ValueError, match=r"ik\.priority must be pose or position"):
        load_robot(settings_file=bad)


def _hand(rotation: np.ndarray) -> HandFrame:
    return HandFrame(0.0, np.zeros(3), rotation @ np.array([0.0, -1.0, 0.0]),
                     rotation @ np.array([0.0, 0.0, -1.0]), 1.0)


# The HDT-style arm keeps the study's mapping, written for the tool's own axes in its bent
# initial pose.
@pytest.mark.parametrize("name", ["panda", "ur5", "kinova", "reach_alpha5", "reach_bravo7"])
def test_the_tool_turns_as_the_hand_turns(name):
    """A turn of the hand about any axis turns the tool by as much about the same axis
    (the tracker's axis mapped to the robot's as positions are): fingers up tilts the
    tool up, the hand turned right turns it right."""
    robot = load_robot(name)
    axis_map = robot.settings.axis_map
    leap_to_robot = np.zeros((3, 3))
    for i, (axis, sign) in enumerate(zip(axis_map.position_from, axis_map.position_sign,
                                         strict=True)):
        leap_to_robot[i, LEAP_AXES.index(axis)] = sign
    baseline = Baseline.of(_hand(np.eye(3)))
    for leap_axis in np.eye(3):
        turned = _hand(pin.exp3(0.1 * leap_axis))
        offset = hand_offset(turned, baseline, axis_map, 0.001)
        target = target_pose(robot.initial_pose, offset).rotation
        turn = target @ robot.initial_pose.rotation.T
        want = pin.exp3(0.1 * (leap_to_robot @ leap_axis))
        assert np.linalg.norm(pin.log3(turn.T @ want)) < 1e-6, leap_axis


def test_the_alpha_says_it_follows_the_hands_position_and_roll():
    alpha = load_robot("reach_alpha5")
    (axis,) = alpha.kinematics.turns_in_place(alpha.initial_joints)
    # The one turn it makes with the tool point still: about the jaws' own axis.
    jaws = alpha.kinematics.fk(alpha.initial_joints).rotation[:, 2]
    assert abs(float(axis @ jaws)) > 0.999
    assert alpha.follows() == ("This arm has 4 joints: it follows the hand's position and "
                               "its roll; other turns of the hand it follows as far as it "
                               "can.")
    # An arm that takes any pose says nothing of it; it can turn every way in place.
    bravo = load_robot("reach_bravo7")
    assert bravo.follows() == ""
    assert len(bravo.kinematics.turns_in_place(bravo.initial_joints)) == 3
