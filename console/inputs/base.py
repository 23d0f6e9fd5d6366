"""The input-source interface the control thread polls, and what some sources also do.

Every source is an ``InputSource``. A source may also say how it is (``Describing``),
start its script again (``Restartable``), take the 3D gizmo's target (``TakingTargets``),
count what it took and refused (``Counting``), show the operator the arm's state on its
own page (``TellingTheState``, ``ServingAPage``) and take only the page of the tab in
control (``KeyedPage``), or be a synthetic hand of a side and a scale (``SyntheticHand``,
``ScaledHand``). The control loop checks which with ``isinstance``.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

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


@runtime_checkable
class Describing(Protocol):
    def describe(self) -> str:
        """What the source says of itself (its connection, its device), for the operator."""


@runtime_checkable
class Restartable(Protocol):
    def restart(self, now_s: float) -> None:
        """Start again from the beginning at ``now_s`` (a scripted operator, a trial)."""


@runtime_checkable
class TakingTargets(Protocol):
    def set_target(self, target: pin.SE3) -> None:
        """Make the hand reach for ``target`` (base frame): the 3D gizmo's drag."""


@runtime_checkable
class Counting(Protocol):
    def counts(self) -> dict[str, int]:
        """Frames taken, and messages refused by reason."""


@runtime_checkable
class TellingTheState(Protocol):
    def tell_state(self, state: str, message: str,
                   lock: dict[str, Any] | None = None) -> None:
        """The arm's state for the source's own page, a few times a second."""


@runtime_checkable
class ServingAPage(Protocol):
    page_url: str  # the page the operator opens to feed this source


@runtime_checkable
class KeyedPage(Protocol):
    accept_key: str | None  # the key of the tab in control: its page's frames are taken
    known_keys: tuple[str, ...]  # every signed-in tab's page key (any other is wrong)


@runtime_checkable
class SyntheticHand(Protocol):
    hand_type: str  # the side it pretends to be: the pipeline's operating hand


@runtime_checkable
class ScaledHand(Protocol):
    scale_m_per_mm: float  # the pipeline's scale, to map a drag back to a hand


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
