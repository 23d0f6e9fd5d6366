"""What an operator stumbles on in the console (issue 17), through viser's own protocol."""

from __future__ import annotations

import dataclasses
import time

import pytest

from console.params import Params
from tests.consoles import eventually, running_console, signed_in, tab

pytestmark = pytest.mark.process


def test_a_refused_tuning_value_does_not_stay_in_its_field(tmp_path):
    with running_console(tmp_path, "gizmo") as app:
        operator = tab(app)
        assert signed_in(app, operator)
        uuid = operator.find("Alpha")
        assert uuid is not None
        assert operator.set("Alpha", 5.0)  # past its range: refused
        eventually(lambda: operator.gui[uuid]["props"].get("value") == Params().alpha)
        assert any("Not applied" in t and "stays in force" in t for t in operator.texts())
        assert app.probe.snapshot().params == Params()
        assert operator.set("Alpha", 0.5)  # a good one is taken, and shown
        eventually(lambda: app.probe.snapshot().params
                   == dataclasses.replace(Params(), alpha=0.5))
        panel = app.probe.tab(app.probe.holder).panel
        assert panel.controls["alpha"].value == 0.5


def test_only_the_pair_the_guard_answers_to_is_red_and_the_rest_are_listed(tmp_path):
    """The UR5 starts with three pairs of collision hulls within 20 mm: red on the closest
    pair only (what the figures name), steadily; the others said in the figures."""
    with running_console(tmp_path, "gizmo", robot="ur5") as app:
        operator = tab(app)
        assert signed_in(app, operator)
        clearance = app.probe.snapshot().tick.clearance
        assert clearance is not None and len(clearance.close) >= 2
        eventually(lambda: app.scene.links_shown_too_close() == frozenset(clearance.pair))
        seen = set()
        for _ in range(30):  # steady: the same parts, tick after tick
            seen.add(app.scene.links_shown_too_close())
            time.sleep(0.05)
        assert seen == {frozenset(clearance.pair)}
        a, b = clearance.pair

        def figures() -> str:  # the panel's markdown, its escapes taken out
            return " ".join(t.replace("\\", "") for t in operator.texts())

        eventually(lambda: f"{a} and {b}" in figures())
        others = [(x, y) for x, y, _ in clearance.close if {x, y} != {a, b}]
        x, y = others[0]
        eventually(lambda: "also close" in figures()
                   and (f"{x} and {y}" in figures() or f"{y} and {x}" in figures()))
