"""A client of the Foxglove WebSocket protocol, written against its published
specification (foxglove/ws-protocol: serverInfo, advertise, subscribe, binary message data
with opcode 1, getParameters / setParameters, fetchAsset), not foxglove-sdk's own code.

foxglove-sdk 0.30 serves the protocol under the subprotocol name ``foxglove.sdk.v1``, its
newer name for the same messages; the client offers that and ``foxglove.websocket.v1``.
"""

from __future__ import annotations

import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.msg import get_types_from_msg
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
MESSAGE_DATA = 0x01
FETCH_ASSET_RESPONSE = 0x04


@dataclass
class FoxgloveClient:
    ws: ClientConnection
    info: dict[str, Any]
    channels: dict[int, dict[str, Any]] = field(default_factory=dict)
    texts: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def open(cls, port: int, timeout_s: float = 10.0) -> FoxgloveClient:
        ws = connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS,
                     open_timeout=timeout_s)
        info = json.loads(ws.recv(timeout=timeout_s))
        assert info["op"] == "serverInfo", info
        client = cls(ws, info)
        client.wait_for(lambda: len(client.channels) >= 1, timeout_s)
        return client

    def _handle(self, message: str | bytes) -> tuple[int, int, bytes] | None:
        if isinstance(message, str):
            data = json.loads(message)
            if data["op"] == "advertise":
                for ch in data["channels"]:
                    self.channels[ch["id"]] = ch
            elif data["op"] == "unadvertise":
                for cid in data["channelIds"]:
                    self.channels.pop(cid, None)
            self.texts.append(data)
            return None
        if message[0] == MESSAGE_DATA:
            sub, t_ns = struct.unpack_from("<IQ", message, 1)
            return sub, t_ns, bytes(message[13:])
        if message[0] == FETCH_ASSET_RESPONSE:
            req, status, n = struct.unpack_from("<IBI", message, 1)
            self.texts.append({"op": "fetchAssetResponse", "requestId": req,
                               "status": status, "error": message[10:10 + n].decode(),
                               "data": bytes(message[10 + n:])})
        return None

    def pump(self, timeout_s: float = 0.2) -> list[tuple[int, int, bytes]]:
        out = []
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                message = self.ws.recv(timeout=left)
            except TimeoutError:
                break
            got = self._handle(message)
            if got is not None:
                out.append(got)
        return out

    def wait_for(self, cond, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            assert time.monotonic() < deadline, "timed out"
            self.pump(0.1)

    def topic_id(self, topic: str) -> int:
        return next(cid for cid, ch in self.channels.items() if ch["topic"] == topic)

    def subscribe(self, topics: list[str]) -> dict[int, str]:
        subs = {i + 1: t for i, t in enumerate(topics)}
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": self.topic_id(t)} for i, t in subs.items()]}))
        return subs

    def collect(self, topics: list[str], timeout_s: float = 10.0) -> dict[str, list[bytes]]:
        """Subscribe to ``topics`` and wait until each has sent at least one message."""
        subs = self.subscribe(topics)
        got: dict[str, list[bytes]] = {t: [] for t in topics}
        deadline = time.monotonic() + timeout_s
        while not all(got.values()):
            assert time.monotonic() < deadline, {t: len(v) for t, v in got.items()}
            for sub, _, payload in self.pump(0.1):
                got[subs[sub]].append(payload)
        return got

    def decode(self, topic: str, payload: bytes) -> Any:
        """The message, decoded with a type store built from nothing but the schema the
        server advertised for ``topic``."""
        ch = self.channels[self.topic_id(topic)]
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg", ch
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(ch["schema"], ch["schemaName"]))
        return store.deserialize_cdr(payload, ch["schemaName"])

    def request(self, op: dict[str, Any], reply_op: str, timeout_s: float = 10.0
                ) -> dict[str, Any]:
        start = len(self.texts)
        self.ws.send(json.dumps(op))
        self.wait_for(lambda: any(t["op"] == reply_op for t in self.texts[start:]), timeout_s)
        return next(t for t in self.texts[start:] if t["op"] == reply_op)

    def close(self) -> None:
        self.ws.close()
