"""The input-source interface the control thread polls, and what some sources also do.

Every source is an ``InputSource`` (poll, finished, close). What a source may do beyond
that is one base class with a default for each (``SourceFeatures``): say how it is, count
what it took and refused, start its script again, take the 3D gizmo's target, show the
operator the arm's state on its own page, take only the page of the tab in control, be a
synthetic hand of a side and a scale. A source class derives from it and overrides what
it does; the control loop calls them all on ``features_of(source)``, so a source that
does not have one does nothing (and a gizmo target it cannot take is refused, counted).
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

from console.pipeline.leap import ParsedFrame

if TYPE_CHECKING:
    import pinocchio as pin


class InputSource(Protocol):
    def poll(self, now_s: float) -> Sequence[str | ParsedFrame]:
        """Frames that became available up to ``now_s`` (seconds since the run began):
        their JSON text, or frames the source parsed on its own thread."""

    @property
    def finished(self) -> bool:
        """True once a finite source has delivered its last frame."""

    def close(self) -> None: ...


class SourceFeatures:
    """The optional features of a source, each with its default (none)."""

    page_url: str | None = None  # the page the operator opens to feed this source
    takes_targets = False  # it takes the 3D gizmo's target (``set_target``)

    def describe(self) -> str:
        """What the source says of itself (its connection, its device), for the operator."""
        return ""

    def counts(self) -> dict[str, int]:
        """Frames taken, and messages refused by reason."""
        return {}

    def restart(self, now_s: float) -> None:
        """Start again from the beginning at ``now_s`` (a scripted operator, at a trial's
        start); by default there is nothing to start again."""

    def set_target(self, target: pin.SE3) -> None:
        """Make the hand reach for ``target`` (base frame): the 3D gizmo's drag. Only
        called when ``takes_targets``."""
        raise NotImplementedError(f"{type(self).__name__} takes no gizmo target")

    def tell_state(self, state: str, message: str,
                   lock: dict[str, Any] | None = None) -> None:
        """The arm's state for the source's own page, a few times a second."""

    def set_page_keys(self, accept: str | None, known: tuple[str, ...]) -> None:
        """``accept``: the key of the tab in control (its page's frames are taken);
        ``known``: every signed-in tab's page key (any other is wrong)."""

    def set_operating_hand(self, side: str) -> None:
        """A synthetic hand pretends to be this side: the pipeline's operating hand."""

    def set_scale(self, scale_m_per_mm: float) -> None:
        """The pipeline's scale, for a source that maps a target back to a hand."""


_NO_FEATURES = SourceFeatures()


def features_of(source: object) -> SourceFeatures:
    """What ``source`` does beyond ``InputSource`` (the defaults for a plain one)."""
    return source if isinstance(source, SourceFeatures) else _NO_FEATURES


class FrameQueue:
    """Frames a live source's own thread receives, waiting for the control thread's poll.

    Bounded: when the loop stalls the oldest frames go first (the newest hand is what
    matters), and how many went is counted."""

    def __init__(self, max_frames: int) -> None:
        self._frames: deque[str] = deque(maxlen=max_frames)
        self._lock = threading.Lock()
        self.dropped = 0

    def push(self, frame: str) -> None:
        with self._lock:
            if len(self._frames) == self._frames.maxlen:
                self.dropped += 1
            self._frames.append(frame)

    def drain(self) -> list[str]:
        with self._lock:
            out = list(self._frames)
            self._frames.clear()
        return out
