"""ROS 2 messages (JointStates, camera images) on a Zenoh session, in one of the two ways
ROS 2 puts them there.

``bridge``: the key is the topic name (``joint_commands``), the payload is the CDR message
and nothing else; zenoh-bridge-ros2dds maps it to the DDS topic on the ROS side.

``rmw_zenoh``: ROS 2's own Zenoh middleware (``rmw_zenoh.py`` has the layout): keys carry
the domain, type and type hash, every sample an attachment, and liveliness tokens put the
node, its publisher and its subscriber in the ROS graph. What comes in is checked before
the payload is decoded: a sample without a well-formed attachment, of another type or
another definition of JointState, of another domain, or older than the newest from the
same publisher, is refused with the reason. The graph is watched too: how many publish
the topic we read (two arm drivers on one topic is a fault worth naming) and how many
read what we publish; a liveliness flood beyond ``MAX_GRAPH_ENTITIES`` is counted, not
kept.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, OrderedDict
from collections.abc import Callable
from typing import Literal

import zenoh

from console.links import rmw_zenoh as rz

Ros2Wire = Literal["bridge", "rmw_zenoh"]
JOINT_STATE = "sensor_msgs/msg/JointState"
MAX_GRAPH_ENTITIES = 1024
MAX_PUBLISHERS_TRACKED = 64  # sequence numbers kept for this many publisher GIDs


class TopicWire:
    """A publisher and/or a subscriber on ``session``: of ``typename`` (JointState unless
    told) and what it subscribes of ``subscribe_typename`` (the same unless told).

    ``on_payload`` gets the CDR bytes of each sample that passed the wire's checks;
    ``on_refused`` the reason for each that did not. Both run on Zenoh's threads.
    ``entity_ids``: the publisher's and the subscriber's ids within the node (a node with
    two wires gives each its own).
    """

    def __init__(self, session: zenoh.Session, wire: Ros2Wire, *, publish: str | None,
                 subscribe: str | None, on_payload: Callable[[bytes], None] | None = None,
                 on_refused: Callable[[str], None] | None = None, node: str,
                 domain_id: int = 0, express: bool = False, typename: str = JOINT_STATE,
                 entity_ids: tuple[int, int] = (1, 2),
                 subscribe_typename: str | None = None) -> None:
        self.wire = wire
        self.typename = typename
        self.subscribe_typename = sub_type = subscribe_typename or typename
        self.domain_id = domain_id
        self._on_payload = on_payload or (lambda _payload: None)
        self._on_refused = on_refused or (lambda _reason: None)
        self._lock = threading.Lock()
        self._sequence = 0
        self._last_seq: OrderedDict[bytes, int] = OrderedDict()
        self._graph: dict[str, rz.GraphEntity] = {}
        self.graph_refused: Counter[str] = Counter()
        self._tokens: list[zenoh.LivelinessToken] = []
        self._graph_sub: zenoh.Subscriber[None] | None = None
        self._session = session
        self.publish_topic = "/" + publish.strip("/") if publish else ""
        self.subscribe_topic = "/" + subscribe.strip("/") if subscribe else ""
        listen_key: str | None
        if wire == "bridge":
            self.publish_key, self.subscribe_key = publish or "", subscribe or ""
            self._gid = b""
            listen_key = subscribe
        else:
            pub_hash = rz.type_hash(typename)
            # What comes in is checked against the subscribed type's name and hash.
            self._hash = rz.type_hash(sub_type)
            self._type = rz.dds_type_name(sub_type)
            self.publish_key = rz.topic_key(domain_id, publish, typename, pub_hash) \
                if publish else ""
            self.subscribe_key = rz.topic_key(domain_id, subscribe, sub_type, self._hash) \
                if subscribe else ""
            # Everything on the topic, so that another type or definition is seen and named.
            listen_key = f"{domain_id}/{subscribe.strip('/')}/**" if subscribe else None
            tokens = rz.NodeTokens(domain_id, str(session.info.zid()), node)
            keys = [tokens.node_token()]
            if publish:
                keys.append(tokens.endpoint_token(entity_ids[0], "MP", publish, typename,
                                                  pub_hash))
            self._gid = rz.gid_of(keys[-1]) if publish else b""
            if subscribe:
                keys.append(tokens.endpoint_token(entity_ids[1], "MS", subscribe, sub_type,
                                                  self._hash))
            self.token_keys = tuple(keys)
        # Drop, never block, when the network backs up: the control loop must not wait.
        self._publisher = session.declare_publisher(
            self.publish_key, express=express,
            congestion_control=zenoh.CongestionControl.DROP) if publish else None
        self._subscriber = session.declare_subscriber(listen_key, self._on_sample) \
            if listen_key else None
        if wire == "rmw_zenoh":
            liveliness = session.liveliness()
            self._tokens = [liveliness.declare_token(k) for k in self.token_keys]
            self._graph_sub = liveliness.declare_subscriber(
                f"{rz.ADMIN_SPACE}/{domain_id}/**", self._on_token, history=True)

    @property
    def matching(self) -> bool:
        """Someone subscribes to what we publish (on its exact key)."""
        # (zenoh's stub gives matching_status as a bool; it is a MatchingStatus)
        return self._publisher is not None and bool(
            self._publisher.matching_status.matching)  # type: ignore[attr-defined]

    def put(self, payload: bytes) -> None:
        if self._publisher is None:
            raise ValueError("this wire publishes nothing")
        if self.wire == "bridge":
            self._publisher.put(payload)
            return
        with self._lock:
            self._sequence += 1
            seq = self._sequence
        self._publisher.put(payload, attachment=rz.Attachment(
            seq, time.time_ns(), self._gid).encode())

    def _refuse(self, reason: str) -> None:
        self._on_refused(reason)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        # Zenoh's thread: nothing may raise out of here.
        try:
            if self.wire == "rmw_zenoh":
                reason = self._check(sample)
                if reason:
                    self._refuse(reason)
                    return
            self._on_payload(sample.payload.to_bytes())
        except Exception as exc:  # a callback must not raise into Zenoh
            self._refuse(f"{type(exc).__name__} in the subscriber")

    def _check(self, sample: zenoh.Sample) -> str:
        """Why ``sample`` is refused, or "" if it is a JointState from an rmw_zenoh
        publisher of our domain, newer than the last one from that publisher."""
        key = str(sample.key_expr)
        rest = key.split("/", 1 + self.subscribe_topic.count("/"))[-1]
        parts = rest.split("/")
        if len(parts) != 2:
            return "a key not in rmw_zenoh's layout"
        type_name, hash_ = parts
        if type_name != self._type:
            return f"a {type_name[:60]} on {self.subscribe_topic}"
        if hash_ != self._hash:
            name = self.subscribe_typename.rsplit("/", 1)[-1]
            return f"{name} of another definition ({hash_[:15]}...)"
        try:
            att = rz.Attachment.decode(
                None if sample.attachment is None else sample.attachment.to_bytes())
        except rz.BadAttachment as exc:
            return str(exc)
        with self._lock:
            last = self._last_seq.get(att.gid)
            if last is not None and att.sequence <= last:
                return "a sample older than the publisher's last (replayed or reordered)"
            self._last_seq[att.gid] = att.sequence
            self._last_seq.move_to_end(att.gid)
            while len(self._last_seq) > MAX_PUBLISHERS_TRACKED:
                self._last_seq.popitem(last=False)
        return ""

    def _on_token(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            with self._lock:
                if sample.kind == zenoh.SampleKind.DELETE:
                    self._graph.pop(key, None)
                    return
                if key in self._graph:
                    return
                if len(self._graph) >= MAX_GRAPH_ENTITIES:
                    self.graph_refused["liveliness flood"] += 1
                    return
            entity = rz.parse_token(key, self.domain_id)
        except ValueError:
            with self._lock:
                self.graph_refused["malformed liveliness token"] += 1
            return
        except Exception:  # a callback must not raise into Zenoh
            return
        with self._lock:
            self._graph[key] = entity

    def peers(self) -> tuple[list[str], list[str]]:
        """Nodes (other than ours) publishing the topic we read, and reading the topic we
        publish, from the ROS graph; empty with the bridge."""
        if self.wire == "bridge":
            return [], []
        with self._lock:
            entities = list(self._graph.values())
        pubs = sorted({e.node for e in entities if e.kind == "MP"
                       and e.topic == self.subscribe_topic})
        subs = sorted({e.node for e in entities if e.kind == "MS"
                       and e.topic == self.publish_topic})
        return pubs, subs

    def describe(self) -> str:
        if self.wire == "bridge":
            return ""
        pubs, subs = self.peers()
        said = (f"ROS graph: {self.subscribe_topic} from "
                f"{', '.join(pubs) or 'no publisher'}; {self.publish_topic} to "
                f"{', '.join(subs) or 'no subscriber'}")
        if len(pubs) > 1:
            said += f" ({len(pubs)} publishers of {self.subscribe_topic})"
        with self._lock:
            bad = sum(self.graph_refused.values())
        return said + (f"; {bad} liveliness tokens refused" if bad else "")

    def close(self) -> None:
        for token in self._tokens:
            token.undeclare()
        if self._graph_sub is not None:
            self._graph_sub.undeclare()
        if self._subscriber is not None:
            self._subscriber.undeclare()
        if self._publisher is not None:
            self._publisher.undeclare()
