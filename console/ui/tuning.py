"""A control per pipeline parameter: the ranges the sliders offer."""

from __future__ import annotations

from dataclasses import dataclass

from console.params import Params, SolveMode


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
    "ik_budget_s": Range("IK time budget (s)", 0.001, 0.02, 0.001),
    "ik_tolerance": Range("IK tolerance", 1e-6, 1e-3, 1e-6),
    "alpha": Range("Alpha", 0.05, 1.0, 0.05),
    "beta": Range("Beta", 0.0, 0.1, 0.001),
    "sample_time_s": Range("Sample time (s)", 0.05, 2.0, 0.05),
    "median_window": Range("Median window", 1, 21, 1),
    "velocity_limit_rad_s": Range("Velocity limit (rad/s)", 0.05, 2.6, 0.05),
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
    "tracking_tolerance_rad": Range("Tracking fault: error (rad)", 0.02, 1.5, 0.01),
    "tracking_fault_s": Range("Tracking fault: for (s)", 0.05, 5.0, 0.05),
    "pose_mismatch_rad": Range("Measured pose refused beyond (rad)", 0.1, 3.0, 0.05),
}

CHOICES: dict[str, tuple[str, ...]] = {"solve_mode": tuple(m.value for m in SolveMode)}
SWITCHES = {"position_only": "Position only IK", "collision_check": "Collision check"}


def all_controls_cover_params() -> bool:
    names = set(Params().to_dict())
    return names == set(RANGES) | set(CHOICES) | set(SWITCHES)
