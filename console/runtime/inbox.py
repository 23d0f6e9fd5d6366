"""The control loop's one way in: typed messages, checked before they are queued.

Whatever drives the loop (the browser UI in another process, the headless runner, a test)
sends these and nothing else; the loop applies them, in order, at the start of its next
tick. A message that is not one of them, or whose content is wrong, is refused with a
reason and changes nothing (``refusal``): it never moves the arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from console.params import Params
from console.pipeline.collision import KeepOutBox
from console.pipeline.controller import Command
from console.pipeline.trial import TrialSpec

RECORD_TOPICS = frozenset({"control", "ui"})  # the events a UI may add to the recording
MAX_EVENT_CHARS = 2000
MAX_KEY_CHARS = 128


@dataclass(frozen=True)
class SendCommand:
    """An operator command (start, pause, e-stop ...)."""

    command: Command


@dataclass(frozen=True)
class SetParams:
    """A whole new set of pipeline parameters."""

    params: Params


@dataclass(frozen=True)
class SetKeepOut:
    """Replace the keep-out volumes."""

    volumes: tuple[KeepOutBox, ...]


@dataclass(frozen=True)
class StartTrial:
    spec: TrialSpec


@dataclass(frozen=True)
class AbortTrial:
    pass


@dataclass(frozen=True)
class GizmoTarget:
    """Where the operator dragged the target gizmo (base frame): the gizmo input's hand."""

    rotation: tuple[float, ...]  # 3x3, row-major
    translation_m: tuple[float, float, float]

    @staticmethod
    def of(rotation: np.ndarray, translation_m: np.ndarray) -> GizmoTarget:
        return GizmoTarget(tuple(float(v) for v in np.asarray(rotation).reshape(9)),
                           (float(translation_m[0]), float(translation_m[1]),
                            float(translation_m[2])))

    def pose(self) -> pin.SE3:
        return pin.SE3(np.array(self.rotation).reshape(3, 3), np.array(self.translation_m))


@dataclass(frozen=True)
class WebKey:
    """The key a webcam or gamepad page must carry to drive the arm (the tab in control's);
    None: no page drives it. ``known``: every signed-in tab's page key (a page with one is
    this console's, driving or not; any other key is a wrong one, judged as a sign-in try)."""

    key: str | None
    known: tuple[str, ...] = ()


@dataclass(frozen=True)
class Viewers:
    """The signed-in tabs' watch keys (each tab's page reports on the loop's watch socket
    what it shows, and may stop the arm there), and the tab in control's, None: nobody."""

    keys: tuple[str, ...]
    holder: str | None


@dataclass(frozen=True)
class RecordEvent:
    """An event of the UI's for the run's recording (a hand-over of control, say)."""

    topic: str
    data: dict[str, Any]
    time_s: float


@dataclass(frozen=True)
class Stop:
    """Finish: stop the loop, close the link, the input and the recording."""


InboxMessage = (SendCommand | SetParams | SetKeepOut | StartTrial | AbortTrial | GizmoTarget
                | WebKey | Viewers | RecordEvent | Stop)
MESSAGE_TYPES = (SendCommand, SetParams, SetKeepOut, StartTrial, AbortTrial, GizmoTarget,
                 WebKey, Viewers, RecordEvent, Stop)
MAX_VIEWERS = 256


def _finite(values: tuple[Any, ...]) -> bool:
    return all(isinstance(v, float | int) and math.isfinite(v) for v in values)


def refusal(message: object) -> str | None:
    """Why this message must not be applied, or None when it may be."""
    if not isinstance(message, MESSAGE_TYPES):
        return f"not an inbox message: {type(message).__name__}"
    if isinstance(message, SendCommand) and not isinstance(message.command, Command):
        return f"unknown command {message.command!r}"
    if isinstance(message, SetParams):
        if not isinstance(message.params, Params):
            return "params must be a Params"
        try:
            message.params.validated()
        except ValueError as exc:
            return f"bad params: {exc}"
    if isinstance(message, SetKeepOut) and not (
            isinstance(message.volumes, tuple)
            and all(isinstance(v, KeepOutBox) for v in message.volumes)):
        return "keep-out volumes must be a tuple of KeepOutBox"
    if isinstance(message, StartTrial) and not isinstance(message.spec, TrialSpec):
        return "a trial needs a TrialSpec"
    if isinstance(message, GizmoTarget):
        if len(message.rotation) != 9 or len(message.translation_m) != 3 \
                or not _finite((*message.rotation, *message.translation_m)):
            return "a gizmo target needs 9 + 3 finite numbers"
        r = np.array(message.rotation, dtype=float).reshape(3, 3)
        with np.errstate(over="ignore", invalid="ignore"):  # huge numbers: refused below
            rotation = np.allclose(r @ r.T, np.eye(3), atol=1e-6) and np.linalg.det(r) > 0
        if not rotation:
            return "the gizmo's rotation is not a rotation"
    if isinstance(message, WebKey):
        if message.key is not None and not (
                isinstance(message.key, str) and 0 < len(message.key) <= MAX_KEY_CHARS):
            return "a web key is a short non-empty string or None"
        if not (isinstance(message.known, tuple) and len(message.known) <= MAX_VIEWERS
                and all(isinstance(k, str) and 0 < len(k) <= MAX_KEY_CHARS
                        for k in message.known)):
            return f"known web keys are a tuple of at most {MAX_VIEWERS} short keys"
    if isinstance(message, Viewers):
        keys = message.keys
        if not (isinstance(keys, tuple) and len(keys) <= MAX_VIEWERS
                and all(isinstance(k, str) and 0 < len(k) <= MAX_KEY_CHARS for k in keys)):
            return f"viewers are a tuple of at most {MAX_VIEWERS} short non-empty keys"
        if message.holder is not None and message.holder not in keys:
            return "the viewer in control must be one of the viewers"
    if isinstance(message, RecordEvent):
        if message.topic not in RECORD_TOPICS:
            return f"events of topic {message.topic!r} are not the UI's to record"
        if not isinstance(message.data, dict) or len(repr(message.data)) > MAX_EVENT_CHARS:
            return "an event's data is a small dict"
        if not _finite((message.time_s,)):
            return "an event's time must be finite"
    return None
