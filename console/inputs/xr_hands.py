"""WebXR hand joints (a VR/AR headset) -> a Leap v6 frame, so the same pipeline runs.

The WebXR Hand Input API gives 25 joints per hand, each a pose in the session's reference
space (metres; y up, -z the way the viewer faced when the space was made, x to their
right): the wrist, four of the thumb and five of each finger (metacarpal, proximal,
intermediate, distal, tip). The page sends their positions, with a virtual sensor it puts
once, at the start of the session, where a Leap would sit: ``origin`` (m) and the viewer's
heading then, ``yaw`` (rad, about +y, 0 facing -z).

A Leap's axes are the reference space's own (x right, y up, z towards the operator), in
millimetres, from the sensor:

    p_leap = 1000 R_y(-yaw) (p_xr - origin)

where R_y(a) turns by a about +y; so the operator's forward is the Leap's -z whichever
way they faced. Dropping the four finger metacarpals leaves MediaPipe's 21 joints in
MediaPipe's order, and the frame is built as the webcam's is (``landmarks.hand_frame``):

    palm         c = mean(wrist, index, middle, ring and pinky proximal joints)
    palm normal  n = s normalise((index_prox - wrist) x (pinky_prox - wrist)),  s = +1 right,
                 -1 left (a flat right hand, palm down, gives n = -y: down)
    direction    d = normalise(middle_prox - wrist), made orthogonal to n
    grab         the four fingers' mean bend (tip - proximal against d) over 3 pi / 4
    pinch        thumb tip to index tip: 1 at 20 mm, 0 at 80 mm

with the metacarpals' bases as the Leap's ``carpPosition``. The page flags the hand it
takes for the operating one (``"operating"``, for people reading the stream); the console's
own operating-hand setting decides which hand drives. Joint data that is not 25
finite joints of a left or right hand raises ``XrHandError`` (a ValueError): the web input
counts and drops it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from console.inputs.landmarks import hand_frame

N_JOINTS = 25
JOINT_NAMES = (
    "wrist",
    "thumb-metacarpal", "thumb-phalanx-proximal", "thumb-phalanx-distal", "thumb-tip",
    *(f"{finger}-{part}" for finger in ("index-finger", "middle-finger", "ring-finger",
                                         "pinky-finger")
      for part in ("metacarpal", "phalanx-proximal", "phalanx-intermediate",
                   "phalanx-distal", "tip")),
)
# WebXR joint index of each of MediaPipe's 21 (the finger metacarpals are left out).
TO_MEDIAPIPE = (0, 1, 2, 3, 4, 6, 7, 8, 9, 11, 12, 13, 14, 16, 17, 18, 19, 21, 22, 23, 24)
METACARPALS = (5, 10, 15, 20)  # index, middle, ring, pinky
MAX_ABS_M = 100.0  # a joint further than this from the space's origin is not a hand
MAX_HANDS = 2


class XrHandError(ValueError):
    """Joint data that is not a hand."""


def to_leap_mm(points_m: np.ndarray, origin_m: np.ndarray, yaw_rad: float) -> np.ndarray:
    """XR reference-space points (m) as Leap tracker points (mm) from the virtual sensor."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    # R_y(-yaw) as a matrix acting on column vectors (x, y, z).
    r = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    return np.asarray((r @ (points_m - origin_m).T).T * 1000.0)


def joint_positions(joints: Any) -> np.ndarray:
    """The 25 joints' positions (m) from [[x, y, z, qx, qy, qz, qw] or [x, y, z]] x 25."""
    if not isinstance(joints, list) or len(joints) != N_JOINTS:
        raise XrHandError(f"a hand has {N_JOINTS} joints, not "
                          f"{len(joints) if isinstance(joints, list) else type(joints).__name__}")
    out = np.empty((N_JOINTS, 3))
    for k, joint in enumerate(joints):
        if not isinstance(joint, list) or len(joint) not in (3, 7) \
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           for v in joint):
            raise XrHandError(f"joint {JOINT_NAMES[k]}: expected [x, y, z] or a pose of 7 "
                              "numbers")
        values = np.asarray(joint, dtype=float)
        if not np.all(np.isfinite(values)):
            raise XrHandError(f"joint {JOINT_NAMES[k]} is not finite")
        out[k] = values[:3]
    if np.any(np.abs(out) > MAX_ABS_M):
        raise XrHandError(f"a joint is more than {MAX_ABS_M:.0f} m from the origin")
    return out


def xr_frame(message: dict[str, Any], t_s: float, frame_id: int) -> dict[str, Any]:
    """One page message {"origin": [x, y, z], "yaw": rad, "hands": [{"handedness":
    "left"|"right", "joints": [...] x 25}]} as a Leap v6 frame (no hands: an empty
    frame, which the pipeline reads as the hand gone)."""
    origin = message.get("origin")
    yaw = message.get("yaw", 0.0)
    if not isinstance(origin, list) or len(origin) != 3 \
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in origin):
        raise XrHandError("origin must be [x, y, z] in metres")
    origin_m = np.asarray(origin, dtype=float)
    if not isinstance(yaw, int | float) or isinstance(yaw, bool) or not math.isfinite(yaw) \
            or not np.all(np.isfinite(origin_m)) or np.any(np.abs(origin_m) > MAX_ABS_M):
        raise XrHandError("origin and yaw must be finite")
    hands = message.get("hands")
    if not isinstance(hands, list) or len(hands) > MAX_HANDS:
        raise XrHandError(f"hands must be a list of at most {MAX_HANDS}")
    frame: dict[str, Any] = {"id": frame_id, "timestamp": round(t_s * 1e6), "hands": [],
                             "pointables": []}
    seen: set[str] = set()
    for k, hand in enumerate(hands):
        if not isinstance(hand, dict):
            raise XrHandError("each hand must be an object")
        label = str(hand.get("handedness", "")).strip().lower()
        if label not in ("left", "right"):
            raise XrHandError(f"handedness must be left or right, not "
                              f"{str(hand.get('handedness'))[:20]!r}")
        if label in seen:
            raise XrHandError(f"two {label} hands")
        seen.add(label)
        points = to_leap_mm(joint_positions(hand.get("joints")), origin_m, float(yaw))
        try:
            one = hand_frame(points[list(TO_MEDIAPIPE)], label, 1.0, t_s, frame_id,
                             hand_id=k + 1, metacarpals_mm=points[list(METACARPALS)])
        except ValueError as exc:  # coincident joints
            raise XrHandError(str(exc)) from exc
        frame["hands"] += one["hands"]
        frame["pointables"] += one["pointables"]
    return frame
