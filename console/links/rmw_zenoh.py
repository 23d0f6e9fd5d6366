"""rmw_zenoh's wire format: ROS 2 (Jazzy and later) on Zenoh with no bridge and no ROS.

Written from rmw_zenoh's ``docs/design.md``. Everything here is pure (strings and bytes);
``ros2_wire.py`` puts it on a Zenoh session.

Data key of a topic::

    <domain_id>/<topic without its leading slash>/<DDS type name>/<type hash>

e.g. ``0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13e...``. Two ends with
another domain, another type, or another definition of the same type never match.

Every sample carries an attachment (a subscriber drops a sample without one)::

    int64 LE sequence number | int64 LE source time, ns since the UNIX epoch |
    uint8 GID length (16) | 16 bytes publisher GID

Liveliness tokens put the node and its endpoints in the ROS graph (``ros2 node list``,
``ros2 topic list``)::

    @ros2_lv/<domain>/<session zid>/<node id>/<node id>/NN/<enclave>/<namespace>/<node>
    @ros2_lv/<domain>/<session zid>/<node id>/<entity id>/MP|MS/<enclave>/<namespace>/<node>/
        <mangled topic>/<DDS type name>/<type hash>/<QoS>

(a mangled name has every ``/`` replaced by ``%``; an empty enclave or namespace is ``%``).

The type hash is REP-2016's RIHS01: SHA-256 of the JSON of the type's description (its
fields, each with a type id, capacity, string capacity and nested type name; then every
type it refers to, sorted by name), computed here from the message definition rosbags
holds, not pasted.
"""

from __future__ import annotations

import hashlib
import json
import re
import struct
from dataclasses import dataclass
from typing import Any, Literal

from rosbags.interfaces import Nodetype

from console.ros.types import STORE

RIHS01_PREFIX = "RIHS01_"
ADMIN_SPACE = "@ros2_lv"
GID_SIZE = 16
ATTACHMENT_SIZE = 8 + 8 + 1 + GID_SIZE
# Reliable, volatile, keep-last 10 (ROS 2's default profile), written as rmw_zenoh writes
# a profile: a field equal to its default (reliable, volatile, keep-last) left empty.
QOS_DEFAULT_DEPTH_10 = "::,10:,:,:,,"
EntityKind = Literal["NN", "MP", "MS"]


# type_description_interfaces/msg/FieldType: the id of each primitive, then the offsets
# that make it a fixed array, a bounded sequence or an unbounded sequence of it.
_FIELD_TYPE_IDS = {
    "int8": 2, "uint8": 3, "int16": 4, "uint16": 5, "int32": 6, "uint32": 7,
    "int64": 8, "uint64": 9, "float32": 10, "float64": 11, "float128": 12,
    "char": 13, "wchar": 14, "bool": 15, "byte": 16, "octet": 16,
    "string": 17, "wstring": 18,
}
_NESTED_TYPE_ID = 1
_BOUNDED_STRING_OFFSET = 4  # string 17 -> bounded string 21, wstring 18 -> 22
_ARRAY_OFFSET = 48
_BOUNDED_SEQUENCE_OFFSET = 96
_UNBOUNDED_SEQUENCE_OFFSET = 144


class BadAttachment(ValueError):
    """An attachment that is not rmw_zenoh's (the reason is the message)."""


def _field_type(desc: tuple[Any, Any]) -> tuple[dict[str, Any], str | None]:
    """One field's FieldType as a dict, and the nested type it names (if any)."""
    kind, detail = desc
    offset = capacity = 0
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        (kind, detail), size = detail
        if desc[0] == Nodetype.ARRAY:
            offset, capacity = _ARRAY_OFFSET, size
        elif size:
            offset, capacity = _BOUNDED_SEQUENCE_OFFSET, size
        else:
            offset = _UNBOUNDED_SEQUENCE_OFFSET
    string_capacity = 0
    nested = None
    if kind == Nodetype.NAME:
        type_id = _NESTED_TYPE_ID
        nested = str(detail)
    else:
        name, bound = detail
        type_id = _FIELD_TYPE_IDS[name]
        if bound and name in ("string", "wstring"):
            type_id += _BOUNDED_STRING_OFFSET
            string_capacity = bound
    return {"type_id": type_id + offset, "capacity": capacity,
            "string_capacity": string_capacity, "nested_type_name": nested or ""}, nested


def _individual_description(typename: str, store: Any) -> tuple[dict[str, Any], list[str]]:
    _consts, fields = store.fielddefs[typename]
    out, nested = [], []
    for name, desc in fields:
        ftype, ref = _field_type(desc)
        out.append({"name": name, "type": ftype})
        if ref is not None:
            nested.append(ref)
    return {"type_name": typename, "fields": out}, nested


def type_description(typename: str, store: Any = STORE) -> dict[str, Any]:
    """REP-2016's TypeDescription of ``typename`` (default values left out, as the hash
    leaves them out): the type, then every type it refers to, directly or not, by name."""
    main, pending = _individual_description(typename, store)
    referenced: dict[str, dict[str, Any]] = {}
    while pending:
        name = pending.pop()
        if name in referenced:
            continue
        referenced[name], more = _individual_description(name, store)
        pending.extend(more)
    return {"type_description": main,
            "referenced_type_descriptions": [referenced[k] for k in sorted(referenced)]}


