"""One control step: raw input frames in, one joint command out (pipeline stages 1-6).

    frames -> parse -> operating hand -> gate -> map -> dead band -> mean -> One Euro
                                                                    (per input frame)
           -> IK -> clamp -> alpha-beta -> median -> clamp -> singularity scale
           -> speed (acceleration, jerk) limit -> collision guard -> command
                                                                    (per control tick)

Each stage runs as its parameters say: the ``study`` preset is the study's stages and
values exactly (no One Euro, a speed limit only); the default adds the One Euro filter
and a jerk-limited way to each goal, and follows the nearest reachable pose out of reach.

The controller is pure computation: the control thread calls ``tick`` at a fixed rate
with the frames that arrived since the last tick and what the link measured. Every stage
reads the ``Params`` in force for this tick. Frames that cannot be used are counted by
reason; nothing raised by bad input leaves ``tick``.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
import pinocchio as pin

from console.params import Params
from console.pipeline.collision import Clearance, CollisionChecker, GuardedStep, KeepOutBox
from console.pipeline.fingers import HandJoints
from console.pipeline.hand import HandFrame
from console.pipeline.ik import IKSolver
from console.pipeline.input_stage import InputStage
from console.pipeline.joint_limits import clamp_to_limits
from console.pipeline.leap import Rejection, parse_hands
from console.pipeline.link_health import TrackingMonitor
from console.pipeline.mapping import Baseline, hand_offset, target_pose
from console.pipeline.output_stage import OutputStage
from console.pipeline.singularity import assess
from console.pipeline.states import FOLLOWING, OperatorStateMachine, State, Transition, Unseen
from console.robots.config import Robot

# The velocity-limited step lands on its goal (to rounding) once within one step's reach.
HOME_TOLERANCE_RAD = 1e-9


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    return a is not None and b is not None and bool(np.array_equal(a, b))


class Command(StrEnum):
    START = "start"
    TOGGLE_PAUSE = "toggle_pause"
    ESTOP = "estop"
    RESET = "reset"
    HOME = "home"
    LOCK = "lock"  # another operator took control
    HOLD = "hold"  # nobody is in control


@dataclass(frozen=True)
class TickResult:
    """Everything one tick decided, for the link, the recorder and the UI."""

    time_s: float
    state: State
    message: str
    notice: str  # transient advice (near a singularity, large move), "" when none
    q: np.ndarray  # commanded positions, ``Robot.joint_names`` order
    velocity: np.ndarray
    target_pose: pin.SE3 | None  # where the filtered hand asks the tip to go (base frame)
    ee_pose: pin.SE3  # tip pose of the command
    last_valid_ee_m: np.ndarray  # the lock sphere's centre
    hand: HandFrame | None  # the latest accepted frame, if any this tick
    hand_confidence: float
    ik_time_s: float | None  # None when no IK ran this tick
    ik_ok: bool | None
    condition_number: float
    transitions: tuple[Transition, ...]
    accepted_frames: int
    clearance: Clearance | None = None  # at q; None while the collision check is off
    collision_held: bool = False  # the guard stopped the arm short this tick
    collision_scale: float = 1.0  # the fraction of this tick's step the guard let through
    # Send nothing: the arm was measured far from the command and the operator has not yet
    # accepted its pose (POSE_MISMATCH, or an e-stop during one).
    withhold: bool = False
    # Where the hand itself asks the tip to go, before any filter (base frame): what the
    # plots show beside the filtered target, and what lag and jitter are measured from.
    raw_target_pose: pin.SE3 | None = None


@dataclass(frozen=True)
class ResumePoint:
    """What a restarted control loop needs to go on from where an earlier one stopped:
    the command (``Robot.joint_names`` order), the hand pose motion is measured from and
    the lock sphere's centre. A start given before is kept, so the arm comes back locked."""

    q: np.ndarray
    baseline: Baseline | None
    last_valid_ee_m: np.ndarray
    started: bool
    anchor: pin.SE3 | None = None  # the tool pose a zero offset asks for; None: initial


