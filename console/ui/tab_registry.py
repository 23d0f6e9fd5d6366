"""The signed-in tabs: each one's panels and keys, the control lease, and what each is told.

One tab at a time is in control (``runtime.control_lease``); this registry keeps every
signed-in tab's ``ClientConsole``, hands control over, and tells the control loop what the
tabs mean for the arm: which web page's key may drive it (``inbox.WebKey``) and which tabs
watch it (``inbox.Viewers``). It holds no session of its own: ``use`` gives it the one in
force, and a switch or a restart calls ``use`` again. Everything here runs under the
console's lock (the caller's).
"""

from __future__ import annotations

import secrets
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import viser

from console.camera.overlay import camera_overlay
from console.camera.relay import CameraRelay
from console.camera.server import TabCamera, page_url_base
from console.pipeline.controller import Command
from console.recording.trial_results import TrialRecord, TrialResults
from console.robots.config import available_robots
from console.runtime import inbox
from console.runtime.control_lease import ControlLease, HandOver
from console.ui.actions import ConsoleActions
from console.ui.panel import ControlPanel, input_choices
from console.ui.scene import operator_view
from console.ui.session import ConsoleSession
from console.ui.tabs import (
    ClientConsole,
    add_control_folder,
    send_watch_script,
    show_control,
    show_loop_down,
    web_key_in_control,
)
from console.ui.trial_panel import TrialPanel
from console.web.origin import OriginPolicy
from console.web.viser_guard import ServerGuard
from console.web.watch_socket import SOCKET_PATH as WATCH_PATH

COUNTDOWN_REDRAW_S = 0.25  # how often the take-over countdown is redrawn


@dataclass(frozen=True)
class TabSettings:
    """What every tab's panels are built with."""

    sessions: Path  # the trials' results and the panel's saved settings live here
    settings_name: str
    auto_start: bool
    host: str  # the console's, and so its watch socket's
    watch_port: int
    allow_origins: tuple[str, ...]
    tls: bool  # the pages are served over HTTPS (the watch over wss)


