"""Leap v6 frames written by the console's own synthetic hands (the demo operator, the
gamepad, the gizmo, the fidelity benchmark's streams): one builder for all of them.

A synthetic hand is built as a right hand; as a left hand it is its mirror image
(``x -> -x`` for every direction, normal and finger joint) with the palm left where it
is, which is exactly what the pipeline undoes for a left operating hand
(``HandFrame.as_right_hand``): so a synthetic source drives the arm the same whichever
hand the operator uses.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# Finger layout of a right hand, palm down, fingers along -z (Leap's frame, mm):
# (name, knuckle x offset, knuckle z offset, phalanx lengths)
FINGERS = (
    ("thumb", -35.0, -10.0, (0.0, 40.0, 30.0, 25.0)),
    ("index", -22.0, -55.0, (45.0, 40.0, 25.0, 20.0)),
    ("middle", -5.0, -60.0, (45.0, 45.0, 28.0, 20.0)),
    ("ring", 12.0, -55.0, (42.0, 42.0, 26.0, 19.0)),
    ("pinky", 28.0, -48.0, (38.0, 32.0, 20.0, 18.0)),
)
_MIRROR = np.array([-1.0, 1.0, 1.0])
# Where a hand rests over the tracker (mm, tracker axes): every synthetic hand starts there.
PALM_HOME_MM = np.array([0.0, 200.0, 0.0])
PALM_HOME_MM.setflags(write=False)


def direction_and_normal(roll_rad: float, pitch_rad: float,
                         yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Hand direction and palm normal with these Leap angles:
    dir = normalise(tan yaw, tan pitch, -1), n = (sin roll, -cos roll, 0), which give back
    pitch = atan2(dir.y, -dir.z), yaw = atan2(dir.x, -dir.z), roll = atan2(n.x, -n.y)."""
    direction = np.array([math.tan(yaw_rad), math.tan(pitch_rad), -1.0])
    direction /= np.linalg.norm(direction)
    normal = np.array([math.sin(roll_rad), -math.cos(roll_rad), 0.0])
    return direction, normal


def finger_json(index: int, palm_mm: np.ndarray, grab: float, hand_id: int) -> dict[str, Any]:
    """One finger of a right hand over ``palm_mm``, curled by ``grab`` (0 open, 1 fist)."""
    name, dx, dz, lengths = FINGERS[index]
    mcp = palm_mm + np.array([dx, 0.0, dz])
    if name == "thumb":
        # The thumb leaves the palm's side forwards and inwards, closing under the palm.
        direction = np.array([0.5 + 0.3 * grab, -0.3 * grab, -0.8])
        direction = direction / np.linalg.norm(direction)
        pts = [mcp]
        for length in lengths[1:]:
            pts.append(pts[-1] + direction * length)
    else:
        curl = grab * 1.3  # radians per joint at a full grab
        pts = [mcp]
        angle = 0.0
        for length in lengths[1:]:
            angle += curl / 3 * 1.5
            d = np.array([0.0, -math.sin(angle), -math.cos(angle)])
            pts.append(pts[-1] + d * length)
        direction = (pts[-1] - pts[-2]) / np.linalg.norm(pts[-1] - pts[-2])
    mcp_p, pip_p, dip_p, tip_p = pts
    return {
        "id": hand_id * 10 + index, "handId": hand_id, "type": index, "tool": False,
        "extended": grab < 0.5, "length": float(sum(lengths[1:])), "width": 18.0,
        "direction": direction.round(6).tolist(),
        "mcpPosition": mcp_p.round(4).tolist(), "pipPosition": pip_p.round(4).tolist(),
        "dipPosition": dip_p.round(4).tolist(), "tipPosition": tip_p.round(4).tolist(),
        "carpPosition": (mcp_p + np.array([0.0, 0.0, 45.0])).round(4).tolist(),
    }


def _mirrored(v: list[float], about_mm: np.ndarray | None = None) -> list[float]:
    a = np.asarray(v, dtype=float)
    if about_mm is None:
        return [float(x) for x in (a * _MIRROR).round(6)]
    return [float(x) for x in (about_mm + (a - about_mm) * _MIRROR).round(4)]


def hand_json(palm_mm: np.ndarray, direction: np.ndarray, normal: np.ndarray, *,
              grab: float = 0.0, hand_type: str = "right", hand_id: int = 1,
              confidence: float = 1.0, fingers: bool = True,
              extra: dict[str, Any] | None = None) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """A hand and its fingers (pointables), as a right hand or its mirror image."""
    palm = np.asarray(palm_mm, dtype=float)
    hand = {"id": hand_id, "type": hand_type, "confidence": confidence,
            "palmPosition": palm.round(4).tolist(),
            "palmNormal": np.asarray(normal).round(6).tolist(),
            "direction": np.asarray(direction).round(6).tolist(),
            "grabStrength": round(float(grab), 4), "pinchStrength": 0.0, **(extra or {})}
    pointables = [finger_json(i, palm, grab, hand_id) for i in range(5)] if fingers else []
    if hand_type == "left":
        hand["palmNormal"] = _mirrored(hand["palmNormal"])
        hand["direction"] = _mirrored(hand["direction"])
        for p in pointables:
            p["direction"] = _mirrored(p["direction"])
            for key in ("mcpPosition", "pipPosition", "dipPosition", "tipPosition",
                        "carpPosition"):
                p[key] = _mirrored(p[key], palm)
    elif hand_type != "right":
        raise ValueError(f"a hand is 'right' or 'left', not {hand_type!r}")
    return hand, pointables


def frame_json(t_s: float, frame_id: int,
               hands: list[tuple[dict[str, Any], list[dict[str, Any]]]],
               extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """A v6 frame holding these hands (from ``hand_json``)."""
    return {"id": frame_id, "timestamp": round(t_s * 1e6), **(extra or {}),
            "hands": [h for h, _ in hands], "pointables": [p for _, ps in hands for p in ps]}
