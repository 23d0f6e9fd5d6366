"""Dead band (the study's "bounds", SPEC stage 3).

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
