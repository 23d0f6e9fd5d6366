"""The hand-frame type every input adapter produces (SI units, radians)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

FINGER_NAMES = ("thumb", "index", "middle", "ring", "pinky")


@dataclass(frozen=True)
class Finger:
    """One finger's joint positions in metres (tracker frame), base to tip.

    ``joints_m`` rows: carpometacarpal (metacarpal base), MCP, PIP, DIP, tip. The
    metacarpal base is estimated when the tracker does not send it.
    """

    name: str
    joints_m: np.ndarray  # (5, 3)
    extended: bool = True

    def bone_direction(self, bone: int) -> np.ndarray:
        """Unit vector of bone 0..3 (metacarpal, proximal, intermediate, distal)."""
        d = self.joints_m[bone + 1] - self.joints_m[bone]
        n = float(np.linalg.norm(d))
        unit: np.ndarray = d / n if n > 1e-9 else d
        return unit


_MIRROR = np.array([-1.0, 1.0, 1.0])


@dataclass(frozen=True)
class HandFrame:
    """One tracked hand.

    Positions in metres, in the tracker's frame (Leap: x right, y up, z towards the
    operator). Angles follow the Leap SDK: pitch = atan2(dir.y, -dir.z),
    yaw = atan2(dir.x, -dir.z), roll = atan2(n.x, -n.y).
    """

    timestamp_s: float
    palm_position_m: np.ndarray  # (3,)
    palm_normal: np.ndarray  # (3,) unit
    direction: np.ndarray  # (3,) unit, palm towards fingers
    confidence: float
    fingers: tuple[Finger, ...] = ()
    grab_strength: float = 0.0
    pinch_strength: float = 0.0
    frame_id: int = 0
    kind: str = "right"  # "right" or "left", as the tracker labels it
    hand_id: int | None = None  # the tracker's id, kept while it tracks the same hand

    def as_right_hand(self) -> HandFrame:
        """A left hand as the right hand it mirrors (x -> -x for the directions, the
        normal and the fingers, about the palm), with the palm where it is: the pipeline
        reads a left hand through the right hand's mapping, so the same motion of either
        hand (a wrist turned palm up, fingers closing) asks the same of the arm, and
        moving either hand right moves the tool right. Roll and yaw change sign; pitch
        and the palm do not."""
        palm = self.palm_position_m
        fingers = tuple(Finger(f.name, palm + (f.joints_m - palm) * _MIRROR, f.extended)
                        for f in self.fingers)
        return dataclasses.replace(self, palm_normal=self.palm_normal * _MIRROR,
                                   direction=self.direction * _MIRROR, fingers=fingers,
                                   kind="right")

    @property
    def pitch_rad(self) -> float:
        return math.atan2(float(self.direction[1]), float(-self.direction[2]))

    @property
    def yaw_rad(self) -> float:
        return math.atan2(float(self.direction[0]), float(-self.direction[2]))

    @property
    def roll_rad(self) -> float:
        return math.atan2(float(self.palm_normal[0]), float(-self.palm_normal[1]))

    def finger(self, name: str) -> Finger | None:
        for f in self.fingers:
            if f.name == name:
                return f
        return None
