"""Checks across frames that a single frame cannot make on its own.

A frame is refused when its timestamp does not move forward, or when the palm moved
further than a physical hand can between two frames (a tracking glitch or a swapped
hand). Refused frames leave the gate's memory untouched, so one glitch does not poison
the next good frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from console.pipeline.hand import HandFrame
from console.pipeline.leap import Rejection

# Even a glitch-free tracker can report two frames a few microseconds apart; the jump
# test uses at least this interval so that a near-zero dt does not turn noise into speed.
MIN_INTERVAL_S = 1e-3
# Past this gap the last palm position says nothing about the next one.
STALE_AFTER_S = 0.5


@dataclass
class FrameGate:
    max_palm_speed_m_s: float = 5.0
    _last_t_s: float | None = None
    _last_palm_m: np.ndarray | None = None

    def reset(self) -> None:
        self._last_t_s = None
        self._last_palm_m = None

    def check(self, hand: HandFrame) -> Rejection | None:
        if self._last_t_s is not None and self._last_palm_m is not None:
            dt = hand.timestamp_s - self._last_t_s
            if dt <= 0:
                return Rejection(
                    "timestamp_not_increasing",
                    f"frame timestamp went back {-dt * 1e3:.1f} ms",
                )
            if dt < STALE_AFTER_S:
                jump = float(np.linalg.norm(hand.palm_position_m - self._last_palm_m))
                limit = self.max_palm_speed_m_s * max(dt, MIN_INTERVAL_S)
                if jump > limit:
                    return Rejection(
                        "palm_jump",
                        f"palm moved {jump * 1e3:.0f} mm in {dt * 1e3:.1f} ms",
                    )
        self._last_t_s = hand.timestamp_s
        self._last_palm_m = hand.palm_position_m
        return None
