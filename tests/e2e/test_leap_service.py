"""The Leap service client against a real Leap-protocol server process on loopback that
plays the real recordings at their recorded timing, including the server going away and
coming back (issue 4)."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from websockets.asyncio.server import serve

from console.inputs.leap_service import BACKGROUND, FOCUSED, LeapServiceSource
from console.params import Params
from console.pipeline.leap import parse_frame
from console.pipeline.states import State
from console.robots.paths import REPO_ROOT
from console.runner import make_loop
from console.web.ports import free_port
from tests.consoles import config

RECORDING = "rollAndPitchCropped.json.gz"


def wait_until(predicate: Callable[[], bool], timeout_s: float = 10.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.02)
    assert predicate(), "condition not met in time"


def wait_following(loop) -> None:
    """Until the arm follows the served hand (running, or holding an unreachable target)."""
    wait_until(lambda: loop.snapshot() is not None
               and loop.snapshot().tick.state in (State.RUNNING, State.UNREACHABLE))


class Service:
    """`python -m console leap-service` as its own process, with what clients sent."""

    def __init__(self, recording: Path, port: int, *extra: str) -> None:
        self.port = port
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "console", "leap-service", str(recording), "--port",
             str(port), *extra], cwd=REPO_ROOT, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)
        threading.Thread(target=self._read, daemon=True).start()
        wait_until(lambda: any("Leap service" in ln for ln in self.lines), 20)

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/v6.json"

    def received(self) -> list[str]:
        return [ln.removeprefix("client: ") for ln in self.lines if ln.startswith("client: ")]

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(timeout=10)


@pytest.fixture
def service(leap_dir) -> Iterator[Callable[..., Service]]:
    started: list[Service] = []

    def start(*extra: str, port: int | None = None) -> Service:
        s = Service(leap_dir / RECORDING, port or free_port(), *extra)
        started.append(s)
        return s

    yield start
    for s in started:
        if s.proc.poll() is None:
            s.kill()


def test_the_client_says_what_the_bridge_expects_and_gets_real_frames(service):
    svc = service("--loop")
    source = LeapServiceSource(svc.url)
    try:
        wait_until(lambda: source.status.frames > 200)
        # Compact JSON, exactly: the Ultraleap bridge compares the strings.
        wait_until(lambda: len(svc.received()) >= 2)
        assert svc.received()[:2] == [BACKGROUND, FOCUSED] == ['{"background":true}',
                                                                '{"focused":true}']
        status = source.status
        assert status.connected and status.device == "attached" and status.connects == 1
        frames = source.poll(0.0)
        parsed = [parse_frame(f) for f in frames]
        hands = [p for p in parsed if hasattr(p, "palm_position_m")]
        assert len(hands) > 0.8 * len(frames)  # the recording holds a right hand throughout
    finally:
        source.close()


def test_recorded_timing_is_kept(service):
    svc = service()
    source = LeapServiceSource(svc.url)
    try:
        wait_until(lambda: source.status.frames > 0)
        t0, n0 = time.monotonic(), source.status.frames
        time.sleep(2.0)
        rate = (source.status.frames - n0) / (time.monotonic() - t0)
        assert 60 < rate < 200  # the recording's own ~110 frames a second, not a burst
    finally:
        source.close()


def test_the_gemini_bridge_subset_drives_the_pipeline(service, hdt):
    svc = service("--loop", "--bridge")
    source = LeapServiceSource(svc.url)
    loop = make_loop(hdt, Params(), config(input_spec="leap", auto_start=True), source)
    loop.start()
    try:
        wait_following(loop)
        assert source.status.device == "unknown"  # the bridge sends no device events
        assert "receiving frames" in source.describe()
        assert sum(loop.snapshot().stats.rejections.values()) == 0
    finally:
        loop.stop()


def test_the_service_going_away_holds_the_arm_and_its_return_locks_it(service, hdt):
    port = free_port()
    svc = service("--loop", port=port)
    source = LeapServiceSource(svc.url)
    loop = make_loop(hdt, Params(), config(input_spec="leap", auto_start=True), source)
    loop.start()
    try:
        wait_following(loop)
        svc.kill()
        wait_until(lambda: loop.snapshot().tick.state is State.HAND_LOST, 5)
        wait_until(lambda: not source.status.connected, 5)
        assert "retrying" in source.describe()
        held = loop.snapshot().tick.q.copy()
        time.sleep(1.0)  # reconnect attempts fail meanwhile; nothing moves
        assert (loop.snapshot().tick.q == held).all()
        service("--loop", port=port)  # the service comes back on the same address
        wait_until(lambda: source.status.connects == 2, 15)
        # The recording starts again where the hand was at the start, over the sphere:
        # locked, then unlocked at once; never straight back to running.
        def events() -> list[tuple[State, State]]:
            return [(e.before, e.after) for e in list(loop.controller.states.events)]

        wait_until(lambda: (State.HAND_LOST, State.LOCKED) in events(), 5)
        assert (State.HAND_LOST, State.RUNNING) not in events()
    finally:
        loop.stop()


def test_no_service_is_said_and_retried_with_backoff():
    source = LeapServiceSource(f"ws://127.0.0.1:{free_port()}/v6.json")
    try:
        wait_until(lambda: "no Leap service" in source.describe(), 5)
        wait_until(lambda: "retrying in 1 s" in source.describe(), 5)  # 0.25, 0.5, 1, ...
        assert source.poll(0.0) == [] and not source.status.connected
    finally:
        t0 = time.monotonic()
        source.close()
        assert time.monotonic() - t0 < 1.0  # closing does not wait out the backoff


def test_a_service_of_another_protocol_is_refused_with_the_reason():
    port = free_port()
    ready = threading.Event()
    running: list[tuple[asyncio.AbstractEventLoop, asyncio.Event]] = []

    async def old_service(ws) -> None:
        await ws.send('{"serviceVersion":"2.3.1","version":4}')
        await ws.send('{"id":1,"timestamp":1,"hands":[],"pointables":[]}')
        await ws.wait_closed()

    async def main() -> None:
        done = asyncio.Event()
        running.append((asyncio.get_running_loop(), done))
        async with serve(old_service, "127.0.0.1", port):
            ready.set()
            await done.wait()

    thread = threading.Thread(target=lambda: asyncio.run(main()), daemon=True)
    thread.start()
    ready.wait(5)
    source = LeapServiceSource(f"ws://127.0.0.1:{port}/v6.json")
    try:
        wait_until(lambda: "protocol 4" in source.describe(), 5)
        assert source.status.frames == 0 and source.poll(0.0) == []
    finally:
        source.close()
        loop, done = running[0]
        loop.call_soon_threadsafe(done.set)
        thread.join(5)


def test_a_bad_address_is_refused_at_once():
    with pytest.raises(ValueError, match="ws://"):
        LeapServiceSource("http://127.0.0.1:6437/v6.json")


class HostileService:
    """A Leap-protocol server in this process that sends good frames of a real recording,
    then what a hostile or broken service might, again and again."""

    def __init__(self, bad: list[str], good: list[str], rate_hz: float = 10.0) -> None:
        self.port = free_port()
        self.sent = 0
        ready = threading.Event()
        self._running: list[tuple[asyncio.AbstractEventLoop, asyncio.Event]] = []

        async def handler(ws) -> None:
            await ws.send('{"serviceVersion":"2.3.1","version":6}')
            try:
                while True:
                    for message in [*good, *bad]:
                        await ws.send(message)
                        self.sent += 1
                        await asyncio.sleep(1.0 / rate_hz if message in bad else 0.009)
            except Exception:  # the client closed this connection (a message too big)
                return

        async def main() -> None:
            done = asyncio.Event()
            self._running.append((asyncio.get_running_loop(), done))
            async with serve(handler, "127.0.0.1", self.port, max_size=None):
                ready.set()
                await done.wait()

        self._thread = threading.Thread(target=lambda: asyncio.run(main()), daemon=True)
        self._thread.start()
        ready.wait(5)

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/v6.json"

    def close(self) -> None:
        loop, done = self._running[0]
        loop.call_soon_threadsafe(done.set)
        self._thread.join(5)


def _hostile_frames() -> list[str]:
    import json

    hand = {"id": 1, "type": "right", "palmPosition": [0, 200, 0], "palmNormal": [0, -1, 0],
            "direction": [0, 0, -1], "confidence": 1}
    many = {"id": 1, "timestamp": 1, "hands": [dict(hand, id=k) for k in range(10_000)],
            "pointables": []}
    return ['{"event": ' + "[" * 200_000 + "]" * 200_000 + "}",  # 400 kB, dropped unread
            '{"event": ' + "[" * 30_000 + "]" * 30_000 + "}",  # under the size bound: deep
            json.dumps({**many, "hands": many["hands"][:300]}),  # 300 hands, 50 kB
            json.dumps(many)]  # 1.9 MB: over the message limit, the connection is dropped


def test_a_hostile_service_neither_stalls_the_loop_nor_ends_the_input(leap_dir, hdt):
    from console.inputs.replay import load_leap_recording

    good = [t.raw for t in load_leap_recording(leap_dir / RECORDING)[:150]]
    svc = HostileService(_hostile_frames(), good)
    source = LeapServiceSource(svc.url)
    loop = make_loop(hdt, Params(), config(input_spec="leap", auto_start=True), source)
    loop.start()
    try:
        # Through every bad message, good frames keep coming: the arm follows them.
        wait_following(loop)
        wait_until(lambda: source.status.connects >= 2, 20)  # dropped for the 1.9 MB
        wait_until(lambda: {"frame_too_large"} <= set(source.counts()), 10)
        wait_until(lambda: {"malformed_json", "too_many_hands"}
                   <= set(loop.snapshot().stats.rejections), 20)
        assert "dropped" in source.describe()
        before = loop.ticks
        wait_until(lambda: loop.ticks > before + 240, 10)  # the loop ticks on
        assert loop.running and loop.error is None
        assert "internal_error" not in loop.snapshot().stats.rejections
        assert "client_error" not in source.counts()
    finally:
        loop.stop()
        svc.close()


def test_a_headless_console_on_a_hostile_service_ends_cleanly_with_its_report(leap_dir,
                                                                             tmp_path):
    from console.inputs.replay import load_leap_recording

    good = [t.raw for t in load_leap_recording(leap_dir / RECORDING)[:50]]
    svc = HostileService(_hostile_frames()[:2], good, rate_hz=20.0)
    report = tmp_path / "report.json"
    try:
        done = subprocess.run(
            [sys.executable, "-m", "console", "--headless", "--input", "leap", "--leap-url",
             svc.url, "--duration", "4", "--quiet", "--report", str(report)], cwd=REPO_ROOT,
            capture_output=True, text=True, timeout=120)
    finally:
        svc.close()
    said = done.stdout + done.stderr
    assert done.returncode == 0, said
    assert "Event loop is closed" not in said and "Traceback" not in said
    import json

    counts = json.loads(report.read_text())
    assert counts["rejected_frames"].get("malformed_json", 0) > 0
