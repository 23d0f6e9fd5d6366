"""The buoy trial in the panel: start / abort, the results table, the questionnaire, CSV
export and the comparison of inputs. Only the tab in control acts (``may_act``); operator
names and inputs come from users and files, so they are escaped."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import viser
import viser.uplot as uplot

from console.pipeline.trial import TrialStatus
from console.recording.trial_results import (
    QUESTIONS,
    InputSummary,
    TrialRecord,
    TrialResults,
    compare_inputs,
)
from console.ui.actions import ConsoleActions
from console.web.escape import md

RECENT_ROWS = 8


def _s(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


# Short column names for the questionnaire's items (the full question on hover).
QUESTION_LABELS = {"intuitive": "intuitive", "easy_break": "break", "tired_or_sore": "tired",
                   "precise": "precise", "in_control": "control"}


def _question_header(name: str) -> str:
    return f'<abbr title="{QUESTIONS[name]}">{QUESTION_LABELS[name]}</abbr>'


def results_table(records: tuple[TrialRecord, ...]) -> str:
    """The newest trials, narrow enough for the panel: who and with what in one cell (the
    robot and settings small under it), the study's three times and the outcome."""
    rows = ["| operator, input | left (s) | right (s) | total (s) | outcome |",
            "|---|---|---|---|---|"]
    for r in records[-RECENT_ROWS:][::-1]:
        rated = ", rated" if r.questionnaire else ""
        rows.append(f"| {md(r.operator, 60)}, {md(r.input, 80)}<br><small>{md(r.robot, 40)}"
                    f" · {md(r.preset, 40)}</small> | {_s(r.left_buoy_s)} | "
                    f"{_s(r.right_buoy_s)} | {_s(r.total_s)} | {r.outcome}{rated} |")
    if not records:
        rows.append("| no trials yet | | | | |")
    return "\n".join(rows)


def comparison_table(summaries: list[InputSummary]) -> str:
    """Per input (numbered as on the plot): the times, then the mean ratings (1-5)."""
    if not summaries:
        return "No completed or failed trials yet."
    times = ["| input | trials | done | total (s) | left (s) |", "|---|---|---|---|---|"]
    ratings = ["| input | " + " | ".join(_question_header(q) for q in QUESTIONS) + " |",
               "|" + "---|" * (1 + len(QUESTIONS))]
    for i, s in enumerate(summaries, start=1):
        spread = "-" if s.total_mean_s is None else f"{s.total_mean_s:.1f} ± {s.total_sd_s:.1f}"
        times.append(f"| #{i} | {s.trials} | {s.completion_rate:.0%} | {spread} | "
                     f"{_s(s.left_mean_s)} |")
        ratings.append(f"| #{i} | " + " | ".join(
            f"{s.questionnaire_means[q]:.1f}" if q in s.questionnaire_means else "-"
            for q in QUESTIONS) + " |")
    names = "  \n".join(f"#{i}: {md(s.input, 80)}" for i, s in enumerate(summaries, start=1))
    return "\n".join(times) + "\n\n" + names + "\n\nMean ratings (1 low, 5 high):\n\n" \
        + "\n".join(ratings)


def plot_layout(summaries: list[InputSummary]) -> tuple[dict[str, uplot.Scale],
                                                          tuple[uplot.Axis, ...]]:
    """The comparison plot's scales and axes for these inputs: one tick per input (#1,
    #2, ...) with room either side, and the times' axis from 0 to above the highest
    mean + sd (uPlot's own range would clip the top point)."""
    n = max(1, len(summaries))
    top = max([(s.total_mean_s or 0.0) + (s.total_sd_s or 0.0) for s in summaries] + [1.0])
    scales = {"x": uplot.Scale(time=False, range=(0.5, n + 0.5)),
              "y": uplot.Scale(range=(0.0, round(top * 1.15 + 0.5))),
              "pct": uplot.Scale(range=(0.0, 105.0))}
    axes = (uplot.Axis(scale="x", label="input", splits=tuple(float(i) for i in range(1, n + 1)),
                       values=tuple(f"#{i}" for i in range(1, n + 1))),
            uplot.Axis(scale="y", label="total time (s)"),
            uplot.Axis(scale="pct", side=1, label="completed (%)", grid={"show": False}))
    return scales, axes