class TabRegistry:
    def __init__(self, settings: TabSettings, lease: ControlLease, guard: ServerGuard,
                 camera: CameraRelay | None, results: TrialResults,
                 actions: ConsoleActions, restart: Callable[[int], None], lock: Any) -> None:
        self.settings = settings
        self._lock = lock  # the console's: a button's click comes on viser's thread
        self.lease = lease
        self._guard = guard
        self._camera = camera
        self._results = results
        self._actions = actions
        self._restart = restart  # the Restart button (shown while the loop is down)
        self.consoles: dict[int, ClientConsole] = {}
        self._camera_streams: dict[int, TabCamera] = {}  # each open tab's key to the camera
        self.camera_sent_ages_ms: list[float] = []  # closed tabs' (bench camera reads them)
        self._t0 = time.monotonic()  # the lease's clock: the console's, across loops
        self._countdown_at = 0.0
        self._session: ConsoleSession | None = None
        self._loop_down: str | None = None

    def __iter__(self) -> Iterator[ClientConsole]:
        return iter(list(self.consoles.values()))

    @property
    def session(self) -> ConsoleSession:
        assert self._session is not None, "no session yet"
        return self._session

    def now(self) -> float:
        return time.monotonic() - self._t0

    # Sessions ---------------------------------------------------------------------------

    def use(self, session: ConsoleSession, rebuilt: bool) -> None:
        """Show ``session`` in every tab: reframed, and (after a switch or a restart, when
        the scene and the panels were reset) each tab's panels built anew."""
        self._session = session
        self._loop_down = None
        position, look_at = operator_view(session.robot)
        for console in self:  # position first: viser moves the look-at point with it
            console.client.camera.position = position
            console.client.camera.look_at = look_at
        self.route_web_input()
        if rebuilt:
            for console in self:
                console.client.gui.reset()
                self._open(console.client)

    def show_loop_down(self, reason: str, alert: bool) -> None:
        """The control loop is down, for ``reason``: in every tab, and with ``alert`` a
        notification that stays."""
        self._loop_down = reason
        for console in self:
            show_loop_down(console, reason)
            if alert:
                console.client.add_notification("Control loop down", reason, color="red",
                                                auto_close_seconds=None)

    def tell_everyone(self, title: str, text: str) -> None:
        for console in self:
            console.client.add_notification(title, text, color="red", auto_close_seconds=10.0)

    def note(self, cid: int, text: str) -> None:
        """Tell one tab why what it asked was not done."""
        if cid in self.consoles:
            self.consoles[cid].note.content = text

    # Tabs coming and going ------------------------------------------------------------

    def signed_in(self, client: viser.ClientHandle) -> None:
        browser = self._guard.browser_of(client.client_id)
        handover = self.lease.connect(client.client_id, self.now(), browser)
        self._open(client, browser)
        if handover is not None:
            self._handed_over(handover)
        self.show_control()

    def disconnected(self, client_id: int) -> None:
        gone = self.consoles.pop(client_id, None)
        stream = self._camera_streams.pop(client_id, None)
        if stream is not None and self._camera is not None:
            self._camera.drop(stream)
        if gone is None:
            return
        self.camera_sent_ages_ms += gone.panel.camera_view.sent_ages_ms[-1000:]
        del self.camera_sent_ages_ms[:-5000]
        if self.lease.is_holder(client_id):
            # The operator can no longer see the arm or stop it: hold.
            self._command(Command.HOLD)
        handover = self.lease.disconnect(client_id, self.now())
        if handover is not None:  # to the same operator's newer tab
            self._handed_over(handover)
        self.show_control()

    def _open(self, client: viser.ClientHandle, browser: str | None = None) -> None:
        """The tab's panels, for the session in force."""
        s, session = self.settings, self.session
        cid = client.client_id
        gui = client.gui
        # The web page's key: the browser's own (the same after a reload), else the tab's.
        if cid in self.consoles:
            key = self.consoles[cid].web_key
        elif browser is not None and self._guard.browsers is not None:
            key = self._guard.browsers.web_key(browser)
        else:
            key = secrets.token_hex(8)
        page_host = self._guard.host_of(cid)
        stream = self._camera_streams.get(cid)
        if stream is None and self._camera is not None:
            stream = self._camera_streams[cid] = self._camera.stream_for(page_host)
        first = cid not in self.consoles
        watch_key = secrets.token_urlsafe(18) if first else self.consoles[cid].watch_key
        # The stamp of the snapshot this tab shows, which its page reports to the loop's
        # watch (drawn with every snapshot, below the rest of the panel's updates).
        shown = gui.add_html("")
        control = add_control_folder(gui)
        control.take.on_click(lambda _e: self._locked(self.take_control, cid))
        control.release.on_click(lambda _e: self._locked(self.release_control, cid))
        control.restart.on_click(lambda _e: self._restart(cid))

        def in_control() -> bool:
            return self.lease.is_holder(cid)

        robot = session.robot
        panel = ControlPanel(
            gui, self._actions, may_act=in_control, robots=available_robots(),
            robot=robot.name, robot_note=robot.follows(),
            inputs=input_choices(session.input_spec),
            input_spec=session.input_spec, joint_names=robot.joint_names,
            settings_dir=s.sessions / "settings", settings_name=s.settings_name,
            set_camera_background=client.scene.set_background_image,
            camera_overlay=camera_overlay(robot), camera_stream=stream,
            auto_start=s.auto_start)
        trial_panel = TrialPanel(gui, self._results, self._actions, may_act=in_control,
                                 available=session.trial_spec is not None,
                                 order=panel.trial_order)
        self.consoles[cid] = ClientConsole(client, panel, trial_panel, control, key,
                                           page_host, watch_key=watch_key, shown=shown)
        if first:  # the page's watch, once the loop knows its key
            self.tell_viewers()
            send_watch_script(client, self._watch_url(page_host), watch_key)
        show_loop_down(self.consoles[cid], self._loop_down)
        self.show_control()

    def _watch_url(self, page_host: str | None) -> str:
        """The loop's watch socket, as a tab that reached the console by ``page_host``
        reaches it."""
        s = self.settings
        policy = OriginPolicy.for_server(s.host, s.watch_port, s.allow_origins)
        base = page_url_base(policy, "wss" if s.tls else "ws", s.host, s.watch_port,
                             page_host)
        return f"{base}{WATCH_PATH}"

    # Control ----------------------------------------------------------------------------

    def _locked(self, act: Callable[[int], None], cid: int) -> None:
        with self._lock:
            act(cid)

    def take_control(self, cid: int) -> None:
        now = self.now()
        reason = self.lease.why_not(cid, now)
        if reason is not None:
            self.note(cid, f"**Cannot take control:** {reason}")
            return
        handover = self.lease.take(cid, now)
        if handover is not None:
            # A new operator's hand is somewhere else: lock until it finds the sphere.
            self._command(Command.LOCK)
            self._handed_over(handover)
        self.show_control()

    def release_control(self, cid: int) -> None:
        handover = self.lease.release(cid, self.now())
        if handover is not None:
            self._command(Command.HOLD)
            self._handed_over(handover)
        self.show_control()

    def _handed_over(self, handover: HandOver) -> None:
        """Tell everyone, record it, and point the webcam stream and the watch at the new
        holder."""
        text = handover.describe()
        print(f"[{handover.time_s:7.2f} s] {text}", flush=True)  # the console's own log
        for console in self:
            console.client.add_notification("Control", text, auto_close_seconds=6.0)
        loop = self.session.loop
        loop.post(inbox.RecordEvent("control", {
            "before": handover.before, "after": handover.after, "cause": handover.cause},
            loop.elapsed_s()))
        self.route_web_input()
        self.tell_viewers()

    def _command(self, cmd: Command) -> None:
        self.session.loop.post(inbox.SendCommand(cmd))

    def route_web_input(self) -> None:
        if self.session.web_page is not None:
            # Only the page opened from the tab in control drives the arm; nobody's: none.
            self.session.loop.post(inbox.WebKey(
                web_key_in_control(self.consoles, self.lease.holder),
                tuple(c.web_key for c in self.consoles.values())))

    def show_control(self) -> None:
        show_control(self.consoles, self.lease, self.now(), self.session.web_page,
                     self.session.input_spec)
        self.route_web_input()
        self.tell_viewers()

    def show_countdown(self) -> None:
        """While a take-over waits, its countdown and its button (a few times a second)."""
        now = self.now()
        if self.lease.takeover_in(now) is not None and now >= self._countdown_at:
            self._countdown_at = now + COUNTDOWN_REDRAW_S
            self.show_control()

    def tell_viewers(self) -> None:
        """The loop's watch: every signed-in tab's key, and the tab in control's."""
        holder = self.consoles.get(self.lease.holder) if self.lease.holder is not None \
            else None
        self.session.loop.post(inbox.Viewers(
            tuple(c.watch_key for c in self.consoles.values()),
            holder.watch_key if holder is not None else None))

    # Trials -----------------------------------------------------------------------------

    def trial_recorded(self, record: TrialRecord) -> None:
        for cid, console in self.consoles.items():
            console.trial_panel.recorded(record)
            console.trial_panel.set_in_control(self.lease.is_holder(cid))

    def trial_not_kept(self, reason: str) -> None:
        for console in self:
            console.trial_panel.note.content = f"**Result not kept:** {reason}"
