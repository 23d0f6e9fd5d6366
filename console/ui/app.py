"""The browser console: a viser server over the control loop.

The control thread runs the pipeline at its own rate; a UI thread reads the latest
snapshot at 30 Hz and draws it, so drawing never delays a tick. Operator actions go into
the loop's command queue; tuning goes in as a whole new ``Params``.

Who may do what: viser's server is guarded (``console.web.viser_guard``: the console's own
origins only, messages rate-limited, no share tunnel), and this class is its gate: a tab
that has not given the token may send only its camera and its sign-in form; sign-in tries
are rate-limited (``console.web.limits``); each panel acts only for the tab in control,
except the emergency stop, which any signed-in tab may press.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import os
import secrets
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import viser

from console.app import (
    RunOptions,
    TrialOptions,
    demo_for_trial,
    make_loop,
    make_source,
    source_status,
)
from console.inputs.base import InputSource
from console.inputs.gizmo import GizmoOperator
from console.inputs.leap_service import DEFAULT_URL as LEAP_URL
from console.inputs.replay import bundled_recordings
from console.inputs.web_input import DEFAULT_PORT as WEB_PORT
from console.inputs.web_input import BrowserHandSource
from console.links.zenoh_link import ZenohOptions
from console.params import Params, preset_name
from console.pipeline.collision import KeepOutBox
from console.pipeline.controller import Command
from console.pipeline.states import State
from console.pipeline.trial import TrialSpec
from console.recording.trial_results import TrialRecord, TrialResults
from console.robots.config import Robot, available_robots, load_robot
from console.runtime.control_lease import TAKEOVER_AFTER_S, ControlLease, HandOver
from console.runtime.loop import ControlLoop, Snapshot
from console.ui.alerts import set_content
from console.ui.panel import ControlPanel
from console.ui.ports import ensure_port_free
from console.ui.scene import ConsoleScene
from console.ui.trial_panel import TrialPanel
from console.web import viser_guard
from console.web.escape import md
from console.web.limits import SignInLimiter

log = logging.getLogger("console.ui")
UI_RATE_HZ = 30.0
MIN_TOKEN_CHARS = 12
OPERATOR_NAME_CHARS = 60
# What a tab that has not signed in may send: its camera (viser counts a tab as connected
# from its first camera message) and the sign-in form's updates.
SIGNED_OUT_MESSAGES = frozenset({"ViewerCameraMessage", "GuiUpdateMessage"})
CONSOLE_NICE = -5


def raise_process_priority() -> str:
    """Run the console's threads (UI, viser) ahead of other programs such as the browser
    drawing it: a UI thread pre-empted while it holds the GIL would keep the control
    thread waiting. Threads started afterwards inherit it; the control thread goes
    further (real-time). Returns what took effect."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, min(os.getpriority(os.PRIO_PROCESS, 0),
                                               CONSOLE_NICE))
        return f"nice {CONSOLE_NICE}"
    except (AttributeError, OSError):
        return "default"


def input_choices(current: str) -> list[str]:
    choices = ["gizmo", "demo", "leap", "webcam", "gamepad"]
    choices += [f"replay:{name}" for name in bundled_recordings()]
    if current not in choices:
        choices.append(current)
    return choices


def operator_view(robot: Robot, distance_m: float = 1.3,
                  height_m: float = 0.35) -> tuple[np.ndarray, np.ndarray]:
    """A camera where the operator sits (on the tracker's +z side, which the axis map
    says is which way on the robot), looking at the arm: moving the hand right moves the
    tool right on the screen."""
    am = robot.settings.axis_map

    def robot_dir(leap_axis: str) -> np.ndarray:
        i = am.position_from.index(leap_axis)
        return np.eye(3)[i] * am.position_sign[i]

    root_M_base = robot.kinematics.root_M_base
    tool = root_M_base.act(robot.initial_pose.translation)
    look_at = 0.5 * (tool + root_M_base.translation)
    back = root_M_base.rotation @ robot_dir("z")
    up = root_M_base.rotation @ robot_dir("y")
    return look_at + back * distance_m + up * height_m, look_at


