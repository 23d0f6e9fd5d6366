"""``python -m console replay FILE.mcap``: a recording played back in the browser console.

The scene (the commanded arm, the measured arm as a ghost where they differ, the target,
the lock sphere), the state text and the plots, as the operator saw them, with play /
pause / seek and a speed. Nothing here drives an arm: there is no control loop and no link.

Who may watch: on loopback, any tab of the viewer's own origin. On another address (``--host``)
a recording is as private as the run it holds: a token is asked for (``--token``, or one
generated and printed), as the console asks for its own; until a tab gives it, the tab sees
the scene and a sign-in field only (the same ``SignIn``, with its per-address lockouts).
Each signed-in tab has its own panel; playback is one clock for all of them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from pathlib import Path

import numpy as np
import viser
import viser.uplot as uplot

from console.camera.overlay import camera_overlay
from console.foxglove_live import FoxgloveLive, LiveFrame, parameters_of
from console.params import Params, params_from_dict
from console.pipeline.controller import TickResult
from console.pipeline.states import State
from console.recording.recorded_run import PlaybackClock, RecordedRun, RunMoment
from console.robots.config import Robot, load_robot
from console.ui.alerts import STATE_TITLES, alert_html, set_content
from console.ui.camera_view import CameraView
from console.ui.panel import AXIS_COLOURS, JOINT_COLOURS
from console.ui.scene import ConsoleScene, light_scene
from console.ui.sign_in import SignIn
from console.web import viser_guard
from console.web.escape import md
from console.web.origin import is_loopback
from console.web.ports import ensure_port_free
from console.web.token import check_token, token_for

UI_RATE_HZ = 30.0
SPEEDS = ("0.25", "0.5", "1", "2", "4")
PLOT_POINTS = 1500


def slider_end_s(duration_s: float) -> float:
    """The time slider's end: the run's duration rounded up to its 0.01 s steps."""
    return math.ceil(round(max(duration_s, 0.01) * 100, 6)) / 100


def _thin(n: int, most: int = PLOT_POINTS) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, most)).round().astype(int)) if n else \
        np.zeros(0, dtype=int)


def recorded_params(run: RecordedRun) -> Params:
    """The parameters the run started with (kept in its metadata), else the defaults."""
    try:
        return params_from_dict(json.loads(run.metadata["params"]))
    except (KeyError, ValueError, TypeError):
        return Params()


def describe_event(e: dict) -> str:
    """A recorded event in words, for the replay's list (the file's own words are
    escaped by the caller: a recording is from anywhere)."""
    kind = str(e.get("event", "?"))

    def num(key: str) -> str:
        v = e.get(key)
        return f"{v:.2f}" if isinstance(v, (int, float)) else "?"

    if kind == "link":
        return "link up" if e.get("fresh") else f"link lost (no state for {num('state_age_s')} s)"
    if kind == "contact":
        if e.get("touching"):
            return f"{e.get('body', '?')} touched {e.get('with', '?')} ({num('force_n')} N)"
        return f"{e.get('body', '?')} left {e.get('with', '?')}"
    if kind == "trial":
        return f"trial: {e.get('phase', '?')}" + (f" ({e['reason']})" if e.get("reason") else "")
    if kind in ("collision_hold", "collision_clear"):
        held = "collision guard holds" if kind == "collision_hold" else "collision guard lets go"
        return held + (f": {e['notice']}" if e.get("notice") else "")
    rest = ", ".join(f"{k} {v}" for k, v in e.items() if k != "event")
    return f"{kind}: {rest}" if rest else kind


def tick_of(moment: RunMoment, robot: Robot) -> TickResult:
    """What the scene draws, from the recording at one moment."""
    n = len(robot.joint_names)
    q = moment.command if moment.command is not None and len(moment.command) == n \
        else np.concatenate([robot.initial_joints, robot.hand_initial])
    ee = moment.ee if moment.ee is not None else robot.kinematics.fk(q[: robot.kinematics.n])
    try:
        state = State(moment.state)
    except ValueError:
        state = State.WAITING
    return TickResult(
        time_s=moment.time_s, state=state, message=moment.message, notice="", q=q,
        velocity=np.zeros(n), target_pose=moment.target, ee_pose=ee,
        # Locked, the arm holds where it was: the lock sphere is centred on the tool.
        last_valid_ee_m=ee.translation.copy(), hand=None, hand_confidence=0.0,
        ik_time_s=None, ik_ok=None, condition_number=float("nan"), transitions=(),
        accepted_frames=0)


def _add_plots(gui: viser.GuiApi, run: RecordedRun) -> None:
    seconds = {"x": uplot.Scale(time=False)}
    ees = run.ees
    if len(ees):
        i = _thin(len(ees))
        t = ees.times_s[i]
        done = np.array([ees.values[k].translation for k in i])
        asked = np.array([(run.targets.at(float(tk)) or ees.values[k]).translation
                          for tk, k in zip(t, i, strict=True)])
        series = [uplot.Series(label="t (s)")]
        cols: list[np.ndarray] = [t]
        for a, (axis, colour) in enumerate(zip("xyz", AXIS_COLOURS, strict=True)):
            series += [uplot.Series(label=f"{axis} asked", stroke=colour, width=1,
                                    dash=(6, 4)),
                       uplot.Series(label=f"{axis} done", stroke=colour, width=2)]
            cols += [asked[:, a], done[:, a]]
        gui.add_uplot(tuple(cols), tuple(series), title="Tool position (m)", aspect=1.6,
                      scales=seconds)
    for track, title in ((run.commands, "Joint commands (rad)"),
                         (run.measured, "Measured joints (rad)")):
        if not len(track):
            continue
        i = _thin(len(track))
        q = np.array([track.values[k] for k in i])
        series = [uplot.Series(label="t (s)")] + [
            uplot.Series(label=name, stroke=JOINT_COLOURS[j % len(JOINT_COLOURS)],
                         width=1.5) for j, name in enumerate(run.joint_names)]
        gui.add_uplot((track.times_s[i], *[q[:, j] for j in range(q.shape[1])]),
                      tuple(series), title=title, aspect=1.6, scales=seconds)


class ReplayPanel:
    """One signed-in tab's playback panel."""

    def __init__(self, viewer: ReplayViewer, client: viser.ClientHandle,
                 speed: float) -> None:
        self.client = client
        gui = client.gui
        run = viewer.run
        # A recording is a file from anywhere: everything it says is escaped.
        cut = (" **The recording was cut short** (the console was killed): it reads up to "
               "its last whole chunk." if run.cut else "")
        if run.dropped:
            cut += f" **{md(run.dropped_said)}**; the rest plays."
        gui.add_markdown(f"**Replay** of {md(run.path.name)}: robot {md(viewer.robot.name)}, "
                         f"input {md(run.metadata.get('input', '?'))}, link "
                         f"{md(run.metadata.get('link', 'sim'))}, {run.duration_s:.1f} s. "
                         f"Nothing here moves an arm.{cut}")
        self.alert = gui.add_html("")
        self.status = gui.add_markdown("")
        playing = viewer.clock.playing
        self.play_button = gui.add_button("Pause" if playing else "Play",
                                          icon=viser.Icon.PLAYER_PAUSE if playing
                                          else viser.Icon.PLAYER_PLAY)
        self.play_button.on_click(lambda _e: viewer.toggle_play())
        # Its end rounded up, not to the nearest: the slider's last stop (End) is then at or
        # past the run's last moment (the clock stops there), never a tick short of it.
        self.time_slider = gui.add_slider("Time (s)", min=0.0,
                                          max=slider_end_s(run.duration_s),
                                          step=0.01, initial_value=0.0)
        self.slider_written = 0.0  # the last value the UI thread put on the time slider
        self.time_slider.on_update(self._slider_moved)
        self._viewer = viewer
        initial = f"{speed:g}" if f"{speed:g}" in SPEEDS else "1"
        self.speed_dropdown = gui.add_dropdown("Speed", SPEEDS, initial_value=initial)
        self.speed_dropdown.on_update(
            lambda _e: viewer.set_speed(float(self.speed_dropdown.value)))
        self.events = gui.add_markdown("")
        self.camera_view = CameraView(gui, live=False, overlay=camera_overlay(viewer.robot))
        with gui.add_folder("Plots (whole run)"):
            _add_plots(gui, run)

    def _slider_moved(self, event: viser.GuiEvent) -> None:
        value = float(self.time_slider.value)
        if event.client is None or value == self.slider_written:
            return  # the UI thread moving it along with playback
        self._viewer.seek(value)

    def show_playing(self, playing: bool) -> None:
        self.play_button.label = "Pause" if playing else "Play"
        self.play_button.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    def draw(self, moment: RunMoment, tick: TickResult, t_s: float, duration_s: float,
             playing: bool) -> None:
        alert = alert_html(tick.state, moment.message)
        lines = ([] if alert else [f"### {STATE_TITLES[tick.state]}", md(moment.message or "")]) \
            + [f"t = {t_s:.2f} s of {duration_s:.2f} s"]
        set_content(self.status, "\n\n".join(lines))
        set_content(self.alert, alert)
        set_content(self.events, "\n".join(f"- {md(describe_event(e), 200)}"
                                           for e in moment.events))
        self.camera_view.draw(moment.camera, "", tick)
        # The slider follows playback only while playing: viser runs a user's slider
        # callback on another thread after it has set the value, so a write from here in
        # between would replace the time the user asked for. Paused, the slider is theirs.
        if playing and abs(float(self.time_slider.value) - t_s) > 0.005:
            self.slider_written = round(t_s, 2)
            self.time_slider.value = self.slider_written  # type: ignore[misc]  # (viser's stubs)


