"""How well the tool follows the hand: lag, error and jitter, from time series.

``best_lag``: the time shift tau (to ``max_lag_s``) that best aligns the tool's path
with the hand's, minimising the mean of |tool(t) - hand(t - tau)|^2 over the samples
(the hand's path interpolated at t - tau): the end-to-end delay an operator feels
(negative: a prediction leads the hand).
``path_speed``: the tool's path length per second, the jitter of a tool that should stand
still. ``LiveFidelity`` keeps the last few seconds of a running console (the hand's own
target before any filter, and the commanded tool) and gives both figures as it goes.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

LAG_STEP_S = 0.001


def shifted(t: np.ndarray, tt: np.ndarray, values: np.ndarray, shift_s: float) -> np.ndarray:
    """values (sampled at tt, rows) at the times t - shift, linearly interpolated."""
    return np.stack([np.interp(t - shift_s, tt, values[:, i]) for i in range(values.shape[1])],
                    axis=1)


def best_lag(t: np.ndarray, actual: np.ndarray, tt: np.ndarray, truth: np.ndarray,
             max_lag_s: float = 0.5, step_s: float = LAG_STEP_S,
             min_lag_s: float = 0.0) -> tuple[float, float]:
    """(tau, RMS at tau) over the rows of ``actual`` at times ``t``, against ``truth``
    sampled at times ``tt``; tau from ``min_lag_s`` (negative: the tool leads) to
    ``max_lag_s``."""
    best = (0.0, np.inf)
    for shift in np.arange(min_lag_s, max_lag_s + step_s / 2, step_s):
        err = actual - shifted(t, tt, truth, shift)
        mse = float(np.mean(np.sum(err * err, axis=1)))
        if mse < best[1]:
            best = (float(shift), mse)
    return best[0], float(np.sqrt(best[1]))


def best_lag_uniform(t: np.ndarray, actual: np.ndarray, truth: np.ndarray,
                     max_lag_s: float) -> float:
    """``best_lag`` for two paths sampled at the same, about even, times (a running
    console's ticks), cheap enough for its control thread: the error for every whole
    number of samples' shift at once, then a parabola through the best three for the
    fraction of a sample."""
    step = float(t[-1] - t[0]) / max(1, len(t) - 1)
    shifts = int(max_lag_s / step)
    n = len(t) - shifts
    if step <= 0 or n < 2:
        return 0.0
    windows = np.lib.stride_tricks.sliding_window_view(truth, n, axis=0)  # (shifts+1, d, n)
    err = windows[::-1] - actual[shifts:].T[None, :, :]
    mse = np.einsum("kdn,kdn->k", err, err)
    k = int(np.argmin(mse))
    if shifts < 2:
        return k * step
    # The parabola through the best three (at either end, the three nearest it: a lag
    # under half a sample is still found, not read as none), its vertex kept within the
    # shifts searched.
    mid = min(max(k, 1), shifts - 1)
    below, at, above = mse[mid - 1], mse[mid], mse[mid + 1]
    curve = below - 2 * at + above
    vertex = float(mid + 0.5 * (below - above) / curve) if curve > 0 else float(k)
    return min(max(vertex, 0.0), float(shifts)) * step


def rms_distance(a: np.ndarray, b: np.ndarray) -> float:
    d = a - b
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if len(d) else 0.0


def path_speed(t: np.ndarray, positions: np.ndarray) -> float:
    """Path length per second."""
    if len(t) < 2 or t[-1] <= t[0]:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1)) / (t[-1] - t[0]))


@dataclass(frozen=True)
class LiveFigures:
    lag_ms: float | None  # None while the hand has not moved enough to tell
    jitter_mm_s: float | None  # None while the hand is moving


class LiveFidelity:
    """The lag and jitter of a running console over its last ``window_s``."""

    # How far the hand's target (smoothed over SMOOTH_S, so tracker noise does not count)
    # went: this much, and the lag can be told; at most the other, and the tool should
    # stand still.
    MOVING_MM = 15.0
    STILL_MM = 5.0
    SMOOTH_S = 0.2

    def __init__(self, window_s: float = 3.0, max_lag_s: float = 0.4) -> None:
        self.window_s = window_s
        self.max_lag_s = max_lag_s
        self._samples: deque[tuple[float, np.ndarray, np.ndarray]] = deque()


    def add(self, t_s: float, hand_target_m: np.ndarray, tool_m: np.ndarray) -> None:
        self._samples.append((t_s, np.asarray(hand_target_m, float), np.asarray(tool_m, float)))
        while self._samples and self._samples[0][0] < t_s - self.window_s:
            self._samples.popleft()

    def clear(self) -> None:
        self._samples.clear()

    def figures(self) -> LiveFigures:
        if len(self._samples) < 20:
            return LiveFigures(None, None)
        t = np.array([s[0] for s in self._samples])
        hand = np.array([s[1] for s in self._samples])
        tool = np.array([s[2] for s in self._samples])
        n = max(1, int(self.SMOOTH_S * (len(t) - 1) / max(1e-3, float(t[-1] - t[0]))))
        kernel = np.ones(n) / n
        smooth = np.stack([np.convolve(hand[:, i], kernel, mode="valid") for i in range(3)],
                          axis=1)
        travelled_mm = 1e3 * float(np.max(np.linalg.norm(smooth - smooth[0], axis=1)))
        if travelled_mm >= self.MOVING_MM:
            return LiveFigures(1e3 * float(best_lag_uniform(t, tool, hand, self.max_lag_s)),
                               None)
        if travelled_mm <= self.STILL_MM:
            return LiveFigures(None, 1e3 * path_speed(t, tool))
        return LiveFigures(None, None)
