"""The One Euro filter (Casiez, Roussel and Vogel, CHI 2012): a low-pass filter whose
cut-off rises with the signal's speed, so a still hand is smoothed hard and a moving one
is followed with little lag.

For samples x_i at intervals T_e (the tracker's timestamps):

    alpha(f_c) = 1 / (1 + tau / T_e),        tau = 1 / (2 pi f_c)
    dx_i   = (x_i - xh_{i-1}) / T_e                       the speed
    dxh_i  = dxh_{i-1} + alpha(f_d) (dx_i - dxh_{i-1})    ... low-passed at f_d
    f_c    = f_min + beta |dxh_i|                         the adaptive cut-off
    xh_i   = xh_{i-1} + alpha(f_c) (x_i - xh_{i-1})       the output

with xh_1 = x_1 and dxh_1 = 0 (the paper's Algorithm 1; ``tests/test_one_euro.py`` holds
it to the authors' own implementation). ``OneEuroVector`` filters a point as a whole: the
speed is the vector's norm, so every axis shares one cut-off and a diagonal motion keeps
its shape. ``OneEuroRotation`` is the same filter on SO(3), for the hand's orientation
(not three Euler angles, which couple and wrap): with the error as a rotation vector,

    w_i   = log(Rh_{i-1}^T R_i) / T_e                     the angular speed
    Rh_i  = Rh_{i-1} exp(alpha(f_c) log(Rh_{i-1}^T R_i))

``predict(s)`` extrapolates the output along its filtered speed, ``xh + s dxh``: the
filter's lag on a steady ramp is about tau, which a prediction of that length cancels.

The tracker's noise, measured (``NoiseEstimate``): the paper's cut-off rises with the
speed estimate, and a noisy tracker's speed estimate is mostly noise, so a still hand
seen through 1 mm of noise (or a tremor) opens the filter as a moving one would. What the
speed estimate leaves out, r_i = dx_i - dxh_i, is the part of the samples' change that
is not motion: noise and tremor (a steady motion's dx and dxh agree). Its RMS, averaged
over about a second, times T_e, is the input's deviation sigma per axis; the speed the
cut-off sees has the noise's own share taken off,

    f_c = f_min + beta max(0, |dxh| - k sqrt(n) sigma_dxh),
    sigma_dxh = (sigma / T_e) sqrt(alpha(f_d) / (2 - alpha(f_d)))

(the low-passed speed's noise, over n axes; k = ``noise_floor``, 0: the paper's filter),
and ``output_noise`` says how much the output still moves when the hand is still,
sigma sqrt(alpha(f_min) / (2 - alpha(f_min))) per axis: what a play after the filter
(``deadband.Play``) must swallow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin


def smoothing(cutoff_hz: float, interval_s: float) -> float:
    """alpha = 1 / (1 + tau / T_e) with tau = 1 / (2 pi f_c)."""
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau / interval_s)


@dataclass(frozen=True)
class OneEuroSettings:
    min_cutoff_hz: float = 1.0
    beta: float = 0.0  # Hz per unit of speed (per m/s, or per rad/s)
    d_cutoff_hz: float = 1.0
    noise_floor: float = 0.0  # k: the noise's share of the speed taken off (0: the paper's)

    def __post_init__(self) -> None:
        if not (self.min_cutoff_hz > 0 and self.d_cutoff_hz > 0 and self.beta >= 0
                and self.noise_floor >= 0):
            raise ValueError("One Euro cut-offs must be > 0, beta and the floor >= 0")


@dataclass
class NoiseEstimate:
    """The input's noise (standard deviation per axis) from what the speed estimate
    leaves out, averaged over about ``time_constant_s`` (a plain mean over the first
    samples, so it is right from the first few frames)."""

    time_constant_s: float = 1.0
    _var: float | None = None
    _n: int = 0

    def reset(self) -> None:
        self._var = None
        self._n = 0

    @property
    def sigma(self) -> float:
        return 0.0 if self._var is None else math.sqrt(self._var)

    @property
    def samples(self) -> int:
        return self._n

    def update(self, residual: np.ndarray, interval_s: float) -> float:
        """One sample of (dx - dxh) T_e: a position deviation."""
        sample = float(np.dot(residual, residual)) / len(residual)
        self._n += 1
        w = max(min(1.0, interval_s / self.time_constant_s), 1.0 / self._n)
        self._var = sample if self._var is None else self._var + w * (sample - self._var)
        return self.sigma


def output_noise(sigma: float, min_cutoff_hz: float, interval_s: float) -> float:
    """Per axis, how much a still input's noise still moves the output at the minimum
    cut-off: sigma sqrt(alpha / (2 - alpha)), a first-order filter's output deviation."""
    a = smoothing(min_cutoff_hz, interval_s)
    return sigma * math.sqrt(a / (2.0 - a))


