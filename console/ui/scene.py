"""The 3D scene: the commanded arm, its measured ghost, the target gizmo, the lock sphere,
the status label, the tool's trail, the base and tip axes, the keep-out volumes
(translucent) and, in red, the collision geometry of links too close to something."""

from __future__ import annotations

import math
from collections import deque
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import trimesh
import viser
import yourdfpy
from viser.extras import ViserUrdf

from console.pipeline.collision import KEEP_OUT_PREFIX, KeepOutBox
from console.pipeline.controller import TickResult
from console.pipeline.states import State
from console.pipeline.trial import TrialPhase, TrialSpec, TrialStatus
from console.robots.config import Robot
from console.robots.paths import resolve_package_uri
from console.ui.alerts import STATE_TITLES

GHOST_RGBA = (0.35, 0.65, 1.0, 0.35)
TOO_CLOSE_RGBA = (0.95, 0.12, 0.1, 0.6)
KEEP_OUT_RGB = (70, 130, 200)
OPERATOR_KEEP_OUT_RGB = (230, 170, 40)
CLOSE_KEEP_OUT_RGB = (230, 50, 40)
KEEP_OUT_OPACITY = 0.18
HULL_RGB = (120, 128, 138)  # the vehicle, quiet until the arm nears it
HULL_OPACITY = 0.45
HULL_THICKNESS_M = 0.02
BUOY_RGB = (250, 200, 40)
BUOY_TOUCHED_RGB = (40, 200, 90)
LARGE_VOLUME_M = 0.5
LOCK_RGB = (30, 210, 60)
TRAIL_POINTS = 150
# A part shown too close stays red until it is this much further than the threshold.
TOO_CLOSE_HYSTERESIS_M = 0.003
# The measured arm is drawn when it differs from the command by more than this.
GHOST_THRESHOLD_RAD = 0.01


def _filename_handler(fname: str, dir: Path) -> str:
    erd = resolve_package_uri(fname)
    if erd is not None:
        return str(erd)
    return yourdfpy.filename_handler_magic(fname, dir=dir)


def light_scene(server: viser.ViserServer) -> None:
    """Lights that any browser draws quickly: viser's default lights without shadows and
    no image-based (environment map) lighting, and a soft sky light in their place.

    Why: on a computer without a GPU the browser renders WebGL in software, and there the
    shadow maps and the environment map were most of each frame's cost (measured with
    ``bench camera``: the page drew 1.6 frames a second with both, 10 without, on a 2-core
    VM); a slow page shows the camera late and the arm in steps. Nothing here casts a
    shadow anyone reads (the arm hangs in water over no floor).
    """
    server.scene.configure_default_lights(True, cast_shadow=False)
    server.scene.configure_environment_map(None)
    server.scene.add_light_hemisphere("/lights/sky", sky_color=(255, 255, 255),
                                      ground_color=(90, 100, 115), intensity=1.5,
                                      position=(0.0, 0.0, 1.0))


def matte(urdf: yourdfpy.URDF) -> yourdfpy.URDF:
    """The URDF's coloured parts as non-metallic PBR materials, in place.

    A URDF colour reaches the browser as vertex colours with no material, and three.js's
    glTF loader then makes the part fully metallic: lit only by the environment map, near
    black under plain lights (see ``light_scene``). Only a part of one colour (every URDF
    primitive) is changed: a textured mesh keeps its material, a mesh of several vertex
    colours its colours.
    """
    for mesh in urdf.scene.geometry.values():
        visual = getattr(mesh, "visual", None)
        if isinstance(visual, trimesh.visual.ColorVisuals) and len(mesh.faces) \
                and len(np.unique(visual.face_colors, axis=0)) == 1:
            rgba = np.asarray(visual.face_colors[0], dtype=np.uint8)
            mesh.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material
                                                        .PBRMaterial(baseColorFactor=rgba,
                                                                     metallicFactor=0.2,
                                                                     roughnessFactor=0.55))
    return urdf


def load_urdf(path: Path, collision: bool = False) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(path, build_scene_graph=not collision, load_meshes=not collision,
                              build_collision_scene_graph=collision,
                              load_collision_meshes=collision,
                              filename_handler=partial(_filename_handler, dir=path.parent))


