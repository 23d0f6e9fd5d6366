"""The hardware link over Zenoh: JointState commands out, measured JointStates back.

Commands go out on ``joint_commands`` and measured states come in on ``joint_states``
(both configurable), as ROS 2 CDR. zenoh-bridge-ros2dds maps those keys to the ROS 2
topics ``/joint_commands`` and ``/joint_states``, so a ROS 2 arm driver can sit at the far
end unchanged. The link counts as connected while a subscriber matches the command key;
whether the arm is really there is the watchdog's call (measured states stop coming), not
the session's: a session can stay up while the driver is frozen.

``--ros2 rmw_zenoh`` speaks ROS 2's own Zenoh middleware instead of the bridge's keys (no
bridge, no ROS on this machine; ``ros2_wire.py`` and ``rmw_zenoh.py`` say how), in the
domain ``--ros-domain``.

Nothing listens that the options do not name: a console that only connects is a Zenoh
client (a peer would also listen on every interface, where any process could connect and
publish joint states; one that listens nowhere gets nothing routed to it by a router).
Either end may start first: a client's session cannot open while nobody listens at its
endpoints, so ``PatientSession`` opens it again and again until someone does, and Zenoh
itself reconnects a session that was open once, after the far end or a router restarts.
``--zenoh-config FILE`` takes a Zenoh configuration file for what
a real vehicle network needs (TLS, user and password, access control); the endpoint
options given on the command line replace the file's, and scouting stays off unless
``--zenoh-scouting``.
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import json
import re
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import zenoh

from console.camera.frames import (
    CAMERA_KEY,
    COMPRESSED_IMAGE,
    BadImage,
    CameraFrame,
    CameraStream,
    decode_compressed_image,
)
from console.links.base import JointState, LinkFeatures, in_joint_order
from console.links.ros2_wire import JOINT_STATE, Ros2Wire, TopicWire
from console.links.ros_cdr import BadMessage, decode_joint_state
from console.ros.commands import (
    INTERFACES,
    NONE,
    CommandChoice,
    CommandPlan,
    Ros2Choices,
    check_choices,
    command_plan,
)

if TYPE_CHECKING:
    from console.robots.config import Robot

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
# How soon a dropped connection is retried (then backing off to the maximum): a restarted
# arm computer is back within about this much of coming up.
RETRY_INIT_MS = 250
RETRY_MAX_MS = 1000
Role = Literal["connect", "listen"]  # which end uses DEFAULT_ENDPOINT when none is given


# Endpoints with a network address (host:port); Zenoh's others (unixsock-stream, serial,
# vsock, ...) are passed on as they are, and Zenoh says what it makes of them.
ADDRESSED = ("tcp", "udp", "tls", "quic", "ws")
HOST_NAME = re.compile(r"(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
                       r"(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*")


def check_endpoint(endpoint: str) -> str:
    """``endpoint`` if it is a Zenoh endpoint this console can reach or listen on:
    ``PROTOCOL/HOST:PORT`` (an IP address, ``[IPv6]`` or a host name; metadata after
    ``?`` and configuration after ``#`` kept). ValueError with the reason otherwise: a
    session waiting for its far end (``PatientSession``) would retry a typo for ever."""
    proto, sep, rest = endpoint.partition("/")
    if not sep or not proto or not rest:
        raise ValueError(f"a Zenoh endpoint is PROTOCOL/ADDRESS (tcp/192.168.2.1:7447), "
                         f"not {endpoint!r}")
    if proto not in ADDRESSED:
        return endpoint
    address = re.split(r"[?#]", rest, maxsplit=1)[0]
    host, colon, port = address.rpartition(":")
    if not colon or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"the Zenoh endpoint {endpoint!r} needs a port (0-65535) after "
                         "its host: HOST:PORT")
    bracketed = host.startswith("[") and host.endswith("]")
    try:
        ipaddress.ip_address(host[1:-1] if bracketed else host)
    except ValueError:
        numeric = all(c.isdigit() or c == "." for c in host)
        if bracketed or numeric or not HOST_NAME.fullmatch(host):
            raise ValueError(f"the Zenoh endpoint {endpoint!r} names no host: {host!r} is "
                             "not an IP address or a host name") from None
    return endpoint


def _load_config(path: Path | None) -> zenoh.Config:
    if path is None:
        return zenoh.Config()
    try:
        return zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        reason = str(exc).split(" at /", 1)[0]
        raise ValueError(f"Zenoh configuration {path}: {reason}") from exc


def _config_value(cfg: zenoh.Config, key: str) -> Any:
    return json.loads(cfg.get_json(key))


@dataclass(frozen=True)
class ZenohOptions:
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    scouting: bool = False  # multicast scouting; off: only the endpoints given
    # Which controllers take the commands, on which topics (the command line's choices;
    # a robot's [ros2] table fills in what they leave unsaid: ``robot_plan``).
    commands: Ros2Choices = field(default_factory=Ros2Choices)
    config_file: Path | None = None  # a Zenoh configuration (TLS, authentication, ACL)
    camera_key: str = CAMERA_KEY  # the vehicle camera's CompressedImage ("": none)
    ros2: Ros2Wire = "bridge"  # how the JointStates are put on the wire
    ros_domain: int = 0  # ROS_DOMAIN_ID, with rmw_zenoh

    def config(self) -> zenoh.Config:
        cfg = _load_config(self.config_file)
        mode = _config_value(cfg, "mode")
        if mode is None:  # the file did not say: listen only where told to
            mode = "peer" if self.listen or self.scouting else "client"
            cfg.insert_json5("mode", json.dumps(mode))
        cfg.insert_json5("scouting/multicast/enabled", json.dumps(self.scouting))
        if self.listen:
            cfg.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        elif not isinstance(_config_value(cfg, "listen/endpoints"), list):
            # Zenoh's default: a peer listens on every interface, a router on 7447.
            cfg.insert_json5("listen/endpoints", "[]")
        if self.connect:
            cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        cfg.insert_json5("connect/retry", json.dumps({
            "period_init_ms": RETRY_INIT_MS, "period_max_ms": RETRY_MAX_MS,
            "period_increase_factor": 2}))
        return cfg

    def describe(self) -> str:
        parts = [f"listen {', '.join(self.listen)}" if self.listen else "",
                 f"connect {', '.join(self.connect)}" if self.connect else "",
                 "scouting on" if self.scouting else "",
                 f"rmw_zenoh domain {self.ros_domain}" if self.ros2 == "rmw_zenoh" else "",
                 f"config {self.config_file}" if self.config_file else ""]
        return "; ".join(p for p in parts if p) or "no endpoints"


def add_zenoh_arguments(p: argparse.ArgumentParser | argparse._ArgumentGroup,
                        default_role: Role) -> None:
    """The session's options, the same for the console and the arm-sim. ``default_role``
    ("connect" for the console, "listen" for the arm) is what ``DEFAULT_ENDPOINT`` is
    used for when no endpoint is given."""
    p.add_argument("--zenoh-listen", action="append", metavar="ENDPOINT",
                   help="Zenoh: listen here, e.g. tcp/127.0.0.1:7447 (repeatable"
                        + (")" if default_role != "listen" else
                           f"; default {DEFAULT_ENDPOINT} unless --zenoh-connect is given)"))
    p.add_argument("--zenoh-connect", action="append", metavar="ENDPOINT",
                   help="Zenoh: connect to a peer or router here, tried again until it "
                        "answers (repeatable"
                        + (")" if default_role != "connect" else
                           f"; default {DEFAULT_ENDPOINT} when no endpoint is given)"))
    p.add_argument("--zenoh-scouting", action="store_true",
                   help="Zenoh: also find peers by multicast scouting (off by default)")
    p.add_argument("--zenoh-config", type=Path, metavar="FILE",
                   help="Zenoh: a configuration file (JSON5) for TLS, user/password "
                        "authentication and access control; the endpoint options above "
                        "replace its endpoints (see docs/network.md)")
    names = ", ".join(INTERFACES)
    p.add_argument("--command-interface", choices=list(INTERFACES), default=None,
                   help=f"how the arm's controller takes commands: {names} (default: the "
                        "robot's [ros2] table, else joint_state; docs/drivers.md)")
    p.add_argument("--command-topic", "--command-key", dest="command_topic", metavar="TOPIC",
                   help="the arm's command topic (default per interface: joint_commands, "
                        "forward_position_controller/commands, joint_trajectory_controller/"
                        "joint_trajectory, command/joint_positions; under --ros-namespace "
                        "unless it starts with /)")
    p.add_argument("--state-topic", "--state-key", dest="state_topic", metavar="TOPIC",
                   help="the measured joint states' topic (default joint_states)")
    p.add_argument("--controller-joints", type=_joint_list, metavar="A,B,...",
                   help="the joints the arm's controller takes, in the order its arrays "
                        "use (default: the arm's joints in URDF order)")
    p.add_argument("--ros-namespace", metavar="NS",
                   help="the ROS 2 namespace of the driver's topics (default none)")
    p.add_argument("--gripper-interface", choices=[NONE, *INTERFACES], default=None,
                   help="the hand's or gripper's own controller, if it has one "
                        "(default none: the hand rides with the arm, or is not commanded)")
    p.add_argument("--gripper-topic", metavar="TOPIC", help="the gripper's command topic")
    p.add_argument("--gripper-joints", type=_joint_list, metavar="A,B,...",
                   help="the joints the gripper's controller takes (default: the hand's "
                        "joints the arm's controller does not)")
    p.add_argument("--trajectory-time-from-start", type=float, metavar="S",
                   help="joint_trajectory: how far ahead each command's point is, s "
                        "(default 0.05)")
    p.add_argument("--trajectory-positions-only", action="store_true", default=None,
                   help="joint_trajectory: points without velocities (the controller "
                        "then interpolates linearly)")
    p.add_argument("--camera-key", default=CAMERA_KEY,
                   help=f"Zenoh key (with --ros2 rmw_zenoh: ROS 2 topic) of the vehicle "
                        f"camera's JPEG images, sensor_msgs/msg/CompressedImage (default "
                        f"{CAMERA_KEY}; '' for none)")
    p.add_argument("--ros2", choices=["bridge", "rmw_zenoh"], default="bridge",
                   help="how ROS 2 sees the link: 'bridge' (the keys as they are, for "
                        "zenoh-bridge-ros2dds; default) or 'rmw_zenoh' (ROS 2 Jazzy's own "
                        "Zenoh middleware: typed keys, attachments, the node in the ROS graph)")
    p.add_argument("--ros-domain", type=int, default=0, metavar="N",
                   help="ROS_DOMAIN_ID with --ros2 rmw_zenoh (default 0)")


def _joint_list(text: str) -> tuple[str, ...]:
    joints = tuple(j.strip() for j in text.split(",") if j.strip())
    if not joints:
        raise argparse.ArgumentTypeError("a comma-separated list of joint names")
    return joints


def robot_plan(options: ZenohOptions, robot: Robot) -> CommandPlan:
    """The plan for ``robot``: the command line's choices over its ``[ros2]`` table."""
    return command_plan(options.commands.over(robot.settings.ros2), robot.kinematics.names,
                        robot.hand_names)


def zenoh_options_from(args: argparse.Namespace, default_role: Role) -> ZenohOptions:
    """The options ``add_zenoh_arguments`` parsed. With no endpoint at all the console
    connects to ``DEFAULT_ENDPOINT`` (unless it scouts); the arm listens there unless it
    connects somewhere itself."""
    listen = tuple(check_endpoint(e) for e in args.zenoh_listen or ())
    connect = tuple(check_endpoint(e) for e in args.zenoh_connect or ())
    config_file = args.zenoh_config
    if config_file is not None:  # its endpoints count as given
        cfg = _load_config(config_file)
        has_listen = isinstance(_config_value(cfg, "listen/endpoints"), list) and bool(
            _config_value(cfg, "listen/endpoints"))
        has_connect = bool(_config_value(cfg, "connect/endpoints"))
        for endpoint in _config_value(cfg, "connect/endpoints") or ():
            if isinstance(endpoint, str):  # (not the per-mode form, {"peer": [...]})
                check_endpoint(endpoint)
    else:
        has_listen = has_connect = False
    given = listen or connect or has_listen or has_connect
    if default_role == "connect" and not given and not args.zenoh_scouting:
        connect = (DEFAULT_ENDPOINT,)
    elif default_role == "listen" and not given:
        listen = (DEFAULT_ENDPOINT,)
    if not 0 <= args.ros_domain <= 232:  # ROS 2's range of domain ids
        raise ValueError("--ros-domain is a ROS_DOMAIN_ID, 0 to 232")
    commands = Ros2Choices(
        arm=CommandChoice(args.command_interface, args.command_topic, args.controller_joints),
        gripper=CommandChoice(args.gripper_interface, args.gripper_topic, args.gripper_joints),
        state_topic=args.state_topic, namespace=args.ros_namespace,
        trajectory_time_s=args.trajectory_time_from_start,
        trajectory_velocity=None if args.trajectory_positions_only is None else False)
    check_choices(commands)  # a typo fails at start; the robot's joints are checked later
    return ZenohOptions(listen=listen, connect=connect, scouting=args.zenoh_scouting,
                        commands=commands, config_file=config_file, ros2=args.ros2,
                        ros_domain=args.ros_domain,
                        camera_key=args.camera_key)


class NobodyThere(RuntimeError):
    """A client's session could not open: nobody listens at its connect endpoints yet."""


def open_session(options: ZenohOptions) -> zenoh.Session:
    """The session, open; NobodyThere when a client finds nobody at its endpoints yet,
    RuntimeError with Zenoh's reason for anything else."""
    try:
        return zenoh.open(options.config())
    except zenoh.ZError as exc:
        reason = str(exc).split(" at /", 1)[0]  # not the Rust source path it was raised at
        error = NobodyThere if reason.startswith("Unable to connect to any of") \
            else RuntimeError
        raise error(f"cannot open the Zenoh session ({options.describe()}): "
                    f"{reason}") from exc


class PatientSession:
    """A Zenoh session open now or, while nobody listens at its connect endpoints, as
    soon as someone does: opened again on a thread of its own (after ``RETRY_INIT_MS``,
    backing off to ``RETRY_MAX_MS``) until it opens or is closed.

    ``declare(session)`` declares what the session carries (its publishers and
    subscribers), once, under the lock that ``close`` takes: what it raises in the
    constructor is raised; on the thread it is kept in ``failed`` and the session closed.
    Any other reason the session cannot open is raised at once (RuntimeError)."""

    def __init__(self, options: ZenohOptions,
                 declare: Callable[[zenoh.Session], None]) -> None:
        self.options = options
        self._declare = declare
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self.session: zenoh.Session | None = None
        self.failed = ""  # why a session opened late could not be used
        self._ever_reached = False  # as ``connection`` last saw it
        self._thread: threading.Thread | None = None
        try:
            session = open_session(options)
        except NobodyThere:
            self._thread = threading.Thread(target=self._keep_trying, daemon=True,
                                            name="zenoh-connect")
            self._thread.start()
            return
        try:
            declare(session)
        except BaseException:
            session.close()
            raise
        self.session = session

    def _keep_trying(self) -> None:
        wait_s = RETRY_INIT_MS / 1e3
        while not self._closed.wait(wait_s):
            wait_s = min(2 * wait_s, RETRY_MAX_MS / 1e3)
            try:
                session = open_session(self.options)
            except NobodyThere:
                continue
            except RuntimeError as exc:
                self.failed = str(exc)
                return
            with self._lock:
                if self._closed.is_set():
                    session.close()
                    return
                try:
                    self._declare(session)
                except (ValueError, zenoh.ZError) as exc:
                    session.close()
                    self.failed = f"the Zenoh link: {exc}"
                    return
                self.session = session
            return

    def reaches_anyone(self) -> bool:
        session = self.session
        return session is not None and reaches_anyone(session)

    def connection(self) -> tuple[bool, str]:
        """Whether a router or peer is connected now, and what to say of it
        (``connection_said``: waiting, lost, connected, connected again)."""
        reached = self.reaches_anyone()
        said = connection_said(self.options, reached, self._ever_reached)
        self._ever_reached = self._ever_reached or reached
        return reached, said

    def close(self, undeclare: Callable[[], None]) -> None:
        """Stop trying; ``undeclare`` what was declared (if the session opened), then close
        the session."""
        with self._lock:
            self._closed.set()
            session, self.session = self.session, None
            try:
                if session is not None:
                    undeclare()
            finally:
                if session is not None:
                    session.close()
        if self._thread is not None:
            self._thread.join(timeout=5)


def reaches_anyone(session: zenoh.Session) -> bool:
    """A router or a peer is connected to ``session`` (the arm's end may still be missing
    behind a router)."""
    try:
        info = session.info
        return bool(list(info.routers_zid()) or list(info.peers_zid()))
    except zenoh.ZError:  # closed under us
        return False


def connection_said(options: ZenohOptions, reached: bool, reached_before: bool) -> str:
    """What a program says of its session's connection, now ``reached`` or not, having
    ``reached_before`` or not."""
    where = ", ".join(options.connect) or "its listen endpoints"
    if reached:
        return "connected again" if reached_before else "connected"
    if reached_before:
        return f"connection lost; retrying {where}"
    return f"connecting to {where}, nobody there yet (retrying)"


class ZenohLink(LinkFeatures):
    """A ``HardwareLink`` to an arm at the far end of a Zenoh session.

    ``plan``: which controllers take which of ``names`` (default: all of them in one
    ``joint_state`` command, as the options say). ``hold``: values for joints no
    controller takes, kept when the driver's states leave them out.
    """

    def __init__(self, names: tuple[str, ...], options: ZenohOptions,
                 plan: CommandPlan | None = None,
                 hold: dict[str, float] | None = None) -> None:
        self.names = names
        self.options = options
        self.plan = plan or command_plan(options.commands, names)
        unknown = [j for j in self.plan.commanded if j not in names]
        if unknown:
            raise ValueError(f"the Zenoh link: {', '.join(unknown)} not among {names}")
        # Each controller's joints picked out of the console's command, in its order.
        self._picks = tuple(np.array([names.index(j) for j in r.interface.joints])
                            for r in self.plan.routes)
        self._hold = {j: v for j, v in (hold or {}).items()
                      if j in names and j not in self.plan.commanded}
        self._lock = threading.Lock()
        self._latest: JointState | None = None
        self._received_at: float | None = None  # time.monotonic()
        self.state_count = 0
        self.sent = 0
        self.rejected: Counter[str] = Counter()
        self._last_refusal = ""
        self._closed = False
        self.camera = CameraStream()
        # Declared once the session opens: now, or when the arm's end comes.
        self._wire: TopicWire | None = None
        self._gripper_wire: TopicWire | None = None
        self._camera_wire: TopicWire | None = None
        try:
            self._patient = PatientSession(options, self._declare)
        except (ValueError, zenoh.ZError) as exc:
            raise ValueError(f"the Zenoh link: {exc}") from exc

    def _declare(self, session: zenoh.Session) -> None:
        options, plan = self.options, self.plan
        # Not express: on this 2-core machine, loaded, express messages were dropped when
        # the TX queue was busy (4 in 2300); batched, none were, and the loopback round
        # trip was no longer. A newer command follows in one tick anyway.
        with contextlib.ExitStack() as undo:
            wire = TopicWire(
                session, options.ros2, publish=plan.arm.key, subscribe=plan.state_key,
                on_payload=self._on_state, on_refused=self._refused, node="gesture_console",
                domain_id=options.ros_domain, typename=plan.arm.interface.typename,
                subscribe_typename=JOINT_STATE)
            undo.callback(wire.close)
            if plan.gripper is not None:
                self._gripper_wire = TopicWire(
                    session, options.ros2, publish=plan.gripper.key, subscribe=None,
                    node="gesture_console", domain_id=options.ros_domain,
                    typename=plan.gripper.interface.typename, entity_ids=(5, 6))
                undo.callback(self._gripper_wire.close)
            self._camera_wire = TopicWire(
                session, options.ros2, publish=None,
                subscribe=options.camera_key or None, on_payload=self._on_image,
                on_refused=self.camera.refuse, node="gesture_console",
                domain_id=options.ros_domain, typename=COMPRESSED_IMAGE, entity_ids=(3, 4))
            undo.pop_all()
        self._wire = wire

    @property
    def connected(self) -> bool:
        """Someone listens to the commands (the arm's driver, or the bridge on its behalf);
        until then nothing sent would reach an arm."""
        wire = self._wire
        return not self._closed and wire is not None and wire.matching

    def send(self, command: JointState) -> None:
        wire = self._wire
        if self._closed or wire is None:
            return
        if command.names != self.names:
            raise ValueError("command joint names do not match the link's")
        stamp = time.time()
        wires = (wire, self._gripper_wire)
        try:
            for route, pick, out in zip(self.plan.routes, self._picks, wires, strict=False):
                assert out is not None
                out.put(route.interface.encode(np.asarray(command.position)[pick],
                                               np.asarray(command.velocity)[pick], stamp))
            self.sent += 1
        except zenoh.ZError:
            self.rejected["send_failed"] += 1

    def _refused(self, reason: str) -> None:
        with self._lock:
            self.rejected[reason] += 1
            self._last_refusal = reason

    def _on_state(self, payload: bytes) -> None:
        # Zenoh's thread (via the wire): decode, check, keep the newest.
        try:
            js = in_joint_order(self._with_held(decode_joint_state(payload)), self.names)
        except ValueError as exc:  # BadMessage, or joints missing
            self._refused(str(exc) if isinstance(exc, BadMessage) else f"joint_states {exc}")
            return
        with self._lock:
            self._latest = js
            self._received_at = time.monotonic()
            self.state_count += 1

    def _with_held(self, js: JointState) -> JointState:
        """``js`` with the held joints it leaves out put in (at their held values)."""
        missing = [n for n in self._hold if n not in js.names]
        if not missing:
            return js
        return JointState(js.stamp_s, js.names + tuple(missing),
                          np.concatenate([js.position, [self._hold[n] for n in missing]]),
                          np.concatenate([js.velocity, np.zeros(len(missing))]))

    def measured(self) -> JointState | None:
        return self._latest

    def _on_image(self, payload: bytes) -> None:
        # Zenoh's thread: decoded and checked whole here, never on the control thread.
        try:
            stamp, jpeg = decode_compressed_image(payload)
        except BadImage as exc:
            self.camera.refuse(str(exc))
            return
        self.camera.offer(jpeg, stamp)

    def refused_states(self) -> dict[str, int]:
        return dict(self.rejected)

    def camera_frame(self) -> CameraFrame | None:
        return self.camera.latest()

    def camera_status(self) -> str:
        c = self.camera
        return c.describe() if c.accepted or c.dropped else ""

    def describe(self) -> str:
        with self._lock:
            age = None if self._received_at is None else time.monotonic() - self._received_at
            bad = sum(self.rejected.values())
            last_refusal = self._last_refusal
        said = f"zenoh ({self.options.describe()}): {self.state_count} states"
        if self._patient.failed:
            return f"zenoh: {self._patient.failed}"
        if self.options.connect:
            reached, waiting = self._patient.connection()
            if not reached:  # who it waits for, in place of the endpoints
                said = f"zenoh: {waiting}; {self.state_count} states"
        said += ", none yet" if age is None else f", last {age * 1e3:.0f} ms ago"
        wire = self._wire
        graph = wire.describe() if wire is not None else ""
        said += f"; {graph}" if graph else ""
        # The newest reason says why a link stays lost (another arm's joints, say).
        return said + (f", {bad} refused (last: {last_refusal})" if bad else "")

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._patient.close(self._undeclare)

    def _undeclare(self) -> None:
        with contextlib.ExitStack() as closing:
            for wire in (self._wire, self._gripper_wire, self._camera_wire):
                if wire is not None:
                    closing.callback(wire.close)
