"""Moving mean over the last N samples (pipeline stage 3, window 4).

Positions average plainly; angles (the components named in ``angular``) average on the
circle, atan2(mean sin, mean cos), so a window straddling +-pi does not average to zero.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class MeanFilter:
    angular: tuple[int, ...] = ()
    _samples: deque[np.ndarray] = field(default_factory=deque, repr=False)

    def reset(self) -> None:
        self._samples.clear()

    def step(self, x: np.ndarray, window: int) -> np.ndarray:
        self._samples.append(np.array(x, dtype=float))
        while len(self._samples) > max(1, window):
            self._samples.popleft()
        stack = np.stack(self._samples)
        out: np.ndarray = stack.mean(axis=0)
        for i in self.angular:
            out[i] = np.arctan2(np.sin(stack[:, i]).mean(), np.cos(stack[:, i]).mean())
        return out