@dataclass
class UiOptions:
    host: str = "127.0.0.1"
    port: int = 8080
    rate_hz: float = 120.0
    ui_rate_hz: float = UI_RATE_HZ
    auto_start: bool = True
    settings_name: str = "console_settings"  # the panel's Save / Load, in <sessions>/settings
    record: Path | None = None
    sessions: Path = Path("sessions")  # where trial results are kept
    trial: TrialOptions | None = None  # start this trial once the arm runs
    leap_url: str = LEAP_URL
    web_port: int = WEB_PORT
    token: str | None = None  # required to control; None on loopback: no sign-in
    takeover_after_s: float = TAKEOVER_AFTER_S
    zenoh: ZenohOptions | None = None  # the arm over Zenoh; None: the embedded simulated arm
    allow_origins: tuple[str, ...] = ()  # more names the console is reached by

    def __post_init__(self) -> None:
        if self.token is not None and len(self.token) < MIN_TOKEN_CHARS:
            raise ValueError(f"the access token must be at least {MIN_TOKEN_CHARS} "
                             "characters (an empty or short one is guessed)")


@dataclass
class SignInPrompt:
    """A signed-out tab's sign-in form."""

    note: Any
    field: Any
    button: Any

    @property
    def uuids(self) -> frozenset[str]:
        return frozenset(h._impl.uuid for h in (self.note, self.field, self.button))


@dataclass
class ClientConsole:
    """One signed-in browser tab's panels."""

    client: viser.ClientHandle
    panel: ControlPanel
    trial_panel: TrialPanel
    note: Any  # who is in control
    take: Any
    release: Any
    web_link: Any
    web_key: str  # ties a webcam or gamepad page to this tab
    signed_in_at: float = field(default_factory=time.monotonic)


