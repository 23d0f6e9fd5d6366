"""A stand-in Leap service: serves a recording over the Leap WebSocket protocol (v6).

``python -m console leap-service FILE [--port 6437] [--loop] [--bridge]`` plays a Leap
recording (.json.gz) to every client at its recorded timing, the way the real service
streams a live hand: the greeting, a device event, then frames. ``--bridge`` behaves like
Ultraleap's UltraleapTrackingWebSocket for Gemini: a bare ``{"version": 6}`` greeting, no
device events and only the fields that bridge sends. With ``--loop`` the recording repeats
with its timestamps carried on, so time never runs backwards. Each message a client sends
is printed (``client: ...``), so a test can check what the console asked for. It lets the
console be tried and tested end to end, over a real socket, without a device.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path
from typing import Any

from websockets.asyncio.server import ServerConnection, serve
from websockets.exceptions import ConnectionClosed

from console.inputs.leap_service import DEFAULT_URL
from console.inputs.replay import load_leap_recording, recording_path

GREETING = {"serviceVersion": "2.3.1+33747", "version": 6}
DEVICE_EVENT = {"event": {"state": {"attached": True, "id": "LP00000000001",
                                    "streaming": True, "type": "Peripheral"},
                          "type": "deviceEvent"}}
BRIDGE_HAND_FIELDS = ("id", "type", "confidence", "palmPosition", "palmNormal", "direction",
                      "palmVelocity", "grabStrength", "pinchStrength")
BRIDGE_POINTABLE_FIELDS = ("id", "handId", "type", "direction", "tipPosition", "dipPosition",
                           "pipPosition", "mcpPosition", "extended")


def bridge_subset(frame: dict[str, Any]) -> dict[str, Any]:
    """The fields the Ultraleap bridge sends of a frame."""
    return {
        "id": frame.get("id"), "timestamp": frame.get("timestamp"),
        "currentFrameRate": frame.get("currentFrameRate", 0.0),
        "hands": [{k: h[k] for k in BRIDGE_HAND_FIELDS if k in h}
                  for h in frame.get("hands", [])],
        "pointables": [{k: p[k] for k in BRIDGE_POINTABLE_FIELDS if k in p}
                       for p in frame.get("pointables", [])],
    }


class RecordingService:
    def __init__(self, recording: Path, loop: bool = False, bridge: bool = False) -> None:
        timed = load_leap_recording(recording)
        self.frames = [(t.offset_s, json.loads(t.raw)) for t in timed]
        self.duration_s = self.frames[-1][0] + 1.0 / 110
        self.loop = loop
        self.bridge = bridge

    async def handler(self, ws: ServerConnection) -> None:
        await ws.send(json.dumps({"version": 6} if self.bridge else GREETING))
        listener = asyncio.create_task(self._listen(ws))
        try:
            if not self.bridge:
                await ws.send(json.dumps(DEVICE_EVENT))
            t0 = time.monotonic()
            passes = 0
            while True:
                shift_s = passes * self.duration_s
                for offset_s, frame in self.frames:
                    delay = t0 + shift_s + offset_s - time.monotonic()
                    if delay > 0:
                        await asyncio.sleep(delay)
                    out = dict(frame)
                    if isinstance(out.get("timestamp"), int | float):
                        out["timestamp"] = int(out["timestamp"] + shift_s * 1e6)
                    await ws.send(json.dumps(bridge_subset(out) if self.bridge else out))
                passes += 1
                if not self.loop:
                    break
            await ws.wait_closed()
        except ConnectionClosed:
            pass
        finally:
            listener.cancel()

    async def _listen(self, ws: ServerConnection) -> None:
        try:
            async for message in ws:
                print(f"client: {message!r}" if isinstance(message, bytes)
                      else f"client: {message}", flush=True)
        except ConnectionClosed:
            pass


async def run_service(recording: Path, host: str, port: int, loop: bool, bridge: bool) -> None:
    service = RecordingService(recording, loop=loop, bridge=bridge)
    async with serve(service.handler, host, port, max_size=2**22) as server:
        print(f"Leap service (recording {recording.name}) at ws://{host}:{port}/v6.json",
              flush=True)
        await server.serve_forever()


def main(argv: list[str]) -> int:
    default_port = int(DEFAULT_URL.rsplit(":", 1)[1].split("/")[0])
    p = argparse.ArgumentParser(
        prog="python -m console leap-service",
        description="Serve a Leap recording over the Leap service's WebSocket protocol (v6).")
    p.add_argument("recording", type=recording_path,
                   help="a Leap .json.gz recording, or a bundled one by its name (grab, "
                        "wave, pinch, rollAndPitchCropped, waiting-short, confidence2)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=default_port)
    p.add_argument("--loop", action="store_true", help="repeat the recording for ever")
    p.add_argument("--bridge", action="store_true",
                   help="behave like the UltraleapTrackingWebSocket bridge (Gemini)")
    args = p.parse_args(argv)
    if not args.recording.is_file():
        print(f"error: no such recording: {args.recording}", file=sys.stderr)
        return 2
    try:
        asyncio.run(run_service(args.recording, args.host, args.port, args.loop, args.bridge))
    except OSError as exc:
        print(f"error: cannot serve on {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        pass
    return 0
