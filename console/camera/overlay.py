"""What is drawn over the vehicle's camera image, from the camera's known pose
(``robot.toml`` ``[camera]``): the commanded arm as a line through its joints, and the
target as a ring. Where the picture and the line part, the arm is not where it was told to
be (held by a buoy, say). Only numbers this module formats go into the SVG (or the camera
socket's header)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from console.pipeline.camera_projection import PinholeCamera
from console.pipeline.controller import TickResult
from console.robots.config import Robot

ARM_RGB = "#3ea8ff"
TARGET_RGB = "#3dff7a"
ASPECT_TOLERANCE = 0.01


@dataclass(frozen=True)
class OverlayShapes:
    """What the overlay draws, in an image's pixels (u right, v down)."""

    runs: list[list[tuple[float, float]]]  # the commanded arm: polylines through its joints
    joints: list[tuple[float, float]]
    target: tuple[float, float] | None


@dataclass(frozen=True)
class CameraOverlay:
    """What is drawn over the camera's image: the camera (pose, field of view, size) and
    the commanded arm's points for a tick's joint angles (``Kinematics.chain_points``)."""

    camera: PinholeCamera
    chain_points: Callable[[np.ndarray], np.ndarray]
    # The last SVG made, with what it was made from: every open tab is sent the same frame
    # and tick, so it is worked out once, not once a tab.
    _last: list[Any] = field(default_factory=lambda: [None, 0, 0, ""], init=False, compare=False,
                             repr=False)

    def fits(self, width: int, height: int) -> bool:
        """An image of this size is this camera's (the same aspect; any resolution)."""
        return abs(width / height - self.camera.width / self.camera.height) \
            <= ASPECT_TOLERANCE * self.camera.width / self.camera.height

    def svg(self, tick: TickResult, width: int, height: int) -> str:
        """The commanded arm and the target, in the image's pixels (width x height)."""
        last_tick, last_width, last_height, last_svg = self._last
        if last_tick is tick and (last_width, last_height) == (width, height):
            return str(last_svg)
        out = self._make_svg(tick, width, height)
        self._last[:] = [tick, width, height, out]  # holds the tick: its id is not reused
        return out

    def shapes(self, tick: TickResult, width: int, height: int) -> OverlayShapes:
        """The commanded arm (runs of points: the line breaks where the arm passes behind
        the camera), its joints and the target, in the image's pixels (width x height)."""
        scale = np.array([width / self.camera.width, height / self.camera.height])
        uv, ahead = self.camera.project(self.chain_points(tick.q))
        uv = uv * scale
        runs: list[list[tuple[float, float]]] = []
        run: list[tuple[float, float]] = []
        for (u, v), seen in zip(uv, ahead, strict=True):
            if seen:
                run.append((round(float(u), 1), round(float(v), 1)))
                continue
            if len(run) > 1:
                runs.append(run)
            run = []
        if len(run) > 1:
            runs.append(run)
        joints = [(round(float(u), 1), round(float(v), 1))
                  for (u, v), seen in zip(uv[1:-1], ahead[1:-1], strict=True) if seen]
        target = None
        if tick.target_pose is not None:
            ((tu, tv),), (t_ahead,) = self.camera.project(tick.target_pose.translation)
            if t_ahead:
                target = (round(float(tu * scale[0]), 1), round(float(tv * scale[1]), 1))
        return OverlayShapes(runs, joints, target)

    def _make_svg(self, tick: TickResult, width: int, height: int) -> str:
        s = self.shapes(tick, width, height)
        shapes = [f'<polyline points="{" ".join(f"{u:.1f},{v:.1f}" for u, v in r)}" '
                  f'fill="none" stroke="{ARM_RGB}" stroke-width="2.5" '
                  'stroke-linejoin="round" stroke-opacity="0.9"/>' for r in s.runs]
        shapes += [f'<circle cx="{u:.1f}" cy="{v:.1f}" r="2.5" fill="{ARM_RGB}"/>'
                   for u, v in s.joints]
        if s.target is not None:
            shapes.append(f'<circle cx="{s.target[0]:.1f}" cy="{s.target[1]:.1f}" r="7" '
                          f'fill="none" stroke="{TARGET_RGB}" stroke-width="2"/>')
        return (f'<svg viewBox="0 0 {int(width)} {int(height)}" preserveAspectRatio="none" '
                'style="position:absolute;left:0;top:0;width:100%;height:100%;'
                f'overflow:hidden;pointer-events:none">{"".join(shapes)}</svg>')


def camera_overlay(robot: Robot) -> CameraOverlay | None:
    """The overlay for a robot with a camera in its robot.toml; None without one."""
    m = robot.settings.camera
    if m is None:
        return None
    kin = robot.kinematics
    # A tick's q is in Robot.joint_names order, the hand's joints after the arm's.
    arm = np.array([robot.joint_names.index(name) for name in kin.names])
    return CameraOverlay(PinholeCamera.looking_at(np.array(m.position_m), np.array(m.look_at_m),
                                                  m.fovy_deg, m.width, m.height),
                         lambda q: kin.chain_points(np.asarray(q)[arm]))