class ReplayViewer:
    def __init__(self, run: RecordedRun, robot: Robot, host: str = "127.0.0.1",
                 port: int = 8080, speed: float = 1.0, token: str | None = None) -> None:
        """``token``: what a tab must give before it gets a panel (required off
        loopback: ValueError without one)."""
        check_token(token)
        if token is None and not is_loopback(host):
            raise ValueError(f"a replay served on {host} needs an access token (--token): a "
                             "recording is as private as the run it holds")
        if run.joint_names and run.joint_names != robot.joint_names:
            raise ValueError(f"the recording's joints ({', '.join(run.joint_names)}) are not "
                             f"robot {robot.name}'s: give the robot it was made with")
        ensure_port_free(host, port)
        self.run = run
        self.robot = robot
        self.params = recorded_params(run)
        self.guard = viser_guard.protect(host, port)  # its own origins only, no share
        self.server = viser.ViserServer(host=host, port=port, label="Console replay")
        if self.server.get_port() != port:
            self.server.stop()
            raise RuntimeError(f"viser took port {self.server.get_port()} instead of {port}")
        self.server.gui.configure_theme(show_share_button=False)
        self.url = f"http://{host}:{port}"
        self.server.scene.set_up_direction("+z")
        light_scene(self.server)
        from console.ui.scene import operator_view

        position, look_at = operator_view(robot)
        self.server.initial_camera.position = position
        self.server.initial_camera.look_at = look_at
        self.scene = ConsoleScene(self.server, robot, gizmo_is_input=False,
                                  draggable_target=False)
        # Paused until someone opens the page: a replay nobody watches does not run out.
        self.clock = PlaybackClock(run.duration_s, speed=speed, playing=False)
        self.autoplay = True  # start on the first tab (--paused: stay paused)
        self._lock = threading.RLock()
        self._jumped = False
        self._speed = speed
        self.shown: RunMoment | None = None
        self.panels: dict[int, ReplayPanel] = {}
        self.sign_in = SignIn(token, self.guard.address_of, self._signed_in, self._lock)
        self.guard.attach(self.server, self.sign_in)  # a signed-out tab may only sign in
        self.server.on_client_connect(self.sign_in.connected)
        self.server.on_client_disconnect(self._gone)
        for client in self.server.get_clients().values():  # came while this was built
            self.sign_in.connected(client)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._ui_loop, name="replay-ui", daemon=True)
        self._thread.start()

    def _signed_in(self, client: viser.ClientHandle) -> None:
        """A tab is in (under the lock): its panel, and playback if it is the first."""
        self.panels[client.client_id] = ReplayPanel(self, client, self._speed)
        self.first_viewer()

    def _gone(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self.sign_in.disconnected(client.client_id)
            self.panels.pop(client.client_id, None)

    def first_viewer(self) -> None:
        """Someone opened the page (or subscribed in Foxglove): play, unless --paused."""
        with self._lock:
            start = self.autoplay and not self.clock.playing
            self.autoplay = False
        if start:
            self.toggle_play()

    # Controls ---------------------------------------------------------------------------

    def toggle_play(self) -> None:
        with self._lock:
            now = time.monotonic()
            if self.clock.playing:
                self.clock.pause(now)
            else:
                self.clock.play(now)
            playing = self.clock.playing
            for panel in self.panels.values():
                panel.show_playing(playing)

    def seek(self, t_s: float) -> None:
        with self._lock:
            self.clock.seek(t_s, time.monotonic())
            self._jumped = True  # the UI thread clears the trail before it draws

    def set_speed(self, speed: float) -> None:
        with self._lock:
            self.clock.set_speed(speed, time.monotonic())

    # Drawing ----------------------------------------------------------------------------

    def position_s(self) -> float:
        with self._lock:
            return self.clock.position(time.monotonic())

    def draw(self, t_s: float) -> RunMoment:
        with self._lock:
            jumped, self._jumped = self._jumped, False
        if jumped:
            self.scene.clear_trail()
        moment = self.run.at(t_s)
        tick = tick_of(moment, self.robot)
        measured = moment.measured if moment.measured is not None \
            and len(moment.measured) == len(self.robot.joint_names) else None
        self.scene.draw(tick, measured, self.params.lock_radius_m, dragging=False)
        with self._lock:
            playing = self.clock.playing
            for panel in list(self.panels.values()):
                panel.draw(moment, tick, t_s, self.run.duration_s, playing)
        self.shown = moment
        return moment

    def _ui_loop(self) -> None:
        period = 1.0 / UI_RATE_HZ
        while not self._stop.is_set():
            self.draw(self.position_s())
            self._stop.wait(period)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.server.stop()
        viser_guard.release(self.guard)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m console replay",
                                description="Play a console recording back in the browser "
                                            "(scene, plots, state text; play, pause, seek).")
    p.add_argument("file", type=Path, metavar="FILE.mcap")
    p.add_argument("--robot", help="the robot it was recorded with (default: as recorded)")
    p.add_argument("--urdf", type=Path, help="an arm's URDF, for a recording of another arm")
    p.add_argument("--robot-settings", type=Path, metavar="TOML",
                   help="that arm's settings (see robot_description/*/robot.toml)")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (default "
                   "127.0.0.1; elsewhere a tab must give the access token)")
    p.add_argument("--token", metavar="TOKEN",
                   help="the access token a tab must give (at least 12 characters); off "
                        "loopback one is generated and printed when none is given")
    p.add_argument("--port", type=int, default=8080,
                   help="port (default 8080); a taken port is an error")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed (default 1)")
    p.add_argument("--paused", action="store_true", help="open paused at the start")
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, metavar="PORT",
                   help="also stream the replay live to Foxglove on 127.0.0.1:PORT (default "
                        "8765), in step with the viewer's play, pause and seek")
    return p


