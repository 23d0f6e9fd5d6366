"""Operator fingers -> hand joints (pipeline stage 6, study section 4.3).

Bone frames are built from the tracked joint positions (Leap's convention: z points back
along the bone, y away from the palm, x to the side), so relative rotations can be taken
whether or not the tracker sends bone bases. With R = R_a^T R_b the rotation of bone b
relative to bone a, and (roll, pitch, yaw) its x-y-z angles:

    thumb_base  = roll(thumb distal vs index metacarpal)  * 2   + 0.5
    thumb_prox  = pitch(thumb distal vs index metacarpal) * 1.5 + 1.2
    finger_prox = |degrees(roll(finger distal vs its metacarpal))| * 0.01

Each value is then clamped to its joint's limits. Arms with a parallel gripper instead map
the grab strength (0 open .. 1 closed) linearly onto the gripper's travel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from console.pipeline.hand import HandFrame
from console.pipeline.joint_limits import clamp_to_limits
from console.pipeline.velocity_limit import limit_step

if TYPE_CHECKING:
    from console.robots.config import Robot

METACARPAL, DISTAL = 0, 3


@dataclass(frozen=True)
class FingerGains:
    thumb_base_scale: float = 2.0
    thumb_base_offset: float = 0.5
    thumb_prox_scale: float = 1.5
    thumb_prox_offset: float = 1.2
    finger_scale_per_deg: float = 0.01


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # numpy.cross costs ~10x this for single 3-vectors; this runs 10 times per frame.
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def bone_frame(direction: np.ndarray, palm_normal: np.ndarray) -> np.ndarray:
    """Rotation of a bone: z = -direction, y = -palm normal made orthogonal, x = y x z."""
    z = -direction / max(float(np.linalg.norm(direction)), 1e-9)
    y = -palm_normal - float(np.dot(-palm_normal, z)) * z
    ny = float(np.linalg.norm(y))
    if ny < 1e-6:  # bone along the normal: any perpendicular will do
        y = _cross(z, np.array([1.0, 0.0, 0.0]))
        ny = float(np.linalg.norm(y))
    y = y / ny
    R = np.empty((3, 3))
    R[:, 0] = _cross(y, z)
    R[:, 1] = y
    R[:, 2] = z
    return R


def relative_rpy(frame_a: np.ndarray, frame_b: np.ndarray) -> np.ndarray:
    rpy: np.ndarray = pin.rpy.matrixToRpy(frame_a.T @ frame_b)
    return rpy


ROLES = ("thumb_base", "thumb_prox", "index_prox", "middle_prox", "ring_prox", "pinky_prox")


def finger_angles(hand: HandFrame, gains: FingerGains = FingerGains(),
                  roles: frozenset[str] | tuple[str, ...] = ROLES) -> dict[str, float]:
    """Unclamped hand-joint values by role: thumb_base, thumb_prox, index_prox, middle_prox
    (and ring_prox, pinky_prox), of those in ``roles`` (the robot's hand has only some).

    Roles whose fingers are not tracked in this frame are left out.
    """
    out: dict[str, float] = {}
    index = hand.finger("index")
    thumb = hand.finger("thumb")
    n = hand.palm_normal
    if index is not None and thumb is not None and ("thumb_base" in roles
                                                    or "thumb_prox" in roles):
        index_meta = bone_frame(index.bone_direction(METACARPAL), n)
        thumb_tip = bone_frame(thumb.bone_direction(DISTAL), n)
        rpy = relative_rpy(index_meta, thumb_tip)
        out["thumb_base"] = rpy[0] * gains.thumb_base_scale + gains.thumb_base_offset
        out["thumb_prox"] = rpy[1] * gains.thumb_prox_scale + gains.thumb_prox_offset
    for name in ("index", "middle", "ring", "pinky"):
        f = hand.finger(name) if f"{name}_prox" in roles else None
        if f is None:
            continue
        rpy = relative_rpy(
            bone_frame(f.bone_direction(METACARPAL), n), bone_frame(f.bone_direction(DISTAL), n)
        )
        out[f"{name}_prox"] = abs(math.degrees(rpy[0])) * gains.finger_scale_per_deg
    return out


def gripper_opening(hand: HandFrame, open_value: float, closed_value: float) -> float:
    g = min(1.0, max(0.0, hand.grab_strength))
    return open_value + (closed_value - open_value) * g


@dataclass(frozen=True)
class HandJoints:
    """The robot hand's joints, driven from the operator's fingers (pipeline stage 6):
    ``kind`` "hdt" (each joint by its finger's role), "gripper" (all joints by the grab)
    or anything else (the hand is not driven; it holds)."""

    kind: str
    roles: tuple[str, ...]  # each joint's role, "" for none
    lower: np.ndarray
    upper: np.ndarray
    max_velocity: np.ndarray  # rad/s (or m/s), per joint
    open_value: float = 0.0
    closed_value: float = 0.0

    @staticmethod
    def of(robot: Robot) -> HandJoints:
        hs = robot.settings.hand
        role_of = {joint: role for role, joint in hs.roles.items()}
        return HandJoints(hs.kind, tuple(role_of.get(name, "") for name in robot.hand_names),
                          robot.hand_lower, robot.hand_upper, robot.hand_max_velocity,
                          hs.open_value, hs.closed_value)

    @cached_property
    def _role_set(self) -> frozenset[str]:
        return frozenset(self.roles)

    def goal(self, hand: HandFrame, previous: np.ndarray) -> np.ndarray:
        """Where the operator's fingers ask the joints to go; a joint whose finger gives
        no angle (or an undriven hand) keeps its previous goal."""
        if self.kind == "hdt":
            angles = finger_angles(hand, roles=self._role_set)
            goal = previous.copy()
            for i, role in enumerate(self.roles):
                if role in angles and math.isfinite(angles[role]):
                    goal[i] = angles[role]
        elif self.kind == "gripper":
            goal = np.full(len(self.roles),
                           gripper_opening(hand, self.open_value, self.closed_value))
        else:
            return previous
        return clamp_to_limits(goal, self.lower, self.upper)

    def step(self, q: np.ndarray, goal: np.ndarray, dt_s: float) -> np.ndarray:
        """The joints one step from q towards goal at their own speed limits."""
        step = limit_step(q, goal, self.max_velocity, dt_s, math.inf, 1.0)
        return clamp_to_limits(step.q, self.lower, self.upper)
