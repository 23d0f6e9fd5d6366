"""zenoh-ros2-sdk, the independent rmw_zenoh implementation the tests put at the far end.

The SDK keeps one Zenoh session a process, connected to the router the first user named,
and one message registry, read from the first folder given: so each test process gets one
router and one folder of definitions (written out here, not taken from the console's type
store: offline, the SDK reads them from the folder instead of git), shared by every test
that uses the SDK (the ``ros2_sdk`` fixture, in tests/conftest.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

MSGS = {
    "sensor_msgs/msg/JointState.msg": "std_msgs/Header header\nstring[] name\n"
    "float64[] position\nfloat64[] velocity\nfloat64[] effort\n",
    "std_msgs/msg/Header.msg": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "builtin_interfaces/msg/Time.msg": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/msg/Duration.msg": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/MultiArrayDimension.msg": "string label\nuint32 size\nuint32 stride\n",
    "std_msgs/msg/MultiArrayLayout.msg": "MultiArrayDimension[] dim\nuint32 data_offset\n",
    "std_msgs/msg/Float64MultiArray.msg": "MultiArrayLayout layout\nfloat64[] data\n",
    "std_msgs/msg/Float32MultiArray.msg": "MultiArrayLayout layout\nfloat32[] data\n",
    "trajectory_msgs/msg/JointTrajectoryPoint.msg":
        "float64[] positions\nfloat64[] velocities\nfloat64[] accelerations\n"
        "float64[] effort\nbuiltin_interfaces/Duration time_from_start\n",
    "trajectory_msgs/msg/JointTrajectory.msg":
        "std_msgs/Header header\nstring[] joint_names\nJointTrajectoryPoint[] points\n",
}


@dataclass(frozen=True)
class Ros2Sdk:
    sdk: ModuleType  # zenoh_ros2_sdk
    router: str  # the router's endpoint, tcp/127.0.0.1:PORT
    port: int


def write_definitions(folder: Path) -> Path:
    for rel, text in MSGS.items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return folder
