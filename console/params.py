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
from dataclasses import dataclass, field, fields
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


FOLDERS = ("Hand input filters", "Inverse kinematics", "Output smoothing", "Safety")
"""The panel's tuning folders, in order, one per stage of the pipeline (and safety)."""


@dataclass(frozen=True)
class Rule:
    """The values a parameter may take: ``low`` and ``high`` inclusive unless ``open_low``
    (``>``) or ``open_high`` (``<``); ``None`` for no bound."""

    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False

    def refusal(self, name: str, value: float, integer: bool = False) -> str | None:
        """Why ``value`` is refused, or None."""
        low_ok = self.low is None or (value > self.low if self.open_low else value >= self.low)
        high_ok = self.high is None or (value < self.high if self.open_high
                                        else value <= self.high)
        if low_ok and high_ok:
            return None
        return f"{name} must be {self.text(integer)}, got {value!r}"

    def text(self, integer: bool = False) -> str:
        if self.high is None:
            return f"{'>' if self.open_low else '>='} {self.low:g}"
        kind = "an integer in " if integer else "in "
        return (f"{kind}{'(' if self.open_low else '['}{self.low:g}, {self.high:g}"
                f"{')' if self.open_high else ']'}")


POSITIVE = Rule(0.0, open_low=True)
NON_NEGATIVE = Rule(0.0)
FRACTION = Rule(0.0, 1.0, open_low=True)  # (0, 1]
UNIT_INTERVAL = Rule(0.0, 1.0)  # [0, 1]
WINDOW = Rule(1, 100)
ANY = Rule()


@dataclass(frozen=True)
class ParamInfo:
    """What the panel, the validation and the docs say of one parameter: its one source.

    ``label`` is the control's name in the panel; ``unit`` its SI unit ("" for a pure
    number); ``low``, ``high`` and ``step`` the slider's range (a narrower one than
    ``rule``, which is what a settings file or ``--set`` may give); ``folder`` one of
    ``FOLDERS`` (None: at the top of Tuning)."""

    label: str
    help: str
    folder: str | None
    unit: str = ""
    low: float | None = None
    high: float | None = None
    step: float | None = None
    rule: Rule = ANY


def _param(default: Any, label: str, help: str, folder: str | None, unit: str = "",
           slider: tuple[float, float, float] | None = None, rule: Rule = ANY) -> Any:
    low, high, step = slider if slider is not None else (None, None, None)
    info = ParamInfo(label, help, folder, unit, low, high, step, rule)
    return field(default=default, metadata={"info": info})


_HAND, _IK, _OUT, _SAFE = FOLDERS

# The parameters checked against another (validation and the tuning reference): each must
# exceed its partner.
MUST_EXCEED = {"collision_slow_distance_m": "collision_stop_distance_m",
               "singularity_stop_cond": "singularity_slow_cond"}


