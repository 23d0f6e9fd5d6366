"""Dead band (the study's "bounds", pipeline stage 3).

Each component of the target offset only moves when the new value differs from the
value last let through by more than its threshold, so hand tremor leaves the arm still:

    y_i <- x_i   if |x_i - y_i| > threshold_i,   else y_i unchanged
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class DeadBand:
    _held: np.ndarray | None = field(default=None, repr=False)

    def reset(self, value: np.ndarray | None = None) -> None:
        self._held = None if value is None else np.array(value, dtype=float)

    def step(self, x: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
        if self._held is None:
            self._held = np.array(x, dtype=float)
        else:
            move = np.abs(x - self._held) > thresholds
            self._held = np.where(move, x, self._held)
        return self._held.copy()


@dataclass
class Play:
    """A dead band without the jump (mechanical play, backlash): the output stays put
    while the input moves within ``radius`` of it, and beyond that is dragged along at
    exactly that distance behind, continuously:

        y <- y + (x - y) max(0, 1 - r / |x - y|)

    over a vector (the target's position, or its rotation). A still hand's leftover
    noise never moves the tool; a moving one is followed with a lag of r / speed, and
    nothing jumps when the input leaves the band (the study's dead band jumps by the
    whole excess).
    """

    _held: np.ndarray | None = field(default=None, repr=False)

    def reset(self, value: np.ndarray | None = None) -> None:
        self._held = None if value is None else np.array(value, dtype=float)

    def step(self, x: np.ndarray, radius: float) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self._held is None or self._held.shape != x.shape:
            self._held = x.copy()
            return x.copy()
        d = x - self._held
        n = float(np.linalg.norm(d))
        if n > radius:
            self._held = self._held + d * (1.0 - radius / n)
        return self._held.copy()
