"""The browser console: a viser server over a control loop in its own process.

The loop process (``console.runtime.loop_process``) runs the pipeline at its own rate; a
UI thread here reads the newest snapshot at 30 Hz and draws it, so neither drawing nor
viser's work can delay a tick. Operator actions, tuning (a whole new ``Params``), keep-out
volumes and the gizmo's pose go into the loop's inbox; everything a tab shows comes out in
the snapshot. A loop process that dies or stops publishing is shown in every tab, with a
restart that comes back locked.

Who may do what: viser's server is guarded (``console.web.viser_guard``: the console's own
origins only, messages rate-limited, no share tunnel), and ``allow`` is its gate: a tab
that has not given the token may send only its camera and its sign-in form
(``console.ui.sign_in``); each panel acts only for the tab in control, except the
emergency stop, which any signed-in tab may press.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import secrets
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pinocchio as pin
import viser

from console.camera.overlay import camera_overlay
from console.camera.relay import CameraRelay, RelayConfig
from console.camera.server import TabCamera, page_url_base
from console.foxglove_live import FoxgloveLive, LiveFrame, live_frame
from console.inputs.leap_service import DEFAULT_URL as LEAP_URL
from console.inputs.web_input import DEFAULT_PORT as WEB_PORT
from console.links.zenoh_link import ZenohOptions
from console.params import Params
from console.pipeline.collision import KeepOutBox
from console.pipeline.controller import Command, ResumePoint
from console.pipeline.trial import TrialSpec
from console.recording.trial_results import TrialResults
from console.robots.config import Robot, available_robots, load_robot
from console.runner import LoopSpec, RunOptions, TrialOptions
from console.runtime import inbox
from console.runtime.control_lease import TAKEOVER_AFTER_S, ControlLease, HandOver
from console.runtime.loop import LoopReport, Snapshot
from console.runtime.loop_process import LoopProcess, LoopProcessError
from console.runtime.priority import LOOP_NICE
from console.runtime.trials import TrialKeeper, operator_name
from console.ui.alerts import set_content
from console.ui.gizmo_drive import GizmoDrive, put
from console.ui.panel import ControlPanel, input_choices
from console.ui.scene import ConsoleScene, light_scene, operator_view
from console.ui.sign_in import SignIn
from console.ui.tabs import (
    ClientConsole,
    add_control_folder,
    send_watch_script,
    show_control,
    show_loop_down,
    shown_stamp,
    web_key_in_control,
)
from console.ui.trial_panel import TrialPanel
from console.web import viser_guard
from console.web.escape import md
from console.web.origin import OriginPolicy
from console.web.ports import CAMERA_PORT, ensure_port_free
from console.web.tls import TlsFiles
from console.web.token import check_token
from console.web.watch_socket import DEFAULT_PORT as WATCH_PORT
from console.web.watch_socket import SOCKET_PATH as WATCH_PATH

log = logging.getLogger("console.ui")
UI_RATE_HZ = 30.0
CAMERA_POLL_S = 0.005  # between draws, how often the UI looks for a new camera frame
UI_ERRORS_LOGGED = 5  # a drawing failure repeating at 30 Hz is logged this often, then counted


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
    camera_port: int = CAMERA_PORT  # the camera's frames to each tab's panel
    token: str | None = None  # required to control; None on loopback: no sign-in
    takeover_after_s: float = TAKEOVER_AFTER_S
    zenoh: ZenohOptions | None = None  # the arm over Zenoh; None: the embedded simulated arm
    allow_origins: tuple[str, ...] = ()  # more names the console is reached by
    foxglove_port: int | None = None  # serve the run to Foxglove on loopback here
    sim: str = "servo"  # the embedded arm: the servo model or MuJoCo
    camera: bool = True  # with MuJoCo: render the vehicle's camera
    loop_nice: int = LOOP_NICE  # the loop process's nice value, when allowed
    web_tls: TlsFiles | None = None  # the console and its web pages over HTTPS
    # The loop's watch socket: each tab reports what it shows and may stop the arm there.
    watch_port: int = WATCH_PORT

    def __post_init__(self) -> None:
        check_token(self.token, "the access token")


@dataclass(frozen=True)
class ConsoleSession:
    """What one robot and one input make: the loop process driving the arm, the scene
    drawn for it, its trials and (with the gizmo input) the gizmo. Built whole by
    ``ConsoleApp._build`` and replaced whole on a switch or a restart, so a reader never
    meets one robot's scene over another's loop."""

    robot: Robot
    input_spec: str
    loop: LoopProcess
    scene: ConsoleScene
    trials: TrialKeeper
    trial_spec: TrialSpec | None  # the buoy trial this robot offers
    gizmo: GizmoDrive | None  # the gizmo, when it is the input
    web_page: str | None  # the webcam or gamepad page's address, if any


class ConsoleApp:
    session: ConsoleSession

    def __init__(self, robot: Robot, params: Params, input_spec: str, options: UiOptions) -> None:
        if options.web_tls is not None:
            options.web_tls.context()  # files that do not load: said before anything starts
        ensure_port_free(options.host, options.port)
        if options.foxglove_port is not None:
            ensure_port_free("127.0.0.1", options.foxglove_port)
        self.options = options
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self.params = params
        self.draw_count = 0
        self._record_path: Path | None = options.record
        self.results = TrialResults(options.sessions)
        self._trial_override: TrialSpec | None = options.trial.spec if options.trial else None
        self._auto_trial = options.trial
        self.lease = ControlLease(options.takeover_after_s)
        self.consoles: dict[int, ClientConsole] = {}
        self._t0 = time.monotonic()  # the control lease's clock: the UI's, across loops
        self.loop_down: str | None = None  # why the control loop is not running
        self.loop_report: LoopReport | None = None  # the last loop's, once it stopped
        self.loop_restarts = 0
        self.drawn_tick_s = -1.0  # the loop time of the newest snapshot drawn
        self.ui_errors = 0  # drawing failures the UI thread caught and went on from
        self.camera_sent_ages_ms: list[float] = []  # closed tabs' (bench camera reads them)
        self._countdown_at = 0.0  # when the take-over countdown is next redrawn
        self._camera_seq = -1  # the newest camera frame every tab has been sent
        self._camera_down_said = False
        self._page_said: str | None = None  # the web page last told on the console's log
        # Each signed-in tab's key to the camera's socket (while the tab is open).
        self._camera_streams: dict[int, TabCamera] = {}
        # The camera's socket, in a process of its own (console.camera.relay): started
        # now, so that it loads while the loop does; it serves once the loop runs.
        self.camera_socket: CameraRelay | None = None
        self.foxglove: FoxgloveLive | None = None  # the run served to Foxglove, if asked
        # Whatever fails on the way, what was started before it is stopped (last first).
        with contextlib.ExitStack() as started:
            if self._camera_may_come():
                self.camera_socket = CameraRelay(RelayConfig(
                    options.host, options.camera_port, options.port, options.allow_origins,
                    options.web_tls))
                started.callback(self.camera_socket.close)
            # The loop first: an input that cannot start is one error, before any server.
            loop = self._start_loop(robot, input_spec)
            started.callback(loop.stop)
            self.guard = viser_guard.protect(
                options.host, options.port, options.allow_origins,
                options.web_tls.context() if options.web_tls is not None else None)
            started.callback(viser_guard.release, self.guard)
            self.server = viser.ViserServer(host=options.host, port=options.port,
                                            label="Gesture teleoperation console")
            started.callback(self.server.stop)
            if self.server.get_port() != options.port:
                raise RuntimeError(f"viser took port {self.server.get_port()} instead of "
                                   f"{options.port}")
            scheme = "https" if options.web_tls is not None else "http"
            self.url = f"{scheme}://{options.host}:{options.port}"
            # The console never publishes itself (the guard refuses the request as well).
            self.server.gui.configure_theme(show_share_button=False)
            self.server.scene.set_up_direction("+z")
            light_scene(self.server)
            self.sign_in = SignIn(options.token, self.guard.address_of, self._signed_in,
                                  self._lock)
            if self.camera_socket is not None:
                ensure_port_free(options.host, options.camera_port, "--camera-port")
                self.camera_socket.serve()
            self._build(robot, input_spec, loop)
            if options.foxglove_port is not None:
                self.foxglove = FoxgloveLive(self.robot, self._foxglove_frame,
                                             options.foxglove_port,
                                             allow_origins=options.allow_origins)
            started.pop_all()  # all running: close() stops them from here on
        self.guard.attach(self.server, self)
        self.server.on_client_connect(self.sign_in.connected)
        self.server.on_client_disconnect(self._client_disconnected)
        self._ui_thread = threading.Thread(target=self._ui_loop, name="ui", daemon=True)
        self._ui_thread.start()

    def _camera_may_come(self) -> bool:
        """A camera's frames may come: MuJoCo's, or a camera's on the Zenoh link."""
        if self.options.zenoh is not None:
            return bool(self.options.zenoh.camera_key)
        return self.options.sim == "mujoco" and self.options.camera

    # Building and switching -----------------------------------------------------------

    def _start_loop(self, robot: Robot, input_spec: str,
                    keep_out: tuple[KeepOutBox, ...] | None = None,
                    resume: ResumePoint | None = None,
                    gizmo_target: pin.SE3 | None = None) -> LoopProcess:
        """A loop process for this robot and input; LoopProcessError (with the reason) when
        it cannot start. Nothing on screen changes here."""
        trial = self._trial_override or robot.settings.trial
        run = RunOptions(input_spec=input_spec, auto_start=self.options.auto_start,
                         rate_hz=self.options.rate_hz, record=self._record_path,
                         zenoh=self.options.zenoh, sim=self.options.sim,
                         camera=self.options.camera, loop_nice=self.options.loop_nice,
                         leap_url=self.options.leap_url,
                         web_host=self.options.host, web_port=self.options.web_port,
                         allow_origins=self.options.allow_origins,
                         web_tls=self.options.web_tls, watch_port=self.options.watch_port,
                         console_port=self.options.port)
        # A web page drives the arm only with the key of the tab in control (none yet).
        loop = LoopProcess(LoopSpec(
            robot.settings, self.params, run,
            trial=trial if input_spec == "demo" else None, keep_out=keep_out, resume=resume,
            gizmo_target=inbox.GizmoTarget.of(gizmo_target.rotation, gizmo_target.translation)
            if input_spec == "gizmo" and gizmo_target is not None else None),
            camera=self.camera_socket.channel if self.camera_socket is not None else None)
        self._record_path = None  # a recording covers the robot and input it started with
        return loop

    def _build(self, robot: Robot, input_spec: str, loop: LoopProcess,
               gizmo_target: pin.SE3 | None = None) -> None:
        """A session over a loop that runs: the scene, then every signed-in tab's panels."""
        if self.camera_socket is not None:
            self.camera_socket.set_robot(robot.settings)
        if self.foxglove is not None and self.foxglove.robot is not robot:
            self.foxglove.set_robot(robot)
        trial_spec = self._trial_override or robot.settings.trial
        self._trial_override = None  # a command-line trial is for the robot it started with
        first = loop.snapshot()
        assert first is not None
        self.keep_out = first.keep_out
        if first.web_page is not None and first.web_page != self._page_said:
            print(f"{input_spec} page: {first.web_page} (open it from the link under Control "
                  "in the tab in control: that link carries the browser's key)", flush=True)
        self._page_said = first.web_page
        position, look_at = operator_view(robot)
        self.server.initial_camera.position = position
        self.server.initial_camera.look_at = look_at
        for console in self.consoles.values():  # after a switch: each open tab reframed
            # (position first: viser moves the look-at point along with the position)
            console.client.camera.position = position
            console.client.camera.look_at = look_at
        scene = ConsoleScene(self.server, robot, gizmo_is_input=input_spec == "gizmo")
        scene.show_buoys(trial_spec)
        scene.show_keep_out(self.keep_out)
        gizmo = GizmoDrive(scene.gizmo, gizmo_target or robot.initial_pose, loop.post,
                           self.lease.is_holder) if input_spec == "gizmo" else None
        if gizmo is not None and gizmo_target is not None:
            gizmo.move(gizmo_target)  # on screen where the operator left it
        auto = self._auto_trial
        self._auto_trial = None  # the command line's trial runs once
        trials = TrialKeeper(loop, robot.name, input_spec, self.results,
                             auto_start=auto.spec if auto and trial_spec else None,
                             operator=operator_name(auto.operator) if auto else "anonymous")
        self.session = ConsoleSession(robot, input_spec, loop, scene, trials, trial_spec,
                                      gizmo, first.web_page)  # the scene takes snapshots now
        self.loop_down = None
        self._route_web_input()
        for cid in list(self.consoles):  # after a switch: each signed-in tab's panel anew
            self._open_console(self.consoles[cid].client)

    # The session's parts, read-only (replaced only as a whole session).
    @property
    def robot(self) -> Robot:
        return self.session.robot

    @property
    def input_spec(self) -> str:
        return self.session.input_spec

    @property
    def loop(self) -> LoopProcess:
        return self.session.loop

    @property
    def scene(self) -> ConsoleScene:
        return self.session.scene

    @property
    def trials(self) -> TrialKeeper:
        return self.session.trials

    @property
    def trial_spec(self) -> TrialSpec | None:
        return self.session.trial_spec

    @property
    def gizmo(self) -> GizmoDrive | None:
        return self.session.gizmo

    @property
    def web_page(self) -> str | None:
        return self.session.web_page

    def _rebuild(self, robot: Robot, input_spec: str, loop: LoopProcess,
                 gizmo_target: pin.SE3 | None = None) -> None:
        self.server.scene.reset()  # everything in the scene is this robot's
        for console in self.consoles.values():
            console.client.gui.reset()
        self._build(robot, input_spec, loop, gizmo_target)

    def _stop_loop(self) -> None:
        snap = self.loop.snapshot()
        report = self.loop.stop()
        self.loop_report = report or self.loop_report
        if snap is not None and snap.recording is not None:
            print(f"recording {snap.recording} ended", flush=True)

    def _tell_everyone(self, title: str, text: str) -> None:
        for console in self.consoles.values():
            console.client.add_notification(title, text, color="red", auto_close_seconds=10.0)

    def switch(self, robot_name: str, input_spec: str) -> None:
        """Reload with another robot or input (the arm holds while the scene is rebuilt).
        One that cannot start is said, and the console goes on with what it had (locked,
        from where the arm is)."""
        with self._lock:
            robot = self.robot if robot_name == self.robot.name else load_robot(robot_name)
            last = self.loop.snapshot()
            self._stop_loop()  # never two loops driving one arm
            gizmo = None
            try:
                loop = self._start_loop(robot, input_spec)
            except LoopProcessError as exc:
                log.error("switch to %s / %s failed: %s", robot_name, input_spec, exc)
                self._tell_everyone("Switch failed", f"{robot_name}, {input_spec}: {exc}. "
                                    "Back to what was running, locked.")
                robot, input_spec, gizmo = self.robot, self.input_spec, self.gizmo_target
                try:
                    loop = self._start_loop(
                        robot, input_spec, keep_out=last.keep_out if last else None,
                        resume=last.resume if last else None, gizmo_target=gizmo)
                except LoopProcessError as again:
                    self._loop_failed(f"the control loop could not start again: {again}")
                    return
            self._rebuild(robot, input_spec, loop, gizmo)

    def restart_loop(self, cid: int | None = None) -> None:
        """After the loop process failed: a new one, going on from the last snapshot's arm
        (locked, if it had been started), with the same volumes and tuning."""
        with self._lock:
            if self.loop_down is None:
                return
            if cid is not None and self.lease.holder not in (None, cid):
                if cid in self.consoles:
                    self.consoles[cid].note.content = ("**Cannot restart:** another tab is "
                                                       "in control")
                return
            last = self.loop.snapshot()
            self.loop.kill()
            try:
                loop = self._start_loop(
                    self.robot, self.input_spec,
                    keep_out=last.keep_out if last is not None else None,
                    resume=last.resume if last is not None else None,
                    gizmo_target=self.gizmo_target)
            except LoopProcessError as exc:
                self._loop_failed(f"the restart failed: {exc}")
                return
            self.loop_restarts += 1
            self._rebuild(self.robot, self.input_spec, loop, self.gizmo_target)
            log.warning("control loop restarted (%d)", self.loop_restarts)

    def _loop_failed(self, reason: str) -> None:
        self.loop_down = reason
        log.error("%s", reason)
        for console in self.consoles.values():
            show_loop_down(console, self.loop_down)

    def _watch_loop(self) -> None:
        """Called by the UI thread: a loop that exited or stopped publishing is down. A
        stuck one is killed, so that nothing more reaches the arm from it."""
        if self.loop_down is not None:
            return
        reason = self.loop.down()
        if reason is None:
            return
        self.loop_down = reason
        self.loop.kill()
        log.error("control loop down: %s", reason)
        print(f"error: {reason}; the arm holds (restart from the console)", flush=True)
        for console in self.consoles.values():
            show_loop_down(console, self.loop_down)
            console.client.add_notification("Control loop down", reason, color="red",
                                            auto_close_seconds=None)

    # Tabs: sign-in (``sign_in.SignIn``), one in control ------------------------------

    def allow(self, client_id: int, message: Any) -> bool:
        """The gate viser's guard asks about every message (on viser's event loop)."""
        return self.sign_in.allow(client_id, message)

    def _signed_in(self, client: viser.ClientHandle) -> None:
        browser = self.guard.browser_of(client.client_id)
        handover = self.lease.connect(client.client_id, self._now(), browser)
        self._open_console(client, browser)
        if handover is not None:
            self._handed_over(handover)
        self._show_control()

    def _client_disconnected(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.sign_in.disconnected(client.client_id)
            gone = self.consoles.pop(client.client_id, None)
            stream = self._camera_streams.pop(client.client_id, None)
            if stream is not None and self.camera_socket is not None:
                self.camera_socket.drop(stream)
            if gone is not None:
                self.camera_sent_ages_ms += gone.panel.camera_view.sent_ages_ms[-1000:]
                del self.camera_sent_ages_ms[:-5000]
                if self.lease.is_holder(client.client_id):
                    # The operator can no longer see the arm or stop it: hold.
                    self.command(Command.HOLD)
                handover = self.lease.disconnect(client.client_id, self._now())
                if handover is not None:  # to the same operator's newer tab
                    self._handed_over(handover)
                self._show_control()

    def _open_console(self, client: viser.ClientHandle, browser: str | None = None) -> None:
        cid = client.client_id
        gui = client.gui
        # The web page's key: the browser's own (the same after a reload), else the tab's.
        if cid in self.consoles:
            key = self.consoles[cid].web_key
        elif browser is not None and self.guard.browsers is not None:
            key = self.guard.browsers.web_key(browser)
        else:
            key = secrets.token_hex(8)
        page_host = self.guard.host_of(cid)
        stream = self._camera_streams.get(cid)
        if stream is None and self.camera_socket is not None:
            stream = self._camera_streams[cid] = self.camera_socket.stream_for(page_host)
        first = cid not in self.consoles
        watch_key = secrets.token_urlsafe(18) if first else self.consoles[cid].watch_key
        # The stamp of the snapshot this tab shows, which its page reports to the loop's
        # watch (drawn with every snapshot, below the rest of the panel's updates).
        shown = gui.add_html("")
        control = add_control_folder(gui)
        control.take.on_click(lambda _e: self.take_control(cid))
        control.release.on_click(lambda _e: self.release_control(cid))
        control.restart.on_click(lambda _e: self.restart_loop(cid))

        def in_control() -> bool:
            return self.lease.is_holder(cid)

        panel = ControlPanel(
            gui, self, may_act=in_control, robots=available_robots(), robot=self.robot.name,
            inputs=input_choices(self.input_spec), input_spec=self.input_spec,
            joint_names=self.robot.joint_names,
            settings_dir=self.options.sessions / "settings",
            settings_name=self.options.settings_name,
            set_camera_background=client.scene.set_background_image,
            camera_overlay=camera_overlay(self.robot), camera_stream=stream,
            auto_start=self.options.auto_start)
        trial_panel = TrialPanel(gui, self.results, self, may_act=in_control,
                                 available=self.trial_spec is not None,
                                 order=panel.trial_order)
        self.consoles[cid] = ClientConsole(client, panel, trial_panel, control, key,
                                           page_host, watch_key=watch_key, shown=shown)
        if first:  # the page's watch, once the loop knows its key
            self._tell_viewers()
            send_watch_script(client, self._watch_url(page_host), watch_key)
        show_loop_down(self.consoles[cid], self.loop_down)
        self._show_control()

    def _watch_url(self, page_host: str | None) -> str:
        """The loop's watch socket, as a tab that reached the console by ``page_host``
        reaches it."""
        o = self.options
        policy = OriginPolicy.for_server(o.host, o.watch_port, o.allow_origins)
        scheme = "wss" if o.web_tls is not None else "ws"
        return f"{page_url_base(policy, scheme, o.host, o.watch_port, page_host)}{WATCH_PATH}"

    def take_control(self, cid: int) -> None:
        with self._lock:
            now = self._now()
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
            handover = self.lease.release(cid, self._now())
            if handover is not None:
                self.command(Command.HOLD)
                self._handed_over(handover)
            self._show_control()

    def _handed_over(self, handover: HandOver) -> None:
        """Tell everyone, record it, and point the webcam stream and the watch at the new
        holder."""
        text = handover.describe()
        print(f"[{handover.time_s:7.2f} s] {text}", flush=True)  # the console's own log
        for console in self.consoles.values():
            console.client.add_notification("Control", text, auto_close_seconds=6.0)
        self.loop.post(inbox.RecordEvent("control", {
            "before": handover.before, "after": handover.after, "cause": handover.cause},
            self.loop.elapsed_s()))
        self._route_web_input()
        self._tell_viewers()

    def _now(self) -> float:
        return time.monotonic() - self._t0

    def _route_web_input(self) -> None:
        if self.web_page is not None:
            # Only the page opened from the tab in control drives the arm; nobody's: none.
            self.loop.post(inbox.WebKey(web_key_in_control(self.consoles, self.lease.holder),
                                        tuple(c.web_key for c in self.consoles.values())))

    def _show_control(self) -> None:
        show_control(self.consoles, self.lease, self._now(), self.web_page, self.input_spec)
        self._route_web_input()
        self._tell_viewers()

    def _tell_viewers(self) -> None:
        """The loop's watch: every signed-in tab's key, and the tab in control's."""
        holder = self.consoles.get(self.lease.holder) if self.lease.holder is not None \
            else None
        self.loop.post(inbox.Viewers(tuple(c.watch_key for c in self.consoles.values()),
                                     holder.watch_key if holder is not None else None))

    # Entry points from the GUI (viser's threads) -----------------------------------------

    def command(self, cmd: Command) -> None:
        self.loop.post(inbox.SendCommand(cmd))

    def emergency_stop(self) -> None:
        """From any signed-in tab, on viser's event loop: straight into the loop's inbox."""
        self.loop.post(inbox.SendCommand(Command.ESTOP))

    def start_trial(self, operator: str) -> None:
        if self.trial_spec is not None:
            self.trials.start(self.trial_spec, operator)

    def abort_trial(self) -> None:
        self.loop.post(inbox.AbortTrial())

    def _keep_finished_trial(self, snap: Snapshot) -> None:
        """Start the command line's trial once the arm runs; keep each trial once, when it
        ends (called by the UI thread)."""
        try:
            record = self.trials.observe(snap)
        except OSError as exc:
            for console in self.consoles.values():
                console.trial_panel.note.content = f"**Result not kept:** {md(exc)}"
            return
        if record is None:
            return
        for cid, console in self.consoles.items():
            console.trial_panel.recorded(record)
            console.trial_panel.set_in_control(self.lease.is_holder(cid))

    def set_keep_out(self, volumes: tuple[KeepOutBox, ...]) -> None:
        """Replace the keep-out volumes: to the control loop, then on screen."""
        with self._lock:
            volumes = tuple(volumes)
            if self.loop.post(inbox.SetKeepOut(volumes)) is not None:
                return
            self.keep_out = volumes
            self.scene.show_keep_out(volumes)
            for console in self.consoles.values():
                console.panel.show_keep_out(volumes)

    def set_params(self, params: Params) -> None:
        if self.loop.post(inbox.SetParams(params)) is None:
            self.params = params

    @property
    def gizmo_target(self) -> pin.SE3 | None:
        """Where the gizmo input asks the tool to go (None with another input)."""
        return self.gizmo.target if self.gizmo is not None else None

    @property
    def ignored_gizmo_moves(self) -> int:
        return self.gizmo.ignored_moves if self.gizmo is not None else 0

    def move_gizmo(self, pose: pin.SE3) -> None:
        """Put the target gizmo somewhere, as if the operator had dragged it there."""
        if self.gizmo is not None:
            self.gizmo.move(pose)
        else:
            put(self.scene.gizmo, pose)

    # The UI thread ----------------------------------------------------------------------

    def _ui_loop(self) -> None:
        period = 1.0 / self.options.ui_rate_hz
        next_t = time.perf_counter()
        while not self._stop.is_set():
            try:
                with self._lock:
                    self._watch_loop()
                    self._draw()
                    now = self._now()
                    if self.lease.takeover_in(now) is not None and now >= self._countdown_at:
                        self._countdown_at = now + 0.25
                        self._show_control()  # the take-over countdown, and its button
            except Exception as exc:  # a drawing bug must not leave a dead page
                self.ui_errors += 1
                if self.ui_errors <= UI_ERRORS_LOGGED:
                    log.exception("the UI thread failed drawing (it goes on): %s", exc)
            next_t += period
            delay = next_t - time.perf_counter()
            if delay <= 0:
                next_t = time.perf_counter()
            while delay > 0:
                # Between draws a new camera frame goes out at once, not up to a draw
                # (33 ms) later: the pilot works from it.
                time.sleep(min(delay, CAMERA_POLL_S))
                self._draw_new_camera_frame()
                delay = next_t - time.perf_counter()

    def _camera_checked(self, snap: Snapshot | None) -> Snapshot | None:
        """The snapshot, with no camera frame (and why) when the relay that sends the
        frames to the tabs is gone: a tab never shows a frozen frame as live."""
        if snap is None or self.camera_socket is None:
            return snap
        reason = self.camera_socket.down()
        if reason is None:
            return snap
        if not self._camera_down_said:
            self._camera_down_said = True
            log.error("%s: no camera in the tabs", reason)
        return dataclasses.replace(snap, camera=None, camera_status=reason)

    def _draw_new_camera_frame(self) -> None:
        try:
            with self._lock:
                snap = self._camera_checked(self.loop.snapshot())
                if snap is None or snap.camera is None or snap.camera.seq == self._camera_seq:
                    return
                for console in self.consoles.values():
                    console.panel.camera_view.draw(snap.camera, snap.camera_status, snap.tick)
                self._camera_seq = snap.camera.seq
        except Exception as exc:  # as for a draw: counted, logged, the UI thread goes on
            self.ui_errors += 1
            if self.ui_errors <= UI_ERRORS_LOGGED:
                log.exception("the UI thread failed drawing the camera: %s", exc)

    def _draw(self) -> None:
        """Draw the newest snapshot in the scene and every tab's panels."""
        snap = self._camera_checked(self.loop.snapshot())
        if snap is None:
            return
        measured = snap.measured.position if snap.measured is not None else None
        p = snap.params
        # Red from a quarter of the way into the slow-down distance.
        too_close_m = p.collision_stop_distance_m + 0.25 * (
            p.collision_slow_distance_m - p.collision_stop_distance_m)
        dragging = self.gizmo is not None and self.gizmo.dragging
        self.scene.draw(snap.tick, measured, p.lock_radius_m, dragging, too_close_m)
        link_said = snap.link_status if self.options.zenoh or self.options.sim != "servo" \
            else ""
        stamp = shown_stamp(snap)
        for console in self.consoles.values():
            console.panel.input_status = snap.input_status  # escaped by the panel
            console.panel.link_status = link_said
            console.panel.draw(snap)
            console.trial_panel.draw(snap.trial)
            set_content(console.shown, stamp)  # after the rest: what the tab now shows
        self.loop.drawn()
        self._camera_seq = snap.camera.seq if snap.camera is not None else -1
        self.scene.draw_trial(snap.trial)
        if self.loop_down is None:
            self._keep_finished_trial(snap)
        self.draw_count += 1
        self.drawn_tick_s = snap.tick.time_s

    def _foxglove_frame(self) -> LiveFrame | None:
        with self._lock:  # the loop handle changes on a switch or a restart
            loop = self.loop
        return live_frame(loop.snapshot())

    def close(self) -> None:
        self._stop.set()
        if self.foxglove is not None:
            self.foxglove.close()
        self._ui_thread.join(timeout=2)
        with self._lock:
            self._stop_loop()
        self.server.stop()
        if self.camera_socket is not None:
            self.camera_socket.close()
        viser_guard.release(self.guard)