def foxglove_frame(moment: RunMoment | None, params: Params) -> LiveFrame | None:
    """What the Foxglove server shows of the recording at one moment."""
    if moment is None:
        return None
    return LiveFrame(time_s=moment.time_s, state=moment.state, message=moment.message,
                     command=moment.command, measured=moment.measured, target=moment.target,
                     ee=moment.ee, events=moment.events, params=parameters_of(params),
                     camera=moment.camera)


def main(argv: list[str]) -> int:
    from console.web.ports import PortTaken

    args = build_parser().parse_args(argv)
    try:
        token = token_for(args.host, args.token)
        if token is not None and args.token is None:
            print(f"access token (give it in the page to watch): {token}", flush=True)
        run = RecordedRun.load(args.file)
        robot = load_robot(args.robot or run.metadata.get("robot", "hdt_adroit"), args.urdf,
                           args.robot_settings)
        if args.foxglove is not None:
            ensure_port_free("127.0.0.1", args.foxglove)
        viewer = ReplayViewer(run, robot, args.host, args.port, args.speed, token=token)
    except (ValueError, FileNotFoundError, PortTaken, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    foxglove = None
    if args.foxglove is not None:
        foxglove = FoxgloveLive(robot, lambda: foxglove_frame(viewer.shown, viewer.params),
                                args.foxglove, name="console-replay",
                                on_subscribe=viewer.first_viewer)
        print(f"foxglove at {foxglove.url}", flush=True)
    if args.paused:
        viewer.autoplay = False
    print(f"replay at {viewer.url}: {args.file} ({run.duration_s:.1f} s, robot {robot.name}); "
          "Ctrl-C stops", flush=True)
    if run.cut:
        print(f"note: {args.file} was cut short (no summary: the console was killed); "
              f"read up to its last whole chunk, {run.duration_s:.1f} s", flush=True)
    if run.dropped:
        print(f"note: {args.file}: {run.dropped_said}; the rest plays", flush=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        if foxglove is not None:
            foxglove.close()
        viewer.close()
    return 0
