"""Where a point of the arm's workspace appears in the vehicle camera's image.

The camera is a pinhole at the mount's position looking at its look-at point, the world's
+z up in the image, as MuJoCo renders it (``console.links.mujoco_arm``); its axes, in the
frame the mount is given in (the arm's base frame), are the columns of

    R = [right, up, -forward],   right = forward x z / |forward x z|,  up = right x forward

(the camera looks along its own -z). A point p of that frame is seen at

    p_c = R^T (p - c),    f = (h / 2) / tan(fovy / 2)
    u = w / 2 + f x_c / (-z_c),    v = h / 2 - f y_c / (-z_c)

in pixels from the image's top-left corner (v grows downwards); only points with z_c < 0
are in front of the camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class CameraPoseError(ValueError):
    """A camera whose position and look-at point say no direction."""


def look_at_rotation(position_m: np.ndarray, look_at_m: np.ndarray) -> np.ndarray:
    """R (3 x 3): the camera's axes (right, up, backwards) as columns, in the mount's frame.
    Looking straight down or up, +x is taken as the image's up."""
    forward = np.asarray(look_at_m, float) - np.asarray(position_m, float)
    norm = float(np.linalg.norm(forward))
    if not math.isfinite(norm) or norm < 1e-9:
        raise CameraPoseError("the camera's look-at point is where the camera is")
    forward /= norm
    up = np.array([0.0, 0.0, 1.0])
    if abs(float(forward @ up)) > 0.999:
        up = np.array([1.0, 0.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    return np.column_stack([right, np.cross(right, forward), -forward])


@dataclass(frozen=True)
class PinholeCamera:
    position_m: np.ndarray  # (3,) in the mount's frame
    rotation: np.ndarray  # (3, 3) the camera's axes as columns (look_at_rotation)
    fovy_rad: float
    width: int
    height: int

    @classmethod
    def looking_at(cls, position_m: np.ndarray, look_at_m: np.ndarray, fovy_deg: float,
                   width: int, height: int) -> PinholeCamera:
        return cls(np.asarray(position_m, float), look_at_rotation(position_m, look_at_m),
                   math.radians(fovy_deg), int(width), int(height))

    @property
    def focal_px(self) -> float:
        return (self.height / 2) / math.tan(self.fovy_rad / 2)

    def project(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2: u right, v down) of points (N, 3), and which are in front of the
        camera (N,); a point behind it gets NaN pixels."""
        p = np.atleast_2d(np.asarray(points_m, float))
        p_c = (p - self.position_m) @ self.rotation  # rows: R^T (p - c)
        depth = -p_c[:, 2]
        ahead = depth > 1e-6
        safe = np.where(ahead, depth, np.nan)
        f = self.focal_px
        uv = np.column_stack([self.width / 2 + f * p_c[:, 0] / safe,
                              self.height / 2 - f * p_c[:, 1] / safe])
        return uv, ahead
