"""The simulated arm in MuJoCo: physics, obstacles and contacts (``--sim mujoco``).

The arm is loaded from the same URDF as the console's (joints, limits, masses and
inertias), hanging from the vehicle, in water (its density and viscosity: drag on every
link), with gravity, which the drives compensate as a real arm's do. Each joint is driven as a real
servo drive is: the drive's setpoint follows the command as the servo model in ``sim.py``
does (first-order lag of ``response_time_s``, never faster than the joint's speed limit),
and a position actuator holds the joint to the setpoint with a limited torque:

    tau = clip(kp (q_set - q) - kv qdot, -tau_max, tau_max)

``kp`` = 300 N m/rad and ``kv`` = 12 N m s/rad for the arm's joints (±40 N m), 5 and 0.2 for
the fingers (±2 N m); each joint has 0.5 N m s/rad of damping (the water's drag, roughly)
and 0.02 kg m^2 of armature (the motor's rotor). Free, the arm tracks a command as the
servo model does; pushed against something it stops short, so the console's tracking
check has something true to find.

The scene: the vehicle (the robot's keep-out boxes, as solid hulls) and the trial's buoys
(moored: fixed spheres), both touchable. Each new contact of the arm with them, and each
one that ends, is reported (``drain_events``: which bodies, the normal force in N).
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# Offscreen rendering on the CPU through Mesa's EGL (Debian's libegl-mesa0); must be chosen
# before MuJoCo is imported.
os.environ.setdefault("MUJOCO_GL", "egl")
# Mesa's llvmpipe rasterizes on the rendering thread alone, not on a pool of its own: a
# 320x240 frame is small, and on a loaded two-core machine each frame waited for whichever
# pool thread the OS ran last (the render's p95 about half what it was on a loaded machine;
# docs/camera.md).
os.environ.setdefault("LP_NUM_THREADS", "0")
logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's notes on what it lacks

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from console.camera.frames import CameraStream, encode_jpeg  # noqa: E402
from console.links.base import (  # noqa: E402
    Contact,
    JointState,
    LinkEvent,
    LinkFeatures,
    PhysicsReset,
)
from console.links.sim import ArmModel  # noqa: E402
from console.pipeline.camera_projection import look_at_rotation  # noqa: E402
from console.robots.config import CameraMount, Robot  # noqa: E402
from console.robots.paths import resolve_package_uri  # noqa: E402

log = logging.getLogger(__name__)
_warnings_said: set[str] = set()


def _on_mujoco_warning(message: str) -> None:
    """MuJoCo's warnings to the log, each kind once, not to stderr and a MUJOCO_LOG.TXT in
    whatever directory the console was started from (a diverging model warns every step;
    ``MujocoArm`` counts its resets and says so where they happen)."""
    kind = message.split(" Time =")[0]
    if kind not in _warnings_said:
        _warnings_said.add(kind)
        log.warning("MuJoCo: %s (said once)", message)


mujoco.set_mju_user_warning(_on_mujoco_warning)

TIMESTEP_S = 0.002
CAMERA_NAME = "vehicle_camera"
CAMERA_FPS = 15.0
ARM_GAINS = (300.0, 12.0, 40.0)  # kp N m/rad, kv N m s/rad, torque limit N m
FINGER_GAINS = (5.0, 0.2, 2.0)
JOINT_DAMPING = 0.5
# The rotor's inertia, at least kv timestep / 1.2: MuJoCo's Euler takes the drive's kv
# explicitly, stable only while kv timestep / inertia < 2, which a small last link alone
# does not give (the UR5's wrist, ~1e-4 kg m^2, diverged at 0.01). The implicit integrator
# would hold it as well, at twice the physics' cost (the water's drag derivatives).
ARMATURE = 0.02
CONTACT_MIN_N = 0.5  # lighter touches than this are not reported
CONTACT_END_S = 0.25  # a contact ends when it has not been seen for this long


class MujocoUnavailable(ValueError):
    """The URDF cannot be simulated (the reason is the message)."""


@dataclass(frozen=True)
class Obstacle:
    name: str
    kind: str  # "box" or "sphere"
    centre_m: tuple[float, float, float]
    size_m: tuple[float, ...]  # box: full sizes; sphere: (radius,)
    ignore_links: tuple[str, ...] = ()  # links mounted in it: never in contact with it


def _wxyz(rotation: np.ndarray) -> list[float]:
    """A rotation matrix as MuJoCo's quaternion (w, x, y, z)."""
    q = pin.Quaternion(rotation)
    return [q.w, q.x, q.y, q.z]


