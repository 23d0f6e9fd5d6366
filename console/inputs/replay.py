"""Replay a recording at its recorded timing (or faster): Leap .json.gz recordings as
the leapjs-playback project writes them, or a console MCAP recording's /hand topic.

Six real Leap recordings come with the console (``recordings/``, from the leapjs-playback
project, Apache-2.0; their README and licence are beside them): ``replay:grab`` names one
by its own name, ``replay:FILE`` takes any file.
"""

from __future__ import annotations

import gzip
import json
from dataclasses import dataclass
from pathlib import Path

from console.inputs.base import SourceFeatures
from console.recording.mcap_recorder import read_hand_frames

RECORDINGS = Path(__file__).resolve().parent / "recordings"


def bundled_recordings() -> list[str]:
    """The names of the recordings that come with the console."""
    return sorted(p.name.removesuffix(".json.gz") for p in RECORDINGS.glob("*.json.gz"))


def recording_path(name_or_path: str) -> Path:
    """A bundled recording by its name (``grab``), else the file the text names."""
    if name_or_path in bundled_recordings():
        return RECORDINGS / f"{name_or_path}.json.gz"
    return Path(name_or_path)


@dataclass(frozen=True)
class TimedFrame:
    offset_s: float  # when to deliver, from the start of the replay
    raw: str


def load_leap_recording(path: Path) -> list[TimedFrame]:
    """Frames of a leapjs-playback recording, timed by their tracker timestamps."""
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", encoding="utf-8") as fh:
        data = json.load(fh)
    frames = data["frames"] if isinstance(data, dict) else data
    if not isinstance(frames, list) or not frames:
        raise ValueError(f"{path}: no frames")
    out: list[TimedFrame] = []
    t0: float | None = None
    last = 0.0
    for frame in frames:
        ts = frame.get("timestamp") if isinstance(frame, dict) else None
        if isinstance(ts, int | float):
            t0 = ts if t0 is None else t0
            # Keep delivery times monotonic even when the recording's are not.
            last = max(last, (ts - t0) * 1e-6)
        out.append(TimedFrame(last, json.dumps(frame)))
    return out


def load_recording(path: Path) -> list[TimedFrame]:
    if path.suffix == ".mcap":
        return [TimedFrame(t, raw) for t, raw in read_hand_frames(path)]
    return load_leap_recording(path)


class ReplaySource(SourceFeatures):
    def __init__(self, frames: list[TimedFrame], speed: float = 1.0) -> None:
        if speed <= 0:
            raise ValueError("speed must be > 0")
        self._frames = frames
        self._speed = speed
        self._next = 0

    @classmethod
    def from_file(cls, path: Path, speed: float = 1.0) -> ReplaySource:
        return cls(load_recording(path), speed)

    def poll(self, now_s: float) -> list[str]:
        due = now_s * self._speed
        out: list[str] = []
        while self._next < len(self._frames) and self._frames[self._next].offset_s <= due:
            out.append(self._frames[self._next].raw)
            self._next += 1
        return out

    @property
    def finished(self) -> bool:
        return self._next >= len(self._frames)

    def close(self) -> None:
        pass
