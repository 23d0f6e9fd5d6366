"""MediaPipe hand landmarks (a webcam) -> a Leap v6 frame, so the same pipeline runs.

MediaPipe's hand landmarker gives 21 landmarks twice: in the image (x, y normalised to the
frame, y down) and in the world (metres, origin at the hand's centre, axes along the
camera's: x right, y down, z away from the camera). The world shape has no position; the
position comes from fitting it to the image with a pinhole camera of horizontal field of
view ``hfov``. With u = 2 tan(hfov/2) (x - 1/2), v = 2 tan(vfov/2) (y - 1/2), each
landmark k obeys u_k (z_k + T_z) = x_k + T_x and v_k (z_k + T_z) = y_k + T_y, which is
linear in the hand's translation T: 42 equations, 3 unknowns, solved by least squares.

The camera faces the operator, so camera -> tracker axes is the rotation diag(-1, -1, 1):
the operator's right is the camera's left, up is -y, and away from the camera is towards
the operator (Leap +z). Positions are metric, as a Leap's are, with the palm at the
nominal distance ``depth_m`` in front of the camera mapped to 200 mm over a Leap.

    palm normal  n = s normalise((index_mcp - wrist) x (pinky_mcp - wrist)),  s = +1 right, -1 left
    direction    d = normalise(middle_mcp - wrist), made orthogonal to n

MediaPipe names the hands as if the image were a selfie (mirrored); a camera's own frames
are not, so the label is swapped back unless the page says it mirrored the image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

N_LANDMARKS = 21
WRIST = 0
# (Leap pointable type, landmark indices: the Leap joints carp, mcp, pip, dip, tip)
FINGERS = (
    (0, (1, 1, 2, 3, 4)),  # thumb: zero-length metacarpal, as the Leap models it
    (1, (0, 5, 6, 7, 8)),
    (2, (0, 9, 10, 11, 12)),
    (3, (0, 13, 14, 15, 16)),
    (4, (0, 17, 18, 19, 20)),
)
PALM = (0, 5, 9, 13, 17)
CAMERA_TO_LEAP = np.diag([-1.0, -1.0, 1.0])
PALM_HEIGHT_MM = 200.0


@dataclass(frozen=True)
class CameraModel:
    hfov_rad: float = math.radians(60.0)
    aspect: float = 4 / 3  # width / height
    depth_m: float = 0.5  # the nominal hand distance: Leap z = 0 there

    @property
    def tan_half(self) -> tuple[float, float]:
        t = math.tan(self.hfov_rad / 2)
        return t, t / self.aspect


def hand_translation(world_m: np.ndarray, image: np.ndarray, camera: CameraModel) -> np.ndarray:
    """Where the hand's centre is in the camera frame (m), from its shape and its image."""
    tx, ty = camera.tan_half
    u = (image[:, 0] - 0.5) * 2 * tx
    v = (image[:, 1] - 0.5) * 2 * ty
    ones, zeros = np.ones(len(u)), np.zeros(len(u))
    a = np.vstack([np.column_stack([ones, zeros, -u]), np.column_stack([zeros, ones, -v])])
    b = np.concatenate([u * world_m[:, 2] - world_m[:, 0], v * world_m[:, 2] - world_m[:, 1]])
    t, *_ = np.linalg.lstsq(a, b, rcond=None)
    return np.asarray(t)


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        raise ValueError("degenerate hand: landmarks coincide")
    return v / n


