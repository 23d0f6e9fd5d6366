"""``python -m console bench fidelity``: how well the tool follows the hand, per preset.

Each ground-truth stream (``hand_streams``) goes through the whole console as it runs:
Leap JSON frames at the tracker's rate into the control loop's ``step`` at 120 Hz (a
simulated clock), parsing, the operating hand, the filters, IK, the output stage and the
embedded simulated arm's servo model. The console starts on the first frame and takes it
as the baseline, so the true target is the noise-free hand path mapped from that frame
(``mapping.hand_offset``, as the console maps). Per preset and stream:

- ``lag_ms``: the shift that best aligns the commanded tool path with the true target
  path (orientation for the wrist sweep); ``arm_lag_ms``: the same for the arm as the
  servo model moves it;
- ``rms0_mm`` / ``rms_mm``: the RMS distance at zero shift and at that shift;
  ``rot_rms_deg``: the orientation's, at that shift;
- still streams: ``jitter_mm_s`` (the tool's path length per second) and ``rms_mm``
  (its RMS distance from the true pose);
- the step: ``overshoot_mm`` past the final target along the step;
- ``peak_speed_rad_s`` / ``peak_accel_rad_s2``: the command's largest joint speed and
  acceleration (first and second differences), beside the limits in force;
  ``arm_peak_accel_rad_s2`` and ``arm_rms_mm``: the measured arm's.

``--controllers``: the ``adaptive`` preset with the servo model behind each ROS 2
controller ``arm-sim`` plays (``links/controllers.py``: the command encoded and decoded as
on the wire, then forward_position's setpoint or joint_trajectory_controller's spline),
side by side with the embedded servo model alone.

The presets are the console's (``adaptive``, ``study``) and two for comparison:
``adaptive`` with ruckig's jerk-limited trajectory instead of the hand-written
acceleration limit, and ``adaptive`` as the paper's One Euro filter alone (no noise
floor, no play, no prediction).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pinocchio as pin

from console.bench.hand_streams import Stream, streams
from console.inputs.replay import ReplaySource, TimedFrame
from console.links.controllers import CONTROLLER_RATE_HZ, ControlledArm
from console.links.sim import SimulatedArm
from console.params import PRESETS, OutputLimit, Params
from console.pipeline.controller import Controller
from console.pipeline.fidelity import best_lag, path_speed, rms_distance, shifted
from console.pipeline.hand import HandFrame
from console.pipeline.mapping import hand_offset, target_pose
from console.robots.config import Robot
from console.ros.commands import CommandChoice, Ros2Choices, command_plan
from console.runtime.loop import ControlLoop

RATE_HZ = 120.0
# ``bench fidelity --controllers``: the same command stream behind each controller.
CONTROLLER_PATHS = {
    "forward_position": Ros2Choices(arm=CommandChoice("forward_position")),
    "joint_trajectory": Ros2Choices(arm=CommandChoice("joint_trajectory")),
    "joint_trajectory_20ms": Ros2Choices(arm=CommandChoice("joint_trajectory"),
                                         trajectory_time_s=0.02),
    "joint_trajectory_positions": Ros2Choices(arm=CommandChoice("joint_trajectory"),
                                              trajectory_velocity=False),
    "joint_trajectory_open_loop": Ros2Choices(arm=CommandChoice("joint_trajectory")),
}
MAX_LAG_S = 0.5
MIN_LAG_S = -0.2  # a prediction may lead the hand: the search goes that far ahead
SETTLED_S = 0.5  # after the start, before anything is measured


def bench_presets() -> dict[str, Params]:
    out = dict(PRESETS)
    adaptive = PRESETS["adaptive"]
    out["adaptive_jerk"] = replace(adaptive, output_limit=OutputLimit.JERK)
    out["one_euro_only"] = replace(adaptive, one_euro_noise_floor=0.0, play_noise_sigmas=0.0,
                                   prediction_s=0.0)
    return out


def _truth_hand(stream: Stream, t: float) -> HandFrame:
    from console.inputs.leap_json import direction_and_normal

    roll, pitch, yaw = stream.truth.angles_rad(t)
    direction, normal = direction_and_normal(roll, pitch, yaw)
    return HandFrame(t, stream.truth.palm_mm(t) * 1e-3, normal, direction, 1.0)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(float(np.linalg.norm(pin.log3(a.T @ b))))


def _link(robot: Robot, q0: np.ndarray, path: str) -> SimulatedArm | ControlledArm:
    """The embedded servo model, or it behind a controller (``CONTROLLER_PATHS``)."""
    vmax = np.concatenate([robot.kinematics.max_velocity, robot.hand_max_velocity])
    if path == "embedded":
        return SimulatedArm(robot.joint_names, q0, vmax)
    plan = command_plan(CONTROLLER_PATHS[path], robot.kinematics.names, robot.hand_names)
    return ControlledArm(plan.arm, robot.joint_names, q0, vmax,
                         open_loop=path.endswith("_open_loop"))


def run_stream(robot: Robot, params: Params, stream: Stream, seed: int = 0,
               path: str = "embedded") -> dict[str, Any]:
    controller = Controller(robot, params)
    q0 = np.concatenate([controller.q_arm, controller.q_hand])
    link = _link(robot, q0, path)
    frames = stream.frames(seed)
    source = ReplaySource([TimedFrame(t, raw) for t, raw, _ in frames])
    loop = ControlLoop(controller, source, link, rate_hz=RATE_HZ, auto_start=True)
    dt = 1.0 / RATE_HZ
    ts, ee, rot, q, measured = [], [], [], [], []
    started_at = None
    for k in range(int(stream.duration_s * RATE_HZ)):
        snap = loop.step(k * dt, dt)
        tick = snap.tick
        if started_at is None and tick.state.value == "running":
            started_at = tick.time_s
        ts.append(tick.time_s)
        ee.append(tick.ee_pose.translation.copy())
        rot.append(tick.ee_pose.rotation.copy())
        q.append(tick.q[: robot.kinematics.n].copy())
        measured.append(snap.measured.position[: robot.kinematics.n].copy()
                        if snap.measured is not None else q[-1])
    loop.stop()
    if started_at is None or controller.baseline is None:
        raise RuntimeError(f"{stream.name}: the console never started")
    baseline = controller.baseline
    t = np.array(ts)
    tool = np.array(ee)
    q_cmd = np.array(q)
    arm = np.array([robot.kinematics.fk(qm).translation for qm in measured])
    # The true target on a fine grid (the hand's own path, mapped from the baseline).
    tt = np.arange(0.0, stream.duration_s, 0.001)
    truth_poses = [target_pose(robot.initial_pose, hand_offset(
        _truth_hand(stream, ti), baseline, robot.settings.axis_map, params.scale_m_per_mm))
        for ti in tt]
    truth = np.array([p.translation for p in truth_poses])
    truth_rot = np.array([p.rotation for p in truth_poses])
    window = (t >= max(started_at + SETTLED_S, MAX_LAG_S)) & (t <= t[-1] + MIN_LAG_S)
    out: dict[str, Any] = {}
    if stream.kind == "still":
        out["jitter_mm_s"] = 1e3 * path_speed(t[window], tool[window])
        out["rms_mm"] = 1e3 * rms_distance(tool[window], shifted(t[window], tt, truth, 0.0))
    elif stream.kind == "wrist":
        # The rotation's lag: the same search, on the rotation vectors relative to start.
        ref = truth_rot[0]
        truth_vec = np.array([pin.log3(ref.T @ r) for r in truth_rot])
        tool_vec = np.array([pin.log3(ref.T @ r) for r in np.array(rot)])
        lag, _ = best_lag(t[window], tool_vec[window], tt, truth_vec, MAX_LAG_S,
                          min_lag_s=MIN_LAG_S)
        out["lag_ms"] = 1e3 * lag
        idx = np.clip(np.searchsorted(tt, t[window] - lag), 0, len(tt) - 1)
        out["rot_rms_deg"] = float(np.sqrt(np.mean([
            _angle_deg(r, truth_rot[i]) ** 2 for r, i in zip(np.array(rot)[window], idx,
                                                              strict=True)])))
        out["rms_mm"] = 1e3 * rms_distance(tool[window], shifted(t[window], tt, truth, lag))
    else:
        lag, rms = best_lag(t[window], tool[window], tt, truth, MAX_LAG_S,
                            min_lag_s=MIN_LAG_S)
        arm_lag, arm_rms = best_lag(t[window], arm[window], tt, truth, MAX_LAG_S,
                                    min_lag_s=MIN_LAG_S)
        out["lag_ms"] = 1e3 * lag
        out["arm_lag_ms"] = 1e3 * arm_lag
        out["arm_rms_mm"] = 1e3 * arm_rms
        out["rms_mm"] = 1e3 * rms
        out["rms0_mm"] = 1e3 * rms_distance(tool[window], shifted(t[window], tt, truth, 0.0))
        idx = np.clip(np.searchsorted(tt, t[window] - lag), 0, len(tt) - 1)
        out["rot_rms_deg"] = float(np.sqrt(np.mean([
            _angle_deg(r, truth_rot[i]) ** 2 for r, i in zip(np.array(rot)[window], idx,
                                                              strict=True)])))
        if stream.kind == "step":
            final = truth[-1]
            direction = final - truth[0]
            direction /= np.linalg.norm(direction)
            after = t >= (stream.move_end_s or 0.0)
            past = (tool[after] - final) @ direction
            out["overshoot_mm"] = 1e3 * max(0.0, float(np.max(past)))
    # The command's joint speed and acceleration while running.
    running = t >= started_at
    v = np.diff(q_cmd[running], axis=0) / dt
    a = np.diff(v, axis=0) / dt
    out["peak_speed_rad_s"] = float(np.max(np.abs(v))) if len(v) else 0.0
    out["peak_accel_rad_s2"] = float(np.max(np.abs(a))) if len(a) else 0.0
    # The arm's own (as measured): what a controller between the command and it costs.
    v_arm = np.diff(np.array(measured)[running], axis=0) / dt
    a_arm = np.diff(v_arm, axis=0) / dt
    out["arm_peak_accel_rad_s2"] = float(np.max(np.abs(a_arm))) if len(a_arm) else 0.0
    return {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}


def check_targets(results: dict[str, dict[str, dict[str, Any]]],
                  accel_limit: float, default: str = "adaptive") -> list[dict[str, Any]]:
    """The issue's targets, the default against ``study`` from the same run."""
    new, study = results[default], results["study"]
    checks = []

    def check(what: str, ok: bool, figures: str) -> None:
        checks.append({"target": what, "met": bool(ok), "figures": figures})

    for name in ("ramp_10mm_s", "sine_0.5hz", "sine_0.5hz_5mm"):
        a, b = new[name]["lag_ms"], study[name]["lag_ms"]
        check(f"{name}: lag at most half of study's and at most 60 ms",
              a <= 0.5 * b and a <= 60.0, f"{a:.0f} ms against study's {b:.0f} ms")
    for name in (n for n in new if n.startswith("still")):
        a, b = new[name]["jitter_mm_s"], study[name]["jitter_mm_s"]
        worst = new[name]["jitter_max_mm_s"]
        check(f"{name}: jitter at most a fifth of study's", a <= 0.2 * b,
              f"{a:.2f} mm/s (worst of the seeds {worst:.2f}) against study's {b:.2f} mm/s")
    s = new["step_20mm"]["overshoot_mm"]
    check("step_20mm: overshoot at most 2 mm", s <= 2.0, f"{s:.2f} mm")
    worst = max(r["peak_accel_rad_s2"] for r in new.values())
    check("peak joint acceleration never above the robot's limit", worst <= accel_limit + 1e-6,
          f"{worst:.2f} rad/s² against {accel_limit:g}")
    return checks


