"""A console recording read back whole, for playing it again: what was where, when.

Every topic becomes a time-sorted track (seconds from the recording's first message);
``RecordedRun.at(t)`` gives the latest value of each at time t, found by bisection, so a
seek anywhere costs the same as the next frame of playback.
"""

from __future__ import annotations

import bisect
import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from console.camera.frames import BadImage, CameraFrame, check_jpeg
from console.recording.bounded_mcap import McapRefused
from console.recording.mcap_recorder import read_messages


@dataclass(frozen=True)
class Track:
    """Values at times (s, ascending)."""

    times_s: np.ndarray
    values: list[Any]

    def at(self, t_s: float) -> Any | None:
        """The latest value at or before t, None before the first."""
        i = bisect.bisect_right(self.times_s, t_s) - 1
        return self.values[i] if i >= 0 else None

    def __len__(self) -> int:
        return len(self.values)


def _track(items: list[tuple[float, Any]]) -> Track:
    items.sort(key=lambda tv: tv[0])
    return Track(np.array([t for t, _ in items]), [v for _, v in items])


def _pose(msg: Any) -> pin.SE3:
    p, o = msg.pose.position, msg.pose.orientation
    rotation = pin.Quaternion(o.w, o.x, o.y, o.z).normalized().toRotationMatrix()
    return pin.SE3(rotation, np.array([p.x, p.y, p.z]))


@dataclass(frozen=True)
class RunMoment:
    """The recording at one time."""

    time_s: float
    state: str
    message: str
    command: np.ndarray | None
    measured: np.ndarray | None
    target: pin.SE3 | None
    ee: pin.SE3 | None
    events: tuple[dict[str, Any], ...]  # the latest few, newest last
    camera: CameraFrame | None = None  # the newest camera image by then, if recorded


