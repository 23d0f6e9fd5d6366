"""Is the arm there, and is it doing what it is told? Two checks on the measured states.

``StateWatchdog``: the link is alive while measured states keep coming; none for longer
than ``link_timeout_s`` is a lost link. The count of states received, not their stamps,
says whether a new one came (the arm's clock is not the console's).

``TrackingMonitor``: the arm's measured joints should follow the command. With the error
``e_i = |q_cmd,i - q_meas,i|``, a fault is

    max_i e_i > tolerance   continuously for longer than   fault_s

so the ordinary lag of a moving arm (latency x speed, plus the servo's time constant)
passes, and an arm that is stuck, pushed or driven elsewhere does not.

A state near the command restarts that clock, which is right for one arm (it moved back)
but not for two sources on one topic (the arm and someone forging its states): the check
sees the newest state at each tick, and forged states interleaved with the arm's would
each time be forgiven by the next real one. So states far off, past ``far_rad`` (the pose
mismatch: no ordinary lag comes near it), have a clock of their own that states near the
command do not restart, only a quiet spell as long as ``fault_s`` with none far off:

    e_max(t_k) > far_rad   at ticks  t_0 < t_1 < ... < t_n,   t_{k+1} - t_k <= fault_s,
    t_n - t_0 >= fault_s

is a fault too. One stray state far off is forgiven; far-off states that keep coming are
not, whatever came in between.
"""

from __future__ import annotations

import math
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
    # States near the command came between the far-off ones: two sources on one topic?
    interleaved: bool = False

    def describe(self) -> str:
        text = f"{self.joint} is {self.error_rad:.2f} rad off for {self.for_s:.1f} s"
        if self.interleaved:
            text += (" in states that come between ones near the command"
                     " (a second source of joint states?)")
        return text


@dataclass
class _FarStates:
    """The far-off states seen lately: since when, the last, the worst, and whether states
    near the command came between them."""

    first_s: float
    last_s: float
    joint: int
    error_rad: float
    interleaved: bool = False


class TrackingMonitor:
    def __init__(self, joint_names: tuple[str, ...]) -> None:
        self.joint_names = joint_names
        self._since_s: float | None = None  # when the error went past the tolerance
        self._far: _FarStates | None = None

    def reset(self) -> None:
        self._since_s = None
        self._far = None

    def update(self, now_s: float, commanded: np.ndarray, measured: np.ndarray,
               tolerance_rad: float, fault_s: float,
               far_rad: float = math.inf) -> TrackingFault | None:
        """The fault, once the error has stayed past the tolerance for ``fault_s``, or
        states past ``far_rad`` have kept coming for ``fault_s`` (see the module)."""
        error = np.abs(np.asarray(commanded, float) - np.asarray(measured, float))
        worst = int(np.argmax(error))
        if not np.isfinite(error[worst]):
            # An unusable measurement says nothing about tracking (the link refuses those).
            return None
        far = self._far_off(now_s, worst, float(error[worst]), far_rad, fault_s)
        if far is not None:
            self.reset()
            return far
        if error[worst] <= tolerance_rad:
            self._since_s = None
            return None
        if self._since_s is None:
            self._since_s = now_s
        lasted = now_s - self._since_s
        if lasted < fault_s:
            return None
        self.reset()
        return TrackingFault(self.joint_names[worst], float(error[worst]), lasted)

    def _far_off(self, now_s: float, worst: int, error_rad: float, far_rad: float,
                 fault_s: float) -> TrackingFault | None:
        f = self._far
        if f is not None and now_s - f.last_s > fault_s:
            f = self._far = None  # a quiet spell: what came before is forgiven
        if error_rad <= far_rad:
            if f is not None:
                f.interleaved = True
            return None
        if f is None:
            self._far = _FarStates(now_s, now_s, worst, error_rad)
            return None
        f.last_s = now_s
        if error_rad > f.error_rad:
            f.joint, f.error_rad = worst, error_rad
        if now_s - f.first_s < fault_s:
            return None
        return TrackingFault(self.joint_names[f.joint], f.error_rad, now_s - f.first_s,
                             f.interleaved)
