"""The console served live over the Foxglove WebSocket protocol (``--foxglove [PORT]``).

foxglove-sdk runs the server; this module decides what it carries, all ROS 2 messages in
CDR with their ``ros2msg`` definitions as the schemas, so Foxglove (or any client of the
published protocol) decodes them as it decodes a ROS 2 bag:

- ``/robot_description`` (std_msgs/String): the URDF, again every few seconds and when a
  client subscribes, so Foxglove's 3D panel can draw the arm; its meshes are served as
  assets (only files of the robot's own description, nothing else on disk);
- ``/tf`` (tf2_msgs/TFMessage): every URDF joint's parent-to-child transform at the
  commanded joints, as robot_state_publisher would publish them;
- ``/joint_commands``, ``/joint_states`` (sensor_msgs/JointState), ``/target_pose``,
  ``/ee_pose`` (geometry_msgs/PoseStamped, base frame), ``/console/state`` and
  ``/console/events`` (std_msgs/String, JSON; the same topics as the MCAP recording; a
  client subscribing to the events gets the newest 256 again, as a latched topic would);
- the pipeline's parameters as Foxglove parameters, read-only: a client's change is
  refused and the current values returned (they change from the console tab in control,
  where the token allows).

It reads what the control loop's snapshot (or, in the replay, the recording) carries,
through ``LiveFrame``, on a thread of its own at ``RATE_HZ``: the UI's view of the run,
not every tick (the MCAP recording has every tick). The camera, when the link has one, on
``/camera/image/compressed`` (sensor_msgs/CompressedImage, each new frame).

Who may connect: the server listens on loopback only, behind the console's own front
(``console.web.foxglove_front``): foxglove-sdk's server sits on a private TLS port, and
the public port checks ``Host`` and ``Origin`` first (native clients, which send no
``Origin``, and web pages of hosts allowed with ``--allow-origin``), speaking both names of
the protocol. foxglove-sdk has no client authentication, so the console's token cannot
guard it, and a remote Foxglove reaches it through an SSH tunnel
(``ssh -L 8765:127.0.0.1:8765 <console machine>``). Assets: only the running robot's
own files (its URDF's folder and the folders of the meshes it names).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import foxglove
import numpy as np
import pinocchio as pin
from foxglove.websocket import (
    Capability,
    Client,
    Parameter,
    ParameterType,
    ServerListener,
    StatusLevel,
)

from console.camera.frames import CameraFrame, compressed_image_cdr
from console.links.base import JointState
from console.links.ros_cdr import encode_joint_state
from console.params import Params
from console.robots.config import Robot
from console.robots.paths import resolve_package_uri
from console.ros.types import STORE as _STORE
from console.ros.types import msgdef
from console.runtime.loop import Snapshot
from console.web.foxglove_front import FoxgloveFront, PrivateTls

DEFAULT_PORT = 8765
RATE_HZ = 30.0
DESCRIPTION_EVERY_S = 2.0
STATE_EVERY_S = 1.0  # the state again, for a client that joined after it changed
ASSET_SUFFIXES = (".dae", ".stl", ".obj", ".glb", ".gltf", ".png", ".jpg", ".jpeg")
TOPICS = {
    "/robot_description": "std_msgs/msg/String",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/joint_commands": "sensor_msgs/msg/JointState",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/target_pose": "geometry_msgs/msg/PoseStamped",
    "/ee_pose": "geometry_msgs/msg/PoseStamped",
    "/console/state": "std_msgs/msg/String",
    "/console/events": "std_msgs/msg/String",
    "/camera/image/compressed": "sensor_msgs/msg/CompressedImage",
}


@dataclass(frozen=True)
class LiveFrame:
    """What one moment of a run shows, from a snapshot or a recording."""

    time_s: float  # since the run started
    state: str
    message: str
    command: np.ndarray | None  # Robot.joint_names order
    measured: np.ndarray | None
    target: pin.SE3 | None
    ee: pin.SE3 | None
    events: tuple[dict[str, Any], ...] = ()  # the newest few, newest last
    params: dict[str, Any] = field(default_factory=dict)
    camera: CameraFrame | None = None  # the newest camera image, if there is a camera


def live_frame(snap: Snapshot | None) -> LiveFrame | None:
    """What the Foxglove server shows of a control loop's snapshot."""
    if snap is None:
        return None
    tick = snap.tick
    return LiveFrame(
        time_s=tick.time_s, state=tick.state.value, message=tick.message, command=tick.q,
        measured=None if snap.measured is None else snap.measured.position,
        target=tick.target_pose, ee=tick.ee_pose,
        events=tuple({"event": "state", "time_s": round(e.time_s, 4), "from": e.before.value,
                      "to": e.after.value, "cause": e.cause, "message": e.message}
                     for e in snap.events),
        params=parameters_of(snap.params), camera=snap.camera)


