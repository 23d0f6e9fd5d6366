"""Alpha-beta filter per joint (study equations 4.17-4.23).

    predict:  x_p <- x_p + v_p dt          v_p <- v_p
    error:    e   =  x - x_p
    correct:  x_p <- x_p + alpha e         v_p <- v_p + beta e / dt

``dt`` is the filter's own sample-time parameter (the study's 0.5), not the loop period:
it sets how strongly the velocity estimate extrapolates. The study started x_p at zero;
here it starts at the arm's current joints, so switching on never pulls the arm to zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class AlphaBetaFilter:
    _x: np.ndarray | None = field(default=None, repr=False)
    _v: np.ndarray | None = field(default=None, repr=False)

    def reset(self, x0: np.ndarray) -> None:
        self._x = np.array(x0, dtype=float)
        self._v = np.zeros_like(self._x)

    def step(self, x: np.ndarray, alpha: float, beta: float, dt: float) -> np.ndarray:
        if self._x is None or self._v is None or self._x.shape != np.shape(x):
            self.reset(x)
            assert self._x is not None
            return self._x.copy()
        predicted = self._x + self._v * dt
        error = x - predicted
        self._x = predicted + alpha * error
        self._v = self._v + beta * error / dt
        return self._x.copy()
