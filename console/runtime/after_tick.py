"""What the control loop does once a tick's command is on its way: its observers.

``ControlLoop.step`` is the tick and the send policy; everything after it is one of
these, called in order with the tick as it ran (``TickDone``) and each keeping what the
next snapshot carries:

- ``LoopTiming``: the windows the loop's rates and medians come from;
- ``FollowingFidelity``: the live lag and jitter (``pipeline.fidelity``), while running;
- ``TrialRun``: the buoy trial's clock and contacts;
- ``LinkExtras``: what the link saw happen (a simulated arm's contacts) and its camera;
- ``TickRecording``: the tick into the MCAP recording;
- ``SlowStatus``: what is refreshed a few times a second (the stats' medians, the input's
  and the link's own words, the arm's state on a web input's page).

Each is plain bookkeeping on the control thread; none may block.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from console.camera.frames import CameraFrame
from console.inputs.base import InputSource, features_of
from console.links.base import HardwareLink, JointState, link_features_of
from console.pipeline.controller import TickResult
from console.pipeline.fidelity import LiveFidelity
from console.pipeline.leap import ParsedFrame
from console.pipeline.states import State
from console.pipeline.touch import TouchSensor
from console.pipeline.trial import BuoyTrial, TrialStatus
from console.recording.mcap_recorder import McapRecorder

RATE_WINDOW = 240
STATS_EVERY_S = 0.1
FIDELITY_EVERY_S = 1.0  # the live lag and jitter: a search over shifts, once a second


@dataclass(frozen=True)
class LinkStatus:
    """What the watchdog says of the link this tick."""

    fresh: bool  # measured states are coming
    state_age_s: float | None  # since the newest one; None before the first
    states: int  # received so far
    commands_sent: int
    commands_withheld: int  # ticks with nothing sent because the link was lost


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
class TickDone:
    """One tick as the loop ran it."""

    number: int  # 1 for the first tick
    tick: TickResult
    frames: Sequence[str | ParsedFrame]  # as the input delivered them, good or bad
    command: JointState | None  # what went to the link; None when nothing was sent
    measured: JointState | None
    link: LinkStatus
    started_s: float  # the loop's clock when the tick began, the frames arrived and
    arrival_s: float  # the command was handed over
    sent_s: float

    @property
    def now_s(self) -> float:
        return self.tick.time_s


class AfterTick:
    """One piece of the loop's after-tick work."""

    def after_tick(self, done: TickDone) -> None:
        raise NotImplementedError


class LoopTiming(AfterTick):
    def __init__(self) -> None:
        self.durations: deque[float] = deque(maxlen=RATE_WINDOW)
        self.frame_times: deque[float] = deque(maxlen=RATE_WINDOW)
        self.ik_times: deque[float] = deque(maxlen=RATE_WINDOW)
        self.latencies: deque[float] = deque(maxlen=RATE_WINDOW)
        # When each tick started (loop time): the loop rate, and the windows a benchmark
        # counts in.
        self.tick_log: deque[float] = deque(maxlen=200_000)

    def after_tick(self, done: TickDone) -> None:
        tick = done.tick
        self.tick_log.append(done.now_s)
        self.durations.append(done.sent_s - done.started_s)
        for _ in range(tick.accepted_frames):
            self.frame_times.append(done.now_s)
        if done.frames:
            self.latencies.append(done.sent_s - done.arrival_s)
        if tick.ik_time_s is not None:
            self.ik_times.append(tick.ik_time_s)


def _rate(times: deque[float]) -> float:
    """Events per second over the last RATE_WINDOW of them."""
    n = min(len(times), RATE_WINDOW)
    if n < 2 or times[-1] <= times[-n]:
        return 0.0
    return (n - 1) / (times[-1] - times[-n])


def _p50_ms(xs: deque[float]) -> float:
    return float(np.median(xs)) * 1e3 if xs else 0.0


class FollowingFidelity(AfterTick):
    """The commanded tool against the hand's own target, while the arm follows."""

    def __init__(self) -> None:
        self._fidelity = LiveFidelity()
        self._at = -math.inf
        self.figures: tuple[float | None, float | None] = (None, None)  # lag ms, mm/s

    def after_tick(self, done: TickDone) -> None:
        tick = done.tick
        if tick.state is State.RUNNING and tick.raw_target_pose is not None:
            self._fidelity.add(done.now_s, tick.raw_target_pose.translation,
                               tick.ee_pose.translation)
        elif tick.state is not State.UNREACHABLE:
            self._fidelity.clear()  # figures of following only
        if done.now_s - self._at >= FIDELITY_EVERY_S:
            self._at = done.now_s
            f = self._fidelity.figures()
            self.figures = (f.lag_ms, f.jitter_mm_s)


class TrialRun(AfterTick):
    """The buoy trial, once one was started: its status after each tick (recorded at
    each change of phase)."""

    def __init__(self, recorder: McapRecorder | None) -> None:
        self._recorder = recorder
        self._trial: BuoyTrial | None = None
        self._touch: TouchSensor | None = None
        self.status: TrialStatus | None = None

    def start(self, trial: BuoyTrial, sensor: TouchSensor, now_s: float) -> None:
        self._trial, self._touch = trial, sensor
        trial.start(now_s)

    def abort(self, now_s: float) -> None:
        if self._trial is not None:
            self._trial.abort(now_s)

    def after_tick(self, done: TickDone) -> None:
        if self._trial is None or self._touch is None:
            return
        tick, now_s = done.tick, done.now_s
        phase = self._trial.phase
        touched = self._touch.touched(tick.q, tick.ee_pose.translation) \
            if self._trial.active else frozenset()
        status = self.status = self._trial.update(now_s, touched)
        if status.phase is not phase and self._recorder is not None:
            self._recorder.event("trial", {
                "phase": status.phase.value, "elapsed_s": status.elapsed_s,
                "left_buoy_s": status.left_buoy_s, "total_s": status.total_s,
                "reason": status.reason}, now_s)


