"""The compiled descent against Pinocchio: the same kinematics, the error's exact Jacobian."""

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from console.pipeline import ik_kernel as kernel
from console.pipeline.ik import IKSolver, pose_error
from console.pipeline.kinematics import ArmKinematics
from console.robots import load_robot
from tests.budget import examples


@pytest.fixture(scope="module", params=["hdt_adroit", "panda", "ur5", "kinova"])
def kin(request):
    return load_robot(request.param).kinematics


def _chain(kin):
    return kernel.serial_chain(kin.model, kin.tip_frame_id)


def _fk_jacobian(chain, q):
    jac = np.empty((6, len(q)))
    rot, pos = kernel.fk_jacobian(q, chain.kinds, chain.axes, chain.place_R, chain.place_p,
                                  chain.tip_R, chain.tip_p, jac)
    return rot, pos, jac


def _error(chain, q, target, position_only=False):
    m = 3 if position_only else 6
    e, a = np.empty(m), np.empty((m, len(q)))
    kernel.pose_error_and_jacobian(q, chain.kinds, chain.axes, chain.place_R, chain.place_p,
                                   chain.tip_R, chain.tip_p, target.rotation,
                                   target.translation, position_only, e, a)
    return e, a


def _root_pose(kin, q):
    """The tip in the model's root frame, where the kernel works."""
    return kin.root_M_base * kin.fk(q)


def _pinocchio_fk_jacobian(kin, q):
    """Pinocchio's tip pose (root frame) and tip-frame Jacobian."""
    base_M_tip, jac = kin.fk_and_jacobian(q)
    return kin.root_M_base * base_M_tip, jac


def _assert_kinematics_are_pinocchios(kin, chain, seed, count):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(kin.lower, kin.upper)
        rot, pos, jac = _fk_jacobian(chain, q)
        M, J = _pinocchio_fk_jacobian(kin, q)
        np.testing.assert_allclose(rot, M.rotation, atol=1e-12)
        np.testing.assert_allclose(pos, M.translation, atol=1e-12)
        np.testing.assert_allclose(jac, J, atol=1e-12)


def test_forward_kinematics_and_jacobian_are_pinocchios(kin):
    _assert_kinematics_are_pinocchios(kin, _chain(kin), seed=4, count=40)


@pytest.mark.parametrize("position_only", [False, True])
def test_error_jacobian_matches_finite_differences(kin, position_only):
    chain = _chain(kin)
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(20):
        q = rng.uniform(kin.lower, kin.upper)
        # Targets up to ~2.5 rad of rotation away: clear of log3's half-turn fold.
        target = pin.SE3(pin.exp3(rng.uniform(-1.4, 1.4, 3)), rng.normal(0.0, 0.3, 3))
        e, a = _error(chain, q, target, position_only)
        # pose_error's rotation and the kernel's agree; the translations agree at the
        # solution (checked below), here they are e_p against log6's v.
        if position_only:
            np.testing.assert_allclose(e, pose_error(_root_pose(kin, q), target, True), atol=1e-12)
        else:
            np.testing.assert_allclose(e[3:], pin.log3(_root_pose(kin, q).actInv(target).rotation),
                                       atol=1e-9)
        numeric = np.empty_like(a)
        for k in range(kin.n):
            dq = np.zeros(kin.n)
            dq[k] = h
            numeric[:, k] = -(_error(chain, q + dq, target, position_only)[0]
                              - _error(chain, q - dq, target, position_only)[0]) / (2 * h)
        np.testing.assert_allclose(a, numeric, atol=1e-7)


@settings(max_examples=examples(300), deadline=None)
@given(axis=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 1e-3),
       angle=st.one_of(st.floats(0.0, math.pi),
                       st.sampled_from([0.0, 1e-12, 1e-7, math.pi - 1e-2, math.pi - 1e-6,
                                        math.pi])))
def test_log3_is_pinocchios_inverse_of_exp3(axis, angle):
    a = np.array(axis) / np.linalg.norm(axis)
    R = pin.exp3(a * angle)
    w = kernel.log3(np.ascontiguousarray(R))
    np.testing.assert_allclose(pin.exp3(w), R, atol=1e-12)
    assert abs(np.linalg.norm(w) - angle) < 1e-9
    if angle < math.pi - 1e-6:  # a half turn has two answers, both right
        np.testing.assert_allclose(w, pin.log3(R), atol=1e-9)


def test_a_prismatic_joint_is_read_and_moved_as_pinocchio_does():
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([0, 0, 0.1])), "yaw")
    j2 = model.addJoint(j1, pin.JointModelPrismaticUnaligned(np.array([0.6, 0.0, 0.8])),
                        pin.SE3(pin.exp3(np.array([0.3, 0.0, 0.0])), np.array([0.2, 0, 0])),
                        "slide")
    j3 = model.addJoint(j2, pin.JointModelRevoluteUnaligned(np.array([0.0, 0.6, 0.8])),
                        pin.SE3(np.eye(3), np.array([0, 0.1, 0])), "wrist")
    for j, lo, hi in ((j1, -3, 3), (j2, -0.2, 0.4), (j3, -2, 2)):
        model.lowerPositionLimit[j - 1], model.upperPositionLimit[j - 1] = lo, hi
    model.addFrame(pin.Frame("tip", j3, 0, pin.SE3(np.eye(3), np.array([0.05, 0, 0.1])),
                             pin.FrameType.OP_FRAME))
    kin = ArmKinematics(model, ["yaw", "slide", "wrist"], "tip")
    chain = _chain(kin)
    assert list(chain.kinds) == [kernel.REVOLUTE, kernel.PRISMATIC, kernel.REVOLUTE]
    _assert_kinematics_are_pinocchios(kin, chain, seed=6, count=20)
    target = kin.fk(np.array([0.4, 0.25, -0.7]))
    result = IKSolver(kin, 2).solve(target, kin.middle(), position_only=True, budget_s=0.05)
    assert result.success
    np.testing.assert_allclose(kin.fk(result.q).translation, target.translation, atol=1e-5)


def test_a_joint_off_the_chain_to_the_tip_is_refused_with_its_name():
    full = load_robot("hdt_adroit").full_model
    # The full model: the hand's joints hang off the palm, beside the tip frame.
    with pytest.raises(ValueError, match=r"does not hang from the last joint|not on the chain"):
        kernel.serial_chain(full, full.getFrameId("tool_frame"))


def test_descent_converges_inside_the_limits(kin):
    chain = _chain(kin)
    solver = IKSolver(kin, 7)
    rng = np.random.default_rng(8)
    wraps = kin.upper - kin.lower >= 2 * math.pi - 1e-6
    converged = 0
    for _ in range(50):
        target = _root_pose(kin, rng.uniform(kin.lower, kin.upper))
        q0 = solver.random_configuration()
        q, err, its = kernel.lm_descent(q0, kin.lower, kin.upper, wraps, chain.kinds,
                                        chain.axes, chain.place_R, chain.place_p, chain.tip_R,
                                        chain.tip_p, np.ascontiguousarray(target.rotation),
                                        np.ascontiguousarray(target.translation), kernel.POSE,
                                        1e-5, 200, 1.0, 1000, 1e-9)
        assert np.all(q >= kin.lower) and np.all(q <= kin.upper)
        assert 0 <= its <= 200
        if err <= 1e-5:
            converged += 1
            assert np.abs(pose_error(_root_pose(kin, q), target)).max() <= 1e-5
    # From a random start, without restarts, a good share converge (restarts do the rest).
    assert converged >= 15
