"""The fixed-rate control thread.

Every period (default 1/120 s) it takes the frames the input source has ready, runs one
controller tick, sends the command to the hardware link and publishes an immutable
``Snapshot``. Readers (a UI, a status printer) take the latest snapshot reference and
never hold a lock the loop waits on; everything else goes in as ``console.runtime.inbox``
messages through one thread-safe queue (``post``), applied at the start of the next tick.
The snapshot carries all a UI shows, the input's and the link's status included, so that
the loop can run in a process of its own (``console.runtime.loop_process``).
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field

from console.camera.frames import CameraFrame
from console.inputs.base import InputSource, features_of
from console.links.base import HardwareLink, JointState, link_features_of
from console.params import Params
from console.pipeline.collision import CollisionChecker, KeepOutBox
from console.pipeline.controller import Command, Controller, ResumePoint, TickResult
from console.pipeline.link_health import StateWatchdog
from console.pipeline.mapping import palm_offset_mm
from console.pipeline.states import State, Transition, Unseen
from console.pipeline.touch import TouchSensor
from console.pipeline.trial import BuoyTrial, TrialStatus
from console.recording.mcap_recorder import McapRecorder
from console.runtime import inbox
from console.runtime.after_tick import (
    AfterTick,
    FollowingFidelity,
    LinkExtras,
    LinkStatus,
    LoopStats,
    LoopTiming,
    SlowStatus,
    TickDone,
    TickRecording,
    TrialRun,
    loop_stats,
)
from console.runtime.priority import raise_thread_priority
from console.runtime.watch import Watch

__all__ = ["ControlLoop", "LinkStatus", "LoopReport", "LoopStats", "Snapshot"]

# A tick that starts later than this fraction of a period after its slot is late.
LATE_FRACTION = 0.5
# Falling further behind than this many periods resynchronises the schedule: after a
# stall the loop skips the missed slots rather than running a burst of ticks with no time
# between them (which would do nothing useful and count every one of them late).
RESYNC_PERIODS = 1
MAX_DT_PERIODS = 2.0
GIL_SWITCH_INTERVAL_S = 0.0005
RECENT_EVENTS = 32  # state changes a snapshot carries: a reader that skipped some misses none


@dataclass(frozen=True)
class Snapshot:
    """A consistent view of the loop after one tick."""

    tick: TickResult
    measured: JointState | None
    params: Params
    stats: LoopStats
    joint_names: tuple[str, ...]
    trial: TrialStatus | None = None  # the buoy trial, once one was started
    link: LinkStatus | None = None
    keep_out: tuple[KeepOutBox, ...] = ()
    input_status: str = ""  # what the input says of itself (its connection, its device)
    input_counts: dict[str, int] = field(default_factory=dict)  # a web input's frames, refusals
    link_status: str = ""  # what the link says of itself
    web_page: str | None = None  # the webcam or gamepad page a tab opens, for such an input
    recording: str | None = None  # the recording's path, while there is one
    # The newest state changes (a reader reading every few ticks still sees each one).
    events: tuple[Transition, ...] = ()
    refused: dict[str, int] = field(default_factory=dict)  # inbox messages refused, by reason
    resume: ResumePoint | None = None  # for a restarted loop to go on from
    t0_perf: float = 0.0  # the time.perf_counter() reading tick times count from
    camera: CameraFrame | None = None  # the newest camera frame, when the link has a camera
    camera_status: str = ""  # what the camera says of itself ("" without one)
    # Why nobody can see the arm (the browser console's watch), None while the tab in
    # control does or nothing watches (headless); the age of what that tab last showed.
    unseen: Unseen | None = None
    view_age_s: float | None = None


@dataclass(frozen=True)
class LoopReport:
    """What a loop did, once it has stopped: for the runner's report and the benchmarks."""

    ticks: int
    late_ticks: int
    t0_perf: float  # the time.perf_counter() reading tick times count from
    scheduling: str
    tick_times_s: tuple[float, ...]
    late_tick_times_s: tuple[float, ...]
    commands_sent: int
    commands_withheld: int
    states_received: int
    states_refused: dict[str, int]
    final_state: str | None
    rejected_frames: dict[str, int]
    refused_messages: dict[str, int]
    error: str | None = None  # why the loop stopped, when it was not asked to
    # Camera frames' ages (ms) when accepted and when first in a snapshot (timing only).
    camera_ages_ms: tuple[tuple[float, float], ...] = ()

    def as_dict(self, timing: bool = False) -> dict[str, object]:
        out: dict[str, object] = {
            "ticks": self.ticks, "late_ticks": self.late_ticks,
            "final_state": self.final_state, "commands_sent": self.commands_sent,
            "commands_withheld": self.commands_withheld,
            "states_received": self.states_received, "states_refused": self.states_refused,
            "rejected_frames": self.rejected_frames,
            "refused_messages": self.refused_messages, "error": self.error}
        if timing:
            out.update(t0_perf=self.t0_perf, scheduling=self.scheduling,
                       tick_times_s=list(self.tick_times_s),
                       late_tick_times_s=list(self.late_tick_times_s),
                       camera_accepted_ages_ms=[a for a, _ in self.camera_ages_ms],
                       camera_loop_ages_ms=[b for _, b in self.camera_ages_ms])
        return out