def over_seeds(robot: Robot, params: Params, stream: Stream, seeds: int,
               path: str = "embedded") -> dict[str, Any]:
    """Each figure's median over ``seeds`` noise draws (and the still streams' worst
    jitter): one draw of tracker noise is one operator's luck."""
    runs = [run_stream(robot, params, stream, seed, path) for seed in range(seeds)]
    out = {k: round(float(np.median([r[k] for r in runs])), 3) for k in runs[0]}
    if "jitter_mm_s" in out:
        out["jitter_max_mm_s"] = round(max(r["jitter_mm_s"] for r in runs), 3)
    return out


def run_fidelity_bench(robot: Robot, seeds: int = 3,
                       presets: list[str] | None = None) -> dict[str, Any]:
    results: dict[str, dict[str, dict[str, Any]]] = {}
    for name, params in bench_presets().items():
        if presets and name not in presets and name not in ("adaptive", "study"):
            continue
        results[name] = {s.name: over_seeds(robot, params, s, seeds) for s in streams()}
    accel_limit = float(np.min(np.minimum(PRESETS["adaptive"].acceleration_limit_rad_s2,
                                          robot.max_acceleration)))
    return {"robot": robot.name, "seeds": seeds, "presets": results,
            "limits": {"velocity_rad_s": float(PRESETS["adaptive"].velocity_limit_rad_s),
                       "acceleration_rad_s2": accel_limit},
            "targets": check_targets(results, accel_limit)}


def run_controller_bench(robot: Robot, seeds: int = 3) -> dict[str, Any]:
    """The ``adaptive`` preset through each of ``CONTROLLER_PATHS`` side by side, on the
    moving streams: the arm's lag, its RMS distance from the hand's path and its peak
    joint acceleration, as measured behind each controller."""
    keep = ("arm_lag_ms", "arm_rms_mm", "arm_peak_accel_rad_s2", "lag_ms")
    params = PRESETS["adaptive"]
    paths: dict[str, dict[str, dict[str, Any]]] = {}
    for path in ("embedded", *CONTROLLER_PATHS):
        paths[path] = {}
        for s in streams():
            if s.kind == "still":
                continue
            figures = over_seeds(robot, params, s, seeds, path)
            paths[path][s.name] = {k: figures[k] for k in keep if k in figures}
    return {"robot": robot.name, "seeds": seeds, "preset": "adaptive",
            "controller_rate_hz": CONTROLLER_RATE_HZ, "paths": paths}
