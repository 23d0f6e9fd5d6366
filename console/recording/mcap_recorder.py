"""Write a run to MCAP (ROS 2 encoding) off the control thread, and read /hand back.

Topics: /joint_commands and /joint_states (sensor_msgs/msg/JointState), /target_pose and
/ee_pose (geometry_msgs/msg/PoseStamped, base frame), /console/state (std_msgs/msg/String,
state name and message on each change) and /hand (std_msgs/msg/String, the raw frame
JSON, so that a recording can be replayed). ``record`` only enqueues: a writer thread
encodes and writes, so a slow disk never delays the control loop.
"""

from __future__ import annotations

import json
import queue
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from mcap_ros2.reader import read_ros2_messages
from mcap_ros2.writer import Writer

from console.links.base import JointState
from console.recording import msgdefs

_STOP = object()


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
            "joint_state": self._writer.register_msgdef("sensor_msgs/msg/JointState",
                                                        msgdefs.JOINT_STATE),
            "pose": self._writer.register_msgdef("geometry_msgs/msg/PoseStamped",
                                                 msgdefs.POSE_STAMPED),
            "string": self._writer.register_msgdef("std_msgs/msg/String", msgdefs.STRING),
        }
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

    def hand(self, raw: Any, t_s: float) -> None:
        text = raw if isinstance(raw, str) else json.dumps(raw)
        self._queue.put(("/hand", "string", text, t_s))

    def _encode(self, kind: str, payload: Any, t_ns: int) -> Any:
        if kind == "joint_state":
            return _joint_state_msg(payload, t_ns)
        if kind == "pose":
            return _pose_msg(payload, self._base_frame, t_ns)
        return {"data": payload}

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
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


def read_hand_frames(path: Path) -> Iterator[tuple[float, str]]:
    """(seconds from the first /hand message, raw frame JSON) of a recording."""
    t0: int | None = None
    for msg in read_ros2_messages(str(path), topics=["/hand"]):
        t = msg.log_time_ns
        t0 = t if t0 is None else t0
        yield (t - t0) * 1e-9, msg.ros_msg.data


def read_topic(path: Path, topic: str) -> list[tuple[int, Any]]:
    """(log time ns, decoded message) of every message on one topic."""
    return [(m.log_time_ns, m.ros_msg) for m in read_ros2_messages(str(path), topics=[topic])]


def joint_positions(messages: list[tuple[int, Any]]) -> np.ndarray:
    return np.array([list(m.position) for _, m in messages])
