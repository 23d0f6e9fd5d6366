"""How long the emergency stop of the tab in control takes to reach the control loop,
with nobody else connected and while signed-out clients flood the console with sign-in
tries: ``python -m console bench estop``.

The console (with an access token, as on a network) runs in this process; the operator's
tab is a ``ViserWire`` client signed in and in control; the flooders run in another
process, each socket from its own loopback address (127.0.0.2 and up: as many machines,
so the per-address limits slow each only so much, and none touches the operator's own
address), sending wrong tokens as fast as it can and reconnecting whenever the console
closes it. Each press: latency = the time
the loop applied the e-stop (its transition's loop time on the machine's clock) - the
time the click left the operator's socket. Between presses the operator resets and waits
a random 0.1-0.3 s. A new tab's wait for its sign-in field is measured in both phases.

A third phase, ``ui_frozen``: the console as a process of its own (``python -m console``),
the operator's tab signed in and in control, and for each press the console's UI process
stopped (SIGSTOP; its loop process runs on) until the loop has held the arm for the frozen
display, then the stop sent as the tab's watch script sends it, on the loop's own watch
socket (``ViserWire``'s ``WatchWire``). Latency = the time the loop applied the e-stop (the
socket's word ``since``, on the machine's clock) - the time the stop left. Then the UI
process goes on (SIGCONT) and the operator resets.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import random
import secrets
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from console.bench.viser_wire import ViserWire
from console.config import ConsoleConfig, LoopConfig, RunConfig, WebConfig
from console.params import Params
from console.pipeline.states import State
from console.robots.config import Robot
from console.ui.app import ConsoleApp
from console.web.ports import free_port, spare_port_args


def flood_address(k: int) -> str:
    return f"127.0.0.{2 + k}"


def _flood(url: str, seconds: float, sockets: int, counts: Any) -> None:
    """Each of ``sockets`` threads: wrong tokens, as fast as the socket takes them."""
    import threading

    import viser._messages as vm

    from console.bench.viser_wire import encode

    stop = time.monotonic() + seconds

    def one(k: int) -> None:
        while time.monotonic() < stop:
            try:
                wire = ViserWire(url, source_address=flood_address(k), timeout_s=2)
            except Exception:  # refused (too many new connections): try again shortly
                with counts.get_lock():
                    counts[1] += 1
                time.sleep(0.05)
                continue
            field, button = wire.find("Access token", 2), wire.find("Sign in", 2)
            try:
                while field and button and time.monotonic() < stop:
                    guess = secrets.token_hex(6)
                    wire.ws.send(encode(vm.GuiUpdateMessage(field, {"value": guess})))
                    wire.ws.send(encode(vm.GuiUpdateMessage(button, {"value": True})))
                    with counts.get_lock():
                        counts[0] += 1
            except Exception:  # closed by the console for flooding: reconnect
                pass
            wire.close()

    threads = [threading.Thread(target=one, args=(k,)) for k in range(sockets)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


def _press_estop(app: ConsoleApp, operator: ViserWire, timeout_s: float = 5.0) -> float:
    """One e-stop press: seconds from the click leaving to the loop applying it."""
    before = app.probe.snapshot()
    assert before is not None
    last_s = before.events[-1].time_s if before.events else -1.0
    sent = time.perf_counter()
    operator.click("EMERGENCY STOP (Esc)")
    deadline = sent + timeout_s
    while time.perf_counter() < deadline:
        snap = app.probe.snapshot()
        if snap is not None:
            for t in snap.events:
                if t.after is State.ESTOP and t.time_s > last_s:
                    return snap.t0_perf + t.time_s - sent
        time.sleep(0.0005)
    raise RuntimeError("the emergency stop did not reach the loop in time")


def _reset(app: ConsoleApp, operator: ViserWire) -> None:
    operator.click("Reset after emergency stop")
    deadline = time.monotonic() + 5
    while app.probe.snapshot().tick.state is not State.WAITING:  # type: ignore[union-attr]
        if time.monotonic() > deadline:
            raise RuntimeError("reset did not take")
        time.sleep(0.005)


def _sign_in_field_s(app: ConsoleApp) -> float:
    """A new tab (from the operator's address): seconds until its sign-in field shows."""
    t0 = time.perf_counter()
    wire = ViserWire(app.url, timeout_s=30)
    try:
        if wire.find("Access token", timeout_s=30) is None:
            return float("inf")
        return time.perf_counter() - t0
    finally:
        wire.close()


def _figures(xs: list[float]) -> dict[str, float]:
    a = np.array(xs) * 1e3
    return {"n": len(xs), "median_ms": round(float(np.median(a)), 2),
            "p90_ms": round(float(np.percentile(a, 90)), 2), "max_ms": round(float(a.max()), 2)}


def run_estop_bench(robot: Robot, presses: int = 20, sockets: int = 8) -> dict[str, Any]:
    # viser prints each connection; the result is the only thing for stdout.
    with contextlib.redirect_stdout(sys.stderr):
        result = _run(robot, presses, sockets)
        result["ui_frozen"] = _run_frozen(robot, presses)
        return result


def _wait(predicate: Any, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f"{what} did not happen in {timeout_s:g} s")
        time.sleep(0.002)


def _run_frozen(robot: Robot, presses: int) -> dict[str, Any]:
    """The e-stop on the watch socket while the console's UI process is stopped."""
    token = secrets.token_urlsafe(12)
    port, watch_port = free_port(), free_port()
    with tempfile.TemporaryDirectory() as tmp:
        console = subprocess.Popen(
            [sys.executable, "-m", "console", "--robot", robot.name, "--input", "gizmo",
             "--token", token, "--port", str(port), *spare_port_args(),
             "--watch-port", str(watch_port),
             "--sessions", tmp], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        operator: ViserWire | None = None
        try:
            url = f"http://127.0.0.1:{port}"
            deadline = time.monotonic() + 120
            while operator is None:
                try:
                    operator = ViserWire(url)
                except OSError:
                    if console.poll() is not None or time.monotonic() > deadline:
                        raise RuntimeError("the console did not start") from None
                    time.sleep(0.2)
            operator.set("Access token", token)
            operator.click("Sign in")
            if operator.find("EMERGENCY STOP (Esc)", timeout_s=30) is None:
                raise RuntimeError("the operator's tab did not sign in")
            _wait(lambda: operator.watch is not None and operator.watch.connected()
                  and operator.watch.loop.get("state") == "waiting", 30,
                  "the tab's watch socket")
            watch = operator.watch
            assert watch is not None
            latencies: list[float] = []
            for _ in range(presses):
                os.kill(console.pid, signal.SIGSTOP)
                stopped = time.perf_counter()
                try:
                    # The display stopped: the loop says so (it holds a running arm).
                    _wait(lambda t=stopped + 0.7: watch.loop.get("tick", 0.0) > t, 10,
                          "a tick after the UI process stopped")
                    before = watch.loop.get("since", 0.0)
                    sent = time.perf_counter()
                    if not watch.estop():
                        raise RuntimeError("the watch socket is not open")
                    _wait(lambda t=before: watch.loop.get("state") == "estop"
                          and watch.loop.get("since", 0.0) > t, 10,
                          "the e-stop on the watch socket")
                    latencies.append(float(watch.loop["since"]) - sent)
                finally:
                    os.kill(console.pid, signal.SIGCONT)
                operator.click("Reset after emergency stop")
                _wait(lambda: watch.loop.get("state") == "waiting", 10, "the reset")
                time.sleep(random.uniform(0.1, 0.3))
            return {"estop": _figures(latencies),
                    "path": "the tab's watch socket, served by the loop process",
                    "ui_stopped_s_before_each_press": 0.7}
        finally:
            if operator is not None:
                operator.close()
            with contextlib.suppress(ProcessLookupError):
                os.kill(console.pid, signal.SIGCONT)
            console.terminate()
            try:
                console.wait(15)
            except subprocess.TimeoutExpired:
                console.kill()


FLOOD_UNDER_WAY_TRIES = 1000
FLOOD_START_TIMEOUT_S = 60.0


def _until_flooding(counts: Any, flooder: Any) -> None:
    """Until the flooding process has sent its first thousand tries (a spawned process
    takes seconds to start on a busy machine); RuntimeError if it never gets there."""
    deadline = time.perf_counter() + FLOOD_START_TIMEOUT_S
    while counts[0] < FLOOD_UNDER_WAY_TRIES:
        if not flooder.is_alive() or time.perf_counter() > deadline:
            raise RuntimeError(f"the flood did not get under way ({counts[0]} tries sent)")
        time.sleep(0.05)


def _run(robot: Robot, presses: int, sockets: int) -> dict[str, Any]:
    token = secrets.token_urlsafe(12)
    with tempfile.TemporaryDirectory() as tmp:
        app = ConsoleApp(robot, Params(), ConsoleConfig(
            WebConfig(port=free_port(), watch_port=free_port(), token=token),
            loop=LoopConfig(input_spec="gizmo"), run=RunConfig(sessions=Path(tmp))))
        try:
            operator = ViserWire(app.url)
            operator.set("Access token", token)
            operator.click("Sign in")
            if operator.find("EMERGENCY STOP (Esc)", timeout_s=30) is None:
                raise RuntimeError("the operator's tab did not sign in")
            time.sleep(1.0)
            result: dict[str, Any] = {}
            for phase in ("quiet", "flood"):
                flooder = None
                counts = mp.get_context("spawn").Array("q", 2)
                failures_before = app.probe.sign_in_failures
                if phase == "flood":
                    seconds = presses * 0.6 + 10
                    flooder = mp.get_context("spawn").Process(
                        target=_flood, args=(app.url, seconds, sockets, counts), daemon=True)
                    flooder.start()
                    started = time.perf_counter()
                    _until_flooding(counts, flooder)
                field_s = _sign_in_field_s(app)
                latencies = []
                for _ in range(presses):
                    latencies.append(_press_estop(app, operator))
                    _reset(app, operator)
                    time.sleep(random.uniform(0.1, 0.3))
                phase_result: dict[str, Any] = {"estop": _figures(latencies),
                                                "sign_in_field_ms": round(field_s * 1e3, 1)}
                if flooder is not None:
                    flooded_s = time.perf_counter() - started
                    flooder.terminate()
                    flooder.join(5)
                    phase_result.update({
                        "tries_sent": int(counts[0]),
                        "tries_per_s": round(counts[0] / flooded_s, 1),
                        "connections_refused": int(counts[1]),
                        "tries_judged": app.probe.sign_in_failures - failures_before,
                        "tries_locked_out": app.probe.sign_in_tries_refused,
                        "connections_closed_for_flooding": app.probe.closed_connections,
                    })
                result[phase] = phase_result
            operator.close()
        finally:
            app.close()
    return {"robot": robot.name, "presses": presses, "flood_sockets": sockets, **result}
