"""Write a run to MCAP (ROS 2 encoding) off the control thread, and read /hand back.

Topics: /joint_commands and /joint_states (sensor_msgs/msg/JointState), /target_pose and
/ee_pose (geometry_msgs/msg/PoseStamped, base frame), /camera/image/compressed
(sensor_msgs/msg/CompressedImage, each new camera frame), /console/state (std_msgs/msg/String,
state name and message on each change) and /hand (std_msgs/msg/String, the raw frame
JSON, so that a recording can be replayed). ``record`` only enqueues: a writer thread
encodes and writes, so a slow disk never delays the control loop.

Nothing lost when the console is stopped: ``close`` writes MCAP's summary (readers want
it); and a console killed outright (SIGKILL, power loss) leaves a file that reads up to
its last chunk, because the writer ends a chunk and syncs it to disk every
``FLUSH_EVERY_S`` (so at most that much of a run is lost). ``read_messages`` reads such a
cut file and says it was cut.
"""

from __future__ import annotations

import json
import os
import queue
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from mcap.records import Channel, Metadata, Schema
from mcap.records import Message as McapMessage
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

from console.links.base import JointState
from console.pipeline.leap import ParsedFrame
from console.recording.bounded_mcap import RecordStream
from console.ros.types import msgdef

_STOP = object()
FLUSH_EVERY_S = 1.0


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}


def _joint_state_msg(js: JointState, t_ns: int) -> dict[str, Any]:
    return {
        "header": {"stamp": _stamp(t_ns), "frame_id": ""},
        "name": list(js.names),
        "position": [float(x) for x in js.position],
        "velocity": [float(x) for x in js.velocity],
        "effort": [],
    }


def _pose_msg(pose: pin.SE3, frame_id: str, t_ns: int) -> dict[str, Any]:
    q = pin.Quaternion(pose.rotation)
    p = pose.translation
    return {
        "header": {"stamp": _stamp(t_ns), "frame_id": frame_id},
        "pose": {
            "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
            "orientation": {"x": q.x, "y": q.y, "z": q.z, "w": q.w},
        },
    }


def session_recording_path(sessions: Path, now: float | None = None) -> Path:
    """A new, time-stamped recording file in the sessions folder (made if missing)."""
    sessions.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    path = sessions / f"run-{stamp}.mcap"
    n = 1
    while path.exists():  # two runs in one second
        n += 1
        path = sessions / f"run-{stamp}-{n}.mcap"
    return path


class McapRecorder:
    def __init__(self, path: Path, base_frame: str, metadata: dict[str, str] | None = None,
                 wall_start_ns: int | None = None) -> None:
        self.path = path
        self._fh = path.open("wb")
        self._writer = Writer(self._fh)
        self._schemas = {
            key: self._writer.register_msgdef(typename, msgdef(typename))
            for key, typename in (("joint_state", "sensor_msgs/msg/JointState"),
                                  ("pose", "geometry_msgs/msg/PoseStamped"),
                                  ("string", "std_msgs/msg/String"),
                                  ("image", "sensor_msgs/msg/CompressedImage"))}
        if metadata:
            self._writer.add_metadata("console", metadata)
        self._base_frame = base_frame
        self._t0_ns = wall_start_ns if wall_start_ns is not None else time.time_ns()
        self._queue: queue.Queue[Any] = queue.Queue()
        self.dropped = 0
        self.written = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._thread.start()

    def _ns(self, t_s: float) -> int:
        return self._t0_ns + round(t_s * 1e9)

    # Called from the control thread: cheap, never blocks.
    def joint_command(self, js: JointState) -> None:
        self._queue.put(("/joint_commands", "joint_state", js, js.stamp_s))

    def joint_state(self, js: JointState) -> None:
        self._queue.put(("/joint_states", "joint_state", js, js.stamp_s))

    def target_pose(self, pose: pin.SE3, t_s: float) -> None:
        self._queue.put(("/target_pose", "pose", pose.copy(), t_s))

    def ee_pose(self, pose: pin.SE3, t_s: float) -> None:
        self._queue.put(("/ee_pose", "pose", pose.copy(), t_s))

    def state(self, name: str, message: str, t_s: float) -> None:
        self._queue.put(("/console/state", "string",
                         json.dumps({"state": name, "message": message}), t_s))

    def event(self, kind: str, detail: dict[str, Any], t_s: float) -> None:
        """A console event that is not a state change (trial phases, collision holds)."""
        self._queue.put(("/console/events", "string", json.dumps({"event": kind, **detail}),
                         t_s))

    def camera(self, jpeg: bytes, stamp_wall_s: float, t_s: float) -> None:
        """A camera frame (JPEG), on /camera/image/compressed; stamped when it was taken."""
        self._queue.put(("/camera/image/compressed", "image", (jpeg, stamp_wall_s), t_s))

    def hand(self, raw: Any, t_s: float) -> None:
        """A hand frame as it came (a ``ParsedFrame``'s text, a frame's text or its dict)."""
        text = raw if isinstance(raw, str) else raw.raw if isinstance(raw, ParsedFrame) \
            else json.dumps(raw)
        self._queue.put(("/hand", "string", text, t_s))

    def _encode(self, kind: str, payload: Any, t_ns: int) -> Any:
        if kind == "joint_state":
            return _joint_state_msg(payload, t_ns)
        if kind == "pose":
            return _pose_msg(payload, self._base_frame, t_ns)
        if kind == "image":
            jpeg, stamp_s = payload
            return {"header": {"stamp": _stamp(round(stamp_s * 1e9)), "frame_id": "camera"},
                    "format": "jpeg", "data": jpeg}
        return {"data": payload}

    def _flush(self) -> None:
        """End the chunk in progress and put it on the disk (a kill loses no more)."""
        self._writer._writer.flush()  # mcap's Writer; mcap_ros2's has no flush of its own
        os.fsync(self._fh.fileno())

    def _run(self) -> None:
        next_flush = time.monotonic() + FLUSH_EVERY_S
        while True:
            try:
                item = self._queue.get(timeout=FLUSH_EVERY_S)
            except queue.Empty:
                item = None
            if item is _STOP:
                return
            if time.monotonic() >= next_flush and self.error is None:
                next_flush = time.monotonic() + FLUSH_EVERY_S
                try:
                    self._flush()
                except Exception as exc:  # a full or gone disk: report at close
                    self.error = exc
            if item is None:
                continue
            topic, kind, payload, t_s = item
            if self.error is not None:
                self.dropped += 1
                continue
            try:
                t_ns = self._ns(t_s)
                self._writer.write_message(topic, self._schemas[kind],
                                           self._encode(kind, payload, t_ns),
                                           log_time=t_ns, publish_time=t_ns)
                self.written += 1
            except Exception as exc:  # keep draining; report at close
                self.error = exc
                self.dropped += 1

    def close(self) -> None:
        if self._fh.closed:
            return
        self._queue.put(_STOP)
        self._thread.join()
        self._writer.finish()
        self._fh.close()
        if self.error is not None:
            raise RuntimeError(f"recording {self.path} lost {self.dropped} messages") \
                from self.error


