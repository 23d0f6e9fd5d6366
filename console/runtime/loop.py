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

import math
import queue
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from console.camera.frames import CameraFrame
from console.inputs.base import (
    Counting,
    Describing,
    InputSource,
    KeyedPage,
    Restartable,
    ScaledHand,
    ServingAPage,
    SyntheticHand,
    TakingTargets,
    TellingTheState,
)
from console.links.base import (
    CarryingACamera,
    HardwareLink,
    JointState,
    RefusingStates,
    ReportingEvents,
)
from console.params import Params
from console.pipeline.collision import KeepOutBox
from console.pipeline.controller import Command, Controller, ResumePoint, TickResult
from console.pipeline.fidelity import LiveFidelity
from console.pipeline.leap import ParsedFrame
from console.pipeline.link_health import StateWatchdog
from console.pipeline.mapping import palm_offset_mm
from console.pipeline.states import State, Transition, Unseen
from console.pipeline.touch import TouchSensor
from console.pipeline.trial import BuoyTrial, TrialStatus
from console.recording.mcap_recorder import McapRecorder
from console.runtime import inbox
from console.runtime.priority import raise_thread_priority
from console.runtime.watch import Watch

# A tick that starts later than this fraction of a period after its slot is late.
LATE_FRACTION = 0.5
# Falling further behind than this many periods resynchronises the schedule: after a
# stall the loop skips the missed slots rather than running a burst of ticks with no time
# between them (which would do nothing useful and count every one of them late).
RESYNC_PERIODS = 1
RATE_WINDOW = 240
MAX_DT_PERIODS = 2.0
GIL_SWITCH_INTERVAL_S = 0.0005
STATS_EVERY_S = 0.1
RECENT_EVENTS = 32  # state changes a snapshot carries: a reader that skipped some misses none
FIDELITY_EVERY_S = 1.0  # the live lag and jitter: a search over shifts, once a second


@dataclass(frozen=True)
class LoopStats:
    ticks: int = 0
    late_ticks: int = 0
    loop_hz: float = 0.0
    input_hz: float = 0.0
    tick_ms_p50: float = 0.0
    ik_ms_p50: float = 0.0
    latency_ms_p50: float = 0.0  # frame arrival -> command handed to the link
    rejections: dict[str, int] = field(default_factory=dict)
    # Over the last few seconds: the commanded tool's lag behind the hand's own target
    # (None while the hand has not moved enough), and its path per second while the hand
    # is still (None while it moves).
    lag_ms: float | None = None
    jitter_mm_s: float | None = None
    hand_choices: dict[str, int] = field(default_factory=dict)  # hands followed / ignored

    @property
    def late_fraction(self) -> float:
        return self.late_ticks / self.ticks if self.ticks else 0.0


@dataclass(frozen=True)
class LinkStatus:
    """What the watchdog says of the link this tick."""

    fresh: bool  # measured states are coming
    state_age_s: float | None  # since the newest one; None before the first
    states: int  # received so far
    commands_sent: int
    commands_withheld: int  # ticks with nothing sent because the link was lost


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


