"""Moving median over the last N samples per joint (pipeline stage 5, window 5): removes spikes."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class MedianFilter:
    _samples: deque[np.ndarray] = field(default_factory=deque, repr=False)

    def reset(self, x0: np.ndarray | None = None) -> None:
        self._samples.clear()
        if x0 is not None:
            self._samples.append(np.array(x0, dtype=float))

    def step(self, x: np.ndarray, window: int) -> np.ndarray:
        self._samples.append(np.array(x, dtype=float))
        while len(self._samples) > max(1, window):
            self._samples.popleft()
        median: np.ndarray = np.median(np.stack(self._samples), axis=0)
        return median
