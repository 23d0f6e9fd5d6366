"""What the live console and the replay viewer show alike: the red banner for states that
stop the arm for a fault, and text that is sent to the browser only when it changes."""

from __future__ import annotations

import html
from typing import Any

from console.pipeline.states import State

ALERT_STATES = frozenset({State.LINK_LOST, State.TRACKING_FAULT, State.ESTOP,
                          State.POSE_MISMATCH, State.DISPLAY_STOPPED})
_STYLE = ("background:#c62828;color:#ffffff;padding:8px 12px;border-radius:6px;"
          "font-weight:600;font-family:sans-serif;font-size:0.95em")


# Each state's name in words, for headings and the scene's label.
STATE_TITLES: dict[State, str] = {
    State.WAITING: "Waiting", State.RUNNING: "Running", State.PAUSED: "Paused",
    State.LOCKED: "Locked", State.UNREACHABLE: "Out of reach", State.HAND_LOST: "Hand lost",
    State.LINK_LOST: "Link lost", State.TRACKING_FAULT: "Not following",
    State.ESTOP: "Emergency stop", State.HOMING: "Homing", State.POSE_MISMATCH: "Pose mismatch",
    State.DISPLAY_STOPPED: "Display stopped",
}


# Each state's colour where it is shown at a glance (the tab's pinned state): red where
# the arm stopped for a fault or the stop, amber where it holds for the operator, green
# while it follows.
_HOLDING = frozenset({State.WAITING, State.PAUSED, State.LOCKED, State.UNREACHABLE,
                      State.HAND_LOST, State.HOMING})


def state_colour(state: State) -> str:
    if state in ALERT_STATES:
        return "#c62828"
    return "#b26a00" if state in _HOLDING else "#2e7d32"


def alert_html(state: State, message: str) -> str:
    """A red banner with the fault's message (each says what happened: it is the heading
    too), or "" when there is none."""
    if state not in ALERT_STATES:
        return ""
    return f'<div class="console-alert" style="{_STYLE}">{html.escape(message)}</div>'


def loop_down_html(reason: str | None) -> str:
    """The red banner of a control loop that is not running, or "" while it runs."""
    if reason is None:
        return ""
    return (f'<div class="console-alert loop-down" style="{_STYLE}">CONTROL LOOP DOWN: '
            f"{html.escape(reason)}. Nothing is sent to the arm; the simulated arm holds "
            "where it was. Restart the loop to go on: the arm comes back locked.</div>")


def set_content(handle: Any, content: str) -> None:
    """Set a markdown or HTML handle's content; viser sends every assignment to every tab,
    so an unchanged text (most UI frames) is not assigned."""
    if handle.content != content:
        handle.content = content
