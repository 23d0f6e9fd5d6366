"""``python -m console arm-sim --link zenoh``: the simulated arm as its own process.

It plays the arm computer at the far end of the tether: its ROS 2 controllers take the
commands (the interface chosen, as the console's ``--command-interface``; ``controllers.py``
says what each does with them, and a command a controller would refuse is counted and
said), the same servo model the embedded link uses (or MuJoCo) follows their setpoints,
and the measured JointState goes out on ``joint_states`` at its own rate (as a driver's
``joint_state_broadcaster`` does, whether or not commands come: sorted by name and with
extra joints when asked). Faults can be injected on the way in and out: latency, jitter,
loss, and a stall (the driver freezes: no commands applied, no states published).
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import random
import signal
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import zenoh

from console.camera.frames import (
    COMPRESSED_IMAGE,
    CameraFrame,
    CameraStream,
    compressed_image_cdr,
)
from console.links.base import Contact, PhysicsReset
from console.links.controllers import ControllerDrive
from console.links.faults import DelayLine, Stall
from console.links.mujoco_arm import MujocoArm, MujocoCamera, arm_in_scene
from console.links.reach_sim import add_reach_arguments
from console.links.reach_sim import main as reach_main
from console.links.ros2_wire import TopicWire
from console.links.sim import ArmModel
from console.links.zenoh_link import (
    PatientSession,
    ZenohOptions,
    add_zenoh_arguments,
    robot_plan,
    zenoh_options_from,
)
from console.ros.commands import BadCommand, CommandPlan, JointTarget, command_plan
from console.ros.joint_states import encode_joint_state

STATS_EVERY_S = 0.5
MAX_REASONS_SAID = 20  # distinct refusal reasons printed (all are counted)


def build_parser() -> argparse.ArgumentParser:
    from console.robots.config import available_robots

    p = argparse.ArgumentParser(
        prog="python -m console arm-sim",
        description="The simulated arm as its own process at the far end of the link "
                    "(commands in, measured joint states out), with injectable faults.")
    p.add_argument("--link", choices=["zenoh", "reach"], default="zenoh",
                   help="the link to serve (zenoh: a ROS 2 driver's controllers, as "
                        "zenoh-bridge-ros2dds or rmw_zenoh carries them, see --ros2; reach: "
                        "a Reach arm's devices over their own protocol, see --reach-udp)")
    p.add_argument("--robot", default="hdt_adroit",
                   help=f"robot by name (known: {', '.join(available_robots())})")
    p.add_argument("--urdf", type=Path, help="any other arm's URDF (as the console takes it)")
    p.add_argument("--robot-settings", type=Path, metavar="TOML",
                   help="that arm's settings (see robot_description/*/robot.toml)")
    add_zenoh_arguments(p, "listen")
    add_reach_arguments(p)
    p.add_argument("--sim", choices=["servo", "mujoco"], default="servo",
                   help="the arm: 'servo' (each joint a servo model; default) or 'mujoco' "
                        "(physics: pushed against a buoy or the vehicle it stops short)")
    p.add_argument("--no-camera", action="store_true",
                   help="with --sim mujoco: render and publish no camera images")
    p.add_argument("--state-order", choices=["urdf", "sorted"], default=None,
                   help="the joints' order in the published states: the URDF's, or sorted by "
                        "name as a driver may list them (default: urdf with the joint_state "
                        "interface, sorted with a ros2_control controller's)")
    p.add_argument("--extra-state-joints", type=_names, default=(), metavar="A,B,...",
                   help="joints the published states carry beyond the robot's (at 0), as a "
                        "driver's joint_state_broadcaster does for every joint it has")
    p.add_argument("--trajectory-open-loop", action="store_true",
                   help="with joint_trajectory: play the controller with open_loop_control "
                        "on (each trajectory from the last setpoint, not the measured state)")
    p.add_argument("--rate", type=float, default=120.0,
                   help="joint-state publishing rate, Hz (default 120)")
    p.add_argument("--response-time", type=float, default=0.08, metavar="S",
                   help="servo time constant, s (default 0.08)")
    p.add_argument("--latency-ms", type=float, default=0.0,
                   help="added one-way delay, each direction, ms")
    p.add_argument("--jitter-ms", type=float, default=0.0,
                   help="added random delay on top, uniform in [0, J] ms (order kept)")
    p.add_argument("--loss", type=float, default=0.0,
                   help="fraction of messages lost, each direction (0 to <1)")
    p.add_argument("--stall-after", type=float, metavar="S",
                   help="freeze the driver S seconds after start ...")
    p.add_argument("--stall-for", type=float, default=2.0, metavar="S",
                   help="... for this long (default 2)")
    p.add_argument("--seed", type=int, help="random seed of the injected faults")
    p.add_argument("--duration", type=float, metavar="S", help="exit after S seconds")
    p.add_argument("--stats", type=Path, metavar="JSON",
                   help="keep the message counts in this file (rewritten twice a second)")
    return p


def _names(text: str) -> tuple[str, ...]:
    return tuple(n.strip() for n in text.split(",") if n.strip())


class ArmSimProcess:
    """The arm at the far end: its controllers (as ``plan`` says; default one
    ``joint_state`` command for every joint) take the commands, the servos follow, and
    the measured states go out (in ``state_order``, with ``extra_joints`` at 0)."""

    def __init__(self, names: tuple[str, ...], initial: np.ndarray, max_velocity: np.ndarray,
                 options: ZenohOptions, *, plan: CommandPlan | None = None,
                 state_order: str = "urdf", extra_joints: tuple[str, ...] = (),
                 trajectory_open_loop: bool = False,
                 rate_hz: float = 120.0,
                 response_time_s: float = 0.08, latency_s: float = 0.0,
                 jitter_s: float = 0.0, loss: float = 0.0, stall: Stall | None = None,
                 seed: int | None = None, model: ArmModel | MujocoArm | None = None,
                 camera: bool = True) -> None:
        if rate_hz <= 0:
            raise ValueError("rate must be > 0")
        rng = random.Random(seed)
        # The servo model, or the arm in MuJoCo (built by the caller: it needs the robot).
        self.model = model or ArmModel(names, initial, max_velocity, response_time_s)
        self.period_s = 1.0 / rate_hz
        self.stall = stall
        self.plan = plan or command_plan(options.commands, names)
        unknown = [j for j in self.plan.commanded if j not in names]
        if unknown:
            raise ValueError(f"the controllers' joints {', '.join(unknown)} are not the arm's")
        # What each controller does with its commands.
        self._drive = ControllerDrive(self.plan.routes, names, trajectory_open_loop)
        clash = sorted(set(extra_joints) & set(names))
        if clash:
            raise ValueError(f"extra state joints {', '.join(clash)} are the arm's own")
        if state_order not in ("urdf", "sorted"):
            raise ValueError("state_order is urdf or sorted")
        published = names + tuple(extra_joints)
        self._state_names = tuple(sorted(published)) if state_order == "sorted" else published
        self._state_pick = np.array([published.index(n) for n in self._state_names])
        self._extras = np.zeros(len(extra_joints))
        self.refusals: Counter[str] = Counter()  # commands refused, by reason
        self._incoming: DelayLine[tuple[int, JointTarget]] = DelayLine(
            latency_s, jitter_s, loss, rng)
        self._outgoing: DelayLine[bytes] = DelayLine(latency_s, jitter_s, loss, rng)
        self.counts: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self.options = options
        # The vehicle's camera, rendered from the physics, on its own key (MuJoCo only).
        self._camera: MujocoCamera | None = None
        self._with_camera = bool(camera and isinstance(self.model, MujocoArm)
                                 and self.model.camera is not None and options.camera_key)
        # Declared once the session opens: now, or when the console (or router) comes.
        self._wire: TopicWire | None = None  # the states
        self._command_wires: tuple[TopicWire, ...] = ()
        self._camera_wire: TopicWire | None = None
        self._patient = PatientSession(options, self._declare)
        if self._with_camera:
            assert isinstance(self.model, MujocoArm)
            self._camera = MujocoCamera(self.model, CameraStream(self._publish_image))

    def _declare(self, session: zenoh.Session) -> None:
        options, plan = self.options, self.plan
        with contextlib.ExitStack() as undo:
            states = TopicWire(session, options.ros2, publish=plan.state_key, subscribe=None,
                               node="arm_sim", domain_id=options.ros_domain)
            undo.callback(states.close)
            commands = []
            for i, route in enumerate(plan.routes):
                wire = TopicWire(
                    session, options.ros2, publish=None, subscribe=route.key,
                    on_payload=functools.partial(self._on_command, i),
                    on_refused=self._on_refused, node="arm_sim",
                    domain_id=options.ros_domain, typename=route.interface.typename,
                    entity_ids=(5 + 2 * i, 6 + 2 * i))
                undo.callback(wire.close)
                commands.append(wire)
            if self._with_camera:
                self._camera_wire = TopicWire(
                    session, options.ros2, publish=options.camera_key, subscribe=None,
                    node="arm_sim", domain_id=options.ros_domain, typename=COMPRESSED_IMAGE,
                    entity_ids=(3, 4))
            undo.pop_all()
        self._command_wires = tuple(commands)
        self._wire = states

    @property
    def command_key(self) -> str:
        """The key the arm's commands come on (the topic's until the session opens)."""
        wires = self._command_wires
        return wires[0].subscribe_key if wires else self.plan.arm.key

    @property
    def state_key(self) -> str:
        return self._wire.publish_key if self._wire is not None else self.plan.state_key

    @property
    def camera_key(self) -> str:
        if not self._with_camera:
            return ""
        wire = self._camera_wire
        return wire.publish_key if wire is not None else self.options.camera_key

    def elapsed_s(self) -> float:
        return time.monotonic() - self._t0

    def _publish_image(self, frame: CameraFrame) -> None:
        wire = self._camera_wire
        if wire is None or (self.stall is not None and self.stall.active(self.elapsed_s())):
            return  # a frozen driver's computer sends no pictures either
        if wire.matching:
            wire.put(compressed_image_cdr(frame.jpeg, frame.stamp_s))
            with self._lock:
                self.counts["images_published"] += 1

    def _on_refused(self, reason: str) -> None:
        with self._lock:
            self.counts["commands_refused_by_wire"] += 1

    def _on_command(self, route: int, payload: bytes) -> None:
        # Zenoh's thread: decoded and checked as the controller would, then queued.
        interface = self.plan.routes[route].interface
        try:
            target = interface.decode(payload)
        except BadCommand as exc:
            reason = f"{interface.name}: {exc}"
            with self._lock:
                self.counts["commands_bad"] += 1
                first = reason not in self.refusals and len(self.refusals) < MAX_REASONS_SAID
                self.refusals[reason] += 1
            if first:  # said once a reason, as a controller logs it
                print(f"arm-sim: refused a command ({reason})", flush=True)
            return
        with self._lock:
            self.counts["commands_received"] += 1
            if not self._incoming.push((route, target), self.elapsed_s()):
                self.counts["commands_lost"] += 1

    def step(self) -> None:
        now = self.elapsed_s()
        stalled = self.stall is not None and self.stall.active(now)
        with self._lock:
            arrived = self._incoming.due(now)
            if stalled:
                # A frozen driver applies nothing; what was in flight is gone.
                self.counts["commands_stalled"] += len(arrived) + self._incoming.clear()
                arrived = []
        # The controllers take what arrived and move the servos' goal (a trajectory's
        # spline between commands); a frozen driver's servos hold their last goal.
        self._drive.advance(self.model, arrived, now, frozen=stalled)
        self.counts["commands_applied"] += len(arrived)
        if isinstance(self.model, MujocoArm):
            for event in self.model.drain_events():
                if isinstance(event, PhysicsReset):
                    if not self.counts["physics_resets"]:  # said once: it resets every tick
                        print(f"warning: {self.model.diverged}", flush=True)
                    self.counts["physics_resets"] = event.resets
                elif isinstance(event, Contact) and event.touching:
                    self.counts["contacts"] += 1
                    print(f"contact: {event.body} on {event.with_body}, "
                          f"{event.force_n or 0.0:.1f} N", flush=True)
        if stalled:
            self.counts["states_stalled"] += 1
        elif self._outgoing.push(self._state_payload(), now):
            self.counts["states_made"] += 1
        else:
            self.counts["states_lost"] += 1
        due = self._outgoing.due(now)
        if due:
            # Put only while a subscriber (a console) matches: Zenoh would route nothing
            # otherwise, and a put just before the match is seen here can still be
            # delivered, which would make "published" and "received" differ by a state.
            wire = self._wire
            heard = wire is not None and wire.matching
            if heard:
                assert wire is not None
                for payload in due:
                    wire.put(payload)
            self.counts["states_published" if heard else "states_unheard"] += len(due)

    def _state_payload(self) -> bytes:
        state = self.model.state()
        position = np.concatenate([state.position, self._extras])[self._state_pick]
        velocity = np.concatenate([state.velocity, self._extras])[self._state_pick]
        return encode_joint_state(self._state_names, position, velocity, time.time())

    def run(self, duration_s: float | None = None, stats: Path | None = None) -> None:
        next_t = time.monotonic()
        next_stats = next_t
        reached: bool | None = None  # whether anyone is connected, as last said
        failed_said = False
        while not self._stop.is_set():
            if duration_s is not None and self.elapsed_s() >= duration_s:
                break
            self.step()
            now = time.monotonic()
            if now >= next_stats:
                next_stats = now + STATS_EVERY_S
                if stats is not None:
                    self.write_stats(stats)
                if self._patient.failed and not failed_said:
                    print(f"arm-sim: error: {self._patient.failed}", flush=True)
                    failed_said = True
                if self.options.connect:
                    now_reached, said = self._patient.connection()
                    if now_reached != reached:
                        print(f"arm-sim: {said}", flush=True)
                        reached = now_reached
            next_t += self.period_s
            if next_t < now - self.period_s:
                next_t = now  # after a stall of our own: skip the missed slots
            self._stop.wait(max(0.0, next_t - time.monotonic()))
        if stats is not None:
            self.write_stats(stats)

    def stop(self) -> None:
        self._stop.set()

    def write_stats(self, path: Path) -> None:
        with self._lock:
            data: dict[str, float] = dict(self.counts)
        data["elapsed_s"] = self.elapsed_s()
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(data))
        tmp.replace(path)

    def close(self) -> None:
        try:
            if self._camera is not None:
                self._camera.close()
        finally:
            self._patient.close(self._undeclare)

    def _undeclare(self) -> None:
        with contextlib.ExitStack() as closing:
            for wire in (self._wire, *self._command_wires, self._camera_wire):
                if wire is not None:
                    closing.callback(wire.close)


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    if args.link == "reach":
        return reach_main(args)
    from console.robots.config import load_robot

    if not 0.0 <= args.loss < 1.0:
        print("error: --loss is a fraction in [0, 1)", file=sys.stderr)
        return 2
    try:
        robot = load_robot(args.robot, args.urdf, args.robot_settings)
        options = zenoh_options_from(args, "listen")
        plan = robot_plan(options, robot)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stall = Stall(args.stall_after, args.stall_for) if args.stall_after is not None else None
    initial = np.concatenate([robot.initial_joints, robot.hand_initial])
    try:
        model = None
        if args.sim == "mujoco":
            model = arm_in_scene(robot, initial, args.response_time)
        sim = ArmSimProcess(
            robot.joint_names, initial,
            np.concatenate([robot.kinematics.max_velocity, robot.hand_max_velocity]), options,
            plan=plan, extra_joints=args.extra_state_joints,
            trajectory_open_loop=args.trajectory_open_loop,
            state_order=args.state_order or ("urdf" if plan.arm.interface.name == "joint_state"
                                             else "sorted"),
            rate_hz=args.rate, response_time_s=args.response_time,
            latency_s=args.latency_ms / 1e3, jitter_s=args.jitter_ms / 1e3, loss=args.loss,
            stall=stall, seed=args.seed, model=model, camera=not args.no_camera)
    except (RuntimeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, lambda *_: sim.stop())
    signal.signal(signal.SIGINT, lambda *_: sim.stop())
    faults = [f"latency {args.latency_ms:g} ms" if args.latency_ms else "",
              f"jitter {args.jitter_ms:g} ms" if args.jitter_ms else "",
              f"loss {args.loss:.1%}" if args.loss else "",
              f"stall {args.stall_for:g} s after {args.stall_after:g} s" if stall else ""]
    said = ", ".join(f for f in faults if f) or "no faults"
    camera = f", camera on {sim.camera_key!r}" if sim.camera_key else ""
    print(f"arm-sim ready: robot {robot.name} ({args.sim}), {options.describe()}, commands on "
          f"{sim.command_key!r}, states on {sim.state_key!r} at {args.rate:g} Hz{camera}; "
          f"{said}; controllers: {plan.describe()}", flush=True)
    try:
        sim.run(args.duration, args.stats)
    finally:
        sim.close()
    c = sim.counts
    print(f"arm-sim done: {c['commands_received']} commands received "
          f"({c['commands_lost']} lost by injection), {c['states_published']} states "
          f"published, {c['images_published']} camera images", flush=True)
    return 0
