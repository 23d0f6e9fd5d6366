"""Joint-limit clamp (pipeline stage 5): the last word before a command leaves the pipeline."""

from __future__ import annotations

import numpy as np


def clamp_to_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    clamped: np.ndarray = np.minimum(np.maximum(q, lower), upper)
    return clamped
