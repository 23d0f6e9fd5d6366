"""The one ROS 2 type store, and what is made from it.

Every message the console encodes or decodes (CDR with its 4-byte encapsulation header,
as rmw puts it on the wire), every definition it writes into a recording's or Foxglove's
``ros2msg`` schema and every type hash rmw_zenoh needs comes from ``STORE``: one source,
so the bytes, the schema and the hash of a type cannot disagree.
"""

from __future__ import annotations

from typing import Any

from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.ROS2_HUMBLE)


def msg_type(typename: str) -> Any:
    """The message class of ``typename`` (``"sensor_msgs/msg/JointState"``)."""
    return STORE.types[typename]


def msgdef(typename: str) -> str:
    """The definition of ``typename`` with its dependencies, concatenated as rosbag2
    stores it (and a ``ros2msg`` schema carries it)."""
    return str(STORE.generate_msgdef(typename, ros_version=2)[0])


def to_cdr(msg: Any, typename: str) -> bytes:
    return bytes(STORE.serialize_cdr(msg, typename))


def from_cdr(payload: bytes, typename: str) -> Any:
    """The message in ``payload``; whatever rosbags raises on bytes that are not one."""
    return STORE.deserialize_cdr(payload, typename)