# A sample arriving within this of the last counts as arriving this long after it.
MIN_INTERVAL_S = 1e-4
# With a noise floor, the cut-off stays at its minimum until the noise has been measured
# over this many samples (80 ms at a tracker's rate): the first frames' speed estimate,
# with no noise to weigh it against, would open the filter to noise.
NOISE_WARMUP_SAMPLES = 10


@dataclass
class OneEuroVector:
    """The filter on an n-vector; ``step`` takes a sample and its time (s)."""

    _x: np.ndarray | None = field(default=None, repr=False)
    _dx: np.ndarray | None = field(default=None, repr=False)
    _t: float | None = None
    noise: NoiseEstimate = field(default_factory=NoiseEstimate)
    interval_s: float = 1.0 / 110.0  # the newest sampling interval
    _motion: float = 1.0  # the share of the speed estimate that is not noise

    def reset(self) -> None:
        self._x = self._dx = self._t = None
        self.noise.reset()

    @property
    def value(self) -> np.ndarray | None:
        return None if self._x is None else self._x.copy()

    def step(self, x: np.ndarray, t_s: float, s: OneEuroSettings) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self._x is None or self._dx is None or self._t is None or self._x.shape != x.shape:
            self._x, self._dx, self._t = x.copy(), np.zeros_like(x), t_s
            self.noise.reset()
            return x.copy()
        interval = max(t_s - self._t, MIN_INTERVAL_S)
        self.interval_s = interval
        self._t = t_s
        dx = (x - self._x) / interval
        a_d = smoothing(s.d_cutoff_hz, interval)
        self._dx = self._dx + a_d * (dx - self._dx)
        sigma = self.noise.update((dx - self._dx) * interval, interval)
        raw_speed = float(np.linalg.norm(self._dx))
        speed = raw_speed
        if s.noise_floor > 0:
            floor = math.sqrt(len(x)) * sigma / interval * math.sqrt(a_d / (2.0 - a_d))
            speed = max(0.0, speed - s.noise_floor * floor)
            if self.noise.samples < NOISE_WARMUP_SAMPLES:
                speed = 0.0
        # What of the speed stands out of the noise: the prediction extrapolates only that.
        self._motion = 0.0 if raw_speed <= 0 else speed / raw_speed
        cutoff = s.min_cutoff_hz + s.beta * speed
        self._x = self._x + smoothing(cutoff, interval) * (x - self._x)
        return self._x.copy()

    def predict(self, ahead_s: float) -> np.ndarray:
        """Ahead along the filtered speed, less the noise's share of it (with a noise
        floor): a still hand's noisy speed estimate predicts nothing."""
        assert self._x is not None and self._dx is not None
        return self._x + ahead_s * self._motion * self._dx


@dataclass
class OneEuroRotation:
    """The filter on SO(3); samples are rotation matrices (with the same noise floor as
    ``OneEuroVector``, on the rotation vectors)."""

    _r: np.ndarray | None = field(default=None, repr=False)
    _w: np.ndarray | None = field(default=None, repr=False)  # angular speed, rad/s
    _t: float | None = None
    noise: NoiseEstimate = field(default_factory=NoiseEstimate)
    interval_s: float = 1.0 / 110.0
    _motion: float = 1.0

    def reset(self) -> None:
        self._r = self._w = self._t = None
        self.noise.reset()

    def step(self, rotation: np.ndarray, t_s: float, s: OneEuroSettings) -> np.ndarray:
        r = np.asarray(rotation, dtype=float)
        if self._r is None or self._w is None or self._t is None:
            self._r, self._w, self._t = r.copy(), np.zeros(3), t_s
            self.noise.reset()
            return r.copy()
        interval = max(t_s - self._t, MIN_INTERVAL_S)
        self.interval_s = interval
        self._t = t_s
        error = pin.log3(self._r.T @ r)
        a_d = smoothing(s.d_cutoff_hz, interval)
        w = error / interval
        self._w = self._w + a_d * (w - self._w)
        sigma = self.noise.update((w - self._w) * interval, interval)
        raw_speed = float(np.linalg.norm(self._w))
        speed = raw_speed
        if s.noise_floor > 0:
            floor = math.sqrt(3.0) * sigma / interval * math.sqrt(a_d / (2.0 - a_d))
            speed = max(0.0, speed - s.noise_floor * floor)
            if self.noise.samples < NOISE_WARMUP_SAMPLES:
                speed = 0.0
        self._motion = 0.0 if raw_speed <= 0 else speed / raw_speed
        cutoff = s.min_cutoff_hz + s.beta * speed
        self._r = self._r @ pin.exp3(smoothing(cutoff, interval) * error)
        return self._r.copy()

    def predict(self, ahead_s: float) -> np.ndarray:
        assert self._r is not None and self._w is not None
        ahead: np.ndarray = self._r @ pin.exp3(ahead_s * self._motion * self._w)
        return ahead
