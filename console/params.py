"""Every tunable of the control path, and the presets they come in.

All of these can change while the loop runs (the study used dynamic_reconfigure); the
control thread reads one consistent ``Params`` per tick, so a change is never half-applied.

Two presets (``PRESETS``): ``study``, exactly the study's stages and values (dead band,
moving mean, alpha-beta, median, a speed limit; frozen when out of reach), and
``adaptive``, the default: a One Euro filter on the hand (its cut-off adapts to the
hand's speed, less the tracker's measured noise), a play that swallows what noise is
left, a short prediction of motion that stands out of the noise, an acceleration-limited
way to each IK goal, and following the nearest reachable pose when the hand asks for
more. ``bench fidelity`` measures both.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, fields
from enum import StrEnum
from pathlib import Path
from typing import Any


class SolveMode(StrEnum):
    """TRAC-IK's solve types."""

    SPEED = "speed"  # first solution found
    DISTANCE = "distance"  # closest to the current joints
    MANIP1 = "manipulability1"  # maximise sqrt(det(J J^T))
    MANIP2 = "manipulability2"  # maximise sigma_min / sigma_max


class OperatingHand(StrEnum):
    RIGHT = "right"
    LEFT = "left"


class OutputLimit(StrEnum):
    """How the command goes to each IK goal."""

    VELOCITY = "velocity"  # the study's: speed-limited steps
    ACCELERATION = "acceleration"  # speed and acceleration limited (written here)
    JERK = "jerk"  # speed, acceleration and jerk limited (ruckig)


@dataclass(frozen=True)
class Params:
    # The hand the operator drives with (the other is ignored; a left hand is read
    # mirrored, so that the same motion of either hand asks the same of the arm).
    operating_hand: OperatingHand = OperatingHand.RIGHT
    # Mapping (SPEC stage 2)
    scale_m_per_mm: float = 0.005
    # Input stabilisation (stage 3): the study's dead band and moving mean, then the One
    # Euro filter (cut-offs in Hz; beta in Hz per m/s of tool speed, and per rad/s).
    deadband_position_m: float = 0.0
    deadband_orientation_rad: float = 0.0
    mean_window: int = 1
    one_euro: bool = True
    one_euro_min_cutoff_hz: float = 0.2
    one_euro_beta: float = 250.0
    one_euro_d_cutoff_hz: float = 1.0
    one_euro_rot_min_cutoff_hz: float = 0.5
    one_euro_rot_beta: float = 4.0
    # The tracker's measured noise taken off the speed the cut-off sees, in its standard
    # deviations (0: the paper's filter), and the play after the filter widened to this
    # many of the filter's own leftover noise (0: the fixed play only).
    one_euro_noise_floor: float = 2.0
    play_noise_sigmas: float = 8.0
    # Extrapolate the filtered target along its filtered speed by this long (0: off).
    prediction_s: float = 0.0125
    # After the One Euro filter: play (a dead band that drags, never jumps) on the
    # target's position (m) and rotation (rad); 0: none.
    play_position_m: float = 0.0
    play_orientation_rad: float = 0.0
    # Inverse kinematics (stage 4)
    solve_mode: SolveMode = SolveMode.SPEED
    position_only: bool = False
    ik_budget_s: float = 0.005
    ik_tolerance: float = 1e-5
    # Out of reach: follow the nearest pose the IK reaches (off: the study's freeze), and
    # spend at most this on each such tick, starting from the last nearest pose.
    follow_nearest: bool = True
    ik_budget_unreachable_s: float = 0.0002
    # Output stabilisation (stage 5): alpha-beta and median (the study's), then the way to
    # the goal: speed-limited, or speed, acceleration (and jerk) limited. Each limit is
    # capped by the robot's own (robot.toml).
    alpha: float = 1.0
    beta: float = 0.0
    sample_time_s: float = 0.5
    median_window: int = 1
    output_limit: OutputLimit = OutputLimit.ACCELERATION
    velocity_limit_rad_s: float = 0.5
    acceleration_limit_rad_s2: float = 10.0
    jerk_limit_rad_s3: float = 200.0
    # A solution that moves any joint further than this is a "large jump": the arm goes
    # there along a straight line in joint space at the reduced speed below.
    jump_threshold_rad: float = 0.6
    jump_speed_fraction: float = 0.5
    # Singularity handling: slow down past the first condition number, refuse past the second.
    singularity_slow_cond: float = 60.0
    singularity_stop_cond: float = 250.0
    # Collision safety: the distance between any two parts (links, keep-out volumes) at
    # which steps towards each other are scaled down, and at which the arm holds.
    collision_check: bool = True
    collision_slow_distance_m: float = 0.05
    collision_stop_distance_m: float = 0.01
    # Operator states
    lock_radius_m: float = 0.07
    hand_lost_timeout_s: float = 0.25
    min_confidence: float = 0.1
    # Input validation: a palm faster than this between two frames is not a hand.
    max_palm_speed_m_s: float = 5.0
    # The link: no measured state for this long is a lost link (hold; lock on return).
    link_timeout_s: float = 0.5
    # The browser console: the tab in control showing nothing fresher than this, the arm
    # holds (lock when seen again). A page drawing the 3D view in software, on a machine
    # with no GPU and busy, shows state up to about 0.7 s old (measured): raise it there.
    view_timeout_s: float = 1.0
    # A measured joint further than this from its command for longer than the time after
    # it is a tracking fault (the arm is stuck or pushed): hold where it is.
    tracking_tolerance_rad: float = 0.3
    tracking_fault_s: float = 0.5
    # A measured pose further than this from the command (the arm back after a lost link,
    # or a tracking fault this large) is never adopted silently: nothing is sent until the
    # operator has checked the arm. An arm stopped short by an obstacle is a few tenths
    # of a radian off when the fault fires; another arm, or a forged state, is not.
    pose_mismatch_rad: float = 0.8

    def validated(self) -> Params:
        """Return self, or raise ValueError naming the first bad field."""
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"{f.name} must be finite, got {v!r}")
        positive = [
            "scale_m_per_mm", "ik_budget_s", "ik_tolerance", "sample_time_s",
            "velocity_limit_rad_s", "lock_radius_m", "hand_lost_timeout_s",
            "max_palm_speed_m_s", "jump_threshold_rad", "singularity_slow_cond",
            "link_timeout_s", "view_timeout_s", "tracking_tolerance_rad", "tracking_fault_s",
            "pose_mismatch_rad", "one_euro_min_cutoff_hz", "one_euro_d_cutoff_hz",
            "one_euro_rot_min_cutoff_hz", "ik_budget_unreachable_s",
            "acceleration_limit_rad_s2", "jerk_limit_rad_s3",
        ]
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("deadband_position_m", "deadband_orientation_rad", "beta",
                     "one_euro_beta", "one_euro_rot_beta", "prediction_s", "play_position_m",
                     "play_orientation_rad", "one_euro_noise_floor", "play_noise_sigmas"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0 < self.alpha <= 1:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha!r}")
        if not 0 < self.jump_speed_fraction <= 1:
            raise ValueError("jump_speed_fraction must be in (0, 1]")
        if not 0 <= self.min_confidence <= 1:
            raise ValueError("min_confidence must be in [0, 1]")
        for name in ("mean_window", "median_window"):
            if not 1 <= getattr(self, name) <= 100:
                raise ValueError(f"{name} must be an integer in [1, 100]")
        if self.collision_stop_distance_m < 0:
            raise ValueError("collision_stop_distance_m must be >= 0")
        if self.collision_slow_distance_m <= self.collision_stop_distance_m:
            raise ValueError("collision_slow_distance_m must exceed collision_stop_distance_m")
        if self.singularity_stop_cond <= self.singularity_slow_cond:
            raise ValueError("singularity_stop_cond must exceed singularity_slow_cond")
        return self

    def replace(self, **changes: Any) -> Params:
        """A copy with some fields changed, coerced to their types and validated."""
        return params_from_dict({**self.to_dict(), **changes})

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return {k: v.value if isinstance(v, StrEnum) else v for k, v in d.items()}


