"""Ground-truth hand streams for ``bench fidelity``: Leap v6 frames made in code at the
tracker's rate, each with the noise-free path it came from.

Every stream starts with the hand still for ``SETTLE_S`` (the console starts on the first
frame and takes the baseline there), then does its motion:

- ``still_0.2mm`` / ``still_0.5mm`` / ``still_1.0mm``: a still hand, Gaussian tracker noise
  of that standard deviation per axis and frame, and a 9 Hz physiological tremor of
  ``TREMOR_MM`` on top;
- ``ramp_10mm_s`` / ``ramp_100mm_s``: a steady move of 30 mm at that speed (to the
  operator's right), then still;
- ``sine_0.2hz`` ... ``sine_2hz``: 20 mm peak to peak, side to side;
- ``step_20mm``: the palm jumps 20 mm in one frame, then holds (a glitch-free worst case);
- ``wrist_sweep``: wrist roll +-0.25 rad and pitch +-0.15 rad at 0.5 Hz, the palm still.

The moving streams carry 0.2 mm of noise, a good tracker's. Positions are the tracker's
millimetres; the console's scale turns them into tool metres (0.005 m per mm).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from console.inputs.leap_json import PALM_HOME_MM as HOME_MM
from console.inputs.leap_json import direction_and_normal, frame_json, hand_json

RATE_HZ = 110.0
SETTLE_S = 1.0
TREMOR_MM = 0.3
TREMOR_HZ = 9.0
MOVING_NOISE_MM = 0.2


@dataclass(frozen=True)
class HandPath:
    """Where the hand truly is at t: palm (mm, tracker axes) and Leap angles (rad)."""

    palm_mm: Callable[[float], np.ndarray]
    angles_rad: Callable[[float], tuple[float, float, float]]  # roll, pitch, yaw


@dataclass(frozen=True)
class Stream:
    name: str
    kind: str  # "still", "ramp", "sine", "step" or "wrist"
    duration_s: float
    truth: HandPath
    noise_mm: float
    tremor_mm: float = 0.0
    move_start_s: float = SETTLE_S  # when the motion begins
    move_end_s: float | None = None  # when it ends (None: at the end)

    def frames(self, seed: int = 0) -> list[tuple[float, str, np.ndarray]]:
        """(time, frame JSON, the palm as sent in mm) at the tracker's rate."""
        rng = np.random.default_rng(seed)
        phase = rng.uniform(0, 2 * math.pi, 3)
        out = []
        n = int(self.duration_s * RATE_HZ)
        for k in range(n):
            t = k / RATE_HZ
            palm = self.truth.palm_mm(t) + rng.normal(0.0, self.noise_mm, 3)
            if self.tremor_mm:
                palm = palm + self.tremor_mm * np.sin(2 * math.pi * TREMOR_HZ * t + phase)
            roll, pitch, yaw = self.truth.angles_rad(t)
            direction, normal = direction_and_normal(roll, pitch, yaw)
            frame = frame_json(t, k + 1, [hand_json(palm, direction, normal)])
            out.append((t, json.dumps(frame), palm))
        return out


def _still_angles(_t: float) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0)


def _still(_t: float) -> np.ndarray:
    return HOME_MM.copy()


def _ramp(speed_mm_s: float, distance_mm: float = 30.0) -> Callable[[float], np.ndarray]:
    def palm(t: float) -> np.ndarray:
        d = min(max(t - SETTLE_S, 0.0) * speed_mm_s, distance_mm)
        return HOME_MM + np.array([d, 0.0, 0.0])
    return palm


def _sine(freq_hz: float, amplitude_mm: float = 10.0) -> Callable[[float], np.ndarray]:
    def palm(t: float) -> np.ndarray:
        s = max(t - SETTLE_S, 0.0)
        return HOME_MM + np.array([amplitude_mm * math.sin(2 * math.pi * freq_hz * s), 0, 0])
    return palm


def _step(size_mm: float) -> Callable[[float], np.ndarray]:
    def palm(t: float) -> np.ndarray:
        return HOME_MM + np.array([size_mm if t >= SETTLE_S else 0.0, 0.0, 0.0])
    return palm


def _wrist(t: float) -> tuple[float, float, float]:
    s = max(t - SETTLE_S, 0.0)
    w = 2 * math.pi * 0.5 * s
    return (0.25 * math.sin(w), 0.15 * math.sin(w + 0.7), 0.0)


def streams() -> list[Stream]:
    out = [Stream(f"still_{noise}mm", "still", 6.0, HandPath(_still, _still_angles), noise,
                  TREMOR_MM) for noise in (0.2, 0.5, 1.0)]
    for speed in (10.0, 100.0):
        move = 30.0 / speed
        out.append(Stream(f"ramp_{speed:g}mm_s", "ramp", SETTLE_S + move + 2.0,
                          HandPath(_ramp(speed), _still_angles), MOVING_NOISE_MM,
                          move_end_s=SETTLE_S + move))
    for f in (0.2, 0.5, 1.0, 2.0):
        periods = 2 if f < 0.5 else 3
        out.append(Stream(f"sine_{f:g}hz", "sine", SETTLE_S + periods / f,
                          HandPath(_sine(f), _still_angles), MOVING_NOISE_MM))
    # As slow a sweep as the HDT-style arm's shoulder (0.4 rad/s) can follow at 0.5 Hz:
    # the 20 mm ones above are speed-bound on it whatever the filters.
    out.append(Stream("sine_0.5hz_5mm", "sine", SETTLE_S + 3 / 0.5,
                      HandPath(_sine(0.5, 2.5), _still_angles), MOVING_NOISE_MM))
    out.append(Stream("step_20mm", "step", SETTLE_S + 3.0, HandPath(_step(20.0),
                                                                    _still_angles),
                      MOVING_NOISE_MM, move_end_s=SETTLE_S))
    out.append(Stream("wrist_sweep", "wrist", SETTLE_S + 6.0, HandPath(_still, _wrist),
                      MOVING_NOISE_MM))
    return out
