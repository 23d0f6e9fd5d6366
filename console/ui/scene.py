"""The 3D scene: the commanded arm, its measured ghost, the target gizmo, the lock sphere,
the status label, the tool's trail and the base and tip axes."""

from __future__ import annotations

from collections import deque
from functools import partial
from pathlib import Path

import numpy as np
import pinocchio as pin
import viser
import yourdfpy
from viser.extras import ViserUrdf

from console.pipeline.controller import TickResult
from console.pipeline.states import State
from console.robots.config import Robot
from console.robots.paths import resolve_package_uri

GHOST_RGBA = (0.35, 0.65, 1.0, 0.35)
LOCK_RGB = (30, 210, 60)
TRAIL_POINTS = 150
# The measured arm is drawn when it differs from the command by more than this.
GHOST_THRESHOLD_RAD = 0.01


def _filename_handler(fname: str, dir: Path) -> str:
    erd = resolve_package_uri(fname)
    if erd is not None:
        return str(erd)
    return yourdfpy.filename_handler_magic(fname, dir=dir)


def load_urdf(path: Path) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(path, build_scene_graph=True, load_meshes=True,
                              filename_handler=partial(_filename_handler, dir=path.parent))


def _wxyz(R: np.ndarray) -> np.ndarray:
    q = pin.Quaternion(R)
    return np.array([q.w, q.x, q.y, q.z])


class ConsoleScene:
    def __init__(self, server: viser.ViserServer, robot: Robot, gizmo_is_input: bool) -> None:
        self.server = server
        self.robot = robot
        scene = server.scene
        urdf = load_urdf(robot.settings.urdf)
        self.urdf = ViserUrdf(server, urdf, root_node_name="/robot")
        self.ghost = ViserUrdf(server, load_urdf(robot.settings.urdf), root_node_name="/ghost",
                               mesh_color_override=GHOST_RGBA)
        names = list(self.urdf.get_actuated_joint_names())
        self._index = [robot.joint_names.index(n) if n in robot.joint_names else -1
                       for n in names]
        self._cfg = np.zeros(len(names))
        root_M_base = robot.kinematics.root_M_base
        self.base = scene.add_frame("/base", wxyz=_wxyz(root_M_base.rotation),
                                    position=root_M_base.translation, axes_length=0.15,
                                    axes_radius=0.005)
        self.tip = scene.add_frame("/base/tip", axes_length=0.08, axes_radius=0.003)
        init = robot.initial_pose
        self.gizmo_is_input = gizmo_is_input
        self.gizmo = scene.add_transform_controls(
            "/base/target", scale=0.25, wxyz=_wxyz(init.rotation), position=init.translation,
            opacity=1.0 if gizmo_is_input else 0.6)
        self.lock_sphere = scene.add_icosphere("/base/lock", radius=0.07, color=LOCK_RGB,
                                               opacity=0.6, visible=False)
        self._lock_radius = 0.07
        self.label = scene.add_label("/base/status", "", position=(0.0, 0.0, 0.25),
                                     font_screen_scale=1.1)
        self.trail = scene.add_point_cloud("/base/trail", np.zeros((1, 3)),
                                           colors=(255, 160, 40), point_size=0.008,
                                           point_shape="circle")
        self._trail: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        # Carries the loop time of the tick drawn last, for the latency benchmark.
        self.probe = scene.add_frame("/latency_probe", show_axes=False, visible=False)
        self._last_q: np.ndarray | None = None
        self.ghost.show_visual = False  # until the measured arm differs from the command
        self._ghost_shown = False

    def _cfg_of(self, q: np.ndarray) -> np.ndarray:
        for k, i in enumerate(self._index):
            if i >= 0:
                self._cfg[k] = q[i]
        return self._cfg.copy()

    def draw(self, tick: TickResult, measured_q: np.ndarray | None, lock_radius_m: float,
             dragging: bool) -> None:
        with self.server.atomic():
            if self._last_q is None or not np.array_equal(tick.q, self._last_q):
                self.urdf.update_cfg(self._cfg_of(tick.q))
                self._last_q = tick.q.copy()
            differs = measured_q is not None and \
                float(np.max(np.abs(measured_q - tick.q))) > GHOST_THRESHOLD_RAD
            if differs and measured_q is not None:
                self.ghost.update_cfg(self._cfg_of(measured_q))
            if differs != self._ghost_shown:
                self.ghost.show_visual = differs
                self._ghost_shown = differs
            ee = tick.ee_pose
            self.tip.position = ee.translation
            self.tip.wxyz = _wxyz(ee.rotation)
            if not self.gizmo_is_input and tick.target_pose is not None:
                # With a hand source the gizmo shows where the hand asks the arm to go.
                self.gizmo.position = tick.target_pose.translation
                self.gizmo.wxyz = _wxyz(tick.target_pose.rotation)
            elif self.gizmo_is_input and tick.state is State.WAITING and not dragging:
                self.gizmo.position = ee.translation
                self.gizmo.wxyz = _wxyz(ee.rotation)
            locked = tick.state is State.LOCKED
            if locked:
                if abs(lock_radius_m - self._lock_radius) > 1e-9:
                    self.lock_sphere.radius = lock_radius_m
                    self._lock_radius = lock_radius_m
                self.lock_sphere.position = tick.last_valid_ee_m
            if self.lock_sphere.visible != locked:
                self.lock_sphere.visible = locked
            self.label.text = f"{tick.state.value.upper()}: {tick.message}"
            self.label.position = ee.translation + np.array([0.0, 0.0, 0.2])
            if not self._trail or np.linalg.norm(ee.translation - self._trail[-1]) > 0.002:
                self._trail.append(ee.translation.copy())
                self.trail.points = np.array(self._trail)
            self.probe.position = (tick.time_s, 0.0, 0.0)