def params_from_dict(data: dict[str, Any]) -> Params:
    """Build Params from a plain dict; unknown keys and wrong types raise ValueError."""
    known = {f.name: f for f in fields(Params)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"unknown parameter(s): {', '.join(unknown)}")
    defaults = Params()
    values: dict[str, Any] = {}
    for name, value in data.items():
        default = getattr(defaults, name)
        try:
            if isinstance(default, StrEnum):
                values[name] = type(default)(value)
            elif isinstance(default, bool):
                if not isinstance(value, bool):
                    raise TypeError
                values[name] = value
            elif isinstance(default, int):
                if isinstance(value, bool) or float(value) != int(value):
                    raise TypeError
                values[name] = int(value)
            else:
                if isinstance(value, bool):
                    raise TypeError
                values[name] = float(value)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: cannot use {value!r}") from exc
    return Params(**values).validated()


def save_params(params: Params, path: Path) -> None:
    path.write_text(json.dumps(params.to_dict(), indent=2) + "\n")


def load_params(path: Path) -> Params:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object of parameters")
    return params_from_dict(data)


# The presets: the study's stages and values exactly, and the default (see the module's
# docstring; the README says which to pick when, with ``bench fidelity``'s figures).
STUDY = Params(
    deadband_position_m=0.009, deadband_orientation_rad=0.05, mean_window=4,
    one_euro=False, one_euro_noise_floor=0.0, play_noise_sigmas=0.0, prediction_s=0.0,
    play_position_m=0.0, play_orientation_rad=0.0,
    follow_nearest=False, ik_budget_unreachable_s=0.005,
    alpha=0.4, beta=0.005, sample_time_s=0.5, median_window=5,
    output_limit=OutputLimit.VELOCITY)
PRESETS: dict[str, Params] = {"adaptive": Params(), "study": STUDY}


def preset_name(params: Params) -> str:
    """The preset these parameters are, or "custom"."""
    return next((name for name, p in PRESETS.items() if p == params), "custom")
