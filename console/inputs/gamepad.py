"""A gamepad jogs the end effector, the joystick unit's way (the study's baseline).

The browser reads the pad (Gamepad API, standard mapping) and sends its axes and buttons;
this turns them into the Leap frames of a virtual hand, so the comparison with the hand
tracker runs through the same pipeline. Rates, not positions: a stick held over moves the
virtual palm at up to ``SPEED_MM_S``, and the palm stays where it is when the stick is let
go. The enable switch (LB, held) is a dead-man: let go and no frames are sent, which the
console treats as the hand lost (hold); pressed again, the arm locks on the palm, which is
still over the sphere, and carries on.

    left stick     palm x (right) and z (push: away from you)
    right stick    y: palm up / down; x: wrist roll
    d-pad          up / down: wrist pitch; left / right: wrist yaw
    right trigger  grip (grab strength)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from console.inputs.leap_json import PALM_HOME_MM, direction_and_normal, frame_json, hand_json

SPEED_MM_S = 150.0
TURN_RAD_S = 1.0
DEADZONE = 0.12
ENABLE, GRIP = 4, 7  # LB, RT in the standard mapping
DPAD_UP, DPAD_DOWN, DPAD_LEFT, DPAD_RIGHT = 12, 13, 14, 15
MAX_ANGLE_RAD = math.radians(75)
MAX_REACH_MM = 300.0  # the virtual palm stays within this of home
MAX_STEP_S = 0.1  # one late pad report does not fling the palm


def _axis(axes: list[float], i: int) -> float:
    v = float(axes[i]) if i < len(axes) else 0.0
    if not math.isfinite(v) or abs(v) < DEADZONE:
        return 0.0
    v = max(-1.0, min(1.0, v))
    return math.copysign((abs(v) - DEADZONE) / (1 - DEADZONE), v)


def _button(buttons: list[float], i: int) -> float:
    v = float(buttons[i]) if i < len(buttons) else 0.0
    return max(0.0, min(1.0, v)) if math.isfinite(v) else 0.0


@dataclass
class GamepadJog:
    palm_mm: np.ndarray = field(default_factory=lambda: np.array(PALM_HOME_MM))
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    hand_type: str = "right"  # the operating hand (the pipeline's operating_hand)
    _last_t_s: float | None = None
    _frame_id: int = 1

    def update(self, axes: list[float], buttons: list[float], t_s: float) -> dict[str, Any] | None:
        """Advance the virtual hand to t_s; its Leap frame, or None while not enabled."""
        dt = 0.0 if self._last_t_s is None else min(MAX_STEP_S, max(0.0, t_s - self._last_t_s))
        self._last_t_s = t_s
        if _button(buttons, ENABLE) < 0.5:
            return None
        move = np.array([_axis(axes, 0), -_axis(axes, 3), _axis(axes, 1)])
        self.palm_mm = self.palm_mm + move * SPEED_MM_S * dt
        offset = self.palm_mm - PALM_HOME_MM
        reach = float(np.linalg.norm(offset))
        if reach > MAX_REACH_MM:
            self.palm_mm = PALM_HOME_MM + offset * (MAX_REACH_MM / reach)

        def turn(angle: float, rate: float) -> float:
            return max(-MAX_ANGLE_RAD, min(MAX_ANGLE_RAD, angle + rate * TURN_RAD_S * dt))

        self.roll_rad = turn(self.roll_rad, _axis(axes, 2))
        self.pitch_rad = turn(self.pitch_rad, _button(buttons, DPAD_UP)
                              - _button(buttons, DPAD_DOWN))
        self.yaw_rad = turn(self.yaw_rad, _button(buttons, DPAD_RIGHT)
                            - _button(buttons, DPAD_LEFT))
        grab = _button(buttons, GRIP)
        direction, normal = direction_and_normal(self.roll_rad, self.pitch_rad, self.yaw_rad)
        frame = frame_json(t_s, self._frame_id, [hand_json(
            self.palm_mm, direction, normal, grab=grab, hand_type=self.hand_type)])
        self._frame_id += 1
        return frame