@dataclass
class RecordedRun:
    path: Path
    metadata: dict[str, str]
    duration_s: float
    joint_names: tuple[str, ...]
    commands: Track
    measured: Track
    targets: Track
    ees: Track
    states: Track  # (state, message)
    events: Track  # dicts
    hand_frames: int
    wall_start_ns: int = 0
    topics: dict[str, int] = field(default_factory=dict)  # message counts
    camera: Track = field(default_factory=lambda: _track([]))  # CameraFrames
    cut: bool = False  # the console was killed while recording: read up to its last chunk
    # Messages that could not be read (damaged, foreign, nested too deep), by topic:
    # dropped, the rest played.
    dropped: dict[str, int] = field(default_factory=dict)

    @property
    def dropped_said(self) -> str:
        """The dropped messages in words ("" when none)."""
        if not self.dropped:
            return ""
        n = sum(self.dropped.values())
        by = ", ".join(f"{topic} {k}" for topic, k in sorted(self.dropped.items()))
        return f"{n} unreadable message{'s' if n != 1 else ''} dropped ({by})"

    @classmethod
    def load(cls, path: Path) -> RecordedRun:
        """Read a console recording; ValueError with the reason when it is not one."""
        if not path.is_file():
            raise ValueError(f"no such recording: {path}")
        raw: dict[str, list[tuple[int, Any]]] = {}
        try:
            read = read_messages(path)
        except McapRefused as exc:  # it names the file, the record and why
            raise ValueError(str(exc)) from exc
        except Exception as exc:  # the mcap readers raise many types on foreign files
            raise ValueError(f"{path}: not a readable MCAP recording "
                             f"({type(exc).__name__}: {exc})") from exc
        dropped = Counter(read.dropped)
        metadata = read.metadata.get("console", {})
        for topic, t, decoded in read.messages:
            raw.setdefault(topic, []).append((t, decoded))
        if "/joint_commands" not in raw and "/console/state" not in raw:
            raise ValueError(f"{path}: no /joint_commands or /console/state: not a console "
                             "recording")
        t0 = min(items[0][0] for items in raw.values())
        t_end = max(items[-1][0] for items in raw.values())

        def s(t_ns: int) -> float:
            return (t_ns - t0) * 1e-9

        def joints(topic: str) -> Track:
            return _track([(s(t), np.array(m.position, dtype=float))
                           for t, m in raw.get(topic, [])])

        names: tuple[str, ...] = ()
        for topic in ("/joint_commands", "/joint_states"):
            if raw.get(topic):
                names = tuple(raw[topic][0][1].name)
                break
        states = []
        for t, m in raw.get("/console/state", []):
            try:
                d = json.loads(m.data)
                states.append((s(t), (str(d["state"]), str(d.get("message", "")))))
            except (ValueError, KeyError, TypeError, RecursionError):
                # A foreign string on the topic (nested too deep, say): dropped, counted.
                dropped["/console/state"] += 1
        events = []
        for t, m in raw.get("/console/events", []):
            try:
                d = json.loads(m.data)
            except (ValueError, TypeError, RecursionError):
                d = None
            if isinstance(d, dict):
                events.append((s(t), d))
            else:
                dropped["/console/events"] += 1
        frames: list[tuple[float, CameraFrame]] = []
        for t, m in raw.get("/camera/image/compressed", []):
            try:  # checked whole, as a live frame is: a file is from anywhere
                width, height = check_jpeg(bytes(m.data))
            except (BadImage, AttributeError, TypeError):
                continue
            stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            frames.append((s(t), CameraFrame(bytes(m.data), width, height, stamp,
                                             len(frames) + 1)))
        return cls(
            path=path, metadata=metadata, duration_s=s(t_end), joint_names=names,
            camera=_track(frames),
            commands=joints("/joint_commands"), measured=joints("/joint_states"),
            targets=_track([(s(t), _pose(m)) for t, m in raw.get("/target_pose", [])]),
            ees=_track([(s(t), _pose(m)) for t, m in raw.get("/ee_pose", [])]),
            states=_track(states), events=_track(events),
            hand_frames=len(raw.get("/hand", [])), wall_start_ns=t0,
            topics={k: len(v) for k, v in raw.items()}, cut=read.cut, dropped=dict(dropped),
        )

    def at(self, t_s: float, n_events: int = 4) -> RunMoment:
        state = self.states.at(t_s) or ("unknown", "")
        i = bisect.bisect_right(self.events.times_s, t_s)
        recent = tuple(self.events.values[max(0, i - n_events): i])
        return RunMoment(t_s, state[0], state[1], self.commands.at(t_s),
                         self.measured.at(t_s), self.targets.at(t_s), self.ees.at(t_s), recent,
                         self.camera.at(t_s))


@dataclass
class PlaybackClock:
    """Play, pause, seek and speed over [0, duration]; time stops at the end."""

    duration_s: float
    speed: float = 1.0
    playing: bool = True
    _position_s: float = 0.0
    _since: float | None = None  # wall time the position was taken at, while playing

    def position(self, wall_s: float) -> float:
        if not self.playing or self._since is None:
            return self._position_s
        return min(self.duration_s, self._position_s + (wall_s - self._since) * self.speed)

    def play(self, wall_s: float) -> None:
        if self.position(wall_s) >= self.duration_s:
            self._position_s = 0.0  # play at the end starts again
        self.playing, self._since = True, wall_s

    def pause(self, wall_s: float) -> None:
        self._position_s = self.position(wall_s)
        self.playing, self._since = False, None

    def seek(self, t_s: float, wall_s: float) -> None:
        self._position_s = float(np.clip(t_s, 0.0, self.duration_s))
        self._since = wall_s if self.playing else None

    def set_speed(self, speed: float, wall_s: float) -> None:
        if speed <= 0:
            raise ValueError("speed must be > 0")
        self._position_s = self.position(wall_s)
        self._since = wall_s if self.playing else None
        self.speed = speed