class Controller:
    def __init__(self, robot: Robot, params: Params | None = None, now_s: float = 0.0) -> None:
        self.robot = robot
        self.params = (params or Params()).validated()
        kin = robot.kinematics
        self.kin = kin
        self.ik = IKSolver(kin)
        self.states = OperatorStateMachine(now_s)
        self.rejections: Counter[str] = Counter()
        self._input = InputStage()
        self._output = OutputStage(kin.lower, kin.upper, robot.max_acceleration,
                                   robot.max_jerk)
        self._n_arm = kin.n
        self.q_arm = robot.initial_joints.copy()
        self.q_hand = robot.hand_initial.copy()
        self._hand_goal = self.q_hand.copy()
        self._hand_joints = HandJoints.of(robot)
        self._q_ik = self.q_arm.copy()
        self._baseline: Baseline | None = None
        # The tool pose a zero offset asks for: the initial pose from each start, moved to
        # the target of the moment by a re-base (``set_params``).
        self._anchor: pin.SE3 = robot.initial_pose
        self._rebase_pending = False
        self._offset: np.ndarray | None = None  # filtered [dx dy dz droll dpitch dyaw]
        self._raw_offset: np.ndarray | None = None  # the same before any filter
        self._solved_offset: np.ndarray | None = None  # the offset the last IK solved for
        self._unreachable = False  # the last IK found no solution
        self.latest_hand: HandFrame | None = None
        self._last_hand_time_s: float | None = None
        self.last_valid_ee_m = robot.initial_pose.translation.copy()
        self._pending: list[Command] = []
        # Its own checker (the distance queries keep scratch data; a Robot may be shared).
        self.collision: CollisionChecker = robot.collision.with_keep_out(
            robot.collision.keep_out)
        self._clearance: Clearance | None = None  # at the current command
        self._clearance_by: CollisionChecker = self.collision  # measured with this checker
        self._tracking = TrackingMonitor(kin.names)
        self._link_up = False  # measured states were coming at the last tick
        self._linked_before = False  # the link has been up (commands went to the arm)
        self._pose_refused = False  # a far-off measured pose waits for the operator
        self._reset_output_filters()

    # Commands from the operator (buttons, keys) are queued and applied at the next tick,
    # so they take effect between pipeline stages, never inside one.
    def command(self, cmd: Command) -> None:
        self._pending.append(cmd)

    def set_params(self, params: Params) -> None:
        """New parameters, from the next tick. A new scale or operating hand re-bases the
        hand where it is: the target stays where it was (nothing moves), and the hand's
        motion from here on maps at the new scale (or is the other hand's)."""
        old, self.params = self.params, params.validated()
        if old.scale_m_per_mm != self.params.scale_m_per_mm:
            self._rebase()  # from the hand's pose of the moment
        if old.operating_hand != self.params.operating_hand:
            self._rebase_pending = True  # from the other hand's first frame


    def _rebase(self) -> None:
        """Measure the hand's motion from where it is now (``latest_hand``), from where the
        target is."""
        if self._baseline is None or self.latest_hand is None:
            return
        if self._offset is not None:
            self._anchor = target_pose(self._anchor, self._offset)
        self._baseline = Baseline.of(self.latest_hand)
        # The filters start again at rest: this frame, offset zero, is their first sample.
        self._input.reset()
        self._input.deadband.reset(np.zeros(6))
        self._offset = np.zeros(6) if self._offset is not None else None
        self._raw_offset = None
        self._solved_offset = None if self._offset is None else self._offset.copy()

    def set_keep_out(self, volumes: Sequence[KeepOutBox]) -> None:
        """Replace the keep-out volumes. The checker is built here, in the caller's thread;
        the control thread picks up the new one, whole, at its next tick."""
        self.collision = self.robot.collision.with_keep_out(volumes)

    @property
    def keep_out(self) -> tuple[KeepOutBox, ...]:
        return self.collision.keep_out

    def _command_q(self) -> np.ndarray:
        return np.concatenate([self.q_arm, self.q_hand])

    def _move_to(self, q_arm: np.ndarray, q_hand: np.ndarray, checker: CollisionChecker,
                 dt_s: float) -> GuardedStep | None:
        """Take the step to (q_arm, q_hand) through the collision guard; None when the
        check is off."""
        p = self.params
        if not p.collision_check:
            self.q_arm, self.q_hand = q_arm, q_hand
            self._clearance = None
            return None
        q_now = self._command_q()
        if self._clearance is None:
            self._clearance = checker.clearance(q_now, p.collision_slow_distance_m)
        guarded = checker.guard(q_now, self._clearance, np.concatenate([q_arm, q_hand]),
                                dt_s, p.collision_slow_distance_m,
                                p.collision_stop_distance_m)
        self.q_arm = guarded.q[: self._n_arm].copy()
        self.q_hand = guarded.q[self._n_arm:].copy()
        self._clearance = guarded.clearance
        return guarded

    def _restart_from(self, measured_q: np.ndarray) -> bool:
        """Make the arm's measured pose the command (after the link was lost, or when the
        arm stopped following): what is sent next starts where the arm is, so nothing
        jumps, and the lock sphere is centred there. False if the measurement is unusable."""
        q = np.asarray(measured_q, dtype=float)
        if q.shape != (self._n_arm + len(self.q_hand),) or not np.all(np.isfinite(q)):
            return False
        self.q_arm = clamp_to_limits(q[: self._n_arm], self.kin.lower, self.kin.upper)
        self.q_hand = clamp_to_limits(q[self._n_arm:], self.robot.hand_lower,
                                      self.robot.hand_upper)
        self._hand_goal = self.q_hand.copy()
        self._reset_output_filters()
        self.last_valid_ee_m = self.kin.fk(self.q_arm).translation.copy()
        self._solved_offset = None
        self._clearance = None
        self._tracking.reset()
        return True

    def _far_from_command(self, measured_q: np.ndarray) -> str | None:
        """How the measured arm is further than ``pose_mismatch_rad`` from the command
        (arm joints), or None when it is not (or the measurement is unusable)."""
        q = np.asarray(measured_q, dtype=float)[: self._n_arm]
        if q.shape != self.q_arm.shape or not np.all(np.isfinite(q)):
            return None
        error = np.abs(q - self.q_arm)
        worst = int(np.argmax(error))
        if error[worst] <= self.params.pose_mismatch_rad:
            return None
        return f"{self.kin.names[worst]} {error[worst]:.2f} rad away"

    def _take_measured_pose(self, now_s: float, measured_q: np.ndarray,
                            note: Callable[[Transition | None], None]) -> None:
        """The arm is back (or first seen): start the command from where it is, unless it
        is far from where the console last had it, which the operator must accept first."""
        far = self._far_from_command(measured_q) if self._linked_before else None
        if far is not None:
            self._pose_refused = True
            note(self.states.pose_mismatch(now_s, far))
            return
        if self._restart_from(measured_q):
            self._pose_refused = False

    def _accept_pose(self, measured_q: np.ndarray | None) -> bool:
        """The operator accepts the arm's measured pose after a mismatch."""
        if measured_q is None or not self._restart_from(measured_q):
            return False
        self._pose_refused = False
        return True

    def _singular(self, q_arm: np.ndarray) -> bool:
        p = self.params
        return assess(self.kin.condition_number(q_arm, p.position_only),
                      p.singularity_slow_cond, p.singularity_stop_cond).refuse

    def _way_to(self, goal: np.ndarray, speeds: np.ndarray, dt_s: float,
                speed_scale: float = 1.0) -> tuple[np.ndarray, bool]:
        return self._output.way_to(self.q_arm, goal, speeds, dt_s, self.params, speed_scale)

    def _reset_output_filters(self) -> None:
        self._output.reset(self.q_arm)
        self._q_ik = self.q_arm.copy()

    def _apply_command(self, cmd: Command, now_s: float, measured_q: np.ndarray | None,
                       unseen: Unseen | None = None) -> Transition | None:
        sm = self.states
        if cmd is Command.START:
            hand_present = self.latest_hand is not None and self._hand_fresh(now_s)
            t = sm.start(now_s, hand_present, unseen)
            if t is not None and t.after is State.RUNNING:
                assert self.latest_hand is not None
                self._baseline = Baseline.of(self.latest_hand)
                self._anchor = self.robot.initial_pose
                self._input.reset()
                # The dead band and the One Euro filter start at the baseline (zero
                # offset): tremor between the baseline frame and the next must not get
                # through as the first sample.
                self._input.deadband.reset(np.zeros(6))
                self._input.start_at_rest(self.latest_hand.timestamp_s, self.params)
                self._offset = None
                self._raw_offset = None
                self._solved_offset = None
                self._unreachable = False
                self._reset_output_filters()
            return t
        if cmd is Command.TOGGLE_PAUSE:
            if sm.state is State.POSE_MISMATCH and not self._accept_pose(measured_q):
                return None  # nothing measured to go on from
            return sm.toggle_pause(now_s)
        if cmd is Command.ESTOP:
            return sm.emergency_stop(now_s)
        if cmd is Command.RESET:
            if sm.state is State.ESTOP and self._pose_refused \
                    and not self._accept_pose(measured_q):
                return None
            return sm.reset(now_s)
        if cmd is Command.HOME:
            return sm.home(now_s)
        if cmd is Command.HOLD:
            return sm.hold_for_nobody(now_s)
        if cmd is Command.LOCK:
            t = sm.lock(now_s)
            if t is not None:
                self._reset_output_filters()
                self.last_valid_ee_m = self.kin.fk(self.q_arm).translation.copy()
            return t
        return None

    def _check_tracking(self, now_s: float, link_connected: bool,
                        measured_q: np.ndarray | None,
                        note: Callable[[Transition | None], None]) -> None:
        """Arm joints only: fingers closing on an object stop short of their command by
        design."""
        sm = self.states
        if (measured_q is None or not link_connected or self._pose_refused
                or sm.state in (State.LINK_LOST, State.ESTOP, State.TRACKING_FAULT)):
            self._tracking.reset()
            return
        p = self.params
        fault = self._tracking.update(now_s, self.q_arm, np.asarray(measured_q)[: self._n_arm],
                                      p.tracking_tolerance_rad, p.tracking_fault_s,
                                      far_rad=p.pose_mismatch_rad)
        if fault is None:
            return
        if fault.error_rad > p.pose_mismatch_rad:
            # Not an arm stopped short: another arm, or states from someone else. Its
            # pose must not become the command.
            self._pose_refused = True
            note(sm.pose_mismatch(now_s, fault.describe()))
            return
        t = sm.tracking_fault(now_s, fault.describe())
        if t is not None:
            self._restart_from(measured_q)  # stop pushing: hold where the arm is
        note(t)

    def _hand_fresh(self, now_s: float) -> bool:
        return (self._last_hand_time_s is not None
                and now_s - self._last_hand_time_s <= self.params.hand_lost_timeout_s)

    def resume_point(self) -> ResumePoint:
        return ResumePoint(self._command_q(), self._baseline, self.last_valid_ee_m.copy(),
                           self.states.started and self._baseline is not None,
                           self._anchor)

    def resume(self, point: ResumePoint, now_s: float = 0.0) -> Transition:
        """Go on from an earlier loop's arm (before the first tick): hold at its command,
        locked if it had been started (the hand must find the sphere), else waiting."""
        n = self._n_arm
        q = np.asarray(point.q, dtype=float)
        if q.shape != (n + len(self.robot.hand_names),) or not np.all(np.isfinite(q)):
            raise ValueError("a resume point's command does not fit this robot")
        self.q_arm = clamp_to_limits(q[:n], self.kin.lower, self.kin.upper)
        self.q_hand = clamp_to_limits(q[n:], self.robot.hand_lower, self.robot.hand_upper)
        self._hand_goal = self.q_hand.copy()
        self._q_ik = self.q_arm.copy()
        self._baseline = point.baseline
        self._anchor = point.anchor if point.anchor is not None else self.robot.initial_pose
        self.last_valid_ee_m = np.asarray(point.last_valid_ee_m, dtype=float).copy()
        self._reset_output_filters()
        return self.states.resumed(now_s, point.started and point.baseline is not None)

    @property
    def baseline(self) -> Baseline | None:
        """The hand pose taken at Start, that motion is measured from."""
        return self._baseline

    @property
    def hand_choices(self) -> Counter[str]:
        """Which hands were followed or ignored, and why (``pipeline.hand_select``)."""
        return self._input.selector.counts

    def _accept(self, frame: Any, now_s: float) -> HandFrame | None:
        """Parse one raw frame, pick the operating hand and gate it; count the reason
        when it is refused."""
        try:
            stage = self._input
            if not self._hand_fresh(now_s):
                # The hand was lost: what comes now is a new stream (a restarted tracker
                # starts its clock again), judged on its own. The arm locks on it.
                stage.gate.reset()
                stage.selector.reset()
                stage.reset_one_euro()
            if isinstance(frame, HandFrame):
                hand: HandFrame | Rejection = frame
            else:
                hands = parse_hands(frame)
                hand = hands if isinstance(hands, Rejection) else stage.selector.choose(
                    hands, self.params.operating_hand.value)
            if isinstance(hand, Rejection):
                self.rejections[hand.reason] += 1
                return None
            if hand.confidence < self.params.min_confidence:
                self.rejections["low_confidence"] += 1
                return None
            gate = stage.gate
            gate.max_palm_speed_m_s = self.params.max_palm_speed_m_s
            refused = gate.check(hand)
            if refused is not None:
                self.rejections[refused.reason] += 1
                return None
            return hand
        except Exception:  # a parser bug must not stop the arm's loop
            self.rejections["internal_error"] += 1
            return None

    def _stabilise(self, hand: HandFrame) -> None:
        """Map one accepted frame to a target offset and run the input filters."""
        if self._baseline is None:
            return
        p = self.params
        raw = hand_offset(hand, self._baseline, self.robot.settings.axis_map, p.scale_m_per_mm)
        self._raw_offset = raw
        thresholds = np.array([p.deadband_position_m] * 3 + [p.deadband_orientation_rad] * 3)
        held = self._input.deadband.step(raw, thresholds)
        offset = self._input.mean.step(held, p.mean_window)
        if p.one_euro:
            offset = self._input.one_euro(offset, hand.timestamp_s, p)
        self._offset = offset

    def _step_hand(self, goal: np.ndarray, dt_s: float) -> np.ndarray:
        return self._hand_joints.step(self.q_hand, goal, dt_s)

    def tick(self, now_s: float, dt_s: float, frames: Sequence[Any] = (),
             link_connected: bool = True, measured_q: np.ndarray | None = None,
             unseen: Unseen | None = None) -> TickResult:
        """One control step. ``link_connected``: measured states are coming (the loop's
        watchdog); ``measured_q``: the newest of them, ``Robot.joint_names`` order, or None
        when there is none to go by; ``unseen``: why nobody can see the arm now (the
        browser console's watch), None while it is seen (or nothing watches: headless)."""
        p = self.params
        sm = self.states
        sm.hand = p.operating_hand.value
        transitions: list[Transition] = []

        def note(t: Transition | None) -> None:
            if t is not None:
                transitions.append(t)

        # 1. Input frames, in arrival order.
        accepted = 0
        newest: HandFrame | None = None
        for frame in frames:
            hand = self._accept(frame, now_s)
            if hand is None:
                continue
            accepted += 1
            newest = hand
            self.latest_hand = hand
            self._last_hand_time_s = now_s
            if self._rebase_pending:
                self._rebase_pending = False
                self._rebase()
            self._stabilise(hand)
        if newest is not None:
            note(sm.hand_back(now_s))

        # 2. The link, operator commands and the arm's tracking.
        # States back after none (at the first, or after a loss, in whatever state, e-stop
        # included): the command starts again from where the arm now is.
        came_back = link_connected and not self._link_up
        self._link_up = link_connected
        note(sm.link_status(now_s, link_connected))
        if came_back and measured_q is not None:
            self._take_measured_pose(now_s, measured_q, note)
        self._linked_before = self._linked_before or link_connected
        while self._pending:
            note(self._apply_command(self._pending.pop(0), now_s, measured_q, unseen))
        if self._last_hand_time_s is not None:
            note(sm.hand_missing_for(now_s, now_s - self._last_hand_time_s,
                                     p.hand_lost_timeout_s))
        elif sm.state in FOLLOWING:
            note(sm.hand_missing_for(now_s, math.inf, p.hand_lost_timeout_s))
        self._check_tracking(now_s, link_connected, measured_q, note)
        # Nobody can see the arm: hold it, before the lock, the IK and the way to the goal.
        watched = sm.watch(now_s, unseen)
        if watched is not None and watched.after is State.LOCKED:
            self._reset_output_filters()
            self.last_valid_ee_m = self.kin.fk(self.q_arm).translation.copy()
        note(watched)

        # 3. Target, lock and IK.
        target: pin.SE3 | None = None
        if self._offset is not None and self._baseline is not None:
            target = target_pose(self._anchor, self._offset)
        ik_time: float | None = None
        ik_ok: bool | None = None
        notice = ""
        if sm.state is State.LOCKED and target is not None:
            distance = float(np.linalg.norm(target.translation - self.last_valid_ee_m))
            t = sm.lock_check(now_s, distance, p.lock_radius_m)
            if t is not None:
                self._reset_output_filters()
                self._solved_offset = None  # solve for the hand's target right away
            note(t)
        if sm.state in FOLLOWING and target is not None \
                and not _same(self._offset, self._solved_offset):
            self._solved_offset = None if self._offset is None else self._offset.copy()
            ik_checker = self.collision
            q_hand = self.q_hand.copy()

            def clearance_of(q_arm: np.ndarray) -> float:
                return ik_checker.clearance(np.concatenate([q_arm, q_hand])).distance_m

            # Out of reach the last tick: start from the nearest pose it found, and keep
            # to the shorter budget (a target past the arm's reach has no solution to find).
            budget = min(p.ik_budget_s, p.ik_budget_unreachable_s) if self._unreachable \
                else p.ik_budget_s
            result = self.ik.solve(
                target, self._q_ik, mode=p.solve_mode, budget_s=budget,
                tolerance=p.ik_tolerance, position_only=p.position_only, current=self.q_arm,
                clearance=clearance_of if p.collision_check else None,
                clear_levels_m=(p.collision_stop_distance_m, p.collision_slow_distance_m),
            )
            ik_time = result.time_s
            ok = result.q is not None
            detail = ""
            if result.q is not None and self._singular(result.q):
                ok, detail = False, "too close to a singularity"
            ik_ok = ok
            self._unreachable = not ok
            if ok and result.q is not None:
                self._q_ik = clamp_to_limits(result.q, self.kin.lower, self.kin.upper)
                self.last_valid_ee_m = self.kin.fk(self._q_ik).translation.copy()
            elif p.follow_nearest and result.nearest is not None:
                nearest = clamp_to_limits(result.nearest, self.kin.lower, self.kin.upper)
                if not self._singular(nearest):
                    # Follow the nearest pose the arm reaches, still saying it is not the
                    # one asked for.
                    self._q_ik = nearest
                    self.last_valid_ee_m = self.kin.fk(nearest).translation.copy()
                    detail = detail or "following the nearest pose the arm reaches"
                else:  # stretched out towards it: as near as the arm may go
                    detail = detail or "holding short of a singularity, as near as it goes"
            note(sm.ik_outcome(now_s, ok, detail))

        # 4. Output stabilisation, the velocity limit and the collision guard.
        checker = self.collision  # one checker for the whole tick, even if one is swapped in
        if checker is not self._clearance_by:
            # New keep-out volumes: the cached distance was measured without them.
            self._clearance, self._clearance_by = None, checker
        if p.collision_check and self._clearance is None:
            self._clearance = checker.clearance(self._command_q(), p.collision_slow_distance_m)
        condition = self.kin.condition_number(self.q_arm, p.position_only)
        q_before = self._command_q()
        speeds = np.minimum(p.velocity_limit_rad_s, self.kin.max_velocity)
        guarded: GuardedStep | None = None
        moved = False
        if sm.state in FOLLOWING:
            smoothed = self._output.smooth(self._q_ik, p)
            sing = assess(condition, p.singularity_slow_cond, p.singularity_stop_cond)
            q_next, large = self._way_to(smoothed, speeds, dt_s, sing.speed_scale)
            if sing.near:
                notice = "Near a singularity: slowing down"
            elif large:
                notice = "Large move: the arm is moving there slowly"
            if newest is not None:
                self._hand_goal = self._hand_joints.goal(newest, self._hand_goal)
            guarded = self._move_to(q_next, self._step_hand(self._hand_goal, dt_s), checker,
                                    dt_s)
            moved = True
        elif sm.state is State.HOMING:
            q_next, _ = self._way_to(self.robot.initial_joints, speeds, dt_s)
            guarded = self._move_to(q_next, self._step_hand(self.robot.hand_initial, dt_s),
                                    checker, dt_s)
            moved = True
            self._hand_goal = self.q_hand.copy()
            if (np.max(np.abs(self.q_arm - self.robot.initial_joints), initial=0.0)
                    < HOME_TOLERANCE_RAD
                    and np.max(np.abs(self.q_hand - self.robot.hand_initial), initial=0.0)
                    < HOME_TOLERANCE_RAD):
                self._reset_output_filters()
                self.last_valid_ee_m = self.robot.initial_pose.translation.copy()
                self._anchor = self.robot.initial_pose
                self._offset = None
                note(sm.home_reached(now_s))
        self._output.sent(self.q_arm, moved, dt_s)
        if not p.collision_check:
            self._clearance = None
        held = guarded is not None and guarded.held
        if held and self._clearance is not None:
            notice = (f"Holding: {self._clearance.describe()}; "
                      "move the hand away to carry on")
        elif guarded is not None and guarded.scale < 1.0:
            notice = f"Near a collision: {guarded.clearance.describe()}, slowing down"
        velocity = (self._command_q() - q_before) / dt_s if moved and dt_s > 0 \
            else np.zeros(len(q_before))

        ee = self.kin.fk(self.q_arm)
        raw_target = target_pose(self._anchor, self._raw_offset) \
            if self._raw_offset is not None and self._baseline is not None else None
        return TickResult(
            time_s=now_s, state=sm.state, message=sm.message, notice=notice,
            q=self._command_q(), velocity=velocity,
            target_pose=target, ee_pose=ee, last_valid_ee_m=self.last_valid_ee_m.copy(),
            hand=newest,
            hand_confidence=self.latest_hand.confidence if self.latest_hand is not None else 0.0,
            ik_time_s=ik_time, ik_ok=ik_ok, condition_number=condition,
            transitions=tuple(transitions), accepted_frames=accepted,
            clearance=self._clearance, collision_held=held,
            collision_scale=guarded.scale if guarded is not None else 1.0,
            withhold=self._pose_refused, raw_target_pose=raw_target,
        )
