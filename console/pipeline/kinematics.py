"""The arm's kinematic chain, on Pinocchio, in joint-angle coordinates.

The full URDF model is reduced to the arm joints (everything else, such as the hand, is
locked at neutral) so the IK sees exactly the chain from the base frame to the tip frame.
Continuous joints, which Pinocchio stores as (cos, sin), are exposed as plain angles with
limits of +-2 pi, so every joint is one number with a lower and upper limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

CONTINUOUS_LIMIT_RAD = 2 * math.pi


@dataclass(frozen=True)
class JointInfo:
    name: str
    lower_rad: float
    upper_rad: float
    max_velocity_rad_s: float
    continuous: bool


class ArmKinematics:
    """Forward kinematics and Jacobians of one arm chain, poses in the base frame.

    ``position_first``: the arm cannot take every orientation at a point (by default, an
    arm of fewer than six joints), so the IK meets the position and the orientation as
    far as the arm allows (``ik_kernel.POSITION_FIRST``), and its singularities are the
    position's."""

    def __init__(
        self,
        full_model: pin.Model,
        arm_joints: list[str],
        tip_frame: str,
        base_frame: str | None = None,
        position_first: bool | None = None,
    ) -> None:
        missing = [j for j in arm_joints if not full_model.existJointName(j)]
        if missing:
            raise ValueError(f"joints not in the URDF: {', '.join(missing)}")
        if not full_model.existFrame(tip_frame):
            raise ValueError(f"tip frame {tip_frame!r} not in the URDF")
        if base_frame and not full_model.existFrame(base_frame):
            raise ValueError(f"base frame {base_frame!r} not in the URDF")
        lock = [
            full_model.getJointId(full_model.names[j])
            for j in range(1, full_model.njoints)
            if full_model.names[j] not in arm_joints
        ]
        q_ref = pin.neutral(full_model)
        model = pin.buildReducedModel(full_model, lock, q_ref) if lock else full_model.copy()
        self.model: pin.Model = model
        self.data: pin.Data = model.createData()
        self.tip_frame_id: int = model.getFrameId(tip_frame)
        self.tip_frame = tip_frame
        self.base_frame = base_frame or model.frames[0].name
        # Joint order follows the model (the chain's order), not the config's list order.
        joints: list[JointInfo] = []
        self._idx_q: list[int] = []
        self._continuous_idx: list[int] = []
        for jid in range(1, model.njoints):
            j = model.joints[jid]
            name = model.names[jid]
            if j.nv != 1:
                raise ValueError(f"joint {name!r} has {j.nv} DoF; only 1-DoF joints are supported")
            continuous = j.nq == 2
            if continuous:
                lo, hi = -CONTINUOUS_LIMIT_RAD, CONTINUOUS_LIMIT_RAD
                self._continuous_idx.append(len(joints))
            else:
                lo = float(model.lowerPositionLimit[j.idx_q])
                hi = float(model.upperPositionLimit[j.idx_q])
                if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
                    raise ValueError(f"joint {name!r} has no usable position limits")
            vmax = float(model.velocityLimit[j.idx_v])
            joints.append(JointInfo(name, lo, hi, vmax if vmax > 0 else math.inf, continuous))
            self._idx_q.append(j.idx_q)
        self.joints: tuple[JointInfo, ...] = tuple(joints)
        self.n = len(joints)
        self.names: tuple[str, ...] = tuple(j.name for j in joints)
        self.lower = np.array([j.lower_rad for j in joints])
        self.upper = np.array([j.upper_rad for j in joints])
        self.max_velocity = np.array([j.max_velocity_rad_s for j in joints])
        self.position_first = self.n < 6 if position_first is None else position_first
        self._q = pin.neutral(model)
        self._all_plain = not self._continuous_idx and model.nq == self.n
        # Pose of the base frame in the model's root frame (fixed: it precedes the arm).
        pin.framesForwardKinematics(model, self.data, self._q)
        if base_frame:
            self._root_M_base = self.data.oMf[model.getFrameId(base_frame)].copy()
        else:
            self._root_M_base = pin.SE3.Identity()
        self._base_M_root = self._root_M_base.inverse()

    @property
    def root_M_base(self) -> pin.SE3:
        """Pose of the base frame in the model's root frame (where the URDF is drawn)."""
        return self._root_M_base.copy()

    def to_config(self, theta: np.ndarray) -> np.ndarray:
        """Joint angles -> Pinocchio configuration vector."""
        if self._all_plain:
            return np.asarray(theta, dtype=float)
        q: np.ndarray = self._q.copy()
        for k, idx in enumerate(self._idx_q):
            if k in self._continuous_idx:
                q[idx] = math.cos(theta[k])
                q[idx + 1] = math.sin(theta[k])
            else:
                q[idx] = theta[k]
        return q

    def middle(self) -> np.ndarray:
        middle: np.ndarray = (self.lower + self.upper) / 2
        return middle

    def fk(self, theta: np.ndarray) -> pin.SE3:
        """Tip pose in the base frame."""
        # The joints, then the tip frame alone (the IK checks every solution through here).
        pin.forwardKinematics(self.model, self.data, self.to_config(theta))
        pin.updateFramePlacement(self.model, self.data, self.tip_frame_id)
        return self._base_M_root * self.data.oMf[self.tip_frame_id]

    def chain_points(self, theta: np.ndarray) -> np.ndarray:
        """(n + 2, 3): the base, each joint's origin and the tip, in the base frame: the
        arm drawn as a line (over the camera's image, say). Its own Pinocchio data: safe
        beside the other methods on another thread."""
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, self.to_config(theta))
        pin.updateFramePlacement(self.model, data, self.tip_frame_id)
        root = [data.oMi[j].translation for j in range(1, self.model.njoints)]
        root.append(data.oMf[self.tip_frame_id].translation)
        points = np.array([self._base_M_root.act(p) for p in root])
        return np.vstack([np.zeros(3), points])

    def fk_and_jacobian(self, theta: np.ndarray) -> tuple[pin.SE3, np.ndarray]:
        """Tip pose in the base frame and its 6 x n Jacobian in the tip (local) frame."""
        pin.computeJointJacobians(self.model, self.data, self.to_config(theta))
        pin.updateFramePlacement(self.model, self.data, self.tip_frame_id)
        J = pin.getFrameJacobian(self.model, self.data, self.tip_frame_id, pin.LOCAL)
        return self._base_M_root * self.data.oMf[self.tip_frame_id], J

    def turns_in_place(self, theta: np.ndarray) -> list[np.ndarray]:
        """The rotations the arm can make at ``theta`` with its tool point still: unit
        axes in the base frame, one per joint motion that leaves the point where it is
        (none for an arm whose every joint moves it; all three for one of six or more
        that can take any orientation there)."""
        J = pin.computeFrameJacobian(
            self.model, self.data, self.to_config(theta), self.tip_frame_id,
            pin.LOCAL_WORLD_ALIGNED,
        )
        _, s, vt = np.linalg.svd(J[:3])
        moving = int(np.sum(s > 1e-6 * s[0]))
        axes = []
        for motion in vt[moving:]:
            w = self._base_M_root.rotation @ (J[3:] @ motion)
            if np.linalg.norm(w) > 1e-6:
                axes.append(w / np.linalg.norm(w))
        return axes

    def condition_number(self, theta: np.ndarray, position_only: bool = False) -> float:
        """sigma_max / sigma_min of the Jacobian (world-aligned, so it does not depend on
        the tool's orientation), its position rows alone for ``position_only`` or an arm
        that puts position first; inf at a singularity."""
        J = pin.computeFrameJacobian(
            self.model, self.data, self.to_config(theta), self.tip_frame_id,
            pin.LOCAL_WORLD_ALIGNED,
        )
        if position_only or self.position_first:
            J = J[:3]
        s = np.linalg.svd(J, compute_uv=False)
        return math.inf if s[-1] < 1e-12 else float(s[0] / s[-1])