@dataclass(frozen=True)
class Params:
    """Every tunable of the control path; the fields are in the panel's order. Each
    field's ``ParamInfo`` (``param_info``) says its label, unit, ranges, folder and help."""

    # At the top of Tuning: what an operator changes first.
    scale_m_per_mm: float = _param(
        0.005, "Scale (m per mm)", "Tool motion per millimetre of hand motion.", None,
        "m/mm", (0.0005, 0.02, 0.0005), POSITIVE)
    # Hand input (pipeline stages 1-3).
    operating_hand: OperatingHand = _param(
        OperatingHand.RIGHT, "Operating hand",
        "The hand that drives; the other is ignored, and a left hand is read mirrored.",
        _HAND)
    min_confidence: float = _param(
        0.1, "Minimum confidence", "Hands the tracker is less sure of than this are ignored.",
        _HAND, "", (0.0, 1.0, 0.05), UNIT_INTERVAL)
    max_palm_speed_m_s: float = _param(
        5.0, "Max palm speed (m/s)", "A palm faster than this between two frames is not a "
        "hand (the frame is refused).", _HAND, "m/s", (0.5, 20.0, 0.5), POSITIVE)
    hand_lost_timeout_s: float = _param(
        0.25, "Hand lost after (s)", "No hand for this long holds the arm (hand lost).",
        _HAND, "s", (0.05, 2.0, 0.05), POSITIVE)
    deadband_position_m: float = _param(
        0.0, "Dead band, position (m)", "The study's dead band: target moves smaller than "
        "this are ignored (0: off).", _HAND, "m", (0.0, 0.05, 0.001), NON_NEGATIVE)
    deadband_orientation_rad: float = _param(
        0.0, "Dead band, orientation (rad)", "The same for the target's rotation (0: off).",
        _HAND, "rad", (0.0, 0.3, 0.005), NON_NEGATIVE)
    mean_window: int = _param(
        1, "Mean window", "The study's moving mean over this many frames (1: off).",
        _HAND, "frames", (1, 20, 1), WINDOW)
    one_euro: bool = _param(
        True, "One Euro filter", "The One Euro filter on the target (cut-off rising with "
        "the hand's speed).", _HAND)
    one_euro_min_cutoff_hz: float = _param(
        0.2, "One Euro: min cut-off (Hz)", "The filter's cut-off with the hand at rest: "
        "lower is stiller, slower.", _HAND, "Hz", (0.05, 10.0, 0.05), POSITIVE)
    one_euro_beta: float = _param(
        250.0, "One Euro: beta (Hz per m/s)", "How fast the cut-off rises with the tool's "
        "speed: higher follows sooner.", _HAND, "Hz/(m/s)", (0.0, 500.0, 1.0), NON_NEGATIVE)
    one_euro_d_cutoff_hz: float = _param(
        1.0, "One Euro: speed cut-off (Hz)", "The cut-off of the speed estimate the filter "
        "adapts to.", _HAND, "Hz", (0.1, 10.0, 0.1), POSITIVE)
    one_euro_rot_min_cutoff_hz: float = _param(
        0.5, "One Euro: min cut-off, turning (Hz)", "The cut-off at rest for the target's "
        "rotation.", _HAND, "Hz", (0.05, 10.0, 0.05), POSITIVE)
    one_euro_rot_beta: float = _param(
        4.0, "One Euro: beta, turning (Hz per rad/s)", "How fast the rotation's cut-off "
        "rises with turning speed.", _HAND, "Hz/(rad/s)", (0.0, 100.0, 0.5), NON_NEGATIVE)
    one_euro_noise_floor: float = _param(
        2.0, "One Euro: noise floor (sigmas)", "The tracker's measured noise, in standard "
        "deviations, taken off the speed the cut-off sees (0: the paper's filter).", _HAND,
        "sigmas", (0.0, 6.0, 0.25), NON_NEGATIVE)
    play_noise_sigmas: float = _param(
        8.0, "Play: leftover noise (sigmas)", "The play after the filter widened to this "
        "many of the filter's leftover noise (0: the fixed play only).", _HAND, "sigmas",
        (0.0, 12.0, 0.5), NON_NEGATIVE)
    play_position_m: float = _param(
        0.0, "Play, position (m)", "A dead band that drags, never jumps, on the filtered "
        "position (0: none).", _HAND, "m", (0.0, 0.02, 0.0005), NON_NEGATIVE)
    play_orientation_rad: float = _param(
        0.0, "Play, orientation (rad)", "The same on the filtered rotation (0: none).",
        _HAND, "rad", (0.0, 0.2, 0.005), NON_NEGATIVE)
    prediction_s: float = _param(
        0.0125, "Prediction (s)", "Extrapolate the filtered target along its filtered "
        "speed by this long (0: off).", _HAND, "s", (0.0, 0.2, 0.005), NON_NEGATIVE)
    # Inverse kinematics (pipeline stage 4).
    solve_mode: SolveMode = _param(
        SolveMode.SPEED, "IK solve mode", "TRAC-IK's solve types: the first solution, the "
        "nearest to the joints, or the most manipulable.", _IK)
    position_only: bool = _param(
        False, "Position only IK", "Solve for the tool's position only, not its rotation.",
        _IK)
    follow_nearest: bool = _param(
        True, "Out of reach: follow the nearest pose", "Out of reach, follow the nearest "
        "pose the IK reaches (off: the study's freeze).", _IK)
    ik_budget_s: float = _param(
        0.005, "IK time budget (s)", "The most one tick's solve may take.", _IK, "s",
        (0.001, 0.02, 0.001), POSITIVE)
    ik_budget_unreachable_s: float = _param(
        0.0002, "IK budget out of reach (s)", "The most a tick out of reach spends, from "
        "the last nearest pose.", _IK, "s", (0.0001, 0.02, 0.0001), POSITIVE)
    ik_tolerance: float = _param(
        1e-5, "IK tolerance", "The pose error a solution must be within (metres and "
        "radians, as one error vector's norm).", _IK, "m, rad", (1e-6, 1e-3, 1e-6), POSITIVE)
    singularity_slow_cond: float = _param(
        60.0, "Singularity: slow from (cond)", "The Jacobian's condition number past which "
        "the arm slows down.", _IK, "", (10, 500, 5), POSITIVE)
    singularity_stop_cond: float = _param(
        250.0, "Singularity: stop at (cond)", "The condition number past which a solution "
        "is refused.", _IK, "", (20, 2000, 10), ANY)
    # Output smoothing (pipeline stage 5): each limit is capped by the robot's own.
    output_limit: OutputLimit = _param(
        OutputLimit.ACCELERATION, "Output: limit", "How the command goes to each IK goal: "
        "speed limited (the study's), speed and acceleration, or jerk limited too (ruckig).",
        _OUT)
    alpha: float = _param(
        1.0, "Alpha", "The study's alpha-beta filter's position gain (1: off).", _OUT, "",
        (0.05, 1.0, 0.05), FRACTION)
    beta: float = _param(
        0.0, "Beta", "The alpha-beta filter's speed gain (0: off).", _OUT, "",
        (0.0, 0.1, 0.001), NON_NEGATIVE)
    sample_time_s: float = _param(
        0.5, "Sample time (s)", "The alpha-beta filter's sample time (the study's 0.5 s).",
        _OUT, "s", (0.05, 2.0, 0.05), POSITIVE)
    median_window: int = _param(
        1, "Median window", "The study's moving median over this many commands, per joint "
        "(1: off).", _OUT, "ticks", (1, 21, 1), WINDOW)
    velocity_limit_rad_s: float = _param(
        0.5, "Velocity limit (rad/s)", "No joint faster than this (nor than the robot's "
        "own).", _OUT, "rad/s", (0.05, 2.6, 0.05), POSITIVE)
    acceleration_limit_rad_s2: float = _param(
        10.0, "Acceleration limit (rad/s²)", "No joint accelerates faster than this (nor "
        "than the robot's own).", _OUT, "rad/s²", (0.5, 50.0, 0.5), POSITIVE)
    jerk_limit_rad_s3: float = _param(
        200.0, "Jerk limit (rad/s³)", "With the jerk limit, the most jerk (nor than the "
        "robot's own).", _OUT, "rad/s³", (10.0, 2000.0, 10.0), POSITIVE)
    jump_threshold_rad: float = _param(
        0.6, "Large jump (rad)", "A solution that moves any joint further than this is a "
        "large jump, taken in a straight line at reduced speed.", _OUT, "rad",
        (0.1, 3.0, 0.05), POSITIVE)
    jump_speed_fraction: float = _param(
        0.5, "Large jump speed (fraction)", "The reduced speed of a large jump, as a "
        "fraction of the limit.", _OUT, "", (0.1, 1.0, 0.05), FRACTION)
    # Safety.
    lock_radius_m: float = _param(
        0.07, "Lock radius (m)", "How close the hand must come to the lock sphere's centre "
        "to take the arm.", _SAFE, "m", (0.01, 0.3, 0.005), POSITIVE)
    collision_check: bool = _param(
        True, "Collision check", "Slow down and stop short of the arm's own links, the "
        "vehicle and keep-out volumes.", _SAFE)
    collision_slow_distance_m: float = _param(
        0.05, "Collision: slow within (m)", "Steps towards each other are scaled down "
        "within this distance.", _SAFE, "m", (0.01, 0.2, 0.005), ANY)
    collision_stop_distance_m: float = _param(
        0.01, "Collision: stop at (m)", "At this distance the arm holds.", _SAFE, "m",
        (0.0, 0.1, 0.001), NON_NEGATIVE)
    link_timeout_s: float = _param(
        0.5, "Link lost after (s)", "No measured state for this long is a lost link (hold; "
        "lock on return).", _SAFE, "s", (0.05, 5.0, 0.05), POSITIVE)
    view_timeout_s: float = _param(
        1.0, "Tab in control unseen after (s)", "The tab in control showing nothing fresher "
        "than this holds the arm (raise it where the view is drawn in software on a busy "
        "machine: up to about 0.7 s old, measured).", _SAFE, "s", (0.2, 10.0, 0.1), POSITIVE)
    tracking_tolerance_rad: float = _param(
        0.3, "Tracking fault: error (rad)", "A measured joint further than this from its "
        "command ...", _SAFE, "rad", (0.02, 1.5, 0.01), POSITIVE)
    tracking_fault_s: float = _param(
        0.5, "Tracking fault: for (s)", "... for longer than this is a tracking fault (the "
        "arm is stuck or pushed): hold.", _SAFE, "s", (0.05, 5.0, 0.05), POSITIVE)
    pose_mismatch_rad: float = _param(
        0.8, "Measured pose refused beyond (rad)", "A measured pose further than this from "
        "the command is never adopted silently: nothing is sent until the operator checks "
        "the arm.", _SAFE, "rad", (0.1, 3.0, 0.05), POSITIVE)

    def validated(self) -> Params:
        """Return self, or raise ValueError naming the first bad field."""
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"{f.name} must be finite, got {v!r}")
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                why = param_info(f.name).rule.refusal(f.name, v, isinstance(v, int))
                if why is not None:
                    raise ValueError(why)
        for name, below in MUST_EXCEED.items():
            if getattr(self, name) <= getattr(self, below):
                raise ValueError(f"{name} must exceed {below}")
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
# docstring; docs/benchmarks.md says which to pick when, with ``bench fidelity``'s figures).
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


def param_info(name: str) -> ParamInfo:
    """What the panel, the validation and the docs say of parameter ``name``."""
    info = _INFO.get(name)
    if info is None:
        raise KeyError(f"no parameter {name!r}")
    return info


_INFO: dict[str, ParamInfo] = {f.name: f.metadata["info"] for f in fields(Params)}
