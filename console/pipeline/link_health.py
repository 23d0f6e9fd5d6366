"""Is the arm there, and is it doing what it is told? Two checks on the measured states.

``StateWatchdog``: the link is alive while measured states keep coming; none for longer
than ``link_timeout_s`` is a lost link. The count of states received, not their stamps,
says whether a new one came (the arm's clock is not the console's).

``TrackingMonitor``: the arm's measured joints should follow the command. With the error
``e_i = |q_cmd,i - q_meas,i|``, a fault is

    max_i e_i > tolerance   continuously for longer than   fault_s

so the ordinary lag of a moving arm (latency x speed, plus the servo's time constant)
passes, and an arm that is stuck, pushed or driven elsewhere does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class StateWatchdog:
    def __init__(self) -> None:
        self._count: int | None = None
        self._last_s: float | None = None  # when the newest state was first seen

    def observe(self, state_count: int, now_s: float) -> None:
        if state_count != self._count:
            self._count = state_count
            if state_count > 0:
                self._last_s = now_s

    def age_s(self, now_s: float) -> float | None:
        """Time since the newest state came; None before the first."""
        return None if self._last_s is None else now_s - self._last_s

    def fresh(self, now_s: float, timeout_s: float) -> bool:
        age = self.age_s(now_s)
        return age is not None and age <= timeout_s


@dataclass(frozen=True)
class TrackingFault:
    joint: str
    error_rad: float
    for_s: float

    def describe(self) -> str:
        return f"{self.joint} is {self.error_rad:.2f} rad off for {self.for_s:.1f} s"


class TrackingMonitor:
    def __init__(self, joint_names: tuple[str, ...]) -> None:
        self.joint_names = joint_names
        self._since_s: float | None = None  # when the error went past the tolerance

    def reset(self) -> None:
        self._since_s = None

    def update(self, now_s: float, commanded: np.ndarray, measured: np.ndarray,
               tolerance_rad: float, fault_s: float) -> TrackingFault | None:
        """The fault, once the error has stayed past the tolerance for ``fault_s``."""
        error = np.abs(np.asarray(commanded, float) - np.asarray(measured, float))
        worst = int(np.argmax(error))
        if not np.isfinite(error[worst]):
            # An unusable measurement says nothing about tracking (the link refuses those).
            return None
        if error[worst] <= tolerance_rad:
            self._since_s = None
            return None
        if self._since_s is None:
            self._since_s = now_s
        lasted = now_s - self._since_s
        if lasted < fault_s:
            return None
        self._since_s = None
        return TrackingFault(self.joint_names[worst], float(error[worst]), lasted)