def parameters_of(params: Params) -> dict[str, Any]:
    """The pipeline's parameters as Foxglove shows them (the scalar ones, by name)."""
    return {k: v for k, v in dataclasses.asdict(params).items()
            if isinstance(v, (bool, int, float, str))}


def _stamp(t_ns: int) -> Any:
    return _STORE.types["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000,
                                                       nanosec=t_ns % 1_000_000_000)


def _header(t_ns: int, frame: str) -> Any:
    return _STORE.types["std_msgs/msg/Header"](stamp=_stamp(t_ns), frame_id=frame)


def _cdr(msg: Any, typename: str) -> bytes:
    return bytes(_STORE.serialize_cdr(msg, typename))


def string_cdr(text: str) -> bytes:
    return _cdr(_STORE.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String")


def joint_state_cdr(names: tuple[str, ...], position: np.ndarray, t_ns: int) -> bytes:
    """The link's own JointState encoding (no velocities: what is shown is positions)."""
    return encode_joint_state(JointState(0.0, names, np.asarray(position, dtype=np.float64),
                                         np.zeros(0)), stamp_wall_s=t_ns * 1e-9)


def _vec3(p: np.ndarray, kind: str) -> Any:
    return _STORE.types[f"geometry_msgs/msg/{kind}"](x=float(p[0]), y=float(p[1]),
                                                     z=float(p[2]))


def _quat(R: np.ndarray) -> Any:
    q = pin.Quaternion(R)
    return _STORE.types["geometry_msgs/msg/Quaternion"](x=q.x, y=q.y, z=q.z, w=q.w)


def pose_cdr(pose: pin.SE3, frame: str, t_ns: int) -> bytes:
    typename = "geometry_msgs/msg/PoseStamped"
    return _cdr(_STORE.types[typename](
        header=_header(t_ns, frame), pose=_STORE.types["geometry_msgs/msg/Pose"](
            position=_vec3(pose.translation, "Point"), orientation=_quat(pose.rotation))),
        typename)


def tf_cdr(transforms: list[tuple[str, str, pin.SE3]], t_ns: int) -> bytes:
    T = _STORE.types
    return _cdr(T["tf2_msgs/msg/TFMessage"](transforms=[
        T["geometry_msgs/msg/TransformStamped"](
            header=_header(t_ns, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=_vec3(M.translation, "Vector3"), rotation=_quat(M.rotation)))
        for parent, child, M in transforms]), "tf2_msgs/msg/TFMessage")


class JointTransforms:
    """Each URDF joint's parent-link-to-child-link transform at given joint positions
    (robot_state_publisher's /tf), from Pinocchio's model of the whole URDF."""

    def __init__(self, robot: Robot) -> None:
        self.model = robot.full_model
        self.data = self.model.createData()
        root = ElementTree.parse(robot.settings.urdf).getroot()
        self.pairs: list[tuple[str, str]] = []
        for joint in root.iter("joint"):
            parent, child = joint.find("parent"), joint.find("child")
            if parent is None or child is None:
                continue
            p, c = parent.get("link", ""), child.get("link", "")
            if self.model.existFrame(p) and self.model.existFrame(c):
                self.pairs.append((p, c))
        self._frame = {n: self.model.getFrameId(n) for pair in self.pairs for n in pair}
        self._slots = []  # (index in joint_names, idx_q, nq)
        for i, name in enumerate(robot.joint_names):
            if self.model.existJointName(name):
                j = self.model.joints[self.model.getJointId(name)]
                self._slots.append((i, j.idx_q, j.nq))

    def at(self, q: np.ndarray) -> list[tuple[str, str, pin.SE3]]:
        full = pin.neutral(self.model)
        for i, idx, nq in self._slots:
            if nq == 1:
                full[idx] = q[i]
            else:  # a continuous joint: (cos, sin)
                full[idx:idx + 2] = (math.cos(q[i]), math.sin(q[i]))
        pin.framesForwardKinematics(self.model, self.data, full)
        oMf = self.data.oMf
        return [(p, c, oMf[self._frame[p]].actInv(oMf[self._frame[c]]))
                for p, c in self.pairs]


def asset_path(uri: str, roots: list[Path]) -> Path | None:
    """The file a client's asset request names, if it is a mesh or texture of the robot's
    description (under one of ``roots``, the URDF's folder first); None for anything else,
    however the URI is spelled (``..``, links out, other suffixes, other schemes)."""
    path = resolve_package_uri(uri)
    if path is None and uri.startswith("file://"):
        path = Path(uri[len("file://"):])
    elif path is None and "://" not in uri and roots:
        path = roots[0] / uri
    if path is None:
        return None
    real = path.resolve()
    if real.suffix.lower() in ASSET_SUFFIXES and real.is_file() and any(
            real.is_relative_to(root) for root in roots):
        return real
    return None


def robot_asset_roots(urdf: Path) -> list[Path]:
    """The folders a robot's assets may come from: its URDF's own, and each folder of a
    mesh (or texture) the URDF names; never a whole package of other robots."""
    roots = [urdf.parent.resolve()]
    try:
        root = ElementTree.parse(urdf).getroot()
    except (ElementTree.ParseError, OSError):
        return roots
    for mesh in root.iter("mesh"):
        uri = mesh.get("filename", "")
        path = resolve_package_uri(uri)
        if path is None and uri.startswith("file://"):
            path = Path(uri[len("file://"):])
        elif path is None and "://" not in uri and uri:
            path = urdf.parent / uri
        if path is not None:
            folder = path.resolve().parent
            if folder not in roots:
                roots.append(folder)
    return roots


def _parameter(name: str, value: Any) -> Parameter:
    if isinstance(value, float):  # a whole-valued float is not an integer
        return Parameter(name, value=value, type=ParameterType.Float64)
    return Parameter(name, value=value)


class _Listener(ServerListener):
    def __init__(self, live: FoxgloveLive) -> None:
        self.live = live

    def on_subscribe(self, client: Client, channel: Any) -> None:
        if self.live.on_subscribe is not None:
            self.live.on_subscribe()
        if channel.topic == "/robot_description":
            self.live.resend_description.set()
        elif channel.topic == "/console/events":
            self.live.resend_events.set()

    def on_get_parameters(self, client: Client, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        params = self.live.params()
        names = param_names or sorted(params)
        return [_parameter(n, params[n]) for n in names if n in params]

    def on_set_parameters(self, client: Client, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        self.live.refused_sets += 1
        self.live.server.publish_status(
            "The console's parameters are read-only in Foxglove: change them from the "
            "console tab in control.", StatusLevel.Warning, id="parameters-read-only")
        params = self.live.params()
        return [_parameter(n, v) for n, v in sorted(params.items())]


class FoxgloveLive:
    """A Foxglove WebSocket server publishing ``frames()`` of ``robot``'s run."""

    def __init__(self, robot: Robot, frames: Callable[[], LiveFrame | None],
                 port: int = DEFAULT_PORT, *, name: str = "gesture-console",
                 on_subscribe: Callable[[], None] | None = None,
                 allow_origins: tuple[str, ...] = ()) -> None:
        self._frames = frames
        self.on_subscribe = on_subscribe  # someone watches (a replay starts playing)
        self._lock = threading.Lock()
        self.resend_description = threading.Event()
        self.resend_events = threading.Event()  # a new subscriber gets the recent ones
        self.set_robot(robot)
        self._params: dict[str, Any] = {}
        self.refused_sets = 0
        self.refused_assets = 0
        self.skipped_frames = 0
        self.last_skip = ""
        logging.getLogger("foxglove").setLevel(logging.WARNING)  # not each client's hello
        self._ctx = foxglove.Context()
        self.channels = {
            topic: foxglove.Channel(topic, message_encoding="cdr", context=self._ctx,
                                    schema=foxglove.Schema(name=typename, encoding="ros2msg",
                                                           data=msgdef(typename).encode()))
            for topic, typename in TOPICS.items()}
        tls = PrivateTls()
        self.server = foxglove.start_server(
            name=name, host="127.0.0.1", port=0, context=self._ctx,
            capabilities=[Capability.Parameters], server_listener=_Listener(self),
            asset_handler=self._asset, supported_encodings=["cdr"],
            tls_cert=tls.cert_pem, tls_key=tls.key_pem)
        try:
            self.front = FoxgloveFront(port, int(self.server.port), tls, allow_origins)
        except BaseException:
            self.server.stop()
            raise
        self._stop = threading.Event()
        self._seen_events: deque[str] = deque(maxlen=256)
        self._camera_seq = 0
        self._last_t: float | None = None  # the newest frame published
        self._last_state: tuple[str, str] | None = None
        self._next_description = self._next_state = 0.0
        self._thread = threading.Thread(target=self._run, name="foxglove-live", daemon=True)
        self._thread.start()

    def set_robot(self, robot: Robot) -> None:
        """Show another robot from now on (the console switched)."""
        roots = robot_asset_roots(robot.settings.urdf)
        with self._lock:
            self.robot = robot
            self._tf = JointTransforms(robot)
            self._urdf = robot.settings.urdf.read_text()
            self._asset_roots = roots
            self._base = robot.kinematics.base_frame
        self.resend_description.set()

    @property
    def port(self) -> int:
        """The public port (the front's)."""
        return self.front.port

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def params(self) -> dict[str, Any]:
        return dict(self._params)

    def _asset(self, uri: str) -> bytes | None:
        with self._lock:
            roots = list(self._asset_roots)
        path = asset_path(uri, roots)
        if path is None:
            self.refused_assets += 1
            return None
        return path.read_bytes()

    def _run(self) -> None:
        period = 1.0 / RATE_HZ
        while not self._stop.wait(period):
            try:
                self._step()
            except Exception as exc:  # never ends the thread: counted, said, go on
                self.skipped_frames += 1
                self.last_skip = f"{type(exc).__name__}: {exc}"[:200]

    def _step(self) -> None:
        """One look at the run: what is new goes to the channels."""
        try:
            frame = self._frames()
        except Exception:  # a source gone (a loop restarting): wait for the next
            frame = None
        now = time.monotonic()
        with self._lock:
            if self.resend_description.is_set() or now >= self._next_description:
                self.resend_description.clear()
                self._next_description = now + DESCRIPTION_EVERY_S
                self.channels["/robot_description"].log(string_cdr(self._urdf))
            if self.resend_events.is_set():
                self.resend_events.clear()
                for text in self._seen_events:
                    self.channels["/console/events"].log(string_cdr(text))
            if frame is None or frame.time_s == self._last_t:
                return
            self._last_t = frame.time_s
            self._params = dict(frame.params)
            t_ns = time.time_ns()
            if (frame.state, frame.message) != self._last_state or now >= self._next_state:
                self._last_state = (frame.state, frame.message)
                self._next_state = now + STATE_EVERY_S
                self.channels["/console/state"].log(string_cdr(json.dumps(
                    {"state": frame.state, "message": frame.message})), log_time=t_ns)
            try:
                self.publish(frame, t_ns)
            except (ValueError, TypeError, KeyError) as exc:
                # A frame of the robot switched from (its joints): skip it, say so once.
                self.skipped_frames += 1
                self.last_skip = f"{type(exc).__name__}: {exc}"

    def publish(self, frame: LiveFrame, t_ns: int) -> None:
        names = self.robot.joint_names
        ch = self.channels
        if frame.command is not None and len(frame.command) == len(names):
            ch["/joint_commands"].log(joint_state_cdr(names, frame.command, t_ns),
                                      log_time=t_ns)
            ch["/tf"].log(tf_cdr(self._tf.at(frame.command), t_ns), log_time=t_ns)
        if frame.measured is not None and len(frame.measured) == len(names):
            ch["/joint_states"].log(joint_state_cdr(names, frame.measured, t_ns),
                                    log_time=t_ns)
        if frame.target is not None:
            ch["/target_pose"].log(pose_cdr(frame.target, self._base, t_ns), log_time=t_ns)
        if frame.ee is not None:
            ch["/ee_pose"].log(pose_cdr(frame.ee, self._base, t_ns), log_time=t_ns)
        camera = frame.camera
        if camera is not None and camera.seq != self._camera_seq:
            self._camera_seq = camera.seq
            ch["/camera/image/compressed"].log(
                compressed_image_cdr(camera.jpeg, camera.stamp_s), log_time=t_ns)
        for event in frame.events:
            text = json.dumps(event, sort_keys=True)
            if text not in self._seen_events:
                self._seen_events.append(text)
                ch["/console/events"].log(string_cdr(text), log_time=t_ns)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.front.close()
        self.server.stop()
