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
from console.pipeline.ik_step import IkStep
from console.pipeline.joint_limits import clamp_to_limits
from console.pipeline.link_supervision import LinkSupervision
from console.pipeline.mapping import Baseline
from console.pipeline.output_stage import OutputStage
from console.pipeline.singularity import assess
from console.pipeline.states import FOLLOWING, OperatorStateMachine, State, Transition, Unseen
from console.pipeline.target_tracking import TargetTracking
from console.robots.config import Robot

# The velocity-limited step lands on its goal (to rounding) once within one step's reach.
HOME_TOLERANCE_RAD = 1e-9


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
    """The pipeline for one robot: ``tick`` in four named parts, each with its own state.

    - ``tracking`` (``TargetTracking``): frames in, the hand's target out;
    - ``link`` (``LinkSupervision``): the link's arrival, the arm's tracking, a refused
      pose;
    - ``ik_step`` (``IkStep``): the joint goal for the target;
    - the motion (here): the output filters, the speed limit and the collision guard
      from the command ``q_arm``, ``q_hand`` to the goal.
    """

    def __init__(self, robot: Robot, params: Params | None = None, now_s: float = 0.0) -> None:
        self.robot = robot
        self.params = (params or Params()).validated()
        kin = robot.kinematics
        self.kin = kin
        self.ik = IKSolver(kin)
        self.states = OperatorStateMachine(now_s)
        self._n_arm = kin.n
        self.q_arm = robot.initial_joints.copy()
        self.q_hand = robot.hand_initial.copy()
        self.tracking = TargetTracking(robot.initial_pose, robot.settings.axis_map)
        self.link = LinkSupervision(kin.names)
        self.ik_step = IkStep(kin, self.ik, self.q_arm)
        self._output = OutputStage(kin.lower, kin.upper, robot.max_acceleration,
                                   robot.max_jerk)
        self._hand_goal = self.q_hand.copy()
        self._hand_joints = HandJoints.of(robot)
        self.last_valid_ee_m = robot.initial_pose.translation.copy()
        self._pending: list[Command] = []
        # Its own checker (the distance queries keep scratch data; a Robot may be shared).
        self.collision: CollisionChecker = robot.collision.with_keep_out(
            robot.collision.keep_out)
        self._clearance: Clearance | None = None  # at the current command
        self._clearance_by: CollisionChecker = self.collision  # measured with this checker
        self._hold_here()

    @property
    def rejections(self) -> Counter[str]:
        """Input frames refused, by reason."""
        return self.tracking.rejections

    @property
    def latest_hand(self) -> HandFrame | None:
        return self.tracking.latest_hand

    @property
    def baseline(self) -> Baseline | None:
        """The hand pose taken at Start, that motion is measured from."""
        return self.tracking.baseline

    @property
    def hand_choices(self) -> Counter[str]:
        """Which hands were followed or ignored, and why (``pipeline.hand_select``)."""
        return self.tracking.stage.selector.counts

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
            self.tracking.rebase_pending = True  # from the other hand's first frame

    def _rebase(self) -> None:
        if self.tracking.rebase():
            self.ik_step.solved_for(self.tracking.offset)  # the target did not move

    def set_keep_out(self, volumes: Sequence[KeepOutBox]) -> None:
        """Replace the keep-out volumes. The checker is built here, in the caller's thread;
        the control thread picks up the new one, whole, at its next tick."""
        self.collision = self.robot.collision.with_keep_out(volumes)

    def use_collision(self, checker: CollisionChecker) -> None:
        """A checker built elsewhere (``set_keep_out``'s, in another thread), from the
        next tick."""
        self.collision = checker

    @property
    def keep_out(self) -> tuple[KeepOutBox, ...]:
        return self.collision.keep_out

    def resume_point(self) -> ResumePoint:
        return ResumePoint(self._command_q(), self.tracking.baseline,
                           self.last_valid_ee_m.copy(),
                           self.states.started and self.tracking.baseline is not None,
                           self.tracking.anchor)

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
        self.tracking.resume(point.baseline, point.anchor)
        self.last_valid_ee_m = np.asarray(point.last_valid_ee_m, dtype=float).copy()
        self._hold_here()
        return self.states.resumed(now_s, point.started and point.baseline is not None)

    # The tick ---------------------------------------------------------------------------

    def tick(self, now_s: float, dt_s: float, frames: Sequence[Any] = (),
             link_connected: bool = True, measured_q: np.ndarray | None = None,
             unseen: Unseen | None = None) -> TickResult:
        """One control step. ``link_connected``: measured states are coming (the loop's
        watchdog); ``measured_q``: the newest of them, ``Robot.joint_names`` order, or None
        when there is none to go by; ``unseen``: why nobody can see the arm now (the
        browser console's watch), None while it is seen (or nothing watches: headless)."""
        self.states.hand = self.params.operating_hand.value
        transitions: list[Transition] = []

        def note(t: Transition | None) -> None:
            if t is not None:
                transitions.append(t)

        newest, accepted = self._take_frames(frames, now_s, note)  # 1. the hand
        self._supervise(now_s, link_connected, measured_q, unseen, note)  # 2. the link
        target = self.tracking.target()
        ik_time, ik_ok = self._lock_and_solve(now_s, target, note)  # 3. the goal
        move = self._move(now_s, dt_s, newest, note)  # 4. the way there

        tracking = self.tracking
        return TickResult(
            time_s=now_s, state=self.states.state, message=self.states.message,
            notice=move.notice, q=self._command_q(), velocity=move.velocity,
            target_pose=target, ee_pose=self.kin.fk(self.q_arm),
            last_valid_ee_m=self.last_valid_ee_m.copy(), hand=newest,
            hand_confidence=tracking.latest_hand.confidence
            if tracking.latest_hand is not None else 0.0,
            ik_time_s=ik_time, ik_ok=ik_ok, condition_number=move.condition,
            transitions=tuple(transitions), accepted_frames=accepted,
            clearance=self._clearance, collision_held=move.held,
            collision_scale=move.guarded.scale if move.guarded is not None else 1.0,
            withhold=self.link.pose_refused, raw_target_pose=tracking.raw_target(),
        )

    # 1. Input frames, in arrival order.
    def _take_frames(self, frames: Sequence[Any], now_s: float,
                     note: Callable[[Transition | None], None]) -> tuple[HandFrame | None, int]:
        """The newest accepted frame and how many were accepted."""
        tracking, p = self.tracking, self.params
        accepted = 0
        newest: HandFrame | None = None
        for frame in frames:
            hand = tracking.accept(frame, now_s, p)
            if hand is None:
                continue
            accepted += 1
            newest = hand
            tracking.seen(hand, now_s)
            if tracking.rebase_pending:
                tracking.rebase_pending = False
                self._rebase()
            tracking.stabilise(hand, p)
        if newest is not None:
            note(self.states.hand_back(now_s))
        return newest, accepted

    # 2. The link, operator commands, the hand's absence, the arm's tracking and the watch.
    def _supervise(self, now_s: float, link_connected: bool, measured_q: np.ndarray | None,
                   unseen: Unseen | None, note: Callable[[Transition | None], None]) -> None:
        sm, p = self.states, self.params
        # States back after none (at the first, or after a loss, in whatever state, e-stop
        # included): the command starts again from where the arm now is.
        arrival = self.link.observe(link_connected)
        note(sm.link_status(now_s, link_connected))
        if arrival is not None and measured_q is not None:
            self._take_measured_pose(now_s, measured_q, arrival.before, note)
        while self._pending:
            note(self._apply_command(self._pending.pop(0), now_s, measured_q, unseen))
        last_hand_s = self.tracking.last_hand_time_s
        if last_hand_s is not None:
            note(sm.hand_missing_for(now_s, now_s - last_hand_s, p.hand_lost_timeout_s))
        elif sm.state in FOLLOWING:
            note(sm.hand_missing_for(now_s, math.inf, p.hand_lost_timeout_s))
        self._check_tracking(now_s, link_connected, measured_q, note)
        # Nobody can see the arm: hold it, before the lock, the IK and the way to the goal.
        watched = sm.watch(now_s, unseen)
        if watched is not None and watched.after is State.LOCKED:
            self._lock_here()
        note(watched)

    # 3. The lock, then the IK for a target that moved.
    def _lock_and_solve(self, now_s: float, target: pin.SE3 | None,
                        note: Callable[[Transition | None], None]
                        ) -> tuple[float | None, bool | None]:
        """The IK's time and outcome, (None, None) when it did not run."""
        sm, p = self.states, self.params
        if sm.state is State.LOCKED and target is not None:
            distance = float(np.linalg.norm(target.translation - self.last_valid_ee_m))
            t = sm.lock_check(now_s, distance, p.lock_radius_m)
            if t is not None:
                self._hold_here()
                self.ik_step.solve_again()  # solve for the hand's target right away
            note(t)
        offset = self.tracking.offset
        if sm.state not in FOLLOWING or target is None or not self.ik_step.due(offset):
            return None, None
        ik_checker = self.collision
        q_hand = self.q_hand.copy()

        def clearance_of(q_arm: np.ndarray) -> float:
            return ik_checker.clearance(np.concatenate([q_arm, q_hand])).distance_m

        outcome = self.ik_step.solve(target, offset, self.q_arm, q_hand, p, clearance_of)
        if outcome.reached_m is not None:
            self.last_valid_ee_m = outcome.reached_m
        note(sm.ik_outcome(now_s, outcome.ok, outcome.detail))
        return outcome.time_s, outcome.ok

    # 4. Output stabilisation, the velocity limit and the collision guard.
    def _move(self, now_s: float, dt_s: float, newest: HandFrame | None,
              note: Callable[[Transition | None], None]) -> _Move:
        sm, p = self.states, self.params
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
        notice = ""
        if sm.state in FOLLOWING:
            smoothed = self._output.smooth(self.ik_step.q, p)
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
                self._hold_here()
                self.last_valid_ee_m = self.robot.initial_pose.translation.copy()
                self.tracking.homed()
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
        return _Move(notice, velocity, condition, guarded, held)

    # The parts' shared moves ------------------------------------------------------------

    def _command_q(self) -> np.ndarray:
        return np.concatenate([self.q_arm, self.q_hand])

    def _hold_here(self) -> None:
        """The output filters and the joint goal start again at the command."""
        self._output.reset(self.q_arm)
        self.ik_step.hold_goal(self.q_arm)

    def _lock_here(self) -> None:
        """Hold where the command is, the lock sphere centred there."""
        self._hold_here()
        self.last_valid_ee_m = self.kin.fk(self.q_arm).translation.copy()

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

    def _way_to(self, goal: np.ndarray, speeds: np.ndarray, dt_s: float,
                speed_scale: float = 1.0) -> tuple[np.ndarray, bool]:
        return self._output.way_to(self.q_arm, goal, speeds, dt_s, self.params, speed_scale)

    def _step_hand(self, goal: np.ndarray, dt_s: float) -> np.ndarray:
        return self._hand_joints.step(self.q_hand, goal, dt_s)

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
        self._lock_here()
        self.ik_step.solve_again()
        self._clearance = None
        self.link.tracking.reset()
        return True

    def _take_measured_pose(self, now_s: float, measured_q: np.ndarray, linked_before: bool,
                            note: Callable[[Transition | None], None]) -> None:
        """The arm is back (or first seen): start the command from where it is, unless it
        is far from where the console last had it, which the operator must accept first."""
        far = self.link.far_from(self.q_arm, measured_q, self.params) if linked_before \
            else None
        if far is not None:
            self.link.pose_refused = True
            note(self.states.pose_mismatch(now_s, far))
            return
        if self._restart_from(measured_q):
            self.link.pose_refused = False

    def _accept_pose(self, measured_q: np.ndarray | None) -> bool:
        """The operator accepts the arm's measured pose after a mismatch."""
        if measured_q is None or not self._restart_from(measured_q):
            return False
        self.link.pose_refused = False
        return True

    def _check_tracking(self, now_s: float, link_connected: bool,
                        measured_q: np.ndarray | None,
                        note: Callable[[Transition | None], None]) -> None:
        sm = self.states
        driven = link_connected and sm.state not in (State.LINK_LOST, State.ESTOP,
                                                     State.TRACKING_FAULT)
        fault = self.link.tracking_fault(now_s, self.q_arm, measured_q, driven, self.params)
        if fault is None:
            return
        if self.link.pose_refused:
            # Not an arm stopped short: another arm, or states from someone else. Its
            # pose must not become the command.
            note(sm.pose_mismatch(now_s, fault.describe()))
            return
        t = sm.tracking_fault(now_s, fault.describe())
        if t is not None and measured_q is not None:
            self._restart_from(measured_q)  # stop pushing: hold where the arm is
        note(t)

    def _apply_command(self, cmd: Command, now_s: float, measured_q: np.ndarray | None,
                       unseen: Unseen | None = None) -> Transition | None:
        sm = self.states
        if cmd is Command.START:
            tracking = self.tracking
            hand_present = tracking.latest_hand is not None \
                and tracking.hand_fresh(now_s, self.params)
            t = sm.start(now_s, hand_present, unseen)
            if t is not None and t.after is State.RUNNING:
                tracking.start(self.params)
                self.ik_step.reachable_again()
                self._hold_here()
                self.ik_step.solve_again()
            return t
        if cmd is Command.TOGGLE_PAUSE:
            if sm.state is State.POSE_MISMATCH and not self._accept_pose(measured_q):
                return None  # nothing measured to go on from
            return sm.toggle_pause(now_s)
        if cmd is Command.ESTOP:
            return sm.emergency_stop(now_s)
        if cmd is Command.RESET:
            if sm.state is State.ESTOP and self.link.pose_refused \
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
                self._lock_here()
            return t
        return None


@dataclass(frozen=True)
class _Move:
    """What the motion part of a tick did."""

    notice: str
    velocity: np.ndarray
    condition: float
    guarded: GuardedStep | None
    held: bool