def _wxyz(R: np.ndarray) -> np.ndarray:
    q = pin.Quaternion(R)
    return np.array([q.w, q.x, q.y, q.z])


def hull_face(box: KeepOutBox,
              tool_m: np.ndarray) -> tuple[np.ndarray, tuple[float, float, float]]:
    """The face of ``box`` that the tool works beyond (the vehicle's belly, for an arm
    hanging below it), as a thin plate: (centre, dimensions)."""
    centre, size = np.array(box.centre_m), np.array(box.size_m)
    outside = (np.asarray(tool_m) - centre) / (size / 2)
    axis = int(np.argmax(np.abs(outside)))
    side = 1.0 if outside[axis] >= 0 else -1.0
    plate_centre = centre.copy()
    plate_centre[axis] += side * (size[axis] / 2 - HULL_THICKNESS_M / 2)
    plate = size.copy()
    plate[axis] = HULL_THICKNESS_M
    return plate_centre, (float(plate[0]), float(plate[1]), float(plate[2]))


def operator_view(robot: Robot, fov_deg: float = 50.0) -> tuple[np.ndarray, np.ndarray]:
    """A camera where the operator sits (on the tracker's +z side, which the axis map
    says is which way on the robot, a little above), looking at the arm: moving the hand
    right moves the tool right on the screen. Framed on the subject: the base, the tool
    and the trial's buoys, all in view whatever the robot's size."""
    am = robot.settings.axis_map

    def robot_dir(leap_axis: str) -> np.ndarray:
        i = am.position_from.index(leap_axis)
        return np.eye(3)[i] * am.position_sign[i]

    root_M_base = robot.kinematics.root_M_base
    points = [root_M_base.translation, root_M_base.act(robot.initial_pose.translation)]
    trial = robot.settings.trial
    if trial is not None:
        points += [root_M_base.act(np.array(b.centre_m)) for b in (trial.left, trial.right)]
    pts = np.array(points)
    look_at = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    radius = float(np.max(np.linalg.norm(pts - look_at, axis=1))) + 0.15  # and the hand
    distance = max(0.9, 1.15 * radius / math.tan(math.radians(fov_deg) / 2))
    back = root_M_base.rotation @ robot_dir("z")
    up = root_M_base.rotation @ robot_dir("y")
    direction = back + 0.3 * up
    return look_at + direction / np.linalg.norm(direction) * distance, look_at


