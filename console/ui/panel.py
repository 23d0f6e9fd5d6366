"""The control panel: operator controls, live tuning, plots and figures."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import viser
import viser.uplot as uplot

from console.params import Params, SolveMode, load_params, save_params
from console.pipeline.collision import KeepOutBox
from console.pipeline.controller import Command
from console.pipeline.states import State
from console.runtime.loop import Snapshot
from console.ui.alerts import alert_html, set_content
from console.ui.tuning import CHOICES, RANGES, SWITCHES

PLOT_SECONDS = 6.0
PLOT_RATE_HZ = 10.0
AXIS_COLOURS = ("#e8474b", "#3aa657", "#3b6fd9")
JOINT_COLOURS = ("#e8474b", "#f08c2e", "#d1b000", "#3aa657", "#1aa3a3", "#3b6fd9", "#8e4fd1",
                 "#c4489b", "#7a7a7a", "#444444", "#a0522d")


class ControlPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        *,
        send: Callable[[Command], None],
        set_params: Callable[[Params], None],
        get_params: Callable[[], Params],
        robots: list[str],
        robot: str,
        inputs: list[str],
        input_spec: str,
        on_switch: Callable[[str, str], None],
        joint_names: tuple[str, ...],
        settings_path: Path,
        get_keep_out: Callable[[], tuple[KeepOutBox, ...]],
        set_keep_out: Callable[[tuple[KeepOutBox, ...]], None],
    ) -> None:
        self._send = send
        self._set_params = set_params
        self._get_params = get_params
        self._updating = False  # true while the panel writes controls itself
        self.input_status = ""  # what a live input says of itself (connection, device)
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
        for handle, cmd in ((self.start_button, Command.START),
                            (self.pause_button, Command.TOGGLE_PAUSE),
                            (self.home_button, Command.HOME),
                            (self.reset_button, Command.RESET),
                            (self.estop_button, Command.ESTOP)):
            handle.on_click(lambda _e, c=cmd: self._send(c))
        # viser delivers key-down only: each key is one command, never a hold.
        for label, key, cmd in (("Start", "S", Command.START),
                                ("Pause / resume", "space", Command.TOGGLE_PAUSE),
                                ("Emergency stop", "escape", Command.ESTOP)):
            gui.add_command(label, hotkey=key).on_trigger(lambda _e, c=cmd: self._send(c))

        with gui.add_folder("Robot and input"):
            self.robot_dropdown = gui.add_dropdown("Robot", robots, initial_value=robot)
            self.input_dropdown = gui.add_dropdown("Input", inputs, initial_value=input_spec)
            apply = self.switch_button = gui.add_button("Switch")
            apply.on_click(lambda _e: on_switch(self.robot_dropdown.value,
                                                self.input_dropdown.value))

        self.controls: dict[str, Any] = {}
        with gui.add_folder("Tuning"):
            p = get_params()
            for name, r in RANGES.items():
                value = getattr(p, name)
                is_int = isinstance(value, int)
                h = gui.add_slider(r.label, min=int(r.low) if is_int else r.low,
                                   max=int(r.high) if is_int else r.high,
                                   step=int(r.step) if is_int else r.step,
                                   initial_value=value)
                self.controls[name] = h
            for name, label in SWITCHES.items():
                self.controls[name] = gui.add_checkbox(label, initial_value=getattr(p, name))
            for name, options in CHOICES.items():
                self.controls[name] = gui.add_dropdown(
                    "IK solve mode", options, initial_value=getattr(p, name).value)
            for name, h in self.controls.items():
                h.on_update(lambda _e, n=name: self._control_changed(n))
            self.settings_path = gui.add_text("Settings file", initial_value=str(settings_path))
            save = self.save_button = gui.add_button("Save settings")
            load = self.load_button = gui.add_button("Load settings")
            reset = self.defaults_button = gui.add_button("Reset to defaults")
            save.on_click(lambda _e: self._save())
            load.on_click(lambda _e: self._load())
            reset.on_click(lambda _e: self._apply(Params(), "defaults restored"))
            self.tuning_note = gui.add_markdown("")

        self._get_keep_out = get_keep_out
        self._set_keep_out = set_keep_out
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
            add.on_click(lambda _e: self._add_keep_out())
            remove.on_click(lambda _e: self._remove_keep_out())
        self.show_keep_out(get_keep_out())

        with gui.add_folder("Plots"):
            empty = np.zeros(2)
            series_ee = [uplot.Series(label="t (s)")]
            for axis, colour in zip("xyz", AXIS_COLOURS, strict=True):
                series_ee.append(uplot.Series(label=f"{axis} asked", stroke=colour, width=1,
                                              dash=[6, 4]))
                series_ee.append(uplot.Series(label=f"{axis} done", stroke=colour, width=2))
            seconds = {"x": uplot.Scale(time=False)}
            self.ee_plot = gui.add_uplot((empty,) * 7, tuple(series_ee),
                                         title="Tool position (m): asked vs achieved",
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
        self._hist_target: deque[np.ndarray] = deque(maxlen=n)
        self._hist_ee: deque[np.ndarray] = deque(maxlen=n)
        self._hist_q: deque[np.ndarray] = deque(maxlen=n)
        self._next_plot = 0.0
        self._next_figures = 0.0

    def set_in_control(self, in_control: bool) -> None:
        """Enable the controls for the tab in control; others watch (emergency stop stays
        live for every signed-in tab)."""
        handles = [self.start_button, self.pause_button, self.home_button, self.reset_button,
                   self.robot_dropdown, self.input_dropdown, self.switch_button,
                   *self.controls.values(), self.settings_path, self.save_button,
                   self.load_button, self.defaults_button, self.keep_out_name,
                   self.keep_out_centre, self.keep_out_size, self.keep_out_add,
                   self.keep_out_remove, self.keep_out_remove_button]
        for h in handles:
            if h.disabled == in_control:
                h.disabled = not in_control

    # Tuning -------------------------------------------------------------------------------

    def _control_changed(self, name: str) -> None:
        if self._updating:
            return
        value = self.controls[name].value
        try:
            params = self._get_params().replace(**{name: value})
        except ValueError as exc:
            self.tuning_note.content = f"**Not applied:** {exc}"
            return
        self._set_params(params)
        self.tuning_note.content = f"{RANGES[name].label if name in RANGES else name} = {value}"

    def _apply(self, params: Params, note: str) -> None:
        self._set_params(params)
        self.show_params(params)
        self.tuning_note.content = note

    def show_params(self, params: Params) -> None:
        self._updating = True
        try:
            for name, h in self.controls.items():
                v = getattr(params, name)
                h.value = v.value if isinstance(v, SolveMode) else v
        finally:
            self._updating = False

    def _save(self) -> None:
        path = Path(self.settings_path.value)
        try:
            save_params(self._get_params(), path)
            self.tuning_note.content = f"saved to `{path}`"
        except OSError as exc:
            self.tuning_note.content = f"**Not saved:** {exc}"

    def _load(self) -> None:
        path = Path(self.settings_path.value)
        try:
            self._apply(load_params(path), f"loaded `{path}`")
        except (OSError, ValueError) as exc:
            self.tuning_note.content = f"**Not loaded:** {exc}"

    # Keep-out volumes ---------------------------------------------------------------------

    def show_keep_out(self, volumes: tuple[KeepOutBox, ...]) -> None:
        lines = [f"- **{b.name}**{' (yours)' if b.added_by_operator else ''}: centre "
                 f"{', '.join(f'{v:.2f}' for v in b.centre_m)} m, size "
                 f"{', '.join(f'{v:.2f}' for v in b.size_m)} m" for b in volumes]
        self.keep_out_list.content = "\n".join(lines) or "none"
        mine = tuple(b.name for b in volumes if b.added_by_operator)
        self.keep_out_remove.options = mine or ("(none)",)

    def _add_keep_out(self) -> None:
        volumes = self._get_keep_out()
        name = self.keep_out_name.value.strip()
        try:
            if any(b.name == name for b in volumes):
                raise ValueError(f"there is already a volume called {name!r}")
            box = KeepOutBox(name, tuple(self.keep_out_centre.value),
                             tuple(self.keep_out_size.value), added_by_operator=True)
        except ValueError as exc:
            self.keep_out_note.content = f"**Not added:** {exc}"
            return
        self._set_keep_out((*volumes, box))
        self.keep_out_note.content = f"added **{name}**"

    def _remove_keep_out(self) -> None:
        name = self.keep_out_remove.value
        volumes = self._get_keep_out()
        if not any(b.name == name and b.added_by_operator for b in volumes):
            self.keep_out_note.content = "**Nothing removed:** only volumes you added can go"
            return
        self._set_keep_out(tuple(b for b in volumes if b.name != name))
        self.keep_out_note.content = f"removed **{name}**"

    # Each UI frame ------------------------------------------------------------------------

    def draw(self, snap: Snapshot) -> None:
        tick = snap.tick
        seen = tick.state is not State.HAND_LOST and tick.hand_confidence > 0
        confidence = f"{tick.hand_confidence:.2f}" if seen else "no hand"
        lines = [f"### {tick.state.value.replace('_', ' ').upper()}", tick.message]
        if tick.state is State.UNREACHABLE and "not reachable" not in tick.message:
            lines.append("**Position not reachable**")
        if tick.notice:
            lines.append(f"*{tick.notice}*")
        lines.append(f"Hand confidence: {confidence}")
        if self.input_status:
            lines.append(f"Input: {self.input_status}")
        if self.link_status:
            lines.append(f"Link: {self.link_status}")
        set_content(self.status, "\n\n".join(lines))
        set_content(self.alert, alert_html(tick.state, tick.message))
        now = time.monotonic()
        if tick.target_pose is not None:
            target = tick.target_pose.translation
        else:
            target = tick.ee_pose.translation
        if now >= self._next_plot:
            self._next_plot = now + 1.0 / PLOT_RATE_HZ
            self._hist_t.append(tick.time_s)
            self._hist_target.append(np.array(target))
            self._hist_ee.append(tick.ee_pose.translation.copy())
            self._hist_q.append(tick.q.copy())
            t = np.array(self._hist_t)
            asked = np.array(self._hist_target)
            done = np.array(self._hist_ee)
            cols: list[np.ndarray] = [t]
            for i in range(3):
                cols += [asked[:, i], done[:, i]]
            self.ee_plot.data = tuple(cols)
            q = np.array(self._hist_q)
            self.q_plot.data = (t, *[q[:, i] for i in range(q.shape[1])])
        if now >= self._next_figures:
            self._next_figures = now + 0.5
            s = snap.stats
            rejected = ", ".join(f"{k}: {v}" for k, v in sorted(s.rejections.items())) or "none"
            clearance = tick.clearance.describe() if tick.clearance is not None \
                else "collision check off"
            self.figures.content = "\n".join([
                "| figure | value |", "|---|---|",
                f"| control loop | {s.loop_hz:.1f} Hz, {s.late_fraction:.2%} late |",
                f"| tick time p50 | {s.tick_ms_p50:.2f} ms |",
                f"| IK time p50 | {s.ik_ms_p50:.2f} ms |",
                f"| input rate | {s.input_hz:.1f} Hz |",
                f"| frame to link p50 | {s.latency_ms_p50:.2f} ms |",
                f"| condition number | {tick.condition_number:.0f} |",
                f"| nearest contact | {clearance} |",
                f"| rejected frames | {rejected} |",
            ])
