"""A hand made from a dragged target: the gizmo as an input device.

With no hand tracker, the operator drags the end-effector gizmo in the browser. This
source turns the gizmo's pose back into the Leap frame that would have asked for it (the
inverse of ``pipeline.mapping``), so the drag goes through the very same pipeline as a
hand: parsing, validation, dead band, mean filter, IK and output smoothing.

    palm = palm_0 + P^-1 S (p_target - p_init) / scale
    R_delta = R_target R_init^T  ->  (roll, pitch, yaw)  ->  Leap angles by the axis map

Leap angles become vectors with dir = normalise(tan yaw, tan pitch, -1) and
n = (sin roll, -cos roll, 0), which give back the same pitch, yaw and roll.
"""

from __future__ import annotations

import json
import math
import threading

import numpy as np
import pinocchio as pin

from console.inputs.base import SourceFeatures
from console.inputs.leap_json import PALM_HOME_MM, direction_and_normal, frame_json, hand_json
from console.pipeline.mapping import LEAP_ANGLES, AxisMap, palm_offset_mm

FRAME_RATE_HZ = 60.0
# Leap angles past this cannot be written as a hand direction facing away from the operator.
MAX_ANGLE_RAD = math.radians(80)


def frame_for_target(target: pin.SE3, initial: pin.SE3, axis_map: AxisMap,
                     scale_m_per_mm: float, t_s: float, frame_id: int,
                     hand_type: str = "right", palm_home_mm: np.ndarray = PALM_HOME_MM,
                     ) -> str:
    """The Leap frame of a hand asking for ``target``: the palm at ``palm_home_mm`` asks
    for ``initial``'s position, and ``initial``'s orientation is the hand held level."""
    palm = palm_home_mm + palm_offset_mm(target.translation - initial.translation, axis_map,
                                         scale_m_per_mm)
    rpy = pin.rpy.matrixToRpy(target.rotation @ initial.rotation.T)
    angles = dict.fromkeys(LEAP_ANGLES, 0.0)
    for i, (name, sign) in enumerate(zip(axis_map.rotation_from, axis_map.rotation_sign,
                                         strict=True)):
        angles[name] = max(-MAX_ANGLE_RAD, min(MAX_ANGLE_RAD, sign * float(rpy[i])))
    direction, normal = direction_and_normal(angles["roll"], angles["pitch"], angles["yaw"])
    frame = frame_json(t_s, frame_id, [hand_json(palm, direction, normal,
                                                 hand_type=hand_type, fingers=False)])
    return json.dumps(frame)


class GizmoOperator(SourceFeatures):
    """An input source fed by the UI thread with the gizmo's latest pose."""

    def __init__(self, initial: pin.SE3, axis_map: AxisMap, scale_m_per_mm: float) -> None:
        self._initial = initial
        self._axis_map = axis_map
        self._scale_m_per_mm = scale_m_per_mm
        self._palm_home_mm = PALM_HOME_MM.copy()
        self._target = initial.copy()
        self._lock = threading.Lock()
        self._dt = 1.0 / FRAME_RATE_HZ
        self._next_t = 0.0
        self._frame_id = 1
        self.hand_type = "right"  # the operating hand (the pipeline's operating_hand)

    @property
    def scale_m_per_mm(self) -> float:
        return self._scale_m_per_mm

    @scale_m_per_mm.setter
    def scale_m_per_mm(self, scale: float) -> None:
        """A new scale re-bases the hand where it is: the palm stays put (the pipeline keeps
        the target where it is), and drags from here on map at the new scale."""
        with self._lock:
            if scale == self._scale_m_per_mm:
                return
            self._palm_home_mm = self._palm_home_mm + palm_offset_mm(
                self._target.translation - self._initial.translation, self._axis_map,
                self._scale_m_per_mm)
            self._initial = pin.SE3(self._initial.rotation, self._target.translation.copy())
            self._scale_m_per_mm = scale

    takes_targets = True

    def set_operating_hand(self, side: str) -> None:
        self.hand_type = side

    def set_scale(self, scale_m_per_mm: float) -> None:
        self.scale_m_per_mm = scale_m_per_mm

    def set_target(self, target: pin.SE3) -> None:
        with self._lock:
            self._target = target.copy()

    @property
    def target(self) -> pin.SE3:
        with self._lock:
            return self._target.copy()

    @property
    def finished(self) -> bool:
        return False

    def close(self) -> None:
        pass

    def poll(self, now_s: float) -> list[str]:
        # A steady stream, like a tracker: the hand is "seen" while the console is open.
        out: list[str] = []
        if self._next_t <= now_s:
            with self._lock:
                target, initial = self._target.copy(), self._initial
                scale, home = self._scale_m_per_mm, self._palm_home_mm
            out.append(frame_for_target(target, initial, self._axis_map, scale, now_s,
                                        self._frame_id, self.hand_type, home))
            self._frame_id += 1
            while self._next_t <= now_s:
                self._next_t += self._dt
        return out
