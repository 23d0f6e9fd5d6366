import runpy

import numpy as np
import pinocchio as pin
import pytest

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


@pytest.mark.parametrize("name", ["hdt_adroit", "panda", "ur5", "kinova"])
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