class LinkExtras(AfterTick):
    """What a link does beyond the interface: events (drained every tick, recorded) and
    a camera (each new frame recorded once, its ages kept for ``bench camera``)."""

    def __init__(self, link: HardwareLink, recorder: McapRecorder | None) -> None:
        self._link = link_features_of(link)
        self._recorder = recorder
        self._seen = 0  # the seq of the newest camera frame a snapshot carried
        self.camera: CameraFrame | None = None  # the newest, for the snapshot
        # Each new frame's age (ms) when it was accepted and when the loop first carried
        # it, the newest thousand: bench camera's stages, beside the UI's sent ages.
        self.camera_ages_ms: deque[tuple[float, float]] = deque(maxlen=1000)

    def after_tick(self, done: TickDone) -> None:
        events = self._link.drain_events()
        camera = self.camera = self._link.camera_frame()
        new = camera if camera is not None and camera.seq != self._seen else None
        if new is not None:
            self._seen = new.seq
            self.camera_ages_ms.append(((new.received_s - new.stamp_s) * 1e3,
                                        (time.time() - new.stamp_s) * 1e3))
        if self._recorder is None:
            return
        for event in events:
            self._recorder.event(event.kind, event.detail(), done.now_s)
        if new is not None:  # each frame recorded once
            self._recorder.camera(new.jpeg, new.stamp_s, done.now_s)


class TickRecording(AfterTick):
    """The tick into the recording: every frame as received (good or bad, so a replay
    meets the same input), what was sent and only that, each measured state once, the
    tool and its target, state changes, the link's and the collision guard's changes."""

    def __init__(self, recorder: McapRecorder) -> None:
        self._rec = recorder
        self._link_fresh: bool | None = None
        self._states_recorded = -1
        self._was_held = False

    def after_tick(self, done: TickDone) -> None:
        rec, tick, link = self._rec, done.tick, done.link
        for raw in done.frames:
            rec.hand(raw, tick.time_s)
        if done.command is not None:
            rec.joint_command(done.command)
        if link.fresh != self._link_fresh:  # the first tick's status, then each change
            rec.event("link", {"fresh": link.fresh, "state_age_s": link.state_age_s,
                               "states": link.states, "commands_sent": link.commands_sent},
                      tick.time_s)
            self._link_fresh = link.fresh
        measured = done.measured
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
        if done.number == 1 and not tick.transitions:  # the state the run starts in
            rec.state(tick.state.value, tick.message, tick.time_s)
        if tick.collision_held != self._was_held:  # the guard stopped the arm, or let go
            self._was_held = tick.collision_held
            rec.event("collision_hold" if tick.collision_held else "collision_clear",
                      {"notice": tick.notice}, tick.time_s)


class SlowStatus(AfterTick):
    """Medians over the windows cost more than the rest of the bookkeeping: the figures
    and the input's and link's own words are refreshed a few times a second, which is as
    often as anyone reads them."""

    def __init__(self, source: InputSource | None, link: HardwareLink,
                 stats: Callable[[], LoopStats],
                 lock_hint: Callable[[TickResult], dict[str, object] | None],
                 state_message: Callable[[], str]) -> None:
        self._source = features_of(source)
        self._link = link
        self._link_features = link_features_of(link)
        self._stats = stats
        self._lock_hint = lock_hint
        self._state_message = state_message
        self._at = 0.0
        self.stats: LoopStats | None = None
        self.input_said = ""
        self.link_said = ""
        self.camera_said = ""
        self.input_counts: dict[str, int] = {}

    def after_tick(self, done: TickDone) -> None:
        if self.stats is not None and done.now_s - self._at < STATS_EVERY_S:
            return
        self.stats = self._stats()
        self._at = done.now_s
        self.input_said, self.link_said = self._source.describe(), self._link.describe()
        self.camera_said = self._link_features.camera_status()
        self.input_counts = self._source.counts()
        # A web page shows the operator the arm's state beside its own pairing.
        self._source.tell_state(done.tick.state.value, self._state_message(),
                                self._lock_hint(done.tick))


def loop_stats(timing: LoopTiming, ticks: int, late: int, fidelity: FollowingFidelity,
               rejections: Counter[str], hand_choices: Counter[str]) -> LoopStats:
    return LoopStats(
        ticks=ticks, late_ticks=late, loop_hz=_rate(timing.tick_log),
        input_hz=_rate(timing.frame_times), tick_ms_p50=_p50_ms(timing.durations),
        ik_ms_p50=_p50_ms(timing.ik_times), latency_ms_p50=_p50_ms(timing.latencies),
        rejections=dict(Counter(rejections)),
        lag_ms=fidelity.figures[0], jitter_mm_s=fidelity.figures[1],
        hand_choices=dict(hand_choices))
