"""The control panel: operator controls, live tuning, plots and figures.

Every control acts only for the tab in control (``may_act``; viser sends a disabled
control's updates all the same, so disabling is for the eye only), except the emergency
stop, which any signed-in tab may press and which runs on viser's event loop itself, never
queued behind other work. Text the console did not write is escaped (``console.web.escape``).
"""

from __future__ import annotations

import re
import time
from collections import deque
from collections.abc import Callable
from enum import StrEnum
from functools import partial
from pathlib import Path
from typing import Any, Literal

import numpy as np
import viser
import viser.uplot as uplot

from console.camera.overlay import CameraOverlay
from console.camera.server import TabCamera
from console.params import PRESETS, Params, load_params, preset_name, save_params
from console.pipeline.collision import KEEP_OUT_PREFIX, KeepOutBox
from console.pipeline.controller import Command
from console.pipeline.states import HOMES, PAUSES, RESETS, STARTS, State, input_kind
from console.runner import input_names
from console.runtime.loop import Snapshot
from console.ui.actions import ConsoleActions
from console.ui.alerts import STATE_TITLES, alert_html, set_content
from console.ui.camera_view import CameraView
from console.ui.tuning import CHOICES, FIRST, GROUPS, RANGES, SWITCHES, hint
from console.web.escape import md

PLOT_SECONDS = 6.0
PLOT_RATE_HZ = 10.0
AXIS_COLOURS = ("#e8474b", "#3aa657", "#3b6fd9")
JOINT_COLOURS = ("#e8474b", "#f08c2e", "#d1b000", "#3aa657", "#1aa3a3", "#3b6fd9", "#8e4fd1",
                 "#c4489b", "#7a7a7a", "#444444", "#a0522d")
NOT_IN_CONTROL = "**Not in control:** take control first."
SETTINGS_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
KEEP_OUT_NAME_CHARS = 64


def settings_file(folder: Path, name: str) -> Path:
    """The settings file a name stands for, always inside ``folder``: a plain name
    (letters, digits, ``_ . -``; ``.json`` added), never a path. ValueError otherwise."""
    name = name.strip().removesuffix(".json")
    if not SETTINGS_NAME.fullmatch(name) or ".." in name:
        raise ValueError("a settings name is letters, digits, '_', '.' and '-' (up to 64), "
                         "not a path")
    return folder / f"{name}.json"


def input_choices(current: str) -> list[str]:
    choices = input_names()
    if current not in choices:
        choices.append(current)
    return choices


def add_control(gui: viser.GuiApi, name: str, p: Params) -> Any:
    """The slider, switch or picker of one parameter, showing its value in ``p``."""
    value = getattr(p, name)
    if name in SWITCHES:
        return gui.add_checkbox(SWITCHES[name], initial_value=value, hint=hint(name))
    if name in CHOICES:
        label, options = CHOICES[name]
        return gui.add_dropdown(label, options, initial_value=value.value, hint=hint(name))
    r = RANGES[name]
    is_int = isinstance(value, int)
    return gui.add_slider(r.label, min=int(r.low) if is_int else r.low,
                          max=int(r.high) if is_int else r.high,
                          step=int(r.step) if is_int else r.step, initial_value=value,
                          hint=hint(name))


def input_note(input_spec: str, auto_start: bool) -> str:
    """One line under the input picker: what this input is and what the operator does."""
    kind = input_kind(input_spec)
    if input_spec == "demo":
        return ("The demo operator is a scripted right hand repeating the buoy trial"
                + (": it starts the arm by itself (as if S were pressed once its hand is "
                   "seen)." if auto_start else "; press S to start."))
    if input_spec.startswith("replay:"):
        return "A recorded hand, played once; then the arm holds (hand lost)."
    if kind == "gizmo":
        return "Drag the gizmo in the scene (in the tab in control): the arm follows it."
    if kind == "gamepad":
        return "Open your gamepad page (the link under Control); hold LB to move the arm."
    if kind == "webcam":
        return ("Open your webcam page (the link under Control) and hold your hand up in "
                "front of the camera.")
    if kind == "xr":
        return ("Open your headset page (the link under Control) in the headset's browser "
                "and enter VR: the arm follows your hand; the console's state is in front "
                "of you.")
    return "A Leap Motion controller, through its service: hold your hand over it."



def _xyz(value: object, what: str) -> tuple[float, float, float]:
    """Three numbers from a vector field (a hostile tab may send anything): ValueError
    saying what is wrong."""
    try:
        x, y, z = (float(v) for v in value)  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        raise ValueError(f"the {what} must be three numbers") from None
    return x, y, z

class ControlPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        actions: ConsoleActions,
        *,
        may_act: Callable[[], bool],
        robots: list[str],
        robot: str,
        inputs: list[str],
        robot_note: str = "",
        input_spec: str,
        joint_names: tuple[str, ...],
        settings_dir: Path,
        settings_name: str,
        set_camera_background: Callable[[Any], Any] | None = None,
        camera_overlay: CameraOverlay | None = None,
        camera_stream: TabCamera | None = None,
        auto_start: bool = False,
    ) -> None:
        self._actions = actions
        self._in_control = False
        self._state: State | None = None  # the state the command buttons were last set for
        self._may_act = may_act
        self.settings_dir = settings_dir
        self._updating = False  # true while the panel writes controls itself
        self.input_status = ""  # what a live input says of itself (connection, device)
        self._hand_input = input_kind(input_spec) in ("hand", "webcam", "xr")  # a tracked hand
        self.link_status = ""  # what the link says of itself (endpoints, states coming)
        self.joint_names = joint_names

        self.alert = gui.add_html("")  # red while the link is lost, on a fault, on e-stop
        self.status = gui.add_markdown("**Starting...**")
        self.start_button = gui.add_button("Start (S)", icon=viser.Icon.PLAYER_PLAY)
        self.pause_button = gui.add_button("Pause / Resume (space)",
                                           icon=viser.Icon.PLAYER_PAUSE)
        self.home_button = gui.add_button("Home", icon=viser.Icon.HOME)
        self.reset_button = gui.add_button("Reset after emergency stop")
        self.estop_button = gui.add_button("EMERGENCY STOP (Esc)", color="red",
                                           icon=viser.Icon.HAND_STOP)
        self.action_note = gui.add_markdown("")  # why a control did nothing
        # The vehicle's camera: what a pilot works from, so near the top.
        self.camera_view = CameraView(gui, set_camera_background, overlay=camera_overlay,
                                      stream=camera_stream)
        # Where the trial's folders go: right after the camera, above the tuning.
        self.trial_order = float(self.camera_view.folder.order) + 0.5
        for handle, cmd in ((self.start_button, Command.START),
                            (self.pause_button, Command.TOGGLE_PAUSE),
                            (self.home_button, Command.HOME),
                            (self.reset_button, Command.RESET)):
            handle.on_click(self._acting(partial(actions.command, cmd)))

        # The emergency stop: a coroutine, so viser runs it on its event loop at once
        # (a plain callback waits its turn in viser's thread pool behind everything else).
        async def emergency_stop(_event: Any) -> None:
            actions.emergency_stop()

        self.estop_button.on_click(emergency_stop)
        # viser delivers key-down only: each key is one command, never a hold.
        hotkeys: tuple[tuple[str, Literal["S", "space"], Command], ...] = (
            ("Start", "S", Command.START), ("Pause / resume", "space", Command.TOGGLE_PAUSE))
        for label, key, cmd in hotkeys:
            gui.add_command(label, hotkey=key).on_trigger(
                self._acting(partial(actions.command, cmd)))
        gui.add_command("Emergency stop", hotkey="escape").on_trigger(emergency_stop)

        with gui.add_folder("Robot and input"):
            self.robot_dropdown = gui.add_dropdown("Robot", robots, initial_value=robot)
            # What of the hand an arm of few joints follows (the robot says it).
            self.robot_note = gui.add_markdown(md(robot_note)) if robot_note else None
            self.input_dropdown = gui.add_dropdown("Input", inputs, initial_value=input_spec)
            self.input_note = gui.add_markdown(md(input_note(input_spec, auto_start)))
            apply = self.switch_button = gui.add_button("Switch")
            apply.on_click(self._acting(lambda: actions.switch(self.robot_dropdown.value,
                                                          self.input_dropdown.value)))

        self.controls: dict[str, Any] = {}
        with gui.add_folder("Tuning"):
            p = actions.params
            # A preset sets every parameter at once: "adaptive" (the default) or "study"
            # (the study's stages and values); any change after makes the set "custom".
            self.preset = gui.add_dropdown("Preset", (*PRESETS, "custom"),
                                           initial_value=preset_name(p))
            self.preset_button = gui.add_button("Apply preset")
            self.preset_button.on_click(self._acting(self._apply_preset))
            for name in FIRST:
                self.controls[name] = add_control(gui, name, p)
            for group, names in GROUPS.items():
                with gui.add_folder(group, expand_by_default=False):
                    for name in names:
                        self.controls[name] = add_control(gui, name, p)
            for name, h in self.controls.items():
                h.on_update(self._acting(partial(self._control_changed, name),
                                         refused=lambda: self.show_params(actions.params)))
            self.settings_path = gui.add_text("Settings name", initial_value=settings_name)
            save = self.save_button = gui.add_button("Save settings")
            load = self.load_button = gui.add_button("Load settings")
            reset = self.defaults_button = gui.add_button("Reset to defaults")
            save.on_click(self._acting(self._save))
            load.on_click(self._acting(self._load))
            reset.on_click(self._acting(lambda: self._apply(Params(), "defaults restored")))
            self.tuning_note = gui.add_markdown(
                f"Settings are kept in {md(settings_dir)}")

        with gui.add_folder("Keep-out volumes", expand_by_default=False):
            self.keep_out_list = gui.add_markdown("")
            self.keep_out_name = gui.add_text("Name", initial_value="obstacle 1")
            self.keep_out_centre = gui.add_vector3("Centre (m, base frame)",
                                                   initial_value=(-0.3, 0.3, -0.6), step=0.01)
            self.keep_out_size = gui.add_vector3("Size (m)", initial_value=(0.2, 0.2, 0.2),
                                                 step=0.01)
            add = self.keep_out_add = gui.add_button("Add box")
            self.keep_out_remove = gui.add_dropdown("Added by you", ("(none)",))
            remove = self.keep_out_remove_button = gui.add_button("Remove selected")
            self.keep_out_note = gui.add_markdown("")
            add.on_click(self._acting(self._add_keep_out))
            remove.on_click(self._acting(self._remove_keep_out))
        self.show_keep_out(actions.keep_out)

        with gui.add_folder("Plots"):
            empty = np.zeros(2)
            # Per axis: the hand's own target (before any filter), the filtered target
            # (what the IK is asked) and the commanded tool: lag and jitter, visible.
            series_ee = [uplot.Series(label="t (s)")]
            for axis, colour in zip("xyz", AXIS_COLOURS, strict=True):
                series_ee.append(uplot.Series(label=f"{axis} hand", stroke=colour, width=1,
                                              dash=(2, 3)))
                series_ee.append(uplot.Series(label=f"{axis} asked", stroke=colour, width=1,
                                              dash=(6, 4)))
                series_ee.append(uplot.Series(label=f"{axis} done", stroke=colour, width=2))
            seconds = {"x": uplot.Scale(time=False)}
            self.ee_plot = gui.add_uplot((empty,) * 10, tuple(series_ee),
                                         title="Tool position (m): hand, asked, achieved",
                                         aspect=1.6, scales=seconds)
            series_q = [uplot.Series(label="t (s)")] + [
                uplot.Series(label=n, stroke=JOINT_COLOURS[i % len(JOINT_COLOURS)], width=1.5)
                for i, n in enumerate(joint_names)]
            self.q_plot = gui.add_uplot((empty,) * (1 + len(joint_names)), tuple(series_q),
                                        title="Joint commands (rad)", aspect=1.6,
                                        scales=seconds)
        with gui.add_folder("Figures"):
            self.figures = gui.add_markdown("")
        n = int(PLOT_SECONDS * PLOT_RATE_HZ)
        self._hist_t: deque[float] = deque(maxlen=n)
        self._hist_hand: deque[np.ndarray] = deque(maxlen=n)
        self._hist_target: deque[np.ndarray] = deque(maxlen=n)
        self._hist_ee: deque[np.ndarray] = deque(maxlen=n)
        self._hist_q: deque[np.ndarray] = deque(maxlen=n)
        self._next_plot = 0.0
        self._next_figures = 0.0

    def _acting(self, action: Callable[[], None],
                refused: Callable[[], None] | None = None) -> Callable[[Any], None]:
        """A handler that runs ``action`` only while this tab is in control."""

        def handler(_event: Any) -> None:
            if not self._may_act():
                set_content(self.action_note, NOT_IN_CONTROL)
                if refused is not None:
                    refused()  # put the control back as it is in force
                return
            action()

        return handler

    def set_in_control(self, in_control: bool) -> None:
        """Enable the controls for the tab in control; others watch (emergency stop stays
        live for every signed-in tab)."""
        handles = [self.start_button, self.pause_button, self.home_button, self.reset_button,
                   self.robot_dropdown, self.input_dropdown, self.switch_button,
                   *self.controls.values(), self.preset, self.preset_button,
                   self.settings_path, self.save_button,
                   self.load_button, self.defaults_button, self.keep_out_name,
                   self.keep_out_centre, self.keep_out_size, self.keep_out_add,
                   self.keep_out_remove, self.keep_out_remove_button]
        for h in handles:
            if h.disabled == in_control:
                h.disabled = not in_control
        self._in_control = in_control
        self._enable_commands()
        if in_control:
            set_content(self.action_note, "")

    def _enable_commands(self) -> None:
        """Start, Pause, Home and Reset enabled only where they would do something."""
        for handle, acts_in in ((self.start_button, STARTS), (self.pause_button, PAUSES),
                                (self.home_button, HOMES), (self.reset_button, RESETS)):
            disabled = not (self._in_control and self._state in acts_in)
            if handle.disabled != disabled:
                handle.disabled = disabled

    # Tuning -------------------------------------------------------------------------------

    def _control_changed(self, name: str) -> None:
        if self._updating:
            return
        value = self.controls[name].value
        try:
            params = self._actions.params.replace(**{name: value})
        except ValueError as exc:
            in_force = getattr(self._actions.params, name)
            self.tuning_note.content = (f"**Not applied:** {md(exc)}; "
                                        f"{md(in_force)} stays in force")
            self._show_value(name, in_force)  # the field shows what is in force
            return
        self._actions.set_params(params)
        self._updating = True
        try:
            self.preset.value = preset_name(params)  # type: ignore[misc]  # (viser's stubs)
        finally:
            self._updating = False
        self.tuning_note.content = (f"{RANGES[name].label if name in RANGES else name} = "
                                    f"{md(value)}")

    def _apply_preset(self) -> None:
        name = self.preset.value
        if name in PRESETS:
            self._apply(PRESETS[name], f"preset {md(name)} applied")

    def _apply(self, params: Params, note: str) -> None:
        self._actions.set_params(params)
        self.show_params(params)
        self.tuning_note.content = note

    def show_params(self, params: Params) -> None:
        self._updating = True
        try:
            self.preset.value = preset_name(params)  # type: ignore[misc]  # (viser's stubs)
            for name in self.controls:
                self._show_value(name, getattr(params, name))
        finally:
            self._updating = False

    def _show_value(self, name: str, value: Any) -> None:
        was, self._updating = self._updating, True
        try:
            self.controls[name].value = value.value if isinstance(value, StrEnum) else value
        finally:
            self._updating = was

    def _save(self) -> None:
        try:
            path = settings_file(self.settings_dir, self.settings_path.value)
            path.parent.mkdir(parents=True, exist_ok=True)
            save_params(self._actions.params, path)
            self.tuning_note.content = f"saved to {md(path)}"
        except (OSError, ValueError) as exc:
            self.tuning_note.content = f"**Not saved:** {md(exc)}"

    def _load(self) -> None:
        try:
            path = settings_file(self.settings_dir, self.settings_path.value)
            self._apply(load_params(path), f"loaded {md(path)}")
        except (OSError, ValueError) as exc:
            self.tuning_note.content = f"**Not loaded:** {md(exc)}"

    # Keep-out volumes ---------------------------------------------------------------------

    def show_keep_out(self, volumes: tuple[KeepOutBox, ...]) -> None:
        lines = [f"- **{md(b.name)}**{' (yours)' if b.added_by_operator else ''}: centre "
                 f"{', '.join(f'{v:.2f}' for v in b.centre_m)} m, size "
                 f"{', '.join(f'{v:.2f}' for v in b.size_m)} m" for b in volumes]
        self.keep_out_list.content = "\n".join(lines) or "none"
        mine = tuple(b.name for b in volumes if b.added_by_operator)
        self.keep_out_remove.options = mine or ("(none)",)

    def _add_keep_out(self) -> None:
        volumes = self._actions.keep_out
        name = self.keep_out_name.value.strip()
        try:
            if not name or len(name) > KEEP_OUT_NAME_CHARS:
                raise ValueError(f"a name of 1 to {KEEP_OUT_NAME_CHARS} characters, please")
            if any(b.name == name for b in volumes):
                raise ValueError(f"there is already a volume called {name!r}")
            box = KeepOutBox(name, _xyz(self.keep_out_centre.value, "centre"),
                             _xyz(self.keep_out_size.value, "size"), added_by_operator=True)
        except ValueError as exc:
            self.keep_out_note.content = f"**Not added:** {md(exc)}"
            return
        self._actions.set_keep_out((*volumes, box))
        self.keep_out_note.content = f"added **{md(name)}**"

    def _remove_keep_out(self) -> None:
        name = self.keep_out_remove.value
        volumes = self._actions.keep_out
        if not any(b.name == name and b.added_by_operator for b in volumes):
            self.keep_out_note.content = "**Nothing removed:** only volumes you added can go"
            return
        self._actions.set_keep_out(tuple(b for b in volumes if b.name != name))
        self.keep_out_note.content = f"removed **{md(name)}**"

    # Each UI frame ------------------------------------------------------------------------

    def draw(self, snap: Snapshot) -> None:
        tick = snap.tick
        if tick.state is not self._state:
            self._state = tick.state
            self._enable_commands()
        seen = tick.state is not State.HAND_LOST and tick.hand_confidence > 0
        confidence = f"{tick.hand_confidence:.2f}" if seen else "no hand"
        # Messages name keep-out volumes and joints, which operators and files name.
        alert = alert_html(tick.state, tick.message)
        # A fault's message is in its red banner, which is its heading too: said once.
        lines = [] if alert else [f"### {STATE_TITLES[tick.state]}", md(tick.message)]
        if tick.state is State.UNREACHABLE and "not reachable" not in tick.message:
            lines.append("**Position not reachable**")
        if tick.notice:
            lines.append(f"*{md(tick.notice)}*")
        if self._hand_input:  # the gizmo's and the gamepad's hands are always sure
            lines.append(f"Hand confidence: {confidence}")
        if self.input_status:
            lines.append(f"Input: {md(self.input_status)}")
        if self.link_status:
            lines.append(f"Link: {md(self.link_status)}")
        set_content(self.status, "\n\n".join(lines))
        set_content(self.alert, alert)
        self.camera_view.draw(snap.camera, snap.camera_status, tick)
        now = time.monotonic()
        target = tick.target_pose.translation if tick.target_pose is not None \
            else tick.ee_pose.translation
        hand = tick.raw_target_pose.translation if tick.raw_target_pose is not None \
            else target
        if now >= self._next_plot:
            self._next_plot = now + 1.0 / PLOT_RATE_HZ
            self._hist_t.append(tick.time_s)
            self._hist_hand.append(np.array(hand))
            self._hist_target.append(np.array(target))
            self._hist_ee.append(tick.ee_pose.translation.copy())
            self._hist_q.append(tick.q.copy())
            t = np.array(self._hist_t)
            hands = np.array(self._hist_hand)
            asked = np.array(self._hist_target)
            done = np.array(self._hist_ee)
            cols: list[np.ndarray] = [t]
            for i in range(3):
                cols += [hands[:, i], asked[:, i], done[:, i]]
            self.ee_plot.data = tuple(cols)
            q = np.array(self._hist_q)
            self.q_plot.data = (t, *[q[:, i] for i in range(q.shape[1])])
        if now >= self._next_figures:
            self._next_figures = now + 0.5
            s = snap.stats
            rejected = md(", ".join(f"{k}: {v}" for k, v in sorted(s.rejections.items()))
                          or "none")
            c = tick.clearance
            clearance = md(c.describe()) if c is not None else "collision check off"
            others = [] if c is None else sorted(
                (d, a.removeprefix(KEEP_OUT_PREFIX), b.removeprefix(KEEP_OUT_PREFIX))
                for a, b, d in c.close if c.pair is None or {a, b} != set(c.pair))
            also = md(", ".join(f"{a} and {b} {d * 1000:.0f} mm" for d, a, b in others[:4])
                      or "none")
            lag = "-" if s.lag_ms is None else f"{s.lag_ms:.0f} ms"
            jitter = "-" if s.jitter_mm_s is None else f"{s.jitter_mm_s:.1f} mm/s"
            followed = md(", ".join(f"{k}: {v}" for k, v in sorted(s.hand_choices.items()))
                          or "one hand")
            self.figures.content = "\n".join([
                "| figure | value |", "|---|---|",
                f"| control loop | {s.loop_hz:.1f} Hz, {s.late_fraction:.2%} late |",
                f"| tick time p50 | {s.tick_ms_p50:.2f} ms |",
                f"| IK time p50 | {s.ik_ms_p50:.2f} ms |",
                f"| input rate | {s.input_hz:.1f} Hz |",
                f"| frame to link p50 | {s.latency_ms_p50:.2f} ms |",
                f"| tool behind the hand (last 3 s) | {lag} |",
                f"| tool jitter, hand still | {jitter} |",
                f"| hands seen | {followed} |",
                f"| condition number | {tick.condition_number:.0f} |",
                f"| nearest contact (red when close) | {clearance} |",
                f"| also close | {also} |",
                f"| rejected frames | {rejected} |",
            ])
