"""The study's buoy trial (study sections 3.3 and 5.2) as a clocked state machine.

Touch the left buoy, stay in contact for ``hold_s`` (10 s) while a countdown runs, then
touch the right buoy. Losing contact during the hold restarts the count. Over
``time_limit_s`` (5 min 30 s) from the start is a failed trial. Reported, as the study
measured them:

    left_buoy_s   start -> the touch of the left buoy that began the completed hold
    right_buoy_s  end of that hold -> touching the right buoy
    total_s       start -> touching the right buoy

The clock is whatever the caller passes (the control loop's time), and contact comes in
from outside (``pipeline.touch``), so the trial is pure bookkeeping and tests drive it with
any timeline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

HOLD_S = 10.0
TIME_LIMIT_S = 330.0


@dataclass(frozen=True)
class Buoy:
    name: str
    centre_m: tuple[float, float, float]  # base frame
    radius_m: float

    def __post_init__(self) -> None:
        if len(self.centre_m) != 3 or not all(math.isfinite(v) for v in self.centre_m):
            raise ValueError(f"buoy {self.name!r}: the centre needs 3 finite numbers")
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise ValueError(f"buoy {self.name!r}: the radius must be > 0 m")


@dataclass(frozen=True)
class TrialSpec:
    left: Buoy
    right: Buoy
    hold_s: float = HOLD_S
    time_limit_s: float = TIME_LIMIT_S

    def __post_init__(self) -> None:
        if not (self.hold_s > 0 and self.time_limit_s > self.hold_s):
            raise ValueError("a trial needs hold_s > 0 and a time limit longer than the hold")


class TrialPhase(StrEnum):
    READY = "ready"
    TO_LEFT = "to left buoy"
    HOLDING_LEFT = "holding the left buoy"
    TO_RIGHT = "to right buoy"
    COMPLETED = "completed"
    FAILED = "failed"
    ABORTED = "aborted"


ACTIVE = frozenset({TrialPhase.TO_LEFT, TrialPhase.HOLDING_LEFT, TrialPhase.TO_RIGHT})
ENDED = frozenset({TrialPhase.COMPLETED, TrialPhase.FAILED, TrialPhase.ABORTED})


@dataclass(frozen=True)
class TrialStatus:
    phase: TrialPhase
    elapsed_s: float
    hold_remaining_s: float | None  # while holding the left buoy
    left_buoy_s: float | None
    right_buoy_s: float | None
    total_s: float | None
    touching: frozenset[str]
    reason: str = ""  # why it failed or was aborted
    started_s: float = 0.0  # clock time of the start: tells one trial from the next

    @property
    def ended(self) -> bool:
        return self.phase in ENDED

    def describe(self) -> str:
        p = self.phase
        if p is TrialPhase.READY:
            return "Trial ready: press Start trial"
        if p is TrialPhase.HOLDING_LEFT:
            return f"Holding the left buoy: {self.hold_remaining_s:.1f} s to go"
        if p in ACTIVE:
            return f"Trial {self.elapsed_s:.1f} s: {p.value}"
        if p is TrialPhase.COMPLETED:
            return (f"Completed in {self.total_s:.1f} s (left buoy at "
                    f"{self.left_buoy_s:.1f} s, right buoy {self.right_buoy_s:.1f} s after)")
        return f"Trial {p.value}: {self.reason}"


class BuoyTrial:
    def __init__(self, spec: TrialSpec) -> None:
        self.spec = spec
        self._reset()

    def _reset(self) -> None:
        self.phase = TrialPhase.READY
        self._t0 = 0.0
        self._now = 0.0
        self._touch_at: float | None = None  # start of the current contact with the left
        self._left_at: float | None = None  # the touch that began the completed hold
        self._hold_done_at: float | None = None
        self._right_at: float | None = None
        self._ended_at: float | None = None
        self._reason = ""
        self._touching: frozenset[str] = frozenset()

    @property
    def active(self) -> bool:
        return self.phase in ACTIVE

    def start(self, now_s: float) -> None:
        self._reset()
        self.phase = TrialPhase.TO_LEFT
        self._t0 = self._now = now_s

    def abort(self, now_s: float, reason: str = "aborted by the operator") -> None:
        if self.active:
            self._end(now_s, TrialPhase.ABORTED, reason)

    def _end(self, now_s: float, phase: TrialPhase, reason: str = "") -> None:
        self.phase = phase
        self._ended_at = now_s
        self._reason = reason

    def update(self, now_s: float, touching: frozenset[str]) -> TrialStatus:
        """Advance to ``now_s`` with the buoys (by name) the hand touches now."""
        self._touching = touching
        if not self.active:
            return self.status()
        self._now = now_s
        left, right = self.spec.left.name, self.spec.right.name
        if self.phase is TrialPhase.TO_RIGHT and right in touching:
            self._right_at = now_s
            self._end(now_s, TrialPhase.COMPLETED)
            return self.status()
        if now_s - self._t0 > self.spec.time_limit_s:
            self._end(now_s, TrialPhase.FAILED,
                      f"not completed within the {self.spec.time_limit_s:.0f} s limit")
            return self.status()
        if self.phase is TrialPhase.TO_LEFT and left in touching:
            self._touch_at = now_s
            self.phase = TrialPhase.HOLDING_LEFT
        elif self.phase is TrialPhase.HOLDING_LEFT:
            assert self._touch_at is not None
            if left not in touching:
                self._touch_at = None  # contact lost: the count starts again
                self.phase = TrialPhase.TO_LEFT
            elif now_s - self._touch_at >= self.spec.hold_s:
                self._left_at = self._touch_at
                self._hold_done_at = now_s
                self.phase = TrialPhase.TO_RIGHT
        return self.status()

    def status(self) -> TrialStatus:
        end = self._ended_at if self._ended_at is not None else self._now
        hold = None
        if self.phase is TrialPhase.HOLDING_LEFT and self._touch_at is not None:
            hold = max(0.0, self.spec.hold_s - (self._now - self._touch_at))

        def since_start(t: float | None) -> float | None:
            return None if t is None else t - self._t0

        right = None
        if self._right_at is not None and self._hold_done_at is not None:
            right = self._right_at - self._hold_done_at
        return TrialStatus(
            phase=self.phase,
            elapsed_s=0.0 if self.phase is TrialPhase.READY else end - self._t0,
            hold_remaining_s=hold, left_buoy_s=since_start(self._left_at),
            right_buoy_s=right, total_s=since_start(self._right_at),
            touching=self._touching, reason=self._reason, started_s=self._t0,
        )
