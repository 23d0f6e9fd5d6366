"""A control per pipeline parameter: the ranges the sliders offer."""

from __future__ import annotations

from dataclasses import dataclass

from console.params import OperatingHand, OutputLimit, Params, SolveMode


@dataclass(frozen=True)
class Range:
    label: str
    low: float
    high: float
    step: float


RANGES: dict[str, Range] = {
    "scale_m_per_mm": Range("Scale (m per mm)", 0.0005, 0.02, 0.0005),
    "deadband_position_m": Range("Dead band, position (m)", 0.0, 0.05, 0.001),
    "deadband_orientation_rad": Range("Dead band, orientation (rad)", 0.0, 0.3, 0.005),
    "mean_window": Range("Mean window", 1, 20, 1),
    "one_euro_min_cutoff_hz": Range("One Euro: min cut-off (Hz)", 0.05, 10.0, 0.05),
    "one_euro_beta": Range("One Euro: beta (Hz per m/s)", 0.0, 500.0, 1.0),
    "one_euro_d_cutoff_hz": Range("One Euro: speed cut-off (Hz)", 0.1, 10.0, 0.1),
    "one_euro_rot_min_cutoff_hz": Range("One Euro: min cut-off, turning (Hz)", 0.05, 10.0,
                                        0.05),
    "one_euro_rot_beta": Range("One Euro: beta, turning (Hz per rad/s)", 0.0, 100.0, 0.5),
    "one_euro_noise_floor": Range("One Euro: noise floor (sigmas)", 0.0, 6.0, 0.25),
    "play_noise_sigmas": Range("Play: leftover noise (sigmas)", 0.0, 12.0, 0.5),
    "prediction_s": Range("Prediction (s)", 0.0, 0.2, 0.005),
    "play_position_m": Range("Play, position (m)", 0.0, 0.02, 0.0005),
    "play_orientation_rad": Range("Play, orientation (rad)", 0.0, 0.2, 0.005),
    "ik_budget_s": Range("IK time budget (s)", 0.001, 0.02, 0.001),
    "ik_budget_unreachable_s": Range("IK budget out of reach (s)", 0.0001, 0.02, 0.0001),
    "ik_tolerance": Range("IK tolerance", 1e-6, 1e-3, 1e-6),
    "alpha": Range("Alpha", 0.05, 1.0, 0.05),
    "beta": Range("Beta", 0.0, 0.1, 0.001),
    "sample_time_s": Range("Sample time (s)", 0.05, 2.0, 0.05),
    "median_window": Range("Median window", 1, 21, 1),
    "velocity_limit_rad_s": Range("Velocity limit (rad/s)", 0.05, 2.6, 0.05),
    "acceleration_limit_rad_s2": Range("Acceleration limit (rad/s²)", 0.5, 50.0, 0.5),
    "jerk_limit_rad_s3": Range("Jerk limit (rad/s³)", 10.0, 2000.0, 10.0),
    "jump_threshold_rad": Range("Large jump (rad)", 0.1, 3.0, 0.05),
    "jump_speed_fraction": Range("Large jump speed (fraction)", 0.1, 1.0, 0.05),
    "singularity_slow_cond": Range("Singularity: slow from (cond)", 10, 500, 5),
    "singularity_stop_cond": Range("Singularity: stop at (cond)", 20, 2000, 10),
    "collision_slow_distance_m": Range("Collision: slow within (m)", 0.01, 0.2, 0.005),
    "collision_stop_distance_m": Range("Collision: stop at (m)", 0.0, 0.1, 0.001),
    "lock_radius_m": Range("Lock radius (m)", 0.01, 0.3, 0.005),
    "hand_lost_timeout_s": Range("Hand lost after (s)", 0.05, 2.0, 0.05),
    "min_confidence": Range("Minimum confidence", 0.0, 1.0, 0.05),
    "max_palm_speed_m_s": Range("Max palm speed (m/s)", 0.5, 20.0, 0.5),
    "link_timeout_s": Range("Link lost after (s)", 0.05, 5.0, 0.05),
    "view_timeout_s": Range("Tab in control unseen after (s)", 0.2, 10.0, 0.1),
    "tracking_tolerance_rad": Range("Tracking fault: error (rad)", 0.02, 1.5, 0.01),
    "tracking_fault_s": Range("Tracking fault: for (s)", 0.05, 5.0, 0.05),
    "pose_mismatch_rad": Range("Measured pose refused beyond (rad)", 0.1, 3.0, 0.05),
}

CHOICES: dict[str, tuple[str, tuple[str, ...]]] = {
    "operating_hand": ("Operating hand", tuple(h.value for h in OperatingHand)),
    "solve_mode": ("IK solve mode", tuple(m.value for m in SolveMode)),
    "output_limit": ("Output: limit", tuple(m.value for m in OutputLimit)),
}
SWITCHES = {"one_euro": "One Euro filter", "position_only": "Position only IK",
            "follow_nearest": "Out of reach: follow the nearest pose",
            "collision_check": "Collision check"}


# How the panel lays the parameters out: the preset and the scale first (what an operator
# changes first), then one folder per stage of the pipeline, collapsed.
FIRST = ("scale_m_per_mm",)
GROUPS: dict[str, tuple[str, ...]] = {
    "Hand input filters": (
        "operating_hand", "min_confidence", "max_palm_speed_m_s", "hand_lost_timeout_s",
        "deadband_position_m", "deadband_orientation_rad", "mean_window", "one_euro",
        "one_euro_min_cutoff_hz", "one_euro_beta", "one_euro_d_cutoff_hz",
        "one_euro_rot_min_cutoff_hz", "one_euro_rot_beta", "one_euro_noise_floor",
        "play_noise_sigmas", "play_position_m", "play_orientation_rad", "prediction_s"),
    "Inverse kinematics": (
        "solve_mode", "position_only", "follow_nearest", "ik_budget_s",
        "ik_budget_unreachable_s", "ik_tolerance", "singularity_slow_cond",
        "singularity_stop_cond"),
    "Output smoothing": (
        "output_limit", "alpha", "beta", "sample_time_s", "median_window",
        "velocity_limit_rad_s", "acceleration_limit_rad_s2", "jerk_limit_rad_s3",
        "jump_threshold_rad", "jump_speed_fraction"),
    "Safety": (
        "lock_radius_m", "collision_check", "collision_slow_distance_m",
        "collision_stop_distance_m", "link_timeout_s", "view_timeout_s", "tracking_tolerance_rad",
        "tracking_fault_s", "pose_mismatch_rad"),
}


def group_of(name: str) -> str | None:
    """The folder a parameter's control is in (None: at the top of Tuning)."""
    return next((g for g, names in GROUPS.items() if name in names), None)


def panel_order() -> tuple[str, ...]:
    """Every parameter, in the order the panel adds its control."""
    return FIRST + tuple(n for names in GROUPS.values() for n in names)


def all_controls_cover_params() -> bool:
    names = set(Params().to_dict())
    order = panel_order()
    return names == set(RANGES) | set(CHOICES) | set(SWITCHES) == set(order) \
        and len(order) == len(set(order))