def type_hash(typename: str, store: Any = STORE) -> str:
    """RIHS01 hash of ``typename``: SHA-256 of its description as rosidl writes it
    (``json.dumps`` with ``", "`` and ``": "`` separators, keys in field order)."""
    text = json.dumps(type_description(typename, store), separators=(", ", ": "))
    return RIHS01_PREFIX + hashlib.sha256(text.encode()).hexdigest()


def dds_type_name(typename: str) -> str:
    """``pkg/msg/Name`` as DDS (and so rmw_zenoh) spells it: ``pkg::msg::dds_::Name_``."""
    pkg, kind, name = typename.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def mangle(name: str) -> str:
    return name.replace("/", "%")


def _topic_name(topic: str) -> str:
    topic = topic.strip("/")
    if not topic or not re.fullmatch(r"[A-Za-z_~{][A-Za-z0-9_/{}~]*", topic) or "//" in topic:
        raise ValueError(f"{topic!r} is not a ROS 2 topic name")
    return topic


def topic_key(domain_id: int, topic: str, typename: str, hash_: str) -> str:
    return f"{domain_id}/{_topic_name(topic)}/{dds_type_name(typename)}/{hash_}"


def gid_of(token_key: str) -> bytes:
    """A 16-byte GID for the entity whose liveliness token is ``token_key``: stable for the
    entity, distinct between entities (the first bytes of the token's SHA-256)."""
    return hashlib.sha256(token_key.encode()).digest()[:GID_SIZE]


@dataclass(frozen=True)
class Attachment:
    sequence: int
    source_time_ns: int
    gid: bytes

    def encode(self) -> bytes:
        if len(self.gid) != GID_SIZE:
            raise ValueError(f"a GID is {GID_SIZE} bytes, not {len(self.gid)}")
        return struct.pack("<qqB", self.sequence, self.source_time_ns, GID_SIZE) + self.gid

    @classmethod
    def decode(cls, data: bytes | None) -> Attachment:
        if data is None:
            raise BadAttachment("no rmw_zenoh attachment")
        if len(data) != ATTACHMENT_SIZE:
            raise BadAttachment(f"attachment of {len(data)} bytes, not {ATTACHMENT_SIZE}")
        sequence, stamp, gid_len = struct.unpack_from("<qqB", data)
        if gid_len != GID_SIZE:
            raise BadAttachment(f"attachment GID length {gid_len}, not {GID_SIZE}")
        if sequence < 0 or stamp < 0:
            raise BadAttachment("negative attachment sequence or time")
        return cls(sequence, stamp, bytes(data[17:]))


@dataclass(frozen=True)
class NodeTokens:
    """The liveliness keys of one node of ours and its endpoints."""

    domain_id: int
    zid: str  # the Zenoh session's id, hex
    node: str
    namespace: str = ""  # "" is ROS's "/"
    node_id: int = 0

    def _prefix(self, entity_id: int, kind: EntityKind) -> str:
        ns = mangle("/" + self.namespace.strip("/")) if self.namespace.strip("/") else "%"
        return (f"{ADMIN_SPACE}/{self.domain_id}/{self.zid}/{self.node_id}/{entity_id}/"
                f"{kind}/%/{ns}/{self.node}")

    def node_token(self) -> str:
        return self._prefix(self.node_id, "NN")

    def endpoint_token(self, entity_id: int, kind: EntityKind, topic: str, typename: str,
                       hash_: str, qos: str = QOS_DEFAULT_DEPTH_10) -> str:
        return (f"{self._prefix(entity_id, kind)}/{mangle('/' + _topic_name(topic))}/"
                f"{dds_type_name(typename)}/{hash_}/{qos}")


@dataclass(frozen=True)
class GraphEntity:
    """One entity of the ROS graph, read back from its liveliness token."""

    zid: str
    kind: str
    node: str
    topic: str  # "" for a node
    type_name: str  # DDS spelling; "" for a node


def parse_token(key: str, domain_id: int) -> GraphEntity:
    """The entity a liveliness key names; ValueError when it is not a token of
    ``domain_id`` in rmw_zenoh's layout."""
    parts = key.split("/")
    if len(parts) < 9 or parts[0] != ADMIN_SPACE:
        raise ValueError("not an rmw_zenoh liveliness token")
    if parts[1] != str(domain_id):
        raise ValueError(f"a token of domain {parts[1]}")
    kind = parts[5]
    if kind == "NN":
        if len(parts) != 9:
            raise ValueError("a node token of the wrong length")
        return GraphEntity(parts[2], kind, parts[8], "", "")
    if kind not in ("MP", "MS", "SS", "SC") or len(parts) != 13:
        raise ValueError(f"a token of unknown kind {kind!r} or the wrong length")
    return GraphEntity(parts[2], kind, parts[8], parts[9].replace("%", "/"), parts[10])