class ConsoleScene:
    def __init__(self, server: viser.ViserServer, robot: Robot, gizmo_is_input: bool,
                 draggable_target: bool = True) -> None:
        self.server = server
        self.robot = robot
        scene = server.scene
        urdf = load_urdf(robot.settings.urdf)
        self.urdf = ViserUrdf(server, matte(urdf), root_node_name="/robot")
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
        # Where nothing can drag it (a replay), the target is axes, with no handles.
        self.gizmo: Any = scene.add_transform_controls(
            "/base/target", scale=0.25, wxyz=_wxyz(init.rotation), position=init.translation,
            opacity=1.0 if gizmo_is_input else 0.6) if draggable_target or gizmo_is_input \
            else scene.add_frame("/base/target", axes_length=0.08, axes_radius=0.004,
                                 wxyz=_wxyz(init.rotation), position=init.translation)
        self.lock_sphere = scene.add_icosphere("/base/lock", radius=0.07, color=LOCK_RGB,
                                               opacity=0.6, visible=False)
        self._lock_radius = 0.07
        self.label = scene.add_label("/base/status", "", position=(0.0, 0.0, 0.25),
                                     font_screen_scale=1.1)
        self.trail = scene.add_point_cloud("/base/trail", np.zeros((1, 3)),
                                           colors=(255, 160, 40), point_size=0.008,
                                           point_shape="circle")
        self._trail: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        self._last_q: np.ndarray | None = None
        self.ghost.show_visual = False  # until the measured arm differs from the command
        self._ghost_shown = False
        # The links' collision geometry in red, each shown while its link is too close.
        collision_urdf = load_urdf(robot.settings.urdf, collision=True)
        self.too_close = ViserUrdf(server, collision_urdf, root_node_name="/too_close",
                                   load_meshes=False, load_collision_meshes=True,
                                   collision_mesh_color_override=TOO_CLOSE_RGBA)
        # viser names each mesh <root>/collision/<link path>/<geometry>; the geometry's
        # parent in the URDF's collision scene graph is its link.
        parents = collision_urdf.collision_scene.graph.transforms.parents
        self._link_meshes: dict[str, list[viser.SceneNodeHandle]] = {}
        for mesh in self.too_close._meshes:
            link = parents.get(mesh.name.rsplit("/", 1)[-1], collision_urdf.base_link)
            self._link_meshes.setdefault(link, []).append(mesh)
            mesh.visible = False
        self._shown_close: frozenset[str] = frozenset()
        self._keep_out: dict[str, tuple[viser.BoxHandle, viser.BoxHandle]] = {}
        self._hulls: dict[str, viser.BoxHandle] = {}
        self._keep_out_close: frozenset[str] = frozenset()
        self.show_keep_out(robot.collision.keep_out)
        self._buoys: dict[str, viser.IcosphereHandle] = {}
        self._buoy_touched: frozenset[str] = frozenset()
        self.buoy_label = scene.add_label("/base/buoys/label", "", visible=False)

    def show_buoys(self, spec: TrialSpec | None) -> None:
        """Draw the trial's buoys (none without a spec)."""
        for handle in self._buoys.values():
            handle.remove()
        self._buoys = {}
        if spec is None:
            return
        for buoy in (spec.left, spec.right):
            self._buoys[buoy.name] = self.server.scene.add_icosphere(
                f"/base/buoys/{buoy.name}", radius=buoy.radius_m, color=BUOY_RGB,
                position=buoy.centre_m, opacity=0.85, cast_shadow=False)
        self.buoy_label.position = np.array(spec.left.centre_m) + np.array(
            [0.0, 0.0, spec.left.radius_m + 0.05])
        self._buoy_touched = frozenset()

    def buoys_touched(self) -> frozenset[str]:
        return self._buoy_touched

    def draw_trial(self, status: TrialStatus | None) -> None:
        touched = frozenset() if status is None else status.touching & self._buoys.keys()
        if touched != self._buoy_touched:
            for name in touched ^ self._buoy_touched:
                self._buoys[name].color = BUOY_TOUCHED_RGB if name in touched else BUOY_RGB
            self._buoy_touched = touched
        counting = status is not None and status.phase is TrialPhase.HOLDING_LEFT
        if counting and status is not None and status.hold_remaining_s is not None:
            self.buoy_label.text = f"{status.hold_remaining_s:.1f} s"
        if self.buoy_label.visible != counting:
            self.buoy_label.visible = counting

    def show_keep_out(self, volumes: tuple[KeepOutBox, ...]) -> None:
        """Draw these keep-out volumes (and no others), in the base frame: small ones as
        edges and translucent faces. A large one (the vehicle) is drawn as what it is to
        the operator, the face of the hull the arm works below (a grey plate), its whole
        box only while a part of the arm is near it (red then); a box the size of the
        vehicle would fill the view and hide the arm (and a software renderer pays for
        every translucent pixel)."""
        for edges, faces in self._keep_out.values():
            faces.remove()  # the child first: removing the edges takes it along
            edges.remove()
        for hull in self._hulls.values():
            hull.remove()
        self._keep_out = {}
        self._hulls = {}
        self._keep_out_ops = {box.name: box.added_by_operator for box in volumes}
        self._keep_out_large = {box.name for box in volumes if max(box.size_m) > LARGE_VOLUME_M}
        tool = self.robot.initial_pose.translation
        for box in volumes:
            large = box.name in self._keep_out_large
            colour = self._keep_out_colour(box.name, near=False)
            scene = self.server.scene
            self._keep_out[box.name] = (
                scene.add_box(f"/base/keep_out/{box.name}", wireframe=True,
                              visible=not large, dimensions=box.size_m,
                              position=box.centre_m, color=colour, cast_shadow=False,
                              receive_shadow=False),
                scene.add_box(f"/base/keep_out/{box.name}/faces", opacity=KEEP_OUT_OPACITY,
                              visible=not large, dimensions=box.size_m,
                              position=(0.0, 0.0, 0.0), color=colour, cast_shadow=False,
                              receive_shadow=False),
            )
            if large:
                centre, size = hull_face(box, tool)
                self._hulls[box.name] = self.server.scene.add_box(
                    f"/base/hull/{box.name}", dimensions=size, position=centre,
                    color=HULL_RGB, opacity=HULL_OPACITY, cast_shadow=False,
                    receive_shadow=False)
        self._keep_out_close = frozenset()

    def _keep_out_colour(self, name: str, near: bool) -> tuple[int, int, int]:
        if near:
            return CLOSE_KEEP_OUT_RGB
        return OPERATOR_KEEP_OUT_RGB if self._keep_out_ops[name] else KEEP_OUT_RGB

    def links_shown_too_close(self) -> frozenset[str]:
        return self._shown_close

    def _draw_too_close(self, tick: TickResult, too_close_m: float) -> None:
        """Red: the pair the collision guard answers to (the closest), while it is closer
        than too_close_m or slowed or stopped this step; and a keep-out volume closer than
        that. A part once red stays red until it is TOO_CLOSE_HYSTERESIS_M further off, so
        a distance hovering at the threshold does not flicker. Other close pairs are
        listed in the panel's figures, not coloured: the figures and the colours agree."""
        c = tick.clearance
        names: set[str] = set()
        if c is not None:
            shown = set(self._shown_close) | {KEEP_OUT_PREFIX + v for v in self._keep_out_close}
            if c.pair is not None:
                limit = too_close_m + (TOO_CLOSE_HYSTERESIS_M if set(c.pair) <= shown else 0.0)
                if c.distance_m < limit or tick.collision_held or tick.collision_scale < 1.0:
                    names.update(c.pair)
            for a, b, d in c.close:  # keep-out volumes near any part
                for n, other in ((a, b), (b, a)):
                    if n.startswith(KEEP_OUT_PREFIX):
                        near = too_close_m + (TOO_CLOSE_HYSTERESIS_M if n in shown else 0.0)
                        if d < near:
                            names.update((n, other))
        links = frozenset(n for n in names if not n.startswith(KEEP_OUT_PREFIX)
                          and n in self._link_meshes)
        volumes = frozenset(n.removeprefix(KEEP_OUT_PREFIX) for n in names
                            if n.startswith(KEEP_OUT_PREFIX))
        if links:
            self.too_close.update_cfg(self._cfg_of(tick.q))
        if links != self._shown_close:
            for link in links ^ self._shown_close:
                for mesh in self._link_meshes[link]:
                    mesh.visible = link in links
            self._shown_close = links
        if volumes != self._keep_out_close:
            for name in volumes ^ self._keep_out_close:
                if name in self._keep_out:
                    near = name in volumes
                    edges, faces = self._keep_out[name]
                    edges.color = faces.color = self._keep_out_colour(name, near)
                    faces.visible = edges.visible = near or name not in self._keep_out_large
            self._keep_out_close = volumes

    def clear_trail(self) -> None:
        """Forget the tool's trail (a replay jumped in time)."""
        self._trail.clear()
        self.trail.points = np.zeros((1, 3), dtype=np.float32)

    def _cfg_of(self, q: np.ndarray) -> np.ndarray:
        for k, i in enumerate(self._index):
            if i >= 0:
                self._cfg[k] = q[i]
        return self._cfg.copy()

    def draw(self, tick: TickResult, measured_q: np.ndarray | None, lock_radius_m: float,
             dragging: bool, too_close_m: float = 0.0) -> None:
        with self.server.atomic():
            moved = self._last_q is None or not np.array_equal(tick.q, self._last_q)
            if moved:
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
            # The state's name only (its message is in the panel), above the base, clear of
            # the tool and the target.
            self.label.text = STATE_TITLES[tick.state].upper()
            if not self._trail or np.linalg.norm(ee.translation - self._trail[-1]) > 0.002:
                self._trail.append(ee.translation.copy())
                self.trail.points = np.array(self._trail)
            self._draw_too_close(tick, too_close_m)
