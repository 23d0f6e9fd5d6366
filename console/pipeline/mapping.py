"""Hand motion -> end-effector target, relative to a baseline (pipeline stage 2).

At start the current hand pose becomes the baseline. Each frame's change of palm position
is permuted into the robot's axes (Leap X -> robot Y, Y -> Z, Z -> X by default, signs per
robot) and scaled (m of arm per mm of hand). The change of hand angles becomes a rotation
of the end effector about the base axes, applied to the initial orientation:

    p_target = p_init + scale * S P (palm - palm_0)
    R_target = R_rpy(s_r d_a, s_p d_b, s_y d_c) R_init

where P permutes axes, S holds the signs and (d_a, d_b, d_c) are the chosen Leap angle
changes (for the HDT arm: roll = -yaw, pitch = pitch, yaw = -roll).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from console.pipeline.hand import HandFrame

LEAP_AXES = ("x", "y", "z")
LEAP_ANGLES = ("roll", "pitch", "yaw")
MM_PER_M = 1000.0


@dataclass(frozen=True)
class AxisMap:
    """Which tracker axis and angle drives each robot axis and angle, with signs."""

    position_from: tuple[str, str, str] = ("z", "x", "y")  # for robot x, y, z
    position_sign: tuple[float, float, float] = (1.0, 1.0, 1.0)
    rotation_from: tuple[str, str, str] = ("yaw", "pitch", "roll")  # robot roll, pitch, yaw
    rotation_sign: tuple[float, float, float] = (-1.0, 1.0, -1.0)

    def __post_init__(self) -> None:
        if sorted(self.position_from) != sorted(LEAP_AXES):
            raise ValueError(f"position_from must permute x, y, z: {self.position_from}")
        if sorted(self.rotation_from) != sorted(LEAP_ANGLES):
            raise ValueError(f"rotation_from must permute roll, pitch, yaw: {self.rotation_from}")
        for s in (*self.position_sign, *self.rotation_sign):
            if s not in (-1.0, 1.0):
                raise ValueError("signs must be +1 or -1")


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def hand_angles(hand: HandFrame) -> dict[str, float]:
    return {"roll": hand.roll_rad, "pitch": hand.pitch_rad, "yaw": hand.yaw_rad}


@dataclass(frozen=True)
class Baseline:
    palm_m: np.ndarray
    angles_rad: dict[str, float]

    @staticmethod
    def of(hand: HandFrame) -> Baseline:
        return Baseline(hand.palm_position_m.copy(), hand_angles(hand))


def hand_offset(
    hand: HandFrame, baseline: Baseline, axis_map: AxisMap, scale_m_per_mm: float
) -> np.ndarray:
    """The 6-vector [dx, dy, dz, droll, dpitch, dyaw] the hand asks of the arm."""
    delta_mm = (hand.palm_position_m - baseline.palm_m) * MM_PER_M
    out = np.empty(6)
    for i, (axis, sign) in enumerate(zip(axis_map.position_from, axis_map.position_sign,
                                         strict=True)):
        out[i] = sign * scale_m_per_mm * delta_mm[LEAP_AXES.index(axis)]
    angles = hand_angles(hand)
    for i, (name, sign) in enumerate(zip(axis_map.rotation_from, axis_map.rotation_sign,
                                         strict=True)):
        out[3 + i] = sign * wrap_angle(angles[name] - baseline.angles_rad[name])
    return out


def palm_offset_mm(offset_m: np.ndarray, axis_map: AxisMap, scale_m_per_mm: float) -> np.ndarray:
    """The palm movement (mm, tracker axes) that asks for a tool offset (m, robot axes):
    the position part of ``hand_offset``, inverted."""
    palm = np.zeros(3)
    for i, (axis, sign) in enumerate(zip(axis_map.position_from, axis_map.position_sign,
                                         strict=True)):
        palm[LEAP_AXES.index(axis)] = sign * float(offset_m[i]) / scale_m_per_mm
    return palm


def target_pose(initial: pin.SE3, offset: np.ndarray) -> pin.SE3:
    """Apply a [dx, dy, dz, droll, dpitch, dyaw] offset to the initial end-effector pose."""
    rotation = pin.rpy.rpyToMatrix(float(offset[3]), float(offset[4]), float(offset[5]))
    return pin.SE3(rotation @ initial.rotation, initial.translation + offset[:3])


# The hand's turns, named as the operator makes them (about the tracker's axes).
HAND_TURNS = {"x": "pitch (fingers up and down)", "y": "yaw (the hand turned left and right)",
              "z": "roll (the wrist turned)"}


def tracker_to_robot(axis_map: AxisMap) -> np.ndarray:
    """The 3x3 matrix taking a tracker direction to the robot's, as positions map."""
    m = np.zeros((3, 3))
    for i, (axis, sign) in enumerate(zip(axis_map.position_from, axis_map.position_sign,
                                         strict=True)):
        m[i, LEAP_AXES.index(axis)] = sign
    return m


def turns_followed(free_axes_base: list[np.ndarray], axis_map: AxisMap) -> list[str]:
    """The hand's turns (``HAND_TURNS``) nearest the rotations an arm can make with its
    tool point still (unit axes in the robot's base frame): what of the hand's
    orientation the arm follows, for an arm that cannot follow all of it."""
    to_tracker = tracker_to_robot(axis_map).T
    named: list[str] = []
    for axis in free_axes_base:
        along = to_tracker @ axis
        name = HAND_TURNS[LEAP_AXES[int(np.argmax(np.abs(along)))]]
        if name not in named:
            named.append(name)
    return named
