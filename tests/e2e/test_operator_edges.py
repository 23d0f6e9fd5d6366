"""What an operator stumbles on in the console (issue 17), through viser's own protocol."""

from __future__ import annotations

import dataclasses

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
        assert app.loop.snapshot().params == Params()
        assert operator.set("Alpha", 0.5)  # a good one is taken, and shown
        eventually(lambda: app.loop.snapshot().params
                   == dataclasses.replace(Params(), alpha=0.5))
        panel = app.consoles[app.lease.holder].panel
        assert panel.controls["alpha"].value == 0.5