def _mesh_from_collada(mesh: Any, path: Path) -> None:
    """A COLLADA mesh (which MuJoCo does not read; Kinova's are) given to MuJoCo as its
    vertices and faces, read by trimesh (its scene's transforms and unit applied), in
    place of the file."""
    import trimesh

    try:
        loaded: Any = trimesh.load(str(path), force="mesh")  # a Trimesh, with force="mesh"
    except Exception as exc:  # trimesh raises what pycollada or its own parser does
        raise MujocoUnavailable(f"cannot read the mesh {path.name}: {exc}") from exc
    if len(loaded.faces) == 0:
        raise MujocoUnavailable(f"the mesh {path.name} has no faces")
    mesh.file = ""
    mesh.uservert = np.asarray(loaded.vertices, dtype=np.float64).ravel().tolist()
    mesh.userface = np.asarray(loaded.faces, dtype=np.int64).ravel().tolist()


def build_model(urdf: Path, names: Sequence[str], finger_names: Sequence[str],
                obstacles: Sequence[Obstacle], camera: CameraMount | None = None,
                root_M_base: pin.SE3 | None = None) -> Any:
    """The MuJoCo model of the arm in its scene, with one position actuator per joint of
    ``names`` (in that order). The obstacles and the camera are given in the robot's base
    frame, as robot.toml gives them; MuJoCo's world is the URDF's root, so they are placed
    through ``root_M_base`` (the base frame in the root; identity when they coincide)."""
    M = pin.SE3.Identity() if root_M_base is None else root_M_base
    try:
        spec = mujoco.MjSpec.from_file(str(urdf))
    except Exception as exc:  # MuJoCo raises a plain ValueError/Exception with its reason
        raise MujocoUnavailable(f"MuJoCo cannot load {urdf.name}: {exc}") from exc
    for mesh in spec.meshes:  # example-robot-data's package:// URIs, to its files
        uri = mesh.file.replace("package:/", "package://", 1) \
            if mesh.file.startswith("package:/") and not mesh.file.startswith("package://") \
            else mesh.file
        path = resolve_package_uri(uri)
        if path is not None:
            mesh.file = str(path)
        if Path(mesh.file).suffix.lower() == ".dae":
            _mesh_from_collada(mesh, Path(mesh.file))
    # URDF import fuses bodies without joints into their parents: keep the obstacles and
    # the URDF's fixed links as bodies, so that contacts name them.
    spec.compiler.fusestatic = False
    spec.option.timestep = TIMESTEP_S
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.density = 1000.0  # water: MuJoCo's inertia-box drag on every link
    spec.option.viscosity = 0.0009
    joints = {j.name: j for j in spec.joints}
    for name in names:
        if name not in joints:
            raise MujocoUnavailable(f"MuJoCo's model of {urdf.name} has no joint {name!r}")
        j = joints[name]
        j.damping = [JOINT_DAMPING, 0.0, 0.0]  # MuJoCo 4: linear, then higher orders
        j.armature = ARMATURE
        j.actgravcomp = True  # the drive's gravity feed-forward, within its torque limit
        kp, kv, limit = FINGER_GAINS if name in finger_names else ARM_GAINS
        act = spec.add_actuator(name=f"drive_{name}", target=name,
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=kv)
        act.forcelimited = True
        act.forcerange = [-limit, limit]
        act.ctrllimited = False
    for body in spec.bodies:
        body.gravcomp = 1.0  # compensated (through the drives, above), as a real drive does
    for ob in obstacles:
        body = spec.worldbody.add_body(name=ob.name, pos=list(M.act(np.array(ob.centre_m))),
                                       quat=_wxyz(M.rotation))  # a box square to the base
        if ob.kind == "box":
            body.add_geom(name=ob.name, type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=[s / 2 for s in ob.size_m], rgba=[0.35, 0.38, 0.42, 1])
        else:
            body.add_geom(name=ob.name, type=mujoco.mjtGeom.mjGEOM_SPHERE,
                          size=[ob.size_m[0], 0, 0], rgba=[0.98, 0.78, 0.16, 1])
        for link in ob.ignore_links:
            spec.add_exclude(bodyname1=ob.name, bodyname2=link)
    if camera is not None:
        position = M.act(np.array(camera.position_m, float))
        seen_from = M.rotation @ look_at_rotation(np.array(camera.position_m),
                                                  np.array(camera.look_at_m))
        spec.worldbody.add_camera(name=CAMERA_NAME, pos=list(position), quat=_wxyz(seen_from),
                                  fovy=camera.fovy_deg)
        # The vehicle's lamp beside the camera, and a dim sky.
        spec.worldbody.add_light(pos=list(position), dir=list(M.rotation @ np.subtract(
            camera.look_at_m, camera.position_m)), diffuse=[0.9, 0.9, 0.85], castshadow=False)
        spec.visual.headlight.ambient = [0.25, 0.3, 0.35]
        # An offscreen buffer the camera's size, without multisampling: on the CPU (Mesa's
        # llvmpipe) MuJoCo's default 4x MSAA was two thirds of each frame's render (16 ms
        # against 5 at 320x240 here), for edges a JPEG of that size blurs anyway.
        spec.visual.global_.offwidth = camera.width
        spec.visual.global_.offheight = camera.height
        spec.visual.quality.offsamples = 0
    try:
        first = spec.compile()
        # Links a joint connects overlap at the joint (a URDF draws them so): never a
        # contact, as MuJoCo already treats a body and its parent, except next to the world.
        for child in range(1, first.nbody):
            parent = int(first.body_parentid[child])
            if parent != 0:
                spec.add_exclude(bodyname1=first.body(parent).name,
                                 bodyname2=first.body(child).name)
        return spec.compile()
    except Exception as exc:
        raise MujocoUnavailable(f"MuJoCo cannot compile {urdf.name}: {exc}") from exc