class ConsoleApp:
    def __init__(self, robot: Robot, params: Params, input_spec: str, options: UiOptions) -> None:
        ensure_port_free(options.host, options.port)
        self.priority = raise_process_priority()
        self.options = options
        self.guard = viser_guard.protect(options.host, options.port, options.allow_origins)
        self.server = viser.ViserServer(host=options.host, port=options.port,
                                        label="Gesture teleoperation console")
        if self.server.get_port() != options.port:
            self.server.stop()
            raise RuntimeError(f"viser took port {self.server.get_port()} instead of "
                               f"{options.port}")
        self.url = f"http://{options.host}:{options.port}"
        # The console never publishes itself (the guard refuses the request as well).
        self.server.gui.configure_theme(show_share_button=False)
        self.server.scene.set_up_direction("+z")
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._dragging = False
        self.params = params
        self.draw_count = 0
        self._record_path: Path | None = options.record
        self.results = TrialResults(options.sessions)
        self._trial_override: TrialSpec | None = options.trial.spec if options.trial else None
        self._auto_trial = options.trial is not None
        self._trial_operator = "anonymous"
        self.token = options.token
        self.lease = ControlLease(options.takeover_after_s)
        self.consoles: dict[int, ClientConsole] = {}
        self._prompts: dict[int, SignInPrompt] = {}
        self._signed: set[int] = set()  # tabs that gave the token (or needed none)
        self._addresses: dict[int, str] = {}  # each tab's remote address, from its connect
        self.sign_in_limits = SignInLimiter()
        self.sign_in_failures = 0
        self.ignored_gizmo_moves = 0
        self._build(robot, input_spec)
        self.guard.attach(self.server, self)
        self.server.on_client_connect(self._client_connected)
        self.server.on_client_disconnect(self._client_disconnected)
        self._ui_thread = threading.Thread(target=self._ui_loop, name="ui", daemon=True)
        self._ui_thread.start()

    # Building and switching -----------------------------------------------------------

    def _build(self, robot: Robot, input_spec: str) -> None:
        self.robot = robot
        self.input_spec = input_spec
        self.trial_spec = self._trial_override or robot.settings.trial
        self._trial_override = None  # a command-line trial is for the robot it started with
        self._recorded_trial_s: float | None = None  # started_s of the last trial kept
        self.gizmo_source: GizmoOperator | None = None
        source: InputSource
        if input_spec == "gizmo":
            self.gizmo_source = GizmoOperator(robot.initial_pose, robot.settings.axis_map,
                                              self.params.scale_m_per_mm)
            source = self.gizmo_source
        elif input_spec == "demo" and self.trial_spec is not None:
            source = demo_for_trial(robot, self.trial_spec, self.params.scale_m_per_mm)
        else:
            # A web page drives the arm only with the key of the tab in control.
            source = make_source(input_spec, 1.0, leap_url=self.options.leap_url,
                                 web_host=self.options.host, web_port=self.options.web_port,
                                 allow_origins=self.options.allow_origins)
        run = RunOptions(input_spec=input_spec, auto_start=self.options.auto_start,
                         rate_hz=self.options.rate_hz, record=self._record_path,
                         zenoh=self.options.zenoh)
        # A recording covers the robot and input it started with; a switch ends it.
        self._record_path = None
        self.loop: ControlLoop = make_loop(robot, self.params, run, source)
        position, look_at = operator_view(robot)
        self.server.initial_camera.position = position
        self.server.initial_camera.look_at = look_at
        self.scene = ConsoleScene(self.server, robot, gizmo_is_input=self.gizmo_source is not None)
        self.scene.gizmo.on_update(self._gizmo_moved)
        self.scene.show_buoys(self.trial_spec)
        self._route_web_input()
        self.loop.start()
        for cid in list(self.consoles):  # after a switch: each signed-in tab's panel anew
            self._open_console(self.consoles[cid].client)

    def switch(self, robot_name: str, input_spec: str) -> None:
        """Reload with another robot or input (the arm holds while the scene is rebuilt)."""
        with self._lock:
            robot = self.robot if robot_name == self.robot.name else load_robot(robot_name)
            self.loop.stop()
            if self.loop.recorder is not None:
                print(f"recording {self.loop.recorder.path} ended at the switch", flush=True)
            self.server.scene.reset()  # everything in the scene is this robot's
            for console in self.consoles.values():
                console.client.gui.reset()
            self._build(robot, input_spec)

    # Tabs: sign-in, one in control -----------------------------------------------------

    # The gate viser's guard asks about every message (on viser's event loop) ------------

    def allow(self, client_id: int, message: Any) -> bool:
        if self.token is None or client_id in self._signed:
            return True
        if type(message).__name__ not in SIGNED_OUT_MESSAGES:
            return False
        prompt = self._prompts.get(client_id)
        uuid = getattr(message, "uuid", None)
        return uuid is None or (prompt is not None and uuid in prompt.uuids)

    def _client_connected(self, client: viser.ClientHandle) -> None:
        # The address now, while the connection is live: a try judged after it closed is
        # still the same address's.
        self._addresses[client.client_id] = self.guard.address_of(client.client_id)
        with self._lock:
            if self.token is None:
                self._signed.add(client.client_id)
                self._signed_in(client)
                return
            gui = client.gui
            note = gui.add_markdown("**Access token** (printed where the console started): "
                                    "until then you see the scene only.")
            token_field = gui.add_text("Access token", initial_value="")
            enter = gui.add_button("Sign in")
            self._prompts[client.client_id] = SignInPrompt(note, token_field, enter)
            enter.on_click(self._sign_in_clicked)

    async def _sign_in_clicked(self, event: viser.GuiEvent) -> None:
        """Judge a sign-in try, on viser's event loop: a flood of tries costs a look-up
        each and queues no work; only a right token starts building the tab's panel."""
        cid = event.client_id
        prompt = self._prompts.get(cid)
        if cid in self._signed or prompt is None or self.token is None:
            return
        address = self._addresses.get(cid) or self.guard.address_of(cid)
        wait = self.sign_in_limits.wait_s(cid, address)
        if wait > 0:
            set_content(prompt.note, f"**Too many wrong tokens:** try again in {wait:.0f} s.")
            return
        if not hmac.compare_digest(str(prompt.field.value).strip().encode(),
                                   self.token.encode()):
            lockout = self.sign_in_limits.failed(cid, address)
            self.sign_in_failures += 1
            log.warning("wrong access token from %s (tab %d)%s", address, cid,
                        f"; locked out for {lockout:.0f} s" if lockout else "")
            set_content(prompt.note, "**Wrong token.** The scene stays read-only."
                     + (f" Next try in {lockout:.0f} s." if lockout else ""))
            return
        self.sign_in_limits.succeeded(cid)
        self._signed.add(cid)
        log.info("tab %d signed in from %s", cid, address)
        # Building a panel takes a while: not on the event loop (the e-stop runs there).
        await asyncio.get_running_loop().run_in_executor(None, self._finish_sign_in,
                                                         event.client)

    def _finish_sign_in(self, client: viser.ClientHandle) -> None:
        with self._lock:
            prompt = self._prompts.pop(client.client_id, None)
            if prompt is None:
                return  # the tab went away meanwhile
            for handle in (prompt.note, prompt.field, prompt.button):
                handle.remove()
            self._signed_in(client)

    def _signed_in(self, client: viser.ClientHandle) -> None:
        handover = self.lease.connect(client.client_id, self.loop.elapsed_s())
        self._open_console(client)
        if handover is not None:
            self._handed_over(handover)
        self._show_control()

    def _client_disconnected(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._prompts.pop(client.client_id, None)
            self._signed.discard(client.client_id)
            self._addresses.pop(client.client_id, None)
            self.sign_in_limits.forget(client.client_id)
            if self.consoles.pop(client.client_id, None) is not None:
                if self.lease.is_holder(client.client_id):
                    # The operator can no longer see the arm or stop it: hold.
                    self.command(Command.HOLD)
                self.lease.disconnect(client.client_id, self.loop.elapsed_s())
                self._show_control()

    def _open_console(self, client: viser.ClientHandle) -> None:
        cid = client.client_id
        gui = client.gui
        key = self.consoles[cid].web_key if cid in self.consoles else secrets.token_hex(8)
        with gui.add_folder("Control"):
            note = gui.add_markdown("")
            take = gui.add_button("Take control")
            release = gui.add_button("Release control")
            web_link = gui.add_markdown("")
        take.on_click(lambda _e: self.take_control(cid))
        release.on_click(lambda _e: self.release_control(cid))

        def in_control() -> bool:
            return self.lease.is_holder(cid)

        panel = ControlPanel(
            gui, send=self.command, estop=self.emergency_stop, may_act=in_control,
            set_params=self.set_params,
            get_params=lambda: self.params, robots=available_robots(), robot=self.robot.name,
            inputs=input_choices(self.input_spec), input_spec=self.input_spec,
            on_switch=self.switch, joint_names=self.robot.joint_names,
            settings_dir=self.options.sessions / "settings",
            settings_name=self.options.settings_name,
            get_keep_out=lambda: self.loop.controller.keep_out,
            set_keep_out=self.set_keep_out)
        trial_panel = TrialPanel(gui, self.results, start=self.start_trial,
                                 abort=self.abort_trial, may_act=in_control,
                                 available=self.trial_spec is not None)
        self.consoles[cid] = ClientConsole(client, panel, trial_panel, note, take, release,
                                           web_link, key)
        self._show_control()

    def take_control(self, cid: int) -> None:
        with self._lock:
            now = self.loop.elapsed_s()
            reason = self.lease.why_not(cid, now)
            if reason is not None:
                if cid in self.consoles:
                    self.consoles[cid].note.content = f"**Cannot take control:** {reason}"
                return
            handover = self.lease.take(cid, now)
            if handover is not None:
                # A new operator's hand is somewhere else: lock until it finds the sphere.
                self.command(Command.LOCK)
                self._handed_over(handover)
            self._show_control()

    def release_control(self, cid: int) -> None:
        with self._lock:
            handover = self.lease.release(cid, self.loop.elapsed_s())
            if handover is not None:
                self.command(Command.HOLD)
                self._handed_over(handover)
            self._show_control()

    def _handed_over(self, handover: HandOver) -> None:
        """Tell everyone, record it, and point the webcam stream at the new holder."""
        text = handover.describe()
        print(f"[{handover.time_s:7.2f} s] {text}", flush=True)  # the console's own log
        for console in self.consoles.values():
            console.client.add_notification("Control", text, auto_close_seconds=6.0)
        if self.loop.recorder is not None:
            self.loop.recorder.event("control", {
                "before": handover.before, "after": handover.after, "cause": handover.cause},
                handover.time_s)
        self._route_web_input()

    def _route_web_input(self) -> None:
        source = self.loop.source if hasattr(self, "loop") else None
        if isinstance(source, BrowserHandSource):
            holder = self.consoles.get(self.lease.holder) if self.lease.holder is not None \
                else None
            # Only the page opened from the tab in control drives the arm; nobody's: none.
            source.accept_key = holder.web_key if holder is not None else None

    def _show_control(self) -> None:
        holder = self.lease.holder
        for cid, console in self.consoles.items():
            mine = cid == holder
            console.note.content = ("**You are in control.**" if mine else
                                    "Watching: another tab is in control." if holder is not None
                                    else "Nobody is in control: take control to drive the arm.")
            console.take.disabled = mine
            console.release.disabled = not mine
            console.panel.set_in_control(mine)
            console.trial_panel.set_in_control(mine)
            source = self.loop.source
            if isinstance(source, BrowserHandSource):
                console.web_link.content = (
                    f"Your {source.kind} page: [{source.page_url}?key={console.web_key}]"
                    f"({source.page_url}?key={console.web_key})")
        self._route_web_input()

    # Entry points from the GUI (viser's threads) -----------------------------------------

    def command(self, cmd: Command) -> None:
        self.loop.command(cmd)

    def emergency_stop(self) -> None:
        """From any signed-in tab, on viser's event loop: straight into the loop's inbox."""
        self.loop.command(Command.ESTOP)

    def start_trial(self, operator: str) -> None:
        if self.trial_spec is None:
            return
        self._trial_operator = operator.strip()[:OPERATOR_NAME_CHARS] or "anonymous"
        self.loop.start_trial(self.trial_spec)

    def abort_trial(self) -> None:
        self.loop.abort_trial()

    def _keep_finished_trial(self, snap: Snapshot) -> None:
        """Keep each trial once, when it ends (called by the UI thread)."""
        status = snap.trial
        if status is None or not status.ended or status.started_s == self._recorded_trial_s:
            return
        self._recorded_trial_s = status.started_s
        preset = preset_name(snap.params)
        record = TrialRecord.of(status, operator=self._trial_operator,
                                input_spec=self.input_spec, robot=self.robot.name,
                                preset=preset, params=snap.params.to_dict())
        try:
            self.results.add(record)
        except OSError as exc:
            for console in self.consoles.values():
                console.trial_panel.note.content = f"**Result not kept:** {md(exc)}"
            return
        for cid, console in self.consoles.items():
            console.trial_panel.recorded(record)
            console.trial_panel.set_in_control(self.lease.is_holder(cid))

    def set_keep_out(self, volumes: tuple[KeepOutBox, ...]) -> None:
        """Replace the keep-out volumes: in the control loop first, then on screen."""
        with self._lock:
            self.loop.controller.set_keep_out(volumes)
            self.scene.show_keep_out(self.loop.controller.keep_out)
            for console in self.consoles.values():
                console.panel.show_keep_out(self.loop.controller.keep_out)

    def set_params(self, params: Params) -> None:
        self.params = params
        if self.gizmo_source is not None:
            self.gizmo_source.scale_m_per_mm = params.scale_m_per_mm
        self.loop.set_params(params)

    def move_gizmo(self, pose: pin.SE3) -> None:
        """Put the target gizmo somewhere, as if the operator had dragged it there."""
        g = self.scene.gizmo
        q = pin.Quaternion(pose.rotation)
        g.position = pose.translation
        g.wxyz = (q.w, q.x, q.y, q.z)
        if self.gizmo_source is not None:
            self.gizmo_source.set_target(pose)

    def _gizmo_moved(self, event: viser.TransformControlsEvent) -> None:
        if self.gizmo_source is None:
            return
        if event.client_id is not None and not self.lease.is_holder(event.client_id):
            # Only the operator in control drives the arm: put the gizmo back.
            self.ignored_gizmo_moves += 1
            self._dragging = False
            self.move_gizmo(self.gizmo_source.target)
            return
        self._dragging = event.phase != "end"
        g = self.scene.gizmo
        w, x, y, z = (float(v) for v in g.wxyz)
        rotation = pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()
        self.gizmo_source.set_target(pin.SE3(rotation, np.array(g.position, dtype=float)))

    # The UI thread ----------------------------------------------------------------------

    def _ui_loop(self) -> None:
        period = 1.0 / self.options.ui_rate_hz
        next_t = time.perf_counter()
        while not self._stop.is_set():
            with self._lock:
                snap = self.loop.snapshot()
                if snap is not None:
                    measured = snap.measured.position if snap.measured is not None else None
                    p = snap.params
                    # Red from a quarter of the way into the slow-down distance.
                    too_close_m = p.collision_stop_distance_m + 0.25 * (
                        p.collision_slow_distance_m - p.collision_stop_distance_m)
                    self.scene.draw(snap.tick, measured, p.lock_radius_m, self._dragging,
                                    too_close_m)
                    said = source_status(self.loop.source)  # escaped by the panel
                    link_said = self.loop.link.describe() if self.options.zenoh else ""
                    for console in self.consoles.values():
                        console.panel.input_status = said
                        console.panel.link_status = link_said
                        console.panel.draw(snap)
                        console.trial_panel.draw(snap.trial)
                    self.scene.draw_trial(snap.trial)
                    self._keep_finished_trial(snap)
                    if self._auto_trial and snap.tick.state is State.RUNNING:
                        self._auto_trial = False
                        self.start_trial(self.options.trial.operator
                                         if self.options.trial else "anonymous")
                    self.draw_count += 1
            next_t += period
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            else:
                next_t = time.perf_counter()

    def close(self) -> None:
        self._stop.set()
        self._ui_thread.join(timeout=2)
        self.loop.stop()
        self.server.stop()
        viser_guard.release(self.guard)


def write_report(app: ConsoleApp, path: Path) -> None:
    """What a benchmark driving this process from outside needs to know afterwards."""
    snap = app.loop.snapshot()
    path.write_text(json.dumps({
        "t0_perf": app.loop.t0_perf, "scheduling": app.loop.scheduling,
        "ticks": snap.stats.ticks if snap else 0,
        "last_tick_s": snap.tick.time_s if snap else 0.0,
        "tick_times_s": list(app.loop.tick_log),
        "late_tick_times_s": list(app.loop.late_log),
        "draws": app.draw_count,
    }))


def serve(robot: Robot, params: Params, input_spec: str, options: UiOptions,
          report: Path | None = None) -> int:
    app = ConsoleApp(robot, params, input_spec, options)
    print(f"console at {app.url} (robot {robot.name}, input {input_spec}); Ctrl-C stops",
          flush=True)
    if options.token is not None:
        print(f"access token: {options.token} (a tab must give it before it can control)",
              flush=True)
    if options.record is not None:
        print(f"recording to {options.record}", flush=True)
    try:
        while True:
            time.sleep(0.5)
            if app.loop.error is not None:
                print(f"error: the control loop stopped: {app.loop.error!r}")
                return 1
    except KeyboardInterrupt:
        pass
    finally:
        app.close()
        if report is not None:
            write_report(app, report)
    return 0