class TrialPanel:
    def __init__(self, gui: viser.GuiApi, results: TrialResults, actions: ConsoleActions, *,
                 may_act: Callable[[], bool], available: bool,
                 order: float | None = None) -> None:
        """``order``: where in the panel its folders go (viser's order; None: last)."""
        self.results = results
        self._may_act = may_act
        self._available = available
        self._in_control = True
        self._actions = actions
        self.answer_for: str | None = None  # the trial the questionnaire is about
        def place(k: int) -> float | None:
            return None if order is None else order + 0.01 * k

        with gui.add_folder("Buoy trial", order=place(0), expand_by_default=False):
            self.status = gui.add_markdown("Trial ready: press Start trial" if available else
                                           "This robot has no buoys in its settings")
            self.operator = gui.add_text("Operator", initial_value="anonymous")
            self.start_button = gui.add_button("Start trial", disabled=not available)
            self.abort_button = gui.add_button("Abort trial", disabled=True)
            self.start_button.on_click(
                self._acting(lambda _e: actions.start_trial(self.operator.value)))
            self.abort_button.on_click(self._acting(lambda _e: actions.abort_trial()))
            self.table = gui.add_markdown(results_table(results.records))
            export = gui.add_button("Export CSV")
            export.on_click(self._acting(self._export))
            self.note = gui.add_markdown(md(results.note))
        with gui.add_folder("Questionnaire", order=place(1), expand_by_default=False):
            self.question_note = gui.add_markdown("Finish a trial, then rate it here.")
            self.ratings = {name: gui.add_slider(text, min=1, max=5, step=1, initial_value=3)
                            for name, text in QUESTIONS.items()}
            self.save_answers = gui.add_button("Save answers", disabled=True)
            self.save_answers.on_click(self._acting(lambda _e: self._save_answers()))
        with gui.add_folder("Compare inputs", order=place(2), expand_by_default=False):
            series = (uplot.Series(label="input #"),
                      uplot.Series(label="total mean (s)", stroke="#3b6fd9", width=0,
                                   points={"show": True, "size": 12}),
                      uplot.Series(label="mean - sd", stroke="#3b6fd9", width=0, dash=(4, 4),
                                   points={"show": True, "size": 6}),
                      uplot.Series(label="mean + sd", stroke="#3b6fd9", width=0, dash=(4, 4),
                                   points={"show": True, "size": 6}),
                      uplot.Series(label="completed (%)", stroke="#3aa657", width=0,
                                   scale="pct", points={"show": True, "size": 10}))
            scales, axes = plot_layout([])
            self.plot = gui.add_uplot((np.zeros(1),) * 5, series, title="Per input",
                                      aspect=1.3, scales=scales, axes=axes)
            self.compare = gui.add_markdown("")
        self.show_results()

    def _acting(self, action: Callable[[Any], None]) -> Callable[[Any], None]:
        """A handler that runs ``action`` only while this tab is in control."""

        def handler(event: Any) -> None:
            if self._may_act():
                action(event)
            else:
                self.note.content = "**Not in control:** take control first."

        return handler

    def show_results(self) -> None:
        records = self.results.records
        self.table.content = results_table(records)
        summaries = compare_inputs(records)
        self.compare.content = comparison_table(summaries)
        if summaries:
            self.plot.scales, self.plot.axes = plot_layout(summaries)
            x = np.arange(1, len(summaries) + 1, dtype=float)
            mean = np.array([np.nan if s.total_mean_s is None else s.total_mean_s
                             for s in summaries])
            sd = np.array([np.nan if s.total_sd_s is None else s.total_sd_s
                           for s in summaries])
            pct = np.array([100.0 * s.completion_rate for s in summaries])
            self.plot.data = (x, mean, mean - sd, mean + sd, pct)

    def recorded(self, record: TrialRecord) -> None:
        """A trial just ended and was kept: show it and ask about it."""
        self.show_results()
        self.answer_for = record.id
        self.save_answers.disabled = False
        self.question_note.content = (f"Rate the trial of **{md(record.operator, 60)}** "
                                      f"({md(record.input, 80)}, {record.outcome}), "
                                      "1 low to 5 high:")

    def _save_answers(self) -> None:
        if self.answer_for is None:
            return
        answers = {name: int(h.value) for name, h in self.ratings.items()}
        try:
            self.results.set_questionnaire(self.answer_for, answers)
        except (ValueError, OSError) as exc:
            self.question_note.content = f"**Not saved:** {md(exc)}"
            return
        self.question_note.content = "Answers saved with the trial."
        self.save_answers.disabled = True
        self.answer_for = None
        self.show_results()

    def _export(self, event: viser.GuiEvent) -> None:
        try:
            path = self.results.export_csv()
        except OSError as exc:
            self.note.content = f"**Not exported:** {md(exc)}"
            return
        self.note.content = f"exported to {md(path)}"
        if event.client is not None:
            event.client.send_file_download("trials.csv", path.read_bytes(), save_immediately=True)

    def set_in_control(self, in_control: bool) -> None:
        self._in_control = in_control
        self.operator.disabled = not in_control
        if not in_control:
            self.start_button.disabled = self.abort_button.disabled = True
            self.save_answers.disabled = True
        else:
            self.start_button.disabled = not self._available
            self.save_answers.disabled = self.answer_for is None

    def draw(self, status: TrialStatus | None) -> None:
        if status is None:
            return
        text = md(status.describe())
        if self.status.content != text:
            self.status.content = text
        active = not status.ended and status.phase.value != "ready"
        if not self._in_control:
            return
        if self.abort_button.disabled == active:
            self.abort_button.disabled = not active
            self.start_button.disabled = active