class MujocoArm:
    """The arm in MuJoCo, driven like ``ArmModel`` (``command``, ``advance``, ``state``),
    so that the embedded link and the arm-sim process take either. Not thread-safe."""

    def __init__(self, urdf: Path, names: tuple[str, ...], initial: np.ndarray,
                 max_velocity: np.ndarray, *, finger_names: Sequence[str] = (),
                 obstacles: Sequence[Obstacle] = (), response_time_s: float = 0.08,
                 camera: CameraMount | None = None, root_M_base: pin.SE3 | None = None) -> None:
        self.names = names
        self.camera = camera
        self.model = build_model(urdf, names, finger_names, obstacles, camera, root_M_base)
        self.data = mujoco.MjData(self.model)
        self.lock = threading.Lock()  # the physics against the camera's renderer
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in names])
        self._vadr = np.array([self.model.joint(n).dofadr[0] for n in names])
        self.data.qpos[self._qadr] = initial
        self.data.ctrl[:] = initial
        mujoco.mj_forward(self.model, self.data)
        # The drive's setpoint generator: the servo model, advanced with the physics.
        self.drive = ArmModel(names, np.asarray(initial, float), max_velocity, response_time_s)
        self.t_s: float | None = None
        self._sim_t = 0.0
        self._sim_goal = 0.0  # where the physics is owed up to (sim s)
        self._arm_bodies = {self.model.body(self.model.jnt_bodyid[self.model.joint(n).id]).id
                            for n in names}
        self._obstacle_bodies = {self.model.body(ob.name).id for ob in obstacles}
        self._in_contact: dict[tuple[str, str], float] = {}  # pair -> last seen, sim s
        self._events: list[LinkEvent] = []
        self._resets_seen = 0
        self._first_diverged = ""  # the joint: the cause (a reset arm may diverge elsewhere)

    @property
    def q(self) -> np.ndarray:
        return np.asarray(self.data.qpos[self._qadr]).copy()

    def command(self, command: JointState) -> None:
        self.drive.command(command)

    def set_goal(self, index: np.ndarray, positions: np.ndarray) -> None:
        self.drive.set_goal(index, positions)

    def advance(self, now_s: float) -> None:
        """Step the physics up to ``now_s`` (the first call only starts the clock)."""
        if self.t_s is None:
            self.t_s = now_s
            self.drive.advance(0.0)
            return
        # Time owed to the physics accumulates: a call shorter than a time step (a
        # controller's cycle) is stepped with the next. Catch up at most 0.5 s (after a
        # stall of our own the physics does not race).
        self._sim_goal = min(self._sim_goal + max(0.0, now_s - self.t_s), self._sim_t + 0.5)
        self.t_s = now_s
        target = self._sim_goal
        with self.lock:
            diverged_at = ""
            while self._sim_t + TIMESTEP_S <= target + 1e-12:
                self._sim_t += TIMESTEP_S
                self.drive.advance(self._sim_t)
                self.data.ctrl[:] = self.drive.q
                mujoco.mj_step(self.model, self.data)
                # Every step watched (each reset counted), the first joint kept for the event.
                joint = self._watch_divergence()
                diverged_at = diverged_at or joint
            if diverged_at:  # one event a call, however many steps were reset in it
                self._events.append(PhysicsReset(diverged_at, self._resets_seen))
            self._watch_contacts()

    def state(self) -> JointState:
        return JointState(self.t_s or 0.0, self.names, self.q,
                          self.data.qvel[self._vadr].copy())

    def _body_name(self, body_id: int) -> str:
        return str(self.model.body(body_id).name)

    def contacts(self) -> dict[tuple[str, str], float]:
        """Each (arm body, obstacle) pair touching now, with its normal force in N."""
        m, d = self.model, self.data
        out: dict[tuple[str, str], float] = {}
        force = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            if b1 in self._obstacle_bodies:
                b1, b2 = b2, b1
            if b2 not in self._obstacle_bodies or b1 in self._obstacle_bodies:
                continue
            mujoco.mj_contactForce(m, d, i, force)
            key = (self._body_name(b1), self._body_name(b2))
            out[key] = out.get(key, 0.0) + abs(float(force[0]))
        return out

    def _watch_divergence(self) -> str:
        """A model the step cannot hold (an acceleration gone to inf or NaN) is reset by
        MuJoCo to its zero pose, silently: count it and return the joint where it happened
        ("" when it did not), so that the jump the console's tracking check sees has its
        cause beside it (``diverged``, and an event from ``advance``)."""
        warning = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC]
        if warning.number == 0:
            return ""
        warning.number = 0  # counted here: the reset itself may or may not clear it
        self._resets_seen += 1
        joint = str(self.model.joint(int(self.model.dof_jntid[warning.lastinfo])).name)
        self._first_diverged = self._first_diverged or joint
        return joint

    @property
    def diverged(self) -> str:
        """Where the physics first diverged and how often it was reset ("" if never)."""
        if not self._resets_seen:
            return ""
        return (f"the physics diverged at {self._first_diverged} and MuJoCo reset the arm "
                f"to its zero pose ({self._resets_seen} times)")

    def _watch_contacts(self) -> None:
        t = self._sim_t
        for key, f in self.contacts().items():
            if f < CONTACT_MIN_N:
                continue
            if key not in self._in_contact:
                self._events.append(Contact(key[0], key[1], True, round(f, 2)))
            self._in_contact[key] = t
        for key, seen in list(self._in_contact.items()):
            if t - seen > CONTACT_END_S:  # gone for a while, not one step's chatter
                del self._in_contact[key]
                self._events.append(Contact(key[0], key[1], False))

    @property
    def touching(self) -> tuple[tuple[str, str], ...]:
        return tuple(sorted(self._in_contact))

    def drain_events(self) -> list[LinkEvent]:
        events, self._events = self._events, []
        return events


