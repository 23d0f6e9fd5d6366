"""The scripted demo operator: a synthetic right hand that performs the study's trial.

It emits Leap protocol v6 frames (the same JSON a real service sends, so the whole
pipeline runs), about 110 per second, with a physiological tremor (an 8-12 Hz
oscillation of a few tenths of a millimetre plus noise). The script: hold still over the
sensor, move to the left buoy, stay in contact 10 s with the fingers closing, move to the
right buoy, hold, come back to the middle, and repeat. A trial started from the console
restarts the script (``restart``), so that every trial times the same moves: the hand
goes back home in the settling time, smoothly, from wherever it was.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from console.inputs.base import SourceFeatures
from console.inputs.leap_json import PALM_HOME_MM, frame_json, hand_json

FRAME_RATE_HZ = 110.0
# Hand travel (mm) to each buoy when no buoys are given: the HDT-style arm's buoys (its
# robot.toml). With the default scale of 0.005 m/mm the tool moves 0.10 m to the operator's
# left of its initial pose, near where the workspace (with the initial orientation) ends,
# and 0.175 m to the right.
LEFT_BUOY_MM = np.array([-20.0, 0.0, 0.0])
RIGHT_BUOY_MM = np.array([35.0, 0.0, 0.0])
TREMOR_MM = 0.35
TREMOR_HZ = 9.5
NOISE_MM = 0.15


@dataclass(frozen=True)
class Phase:
    name: str
    duration_s: float
    start: str  # where the palm is: "home", "left" or "right"
    end: str
    grab_from: float = 0.0
    grab_to: float = 0.0


SCRIPT: tuple[Phase, ...] = (
    Phase("settle", 3.0, "home", "home"),
    Phase("to left buoy", 4.0, "home", "left"),
    Phase("touch left buoy", 10.0, "left", "left", 0.0, 0.6),
    Phase("to right buoy", 6.0, "left", "right", 0.6, 0.0),
    Phase("touch right buoy", 3.0, "right", "right"),
    Phase("back to middle", 4.0, "right", "home"),
)
LOOP_FROM = 1  # after the first pass, repeat from "to left buoy"


def min_jerk(s: float) -> float:
    """Smooth 0 -> 1 profile with zero velocity and acceleration at both ends."""
    s = min(1.0, max(0.0, s))
    return s**3 * (10 - 15 * s + 6 * s * s)


def phase_at(t_s: float) -> tuple[Phase, float]:
    """The script phase at time t and the fraction of it done."""
    first = sum(p.duration_s for p in SCRIPT)
    if t_s >= first:
        loop = sum(p.duration_s for p in SCRIPT[LOOP_FROM:])
        t_s = sum(p.duration_s for p in SCRIPT[:LOOP_FROM]) + (t_s - first) % loop
    for p in SCRIPT:
        if t_s < p.duration_s:
            return p, t_s / p.duration_s
        t_s -= p.duration_s
    return SCRIPT[-1], 1.0


class ScriptedOperator(SourceFeatures):
    """An input source: frames of the scripted hand up to the time asked for."""

    def __init__(self, seed: int = 7, frame_rate_hz: float = FRAME_RATE_HZ,
                 left_mm: np.ndarray = LEFT_BUOY_MM,
                 right_mm: np.ndarray = RIGHT_BUOY_MM) -> None:
        """left_mm and right_mm: the palm's travel from home to each buoy (tracker axes);
        ``pipeline.mapping.palm_offset_mm`` gives them for buoys placed in the robot's
        frame."""
        self._at = {"home": np.zeros(3), "left": np.asarray(left_mm, dtype=float),
                    "right": np.asarray(right_mm, dtype=float)}
        self._rng = np.random.default_rng(seed)
        self._dt = 1.0 / frame_rate_hz
        self._next_t = 0.0
        self._frame_id = 1
        self._phase_offset = self._rng.uniform(0, 2 * math.pi, size=3)
        self.hand_type = "right"  # the operating hand (the pipeline's operating_hand)
        self._script_t0 = 0.0  # when the script (re)started, in the caller's clock
        self._return_from: tuple[np.ndarray, float] | None = None  # (travel, grab) then

    @property
    def finished(self) -> bool:
        return False

    def close(self) -> None:
        pass

    def _pose_at(self, t_s: float) -> tuple[np.ndarray, float]:
        """The palm's travel from home (mm) and the grab, at time t of the run."""
        script_t = t_s - self._script_t0
        phase, s = phase_at(script_t)
        k = min_jerk(s)
        if self._return_from is not None and script_t < SCRIPT[0].duration_s:
            # Restarted: the settling time brings the hand home from where it was.
            travel, grab = self._return_from
            return travel * (1.0 - k), grab * (1.0 - k)
        start, end = self._at[phase.start], self._at[phase.end]
        return start + (end - start) * k, phase.grab_from + (phase.grab_to - phase.grab_from) * k

    def set_operating_hand(self, side: str) -> None:
        self.hand_type = side

    def restart(self, now_s: float) -> None:
        """Start the script again at ``now_s`` (a trial begins): the hand returns home
        over the settling phase, then does the trial's moves from the start."""
        self._return_from = self._pose_at(now_s)
        self._script_t0 = now_s

    def frame_at(self, t_s: float) -> str:
        travel, grab = self._pose_at(t_s)
        tremor = TREMOR_MM * np.sin(2 * math.pi * TREMOR_HZ * t_s + self._phase_offset)
        palm = PALM_HOME_MM + travel + tremor + self._rng.normal(0.0, NOISE_MM, 3)
        wobble = 0.004 * math.sin(2 * math.pi * 7.0 * t_s)
        direction = np.array([wobble, 0.0, -1.0])
        direction /= np.linalg.norm(direction)
        normal = np.array([0.0, -1.0, wobble])
        normal /= np.linalg.norm(normal)
        frame = frame_json(t_s, self._frame_id, [hand_json(
            palm, direction, normal, grab=grab, hand_type=self.hand_type,
            extra={"palmVelocity": [0.0, 0.0, 0.0], "timeVisible": round(t_s, 3)})],
            extra={"currentFrameRate": 1.0 / self._dt})
        self._frame_id += 1
        return json.dumps(frame)

    def poll(self, now_s: float) -> list[str]:
        out: list[str] = []
        while self._next_t <= now_s:
            out.append(self.frame_at(self._next_t))
            self._next_t += self._dt
        return out
