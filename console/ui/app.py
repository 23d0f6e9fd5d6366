"""The browser console: a viser server over a control loop in its own process.

``ConsoleApp`` is the wiring. The loop process (``console.runtime.loop_process``) runs the
pipeline at its own rate; the parts here are

- the ``Supervisor`` (``ui.supervisor``): the session (robot, input, loop, scene, trials,
  gizmo; ``ui.session``) built whole and replaced whole on a switch or a restart, and the
  loop watched: one that dies or stops publishing is shown in every tab, with a restart
  that comes back locked;
- the ``TabRegistry`` (``ui.tab_registry``): the signed-in tabs, the control lease and
  what each tab is told;
- the ``Drawer`` (``ui.drawer``): the UI thread, which reads the newest snapshot at 30 Hz
  and draws it, so neither drawing nor viser's work can delay a tick.

Operator actions (``ConsoleActions``, as ``ui.loop_actions.LoopActions``), tuning (a
whole new ``Params``), keep-out volumes and the gizmo's pose go into the loop's inbox;
everything a tab shows comes out in the snapshot. Tests and benches read the console
through ``ConsoleProbe``.

Who may do what: viser's server is guarded (``console.web.viser_guard``: the console's own
origins only, messages rate-limited, no share tunnel), and ``allow`` is its gate: a tab
that has not given the token may send only its camera and its sign-in form
(``console.ui.sign_in``); each panel acts only for the tab in control, except the
emergency stop, which any signed-in tab may press.
"""

from __future__ import annotations

import contextlib
import threading
from typing import Any

import viser

from console.camera.relay import CameraRelay
from console.config import ConsoleConfig
from console.foxglove_live import FoxgloveLive, LiveFrame, live_frame
from console.params import Params
from console.recording.trial_results import TrialResults
from console.robots.config import Robot
from console.runtime.control_lease import ControlLease
from console.ui.drawer import Drawer
from console.ui.loop_actions import LoopActions
from console.ui.probe import ConsoleProbe
from console.ui.scene import ConsoleScene, light_scene
from console.ui.session import ConsoleSession, LoopStarter
from console.ui.sign_in import SignIn
from console.ui.supervisor import Supervisor
from console.ui.tab_registry import TabRegistry, TabSettings
from console.web import viser_guard
from console.web.ports import ensure_port_free

__all__ = ["ConsoleApp", "ConsoleProbe"]  # what the console offers its users