@dataclass(frozen=True)
class _TrialReady:
    """A trial with its contact checks, built in the caller's thread (``post``)."""

    trial: BuoyTrial
    sensor: TouchSensor


@dataclass(frozen=True)
class _KeepOutReady:
    """New keep-out volumes' checker, built in the caller's thread (``post``)."""

    checker: CollisionChecker


_Queued = inbox.InboxMessage | _TrialReady | _KeepOutReady


class ControlLoop:
    def __init__(
        self,
        controller: Controller,
        source: InputSource | None,
        link: HardwareLink,
        *,
        rate_hz: float = 120.0,
        recorder: McapRecorder | None = None,
        auto_start: bool = False,
        on_tick: Callable[[Snapshot], None] | None = None,
        clock: Callable[[], float] = time.perf_counter,
        watch: Watch | None = None,
    ) -> None:
        """``watch``: who watches the arm (the browser console's loop process); the arm is
        held while nobody can see it. None: nothing watches (headless, tests)."""
        if rate_hz <= 0:
            raise ValueError("rate_hz must be > 0")
        self.controller = controller
        self.source = source
        self.link = link
        self.period_s = 1.0 / rate_hz
        self.recorder = recorder
        self.auto_start = auto_start
        self._auto_started = False
        self.on_tick = on_tick
        self._clock = clock
        self.watch = watch
        self._inbox: queue.Queue[_Queued] = queue.Queue()
        self.refused: Counter[str] = Counter()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._snapshot: Snapshot | None = None
        self._t0: float | None = None
        self._ticks = 0
        self._late = 0
        self.error: BaseException | None = None
        self.scheduling = "not started"
        # When each late tick started (loop time): the windows a benchmark counts in.
        self.late_log: deque[float] = deque(maxlen=200_000)
        self._watchdog = StateWatchdog()
        self.commands_sent = 0
        self.commands_withheld = 0
        self._estop_told = False  # the link was told of the emergency stop
        self._events: tuple[Transition, ...] = ()
        self._events_seen = 0
        self._features = features_of(source)  # what the source does beyond polling
        self._web_page = self._features.page_url
        self._recording = str(recorder.path) if recorder is not None else None
        self._closed = False
        self._tell_source_the_hand(controller.params)
        # The after-tick work, in the order it runs (``runtime.after_tick``).
        self._timing = LoopTiming()
        self._fidelity = FollowingFidelity()
        self._trial = TrialRun(recorder)
        self._link_extras = LinkExtras(link, recorder)
        self._status = SlowStatus(source, link, self._stats, self._lock_hint,
                                  lambda: self.controller.states.message)
        self._after_tick: tuple[AfterTick, ...] = (
            self._timing, self._fidelity, self._trial, self._link_extras,
            *((TickRecording(recorder),) if recorder is not None else ()), self._status)

    @property
    def tick_log(self) -> deque[float]:
        """When each tick started (loop time)."""
        return self._timing.tick_log

    @property
    def camera_ages_ms(self) -> deque[tuple[float, float]]:
        """Each new camera frame's age (ms) when accepted and when first carried."""
        return self._link_extras.camera_ages_ms

    # Thread-safe entry points ---------------------------------------------------------

    def post(self, message: object) -> str | None:
        """Queue an inbox message for the next tick; a bad one is refused (counted by its
        reason, which is returned) and changes nothing. Every message takes effect on the
        control thread, between ticks, in the order posted."""
        reason = inbox.refusal(message)
        if reason is not None:
            self.refused[reason] += 1
            return reason
        if isinstance(message, inbox.SetKeepOut):
            # The new checker is built here, in the caller's thread (it takes a while):
            # the control thread swaps it in, whole, at its next tick.
            checker = self.controller.robot.collision.with_keep_out(message.volumes)
            self._inbox.put(_KeepOutReady(checker))
        elif isinstance(message, inbox.StartTrial):
            spec = message.spec  # its contact checks too
            sensor = TouchSensor(self.controller.collision, (spec.left, spec.right))
            self._inbox.put(_TrialReady(BuoyTrial(spec), sensor))
        else:
            self._inbox.put(message)  # type: ignore[arg-type]
        return None

    def command(self, cmd: Command) -> None:
        self.post(inbox.SendCommand(cmd))

    def set_params(self, params: Params) -> None:
        self.post(inbox.SetParams(params))

    def abort_trial(self) -> None:
        self.post(inbox.AbortTrial())

    def _lock_hint(self, tick: TickResult) -> dict[str, object] | None:
        """While locked: where the hand must move to unlock, from where it is (tracker
        axes, mm), and the sphere's radius there: ``mapping.palm_offset_mm`` of the way
        from the hand's target to the lock centre."""
        if tick.state is not State.LOCKED or tick.target_pose is None:
            return None
        p = self.controller.params
        way_m = tick.last_valid_ee_m - tick.target_pose.translation  # as the lock checks
        offset = palm_offset_mm(way_m, self.controller.robot.settings.axis_map,
                                p.scale_m_per_mm)
        return {"offset_mm": [round(float(v), 1) for v in offset],
                "radius_mm": round(p.lock_radius_m / p.scale_m_per_mm, 1)}

    def _tell_source_the_hand(self, params: Params) -> None:
        """A synthetic hand (the demo, the gamepad, the gizmo) is the operating hand, and
        the gizmo's drag maps back to a hand at the pipeline's scale."""
        self._features.set_operating_hand(params.operating_hand.value)
        self._features.set_scale(params.scale_m_per_mm)

    def _apply(self, message: _Queued, now_s: float) -> None:
        if isinstance(message, inbox.SendCommand):
            self.controller.command(message.command)
        elif isinstance(message, inbox.SetParams):
            self.controller.set_params(message.params)  # validated there
            self._tell_source_the_hand(message.params)
        elif isinstance(message, _KeepOutReady):
            self.controller.use_collision(message.checker)
        elif isinstance(message, _TrialReady):
            self._trial.start(message.trial, message.sensor, now_s)
            # A scripted operator starts its moves again: every trial times the same ones.
            self._features.restart(now_s)
        elif isinstance(message, inbox.AbortTrial):
            self._trial.abort(now_s)
        elif isinstance(message, inbox.GizmoTarget):
            if self._features.takes_targets:
                self._features.set_target(message.pose())
            else:
                self.refused["no gizmo input"] += 1
        elif isinstance(message, inbox.WebKey):
            # The web input's own thread reads them: the page of the tab in control.
            self._features.set_page_keys(message.key, message.known)
        elif isinstance(message, inbox.Viewers):
            if self.watch is not None:  # the watch socket's thread reads them
                self.watch.set_viewers(message.keys, message.holder)
            else:
                self.refused["no watch"] += 1
        elif isinstance(message, inbox.RecordEvent) and self.recorder is not None:
            self.recorder.event(message.topic, message.data, message.time_s)

    def snapshot(self) -> Snapshot | None:
        return self._snapshot

    @property
    def t0_perf(self) -> float:
        """The clock (time.perf_counter) reading that tick times count from."""
        return 0.0 if self._t0 is None else self._t0

    def elapsed_s(self) -> float:
        return 0.0 if self._t0 is None else self._clock() - self._t0

    # Lifecycle --------------------------------------------------------------------------

    def start(self) -> None:
        # Python hands the GIL between threads every 5 ms by default: a UI thread busy in
        # Python could hold the control thread past its slot. Hand over every 0.5 ms.
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL_S))
        self._thread = threading.Thread(target=self._run, name="control-loop", daemon=True)
        self._thread.start()

    def stop(self) -> LoopReport:
        """Stop the thread, close the input and the link and finish the recording (the
        loop owns its source, link and recorder); what the loop did."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self._closed:
            return self.report()
        self._closed = True
        if self.source is not None:
            self.source.close()
        self.link.close()
        if self.recorder is not None:
            self.recorder.close()
        return self.report()

    def report(self) -> LoopReport:
        snap = self._snapshot
        return LoopReport(
            ticks=self._ticks, late_ticks=self._late, t0_perf=self.t0_perf,
            scheduling=self.scheduling, tick_times_s=tuple(self.tick_log),
            late_tick_times_s=tuple(self.late_log), commands_sent=self.commands_sent,
            commands_withheld=self.commands_withheld, states_received=self.link.state_count,
            states_refused=link_features_of(self.link).refused_states(),
            final_state=snap.tick.state.value if snap else None,
            rejected_frames=dict(Counter(self.controller.rejections)),
            refused_messages=dict(self.refused),
            error=repr(self.error) if self.error is not None else None,
            camera_ages_ms=tuple(self.camera_ages_ms))

    @property
    def ticks(self) -> int:
        """Ticks run so far (exact; the snapshot's stats are refreshed a few times a second)."""
        return self._ticks

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _run(self) -> None:
        self.scheduling = raise_thread_priority()
        try:
            self._t0 = self._clock()
            next_t = self._t0
            last: float | None = None
            while not self._stop.is_set():
                now = self._clock()
                if now < next_t:
                    time.sleep(next_t - now)
                    now = self._clock()
                if now - next_t > LATE_FRACTION * self.period_s:
                    self._late += 1
                    self.late_log.append(now - self._t0)
                if now - next_t > RESYNC_PERIODS * self.period_s:
                    next_t = now
                # The real interval, not the nominal period: a tick that comes early after
                # a late one must not let the velocity limit step further than the time
                # that really passed. Capped, so one stall cannot produce a large step.
                elapsed = now - self._t0
                dt = self.period_s if last is None else min(elapsed - last, MAX_DT_PERIODS
                                                            * self.period_s)
                last = elapsed
                self.step(elapsed, dt)
                next_t += self.period_s
        except BaseException as exc:  # surfaced by the caller; the arm is left holding
            self.error = exc

    # One tick (also called directly by tests and benchmarks) -----------------------------

    def step(self, now_s: float, dt_s: float) -> Snapshot:
        """The inbox, the tick, the send policy, the after-tick work, the snapshot."""
        started = self._clock()
        while True:
            try:
                message = self._inbox.get_nowait()
            except queue.Empty:
                break
            self._apply(message, now_s)
        frames = self.source.poll(now_s) if self.source is not None else []
        arrival = self._clock()
        measured = self.link.measured()
        self._watchdog.observe(self.link.state_count, now_s)
        params = self.controller.params
        fresh = self.link.connected and self._watchdog.fresh(now_s, params.link_timeout_s)
        names = self.controller.robot.joint_names
        measured_q = measured.position if fresh and measured is not None \
            and measured.names == names else None
        unseen = self.watch.unseen(self._clock(), params.view_timeout_s) \
            if self.watch is not None else None
        tick = self.controller.tick(now_s, dt_s, frames, fresh, measured_q, unseen)
        # The demo's own start (as if S were pressed) waits until someone sees the arm.
        if self.auto_start and not self._auto_started and tick.state is State.WAITING \
                and tick.hand is not None and unseen is None:
            self._auto_started = True
            self.controller.command(Command.START)
        estop = tick.state is State.ESTOP
        if estop != self._estop_told:  # the link's arm told to hold by itself, or not
            self._estop_told = estop
            link_features_of(self.link).emergency_stop(estop)
        command = JointState(now_s, names, tick.q, tick.velocity)
        # While the link is lost nothing is sent (whatever the state, e-stop included): the
        # first command that reaches an arm coming back (perhaps restarted, somewhere else)
        # is computed from its measured pose; nor while an arm measured far from its
        # command waits for the operator to accept its pose.
        send = fresh and tick.state is not State.LINK_LOST and not tick.withhold
        if send:
            self.link.send(command)
            self.commands_sent += 1
        else:
            self.commands_withheld += 1
        sent = self._clock()
        link = LinkStatus(fresh, self._watchdog.age_s(now_s), self.link.state_count,
                          self.commands_sent, self.commands_withheld)
        self._ticks += 1
        done = TickDone(self._ticks, tick, frames, command if send else None, measured,
                        link, started, arrival, sent)
        for part in self._after_tick:
            part.after_tick(done)
        snap = self._snapshot = self._snapshot_of(done, unseen)
        if self.on_tick is not None:
            self.on_tick(snap)
        return snap

    def _snapshot_of(self, done: TickDone, unseen: Unseen | None) -> Snapshot:
        events = self.controller.states.events
        if len(events) != self._events_seen:
            self._events_seen = len(events)
            self._events = tuple(events[-RECENT_EVENTS:])
        status = self._status
        assert status.stats is not None  # the first tick refreshed it
        return Snapshot(
            done.tick, done.measured, self.controller.params, status.stats,
            self.controller.robot.joint_names, self._trial.status, done.link,
            keep_out=self.controller.keep_out, input_status=status.input_said,
            link_status=status.link_said, web_page=self._web_page,
            input_counts=status.input_counts, recording=self._recording,
            events=self._events, refused=dict(self.refused),
            resume=self.controller.resume_point(), t0_perf=self.t0_perf,
            camera=self._link_extras.camera, camera_status=status.camera_said,
            unseen=unseen,
            view_age_s=self.watch.view_age_s() if self.watch is not None else None)

    def _stats(self) -> LoopStats:
        return loop_stats(self._timing, self._ticks, self._late, self._fidelity,
                          self.controller.rejections, self.controller.hand_choices)