def arm_in_scene(robot: Robot, initial: np.ndarray,
                 response_time_s: float = 0.08) -> MujocoArm:
    """``robot`` in MuJoCo, in its scene: the vehicle's hulls and the trial's buoys."""
    trial = robot.settings.trial
    buoys = [] if trial is None else [(f"buoy_{b.name}", b.centre_m, b.radius_m)
                                      for b in (trial.left, trial.right)]
    return MujocoArm(robot.settings.urdf, robot.joint_names, initial,
                     np.concatenate([robot.kinematics.max_velocity, robot.hand_max_velocity]),
                     finger_names=robot.hand_names, response_time_s=response_time_s,
                     obstacles=scene_obstacles(robot.settings.keep_out, buoys),
                     camera=robot.settings.camera, root_M_base=robot.kinematics.root_M_base)


def scene_obstacles(keep_out: Sequence[Any], buoys: Sequence[tuple[str, Sequence[float],
                                                                    float]]) -> list[Obstacle]:
    """The vehicle's hulls (keep-out boxes) and the moored buoys, as MuJoCo obstacles."""
    out = [Obstacle(f"hull_{b.name}", "box", tuple(b.centre_m), tuple(b.size_m),
                    tuple(b.ignore_links)) for b in keep_out]
    out += [Obstacle(name, "sphere", (float(c[0]), float(c[1]), float(c[2])), (radius,))
            for name, c, radius in buoys]
    return out