class ConsoleApp:
    def __init__(self, robot: Robot, params: Params, config: ConsoleConfig) -> None:
        """The console for ``robot``, driven by ``config.loop.input_spec``: ValueError,
        RuntimeError or PortTaken (with the reason) when it cannot start; nothing it
        started is left running then."""
        web, run = config.web, config.run
        if web.watch_port is None:
            raise ValueError("the browser console needs its loop's watch port "
                             "(config.web.watch_port)")
        if web.tls is not None:
            web.tls.context()  # files that do not load: said before anything starts
        ensure_port_free(web.host, web.port)
        if web.foxglove_port is not None:
            ensure_port_free("127.0.0.1", web.foxglove_port)
        self.config = config
        self._lock = threading.RLock()
        self.results = TrialResults(run.sessions)
        self.actions = LoopActions(self._lock)  # what the panels ask, into the loop's inbox
        # The camera's socket, in a process of its own (console.camera.relay): started
        # now, so that it loads while the loop does; it serves once the loop runs.
        self.camera_socket: CameraRelay | None = None
        self.foxglove: FoxgloveLive | None = None  # the run served to Foxglove, if asked
        # Whatever fails on the way, what was started before it is stopped (last first).
        with contextlib.ExitStack() as started:
            if config.link.camera_may_come():
                self.camera_socket = CameraRelay(web)
                started.callback(self.camera_socket.close)
            # The loop first: an input that cannot start is one error, before any server.
            starter = LoopStarter(config, self.camera_socket, run.record,
                                  run.trial.spec if run.trial else None)
            loop = starter.start(robot, config.loop.input_spec, params)
            started.callback(loop.stop)
            self.guard = viser_guard.protect(
                web.host, web.port, web.allow_origins,
                web.tls.context() if web.tls is not None else None)
            started.callback(viser_guard.release, self.guard)
            self.server = viser.ViserServer(host=web.host, port=web.port,
                                            label="Gesture teleoperation console")
            started.callback(self.server.stop)
            if self.server.get_port() != web.port:
                raise RuntimeError(f"viser took port {self.server.get_port()} instead of "
                                   f"{web.port}")
            scheme = "https" if web.tls is not None else "http"
            self.url = f"{scheme}://{web.host}:{web.port}"
            # The console never publishes itself (the guard refuses the request as well).
            self.server.gui.configure_theme(show_share_button=False)
            self.server.scene.set_up_direction("+z")
            light_scene(self.server)
            self.tabs = TabRegistry(
                TabSettings(run.sessions, run.settings_name, config.loop.auto_start,
                            web.host, web.watch_port, web.allow_origins, web.tls is not None),
                ControlLease(web.takeover_after_s), self.guard, self.camera_socket,
                self.results, self.actions, self.actions.restart_loop, self._lock)
            self.sign_in = SignIn(web.token, self.guard.address_of, self.tabs.signed_in,
                                  self._lock)
            if self.camera_socket is not None:
                ensure_port_free(web.host, web.camera_port, "--camera-port")
                self.camera_socket.serve()
            self.supervisor = Supervisor(starter, params, self.server, self.tabs,
                                         self.camera_socket, self.results, run.trial)
            self.actions.bind(self.supervisor)
            self.supervisor.build(robot, config.loop.input_spec, loop)
            if web.foxglove_port is not None:
                self.foxglove = self.supervisor.foxglove = FoxgloveLive(
                    robot, self._foxglove_frame, web.foxglove_port,
                    allow_origins=web.allow_origins)
            started.pop_all()  # all running: close() stops them from here on
        self.probe = ConsoleProbe(self)
        self.guard.attach(self.server, self)
        self.server.on_client_connect(self.sign_in.connected)
        self.server.on_client_disconnect(self._client_disconnected)
        link = config.link
        self.drawer = Drawer(self.supervisor, self.tabs, self.camera_socket, self._lock,
                             web.ui_rate_hz,
                             show_link_status=bool(link.zenoh) or link.sim != "servo")
        self.drawer.start()

    @property
    def session(self) -> ConsoleSession:
        """The robot, input, loop, scene and trials in force (replaced whole)."""
        return self.supervisor.session

    @property
    def scene(self) -> ConsoleScene:
        return self.session.scene

    # Tabs: sign-in (``sign_in.SignIn``), one in control (``tab_registry``) ---------------

    def allow(self, client_id: int, message: Any) -> bool:
        """The gate viser's guard asks about every message (on viser's event loop)."""
        return self.sign_in.allow(client_id, message)

    def _client_disconnected(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.sign_in.disconnected(client.client_id)
            self.tabs.disconnected(client.client_id)

    def take_control(self, cid: int) -> None:
        with self._lock:
            self.tabs.take_control(cid)

    def release_control(self, cid: int) -> None:
        with self._lock:
            self.tabs.release_control(cid)

    # Foxglove and closing ------------------------------------------------------------

    def _foxglove_frame(self) -> LiveFrame | None:
        with self._lock:  # the loop handle changes on a switch or a restart
            loop = self.session.loop
        return live_frame(loop.snapshot())

    def close(self) -> None:
        self.drawer.stop()
        if self.foxglove is not None:
            self.foxglove.close()
        with self._lock:
            self.supervisor.stop_loop()
        self.server.stop()
        if self.camera_socket is not None:
            self.camera_socket.close()
        viser_guard.release(self.guard)