def landmarks_to_frame(world_m: Any, image: Any, handedness: str, score: float, t_s: float,
                       frame_id: int, camera: CameraModel = CameraModel(),
                       mirrored: bool = False, hand_id: int = 1) -> dict[str, Any]:
    """One hand's landmarks as a Leap v6 frame (a dict; ``json.dumps`` it to send).

    Raises ValueError for anything that is not 21 finite landmarks of a known hand."""
    world = np.asarray(world_m, dtype=float)
    img = np.asarray(image, dtype=float)
    if world.shape != (N_LANDMARKS, 3) or img.shape[0] != N_LANDMARKS or img.shape[1] < 2:
        raise ValueError(f"expected {N_LANDMARKS} landmarks with x, y, z")
    if not (np.all(np.isfinite(world)) and np.all(np.isfinite(img[:, :2]))):
        raise ValueError("landmarks must be finite")
    label = handedness.strip().lower()
    if label not in ("left", "right"):
        raise ValueError(f"handedness must be Left or Right, not {handedness!r}")
    if not mirrored:
        label = "left" if label == "right" else "right"
    translation = hand_translation(world, img, camera)
    if translation[2] <= 0.05:
        raise ValueError("the hand would be behind or at the camera")
    # Tracker frame, mm, relative to the nominal point over the device.
    points = (CAMERA_TO_LEAP @ (world + translation).T).T * 1000.0
    points += np.array([0.0, PALM_HEIGHT_MM, -camera.depth_m * 1000.0])
    return hand_frame(points, label, score, t_s, frame_id, hand_id)


def hand_frame(points_mm: np.ndarray, label: str, confidence: float, t_s: float,
               frame_id: int, hand_id: int = 1,
               metacarpals_mm: np.ndarray | None = None) -> dict[str, Any]:
    """A Leap v6 frame of one hand from its 21 joints in MediaPipe's order, in the
    tracker's frame (mm); ``metacarpals_mm`` (4 x 3, index to pinky), where a tracker
    gives the metacarpals' bases (the Leap's carpPosition; else the wrist)."""
    palm = points_mm[list(PALM)].mean(axis=0)
    sign = 1.0 if label == "right" else -1.0
    normal = _unit(sign * np.cross(points_mm[5] - points_mm[WRIST],
                                   points_mm[17] - points_mm[WRIST]))
    direction = _unit(points_mm[9] - points_mm[WRIST])
    direction = _unit(direction - normal * float(direction @ normal))
    pointables = []
    curls = []
    for kind, (carp, mcp, pip, dip, tip) in FINGERS:
        bones = points_mm[[mcp, pip, dip, tip]]
        length = float(np.sum(np.linalg.norm(np.diff(bones, axis=0), axis=1)))
        reach = _unit(points_mm[tip] - points_mm[mcp]) if length > 1e-6 else direction
        if kind > 0:
            curls.append(math.acos(max(-1.0, min(1.0, float(reach @ direction)))))
        base = metacarpals_mm[kind - 1] if metacarpals_mm is not None and kind > 0 \
            else points_mm[carp]
        pointables.append({
            "id": hand_id * 10 + kind, "handId": hand_id, "type": kind, "tool": False,
            "carpPosition": base.round(3).tolist(),
            "mcpPosition": points_mm[mcp].round(3).tolist(),
            "pipPosition": points_mm[pip].round(3).tolist(),
            "dipPosition": points_mm[dip].round(3).tolist(),
            "tipPosition": points_mm[tip].round(3).tolist(),
            "direction": _unit(points_mm[tip] - points_mm[dip]).round(6).tolist(),
            "length": round(length, 3), "width": 18.0,
            "extended": bool(float(reach @ direction) > 0.5),
        })
    # Grab: how far the four fingers curl (a fist bends each about 3 pi / 4 back);
    # pinch: thumb tip to index tip, 20 mm (touching) to 80 mm (apart).
    grab = min(1.0, max(0.0, float(np.mean(curls)) / (0.75 * math.pi)))
    pinch_mm = float(np.linalg.norm(points_mm[4] - points_mm[8]))
    pinch = min(1.0, max(0.0, 1.0 - (pinch_mm - 20.0) / 60.0))
    return {
        "id": frame_id, "timestamp": round(t_s * 1e6),
        "hands": [{
            "id": hand_id, "type": label,
            "confidence": float(min(1.0, max(0.0, confidence))),
            "palmPosition": palm.round(3).tolist(), "palmNormal": normal.round(6).tolist(),
            "direction": direction.round(6).tolist(), "grabStrength": round(grab, 4),
            "pinchStrength": round(pinch, 4),
        }],
        "pointables": pointables,
    }