class MujocoCamera:
    """The arm's camera rendered offscreen at ``fps`` on a thread of its own (the GL
    context is that thread's), each image JPEG-encoded and handed to ``sink``."""

    def __init__(self, arm: MujocoArm, sink: CameraStream, fps: float = CAMERA_FPS) -> None:
        if arm.camera is None:
            raise ValueError("the robot has no camera (robot.toml [camera])")
        self.arm = arm
        self.sink = sink
        self.period_s = 1.0 / fps
        self.error: str | None = None
        self.render_ms: list[float] = []  # the newest few hundred, for the benchmark
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()
        self._ready.wait(10.0)
        if self.error is not None:
            raise RuntimeError(self.error)

    def _run(self) -> None:
        mount = self.arm.camera
        assert mount is not None
        try:
            renderer = mujoco.Renderer(self.arm.model, mount.height, mount.width)
        except Exception as exc:  # no EGL here, or no offscreen buffer
            self.error = f"the camera cannot render ({type(exc).__name__}: {exc})"
            self._ready.set()
            return
        self._ready.set()
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                t0 = time.perf_counter()
                with self.arm.lock:
                    renderer.update_scene(self.arm.data, camera=CAMERA_NAME)
                    stamp = time.time()
                jpeg = encode_jpeg(renderer.render())
                self.render_ms.append((time.perf_counter() - t0) * 1e3)
                del self.render_ms[:-300]
                self.sink.offer(jpeg, stamp)
                next_t = max(next_t + self.period_s, time.monotonic())
                self._stop.wait(max(0.0, next_t - time.monotonic()))
        except Exception as exc:  # the GL context lost (the process ending): stop, say why
            self.error = f"the camera stopped ({type(exc).__name__}: {exc})"
            self.sink.refuse(self.error)
        finally:
            with contextlib.suppress(Exception):
                renderer.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)


class MujocoLink(LinkFeatures):
    """The embedded link with the arm in MuJoCo (``--sim mujoco``): each ``send`` steps the
    physics to the command's time, as ``SimulatedArm`` advances its servo model. With a
    camera on the robot, its images render on a thread of their own (``camera_frame``)."""

    def __init__(self, arm: MujocoArm, camera: bool = True) -> None:
        self.arm = arm
        self._lock = threading.Lock()
        self._latest = arm.state()
        self.connected = True
        self.state_count = 1  # a driver publishes before any command
        self.camera = CameraStream() if camera and arm.camera is not None else None
        self._renderer: MujocoCamera | None = None
        self.camera_error = ""
        if self.camera is not None:
            try:
                self._renderer = MujocoCamera(arm, self.camera)
            except RuntimeError as exc:  # no offscreen GL here: the arm runs, without it
                self.camera, self.camera_error = None, str(exc)

    def camera_frame(self) -> Any:
        return None if self.camera is None else self.camera.latest()

    def camera_status(self) -> str:
        return self.camera_error if self.camera is None else self.camera.describe()

    @property
    def names(self) -> tuple[str, ...]:
        return self.arm.names

    def send(self, command: JointState) -> None:
        if command.names != self.arm.names:
            raise ValueError("command joint names do not match the simulated arm")
        with self._lock:
            self.arm.command(command)
            self.arm.advance(command.stamp_s)
            self._latest = self.arm.state()
            self.state_count += 1

    def measured(self) -> JointState | None:
        return self._latest

    def drain_events(self) -> list[LinkEvent]:
        with self._lock:
            return self.arm.drain_events()

    def describe(self) -> str:
        with self._lock:
            touching = self.arm.touching
            diverged = self.arm.diverged
        said = "simulated arm in MuJoCo (in this process)"
        if diverged:
            said += f"; {diverged}"
        if touching:
            said += "; touching " + ", ".join(f"{a} on {b}" for a, b in touching)
        return said

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