def source_status(source: InputSource | None) -> str:
    """What a live source says of itself (its connection, its device), or ""."""
    return source.describe() if isinstance(source, Describing) else ""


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
        self._inbox: queue.Queue[inbox.InboxMessage] = queue.Queue()
        self.refused: Counter[str] = Counter()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._snapshot: Snapshot | None = None
        self._t0: float | None = None
        self._tick_durations: deque[float] = deque(maxlen=RATE_WINDOW)
        self._frame_times: deque[float] = deque(maxlen=RATE_WINDOW)
        self._ik_times: deque[float] = deque(maxlen=RATE_WINDOW)
        self._latencies: deque[float] = deque(maxlen=RATE_WINDOW)
        self._ticks = 0
        self._late = 0
        self.error: BaseException | None = None
        self.scheduling = "not started"
        self._stats_cache: LoopStats | None = None
        self._stats_at = 0.0
        # When each tick and each late tick started (loop time): the loop rate, and the
        # windows a benchmark counts in.
        self.tick_log: deque[float] = deque(maxlen=200_000)
        self.late_log: deque[float] = deque(maxlen=200_000)
        self._trial: BuoyTrial | None = None
        self._touch: TouchSensor | None = None
        self._was_held = False
        self._watchdog = StateWatchdog()
        self._fidelity = LiveFidelity()
        self._fidelity_at = -math.inf
        self._fidelity_figures: tuple[float | None, float | None] = (None, None)
        self._tell_source_the_hand(controller.params)
        self._link_fresh: bool | None = None
        self._states_recorded = -1
        self.commands_sent = 0
        self.commands_withheld = 0
        self._events: tuple[Transition, ...] = ()
        self._events_seen = 0
        self._said = ("", "")  # the input's and the link's own words, refreshed with the stats
        self._camera_said = ""
        self._camera_seen = 0  # the seq of the newest camera frame a snapshot carried
        # Each new frame's age (ms) when it was accepted and when the loop first carried
        # it, the newest thousand: bench camera's stages, beside the UI's sent ages.
        self.camera_ages_ms: deque[tuple[float, float]] = deque(maxlen=1000)
        self._input_counts: dict[str, int] = {}
        self._web_page = source.page_url if isinstance(source, ServingAPage) else None
        # What this link and this source do beyond the interface, asked once.
        self._link_events = link if isinstance(link, ReportingEvents) else None
        self._link_camera = link if isinstance(link, CarryingACamera) else None
        self._source_counts = source if isinstance(source, Counting) else None
        self._source_page = source if isinstance(source, TellingTheState) else None
        self._recording = str(recorder.path) if recorder is not None else None
        self._closed = False
        self.watch = watch

    # Thread-safe entry points ---------------------------------------------------------

    def post(self, message: object) -> str | None:
        """Queue an inbox message for the next tick; a bad one is refused (counted by its
        reason, which is returned) and changes nothing."""
        reason = inbox.refusal(message)
        if reason is not None:
            self.refused[reason] += 1
            return reason
        if isinstance(message, inbox.SetKeepOut):
            # The new checker is built here, in the caller's thread; the control thread
            # picks it up, whole, at its next tick.
            self.controller.set_keep_out(message.volumes)
            return None
        if isinstance(message, inbox.StartTrial):
            # Its contact checks too.
            spec = message.spec
            sensor = TouchSensor(self.controller.collision, (spec.left, spec.right))
            self._inbox.put(_TrialReady(BuoyTrial(spec), sensor))  # type: ignore[arg-type]
            return None
        if isinstance(message, inbox.WebKey):
            # At once, not at the next tick: the web input's own thread reads it.
            if isinstance(self.source, KeyedPage):
                self.source.known_keys = message.known
                self.source.accept_key = message.key
            return None
        if isinstance(message, inbox.Viewers):
            # At once too: the watch socket's thread reads them.
            if self.watch is not None:
                self.watch.set_viewers(message.keys, message.holder)
            else:
                self.refused["no watch"] += 1
            return None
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
        if isinstance(self.source, SyntheticHand):
            self.source.hand_type = params.operating_hand.value
        if isinstance(self.source, ScaledHand):
            self.source.scale_m_per_mm = params.scale_m_per_mm

    def _apply(self, message: inbox.InboxMessage | _TrialReady, now_s: float) -> None:
        if isinstance(message, inbox.SendCommand):
            self.controller.command(message.command)
        elif isinstance(message, inbox.SetParams):
            self.controller.set_params(message.params)  # validated there
            self._tell_source_the_hand(message.params)
        elif isinstance(message, _TrialReady):
            self._trial, self._touch = message.trial, message.sensor
            self._trial.start(now_s)
            # A scripted operator starts its moves again: every trial times the same ones.
            if isinstance(self.source, Restartable):
                self.source.restart(now_s)
        elif isinstance(message, inbox.AbortTrial) and self._trial is not None:
            self._trial.abort(now_s)
        elif isinstance(message, inbox.GizmoTarget):
            if isinstance(self.source, TakingTargets):
                self.source.set_target(message.pose())
            else:
                self.refused["no gizmo input"] += 1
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
            states_refused=dict(self.link.rejected)
            if isinstance(self.link, RefusingStates) else {},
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
        t_start = self._clock()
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
        fresh = self.link.connected and self._watchdog.fresh(
            now_s, self.controller.params.link_timeout_s)
        names = self.controller.robot.joint_names
        measured_q = measured.position if fresh and measured is not None \
            and measured.names == names else None
        unseen = self.watch.unseen(self._clock(), self.controller.params.view_timeout_s) \
            if self.watch is not None else None
        tick = self.controller.tick(now_s, dt_s, frames, fresh, measured_q, unseen)
        # The demo's own start (as if S were pressed) waits until someone sees the arm.
        if self.auto_start and not self._auto_started and tick.state is State.WAITING \
                and tick.hand is not None and unseen is None:
            self._auto_started = True
            self.controller.command(Command.START)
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
        self.tick_log.append(now_s)
        self._tick_durations.append(sent - t_start)
        for _ in range(tick.accepted_frames):
            self._frame_times.append(now_s)
        if frames:
            self._latencies.append(sent - arrival)
        if tick.ik_time_s is not None:
            self._ik_times.append(tick.ik_time_s)
        if tick.state is State.RUNNING and tick.raw_target_pose is not None:
            self._fidelity.add(now_s, tick.raw_target_pose.translation,
                               tick.ee_pose.translation)
        elif tick.state is not State.UNREACHABLE:
            self._fidelity.clear()  # figures of following only
        if now_s - self._fidelity_at >= FIDELITY_EVERY_S:
            self._fidelity_at = now_s
            f = self._fidelity.figures()
            self._fidelity_figures = (f.lag_ms, f.jitter_mm_s)
        trial = None
        if self._trial is not None and self._touch is not None:
            phase = self._trial.phase
            touched = self._touch.touched(tick.q, tick.ee_pose.translation) \
                if self._trial.active else frozenset()
            trial = self._trial.update(now_s, touched)
            if trial.phase is not phase and self.recorder is not None:
                self.recorder.event("trial", {
                    "phase": trial.phase.value, "elapsed_s": trial.elapsed_s,
                    "left_buoy_s": trial.left_buoy_s, "total_s": trial.total_s,
                    "reason": trial.reason}, now_s)
        # What the link saw happen (a simulated arm's contacts), drained every tick.
        link_events: list[dict[str, object]] = \
            self._link_events.drain_events() if self._link_events is not None else []
        camera: CameraFrame | None = \
            self._link_camera.camera_frame() if self._link_camera is not None else None
        new_camera = camera if camera is not None and camera.seq != self._camera_seen else None
        if new_camera is not None:
            self._camera_seen = new_camera.seq
            self.camera_ages_ms.append(((new_camera.received_s - new_camera.stamp_s) * 1e3,
                                        (time.time() - new_camera.stamp_s) * 1e3))
        if self.recorder is not None:
            for event in link_events:
                detail = {k: v for k, v in event.items() if k != "event"}
                self.recorder.event(str(event.get("event", "link")), detail, now_s)
            if new_camera is not None:  # each frame recorded once
                self.recorder.camera(new_camera.jpeg, new_camera.stamp_s, now_s)
            self._record(tick, frames, command if send else None, measured, link)
        # Medians over the windows cost more than the rest of the bookkeeping: refresh the
        # figures a few times a second, which is as often as anyone reads them.
        if self._stats_cache is None or now_s - self._stats_at >= STATS_EVERY_S:
            self._stats_cache = self._stats()
            self._stats_at = now_s
            self._said = (source_status(self.source), self.link.describe())
            self._camera_said = \
                self._link_camera.camera_status() if self._link_camera is not None else ""
            self._input_counts = \
                self._source_counts.counts() if self._source_counts is not None else {}
            # A web page shows the operator the arm's state beside its own pairing.
            if self._source_page is not None:
                self._source_page.tell_state(tick.state.value, self.controller.states.message,
                                             self._lock_hint(tick))
        events = self.controller.states.events
        if len(events) != self._events_seen:
            self._events_seen = len(events)
            self._events = tuple(events[-RECENT_EVENTS:])
        snap = Snapshot(tick, measured, self.controller.params, self._stats_cache, names, trial,
                        link, keep_out=self.controller.keep_out, input_status=self._said[0],
                        link_status=self._said[1], web_page=self._web_page,
                        input_counts=self._input_counts,
                        recording=self._recording,
                        events=self._events, refused=dict(self.refused),
                        resume=self.controller.resume_point(), t0_perf=self.t0_perf,
                        camera=camera, camera_status=self._camera_said, unseen=unseen,
                        view_age_s=self.watch.view_age_s() if self.watch is not None
                        else None)
        self._snapshot = snap
        if self.on_tick is not None:
            self.on_tick(snap)
        return snap

    def _record(self, tick: TickResult, frames: Sequence[str | ParsedFrame],
                command: JointState | None, measured: JointState | None,
                link: LinkStatus) -> None:
        rec = self.recorder
        assert rec is not None
        # Every frame as received, good or bad, so a replay meets the same input.
        for raw in frames:
            rec.hand(raw, tick.time_s)
        if command is not None:  # what was sent, and only that
            rec.joint_command(command)
        if link.fresh != self._link_fresh:  # the first tick's status, then each change
            rec.event("link", {"fresh": link.fresh, "state_age_s": link.state_age_s,
                               "states": link.states, "commands_sent": link.commands_sent},
                      tick.time_s)
            self._link_fresh = link.fresh
        if measured is not None and link.states != self._states_recorded:
            # Each measured state once, stamped when the loop first saw it.
            self._states_recorded = link.states
            rec.joint_state(JointState(tick.time_s, measured.names, measured.position,
                                       measured.velocity))
        rec.ee_pose(tick.ee_pose, tick.time_s)
        if tick.target_pose is not None:
            rec.target_pose(tick.target_pose, tick.time_s)
        for t in tick.transitions:
            rec.state(t.after.value, t.message, t.time_s)
        if self._ticks == 1 and not tick.transitions:  # the state the run starts in
            rec.state(tick.state.value, tick.message, tick.time_s)
        if tick.collision_held != self._was_held:  # the guard stopped the arm, or let go
            self._was_held = tick.collision_held
            rec.event("collision_hold" if tick.collision_held else "collision_clear",
                      {"notice": tick.notice}, tick.time_s)

    def _stats(self) -> LoopStats:
        def rate(times: deque[float]) -> float:
            """Events per second over the last RATE_WINDOW of them."""
            n = min(len(times), RATE_WINDOW)
            if n < 2 or times[-1] <= times[-n]:
                return 0.0
            return (n - 1) / (times[-1] - times[-n])

        def p50(xs: deque[float]) -> float:
            return float(np.median(xs)) * 1e3 if xs else 0.0

        return LoopStats(
            ticks=self._ticks,
            late_ticks=self._late,
            loop_hz=rate(self.tick_log),
            input_hz=rate(self._frame_times),
            tick_ms_p50=p50(self._tick_durations),
            ik_ms_p50=p50(self._ik_times),
            latency_ms_p50=p50(self._latencies),
            rejections=dict(Counter(self.controller.rejections)),
            lag_ms=self._fidelity_figures[0], jitter_mm_s=self._fidelity_figures[1],
            hand_choices=dict(self.controller.hand_choices),
        )
