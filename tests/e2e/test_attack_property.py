"""Property: no message a signed-out or a watching tab can send changes the arm, the
settings, the keep-out volumes, who is in control, or a file (issue 19). Hypothesis picks
the messages from everything viser's protocol lets a client say: updates and clicks of
any GUI element it knows of (its own, and the operator's tab's ids as if leaked), the
hotkey commands, the gizmo, the share tunnel, cameras and bytes that are not messages at
all; they go over real sockets to one running console."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import viser._messages as vm
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from console.bench.viser_wire import ViserWire, encode
from console.params import Params
from console.pipeline.states import State
from tests.consoles import TOKEN, running_console, signed_in, tab

ESTOP = ("EMERGENCY STOP (Esc)", "Emergency stop")  # a watching tab may press this one


class Scene:
    def __init__(self, app, root: Path) -> None:
        self.app = app
        self.root = root
        self.holder = tab(app, TOKEN)
        assert signed_in(app, self.holder)
        self.watcher = self.fresh("watcher")
        self.stranger = self.fresh("stranger")
        self.holder_id = app.probe.holder
        self.keep_out = app.probe.snapshot().keep_out
        self.files = self.listing()
        self.q = app.probe.snapshot().tick.q.copy()
        self.events = app.probe.snapshot().events
        self.target = app.probe.gizmo_target.translation.copy()

    def fresh(self, who: str) -> ViserWire:
        if who == "watcher":
            wire = tab(self.app, TOKEN)
            assert signed_in(self.app, wire)
        else:  # from another address: its lockouts are not the watcher's
            wire = tab(self.app, source_address="127.0.0.2")
            assert wire.find("Sign in") is not None
        return wire

    def listing(self) -> set[Path]:
        return {p for p in self.root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> Iterator[Scene]:
    root = tmp_path_factory.mktemp("attacked")
    with running_console(root, token=TOKEN) as app:
        yield Scene(app, root)


values = st.one_of(st.booleans(), st.integers(-10**6, 10**6),
                   st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=40),
                   st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(-10, 10)),
                   st.just("../../escaped"), st.just(TOKEN[:-1]))


# A message is drawn as a plan (what kind, which element by index, what value) and made
# concrete against the ids the tab knows when it is sent: hypothesis must not depend on them.
plans = st.tuples(
    st.sampled_from(["update", "update", "update", "command", "gizmo", "share", "camera",
                     "garbage"]),
    st.integers(0, 10**6), st.sampled_from(["value", "disabled", "label"]), values,
    st.tuples(*[st.floats(-2, 2)] * 3), st.binary(max_size=64))


def message(plan: tuple, uuids: list[str], commands: list[str]) -> bytes:
    kind, index, key, value, point, garbage = plan
    if kind == "update" and uuids:
        return encode(vm.GuiUpdateMessage(uuids[index % len(uuids)], {key: value}))
    if kind == "command" and commands:
        return encode(vm.CommandTriggerMessage(commands[index % len(commands)]))
    if kind == "gizmo":
        return encode(vm.TransformControlsUpdateMessage("/base/target", (1.0, 0.0, 0.0, 0.0),
                                                        point))
    if kind == "share":
        return encode(vm.ShareUrlRequest() if index % 2 else vm.ShareUrlDisconnect())
    if kind == "camera":
        return encode(vm.ViewerCameraMessage((1.0, 0.0, 0.0, 0.0), point, 1.0, 0.01, 100.0,
                                             480, 640, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)))
    return garbage


def ids(wire: ViserWire, leaked: ViserWire) -> tuple[list[str], list[str]]:
    mine = [u for u, el in wire.gui.items() if el["props"].get("label") not in ESTOP]
    theirs = [u for u, el in leaked.gui.items() if el["props"].get("label") not in ESTOP]
    commands = [u for u, props in wire.commands.items() if props.get("label") not in ESTOP]
    return sorted(mine + theirs), sorted(commands)


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(who=st.sampled_from(["stranger", "watcher"]),
       batch=st.lists(plans, min_size=1, max_size=25))
def test_no_message_from_a_signed_out_or_watching_tab_changes_anything(scene, who, batch):
    wire = scene.stranger if who == "stranger" else scene.watcher
    if wire.closed.is_set():  # closed by the console (garbage, a flood): a new one
        wire = scene.fresh(who)
        setattr(scene, who, wire)
    uuids, commands = ids(wire, scene.holder)
    try:
        for plan in batch:
            wire.send_raw(message(plan, uuids, commands))
    except Exception:  # the console closed it mid-batch: that is a refusal too
        pass
    time.sleep(0.3)
    app = scene.app
    snap = app.probe.snapshot()
    assert snap.tick.state is State.WAITING and np.array_equal(snap.tick.q, scene.q)
    assert np.array_equal(app.probe.gizmo_target.translation, scene.target)
    assert snap.params == Params()
    assert app.probe.snapshot().keep_out == scene.keep_out
    assert app.probe.holder == scene.holder_id
    assert app.probe.session.robot.name == "hdt_adroit" and app.probe.session.input_spec == "gizmo"
    assert snap.events == scene.events  # nothing changed state, nothing waits to
    assert scene.listing() == scene.files
    assert app.server._share_tunnel is None