@dataclass(frozen=True)
class ReadMessages:
    """A recording's messages: (topic, log time ns, decoded message), in log-time order."""

    messages: list[tuple[str, int, Any]]
    metadata: dict[str, dict[str, str]]
    cut: bool  # the file ends before its footer: the recorder was killed; read up to there
    # Messages that could not be decoded (a foreign or damaged file), by topic: dropped,
    # the rest read.
    dropped: dict[str, int] = field(default_factory=dict)


def read_messages(path: Path, topics: list[str] | None = None) -> ReadMessages:
    """Every message of a console recording, or of one cut short (read on from the start
    until the file ends), with every size bounded whatever the file claims
    (``bounded_mcap``). McapError (an ``McapRefused`` naming the record and the reason)
    when it is not an MCAP file, or has a record that is not read."""
    wanted = None if topics is None else set(topics)
    out: list[tuple[str, int, Any]] = []
    metadata: dict[str, dict[str, str]] = {}
    dropped: Counter[str] = Counter()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, Any] = {}
    factory = DecoderFactory()
    stream = RecordStream(path)
    for item in stream.records():
        record = item.record
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Metadata):
            metadata[record.name] = dict(record.metadata)
        elif isinstance(record, McapMessage):
            channel = channels.get(record.channel_id)
            if channel is None:
                dropped["(no channel)"] += 1
                continue
            if wanted is not None and channel.topic not in wanted:
                continue
            try:
                decode = decoders.get(channel.id)
                if decode is None:
                    decode = decoders[channel.id] = factory.decoder_for(
                        channel.message_encoding, schemas.get(channel.schema_id))
                if decode is None:
                    raise ValueError(f"no decoder for {channel.message_encoding!r}")
                out.append((channel.topic, record.log_time, decode(record.data)))
            except Exception:  # a message of a damaged or foreign file: dropped, counted
                dropped[channel.topic] += 1
    out.sort(key=lambda m: m[1])
    return ReadMessages(out, metadata, cut=stream.cut, dropped=dict(dropped))


def read_hand_frames(path: Path) -> Iterator[tuple[float, str]]:
    """(seconds from the first /hand message, raw frame JSON) of a recording (one cut
    short too)."""
    t0: int | None = None
    for _, t, msg in read_messages(path, ["/hand"]).messages:
        t0 = t if t0 is None else t0
        yield (t - t0) * 1e-9, msg.data


def read_topic(path: Path, topic: str) -> list[tuple[int, Any]]:
    """(log time ns, decoded message) of every message on one topic."""
    return [(t, m) for _, t, m in read_messages(path, [topic]).messages]


def joint_positions(messages: list[tuple[int, Any]]) -> np.ndarray:
    return np.array([list(m.position) for _, m in messages])
