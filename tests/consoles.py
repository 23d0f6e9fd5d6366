"""Browser consoles for the tests, driven through viser's own protocol (``ViserWire``):
what a real tab sends, without the cost of a browser where none is needed."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from console.bench.viser_wire import ViserWire
from console.config import ConsoleConfig, LinkConfig, LoopConfig, RunConfig, WebConfig
from console.params import Params
from console.pipeline.states import State
from console.robots import load_robot
from console.ui.app import ConsoleApp
from console.web.ports import free_port

TOKEN = "correct-horse-battery"


def eventually(predicate: Callable[[], bool], timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.02)


_SECTIONS = {"web": WebConfig, "link": LinkConfig, "loop": LoopConfig, "run": RunConfig}


def config(**fields: Any) -> ConsoleConfig:
    """A console's configuration from its fields by name, each put in its part
    (``console.config``: the names are unique across the parts)."""
    parts: dict[str, dict[str, Any]] = {name: {} for name in _SECTIONS}
    for name, value in fields.items():
        part = next((p for p, kind in _SECTIONS.items()
                     if name in {f.name for f in dataclasses.fields(kind)}), None)
        if part is None:
            raise TypeError(f"no configuration field {name!r}")
        parts[part][name] = value
    return ConsoleConfig(**{p: _SECTIONS[p](**kw) for p, kw in parts.items()})


@contextmanager
def running_console(tmp: Path, input_spec: str = "gizmo", robot: str = "hdt_adroit",
                    **options) -> Iterator[ConsoleApp]:
    options.setdefault("port", free_port(options.get("host", "127.0.0.1")))
    options.setdefault("camera_port", free_port(options.get("host", "127.0.0.1")))
    options.setdefault("watch_port", free_port(options.get("host", "127.0.0.1")))
    options.setdefault("sessions", tmp / "sessions")
    app = ConsoleApp(load_robot(robot), Params(), config(input_spec=input_spec, **options))
    try:
        eventually(lambda: app.probe.snapshot() is not None)
        yield app
    finally:
        app.close()


def tab(app: ConsoleApp, token: str | None = None, **kw) -> ViserWire:
    """A tab of this console (signed in with the token when one is given)."""
    wire = ViserWire(app.url, **kw)
    if token is not None:
        assert wire.set("Access token", token) and wire.click("Sign in")
    return wire


def signed_in(app: ConsoleApp, wire: ViserWire) -> bool:
    """The tab has its panel, and the console has finished building it."""
    if wire.find("EMERGENCY STOP (Esc)", timeout_s=10) is None:
        return False
    eventually(lambda: app.probe.signed_in_ids() <= app.probe.tab_ids())
    return True


def seen(app: ConsoleApp) -> bool:
    """The tab in control has shown the arm (its watch reported it): until then the arm
    does not start (S is refused, the demo and ``auto_start`` wait)."""
    snap = app.probe.snapshot()
    return snap is not None and snap.unseen is None


def state(app: ConsoleApp) -> State:
    snap = app.probe.snapshot()
    assert snap is not None
    return snap.tick.state


def counts(app: ConsoleApp) -> dict[str, int]:
    """A web input's frames taken and messages refused, as the loop's snapshot says."""
    snap = app.probe.snapshot()
    assert snap is not None
    return snap.input_counts


def settled_counts(app: ConsoleApp, timeout_s: float = 5.0) -> dict[str, int]:
    """The web input's counts once they stop changing (the snapshot refreshes them ten
    times a second, so a frame taken just now shows a little later)."""
    deadline = time.monotonic() + timeout_s
    before = dict(counts(app))
    while True:
        time.sleep(0.3)
        now = dict(counts(app))
        if now == before or time.monotonic() > deadline:
            return now
        before = now
