"""The runner's inputs by name: what the console's picker offers is what a loop builds."""

import pytest

from console.inputs.base import SourceFeatures
from console.inputs.replay import bundled_recordings
from console.pipeline.states import input_kind
from console.runner import LIVE_INPUTS, input_names, make_source


def test_the_picker_offers_every_live_input_and_each_bundled_recording():
    names = input_names()
    assert names[: len(LIVE_INPUTS)] == list(LIVE_INPUTS)
    recordings = [n.removeprefix("replay:") for n in names if n.startswith("replay:")]
    assert recordings == bundled_recordings() and len(recordings) >= 1


@pytest.mark.socket  # the web inputs serve their pages from the start (on a free port here)
def test_every_offered_input_but_the_gizmo_is_one_make_source_builds():
    # The gizmo is built by the loop itself (from the robot's home pose), not by name.
    for name in input_names():
        if name == "gizmo":
            continue
        source = make_source(name, speed=1.0, web_port=0)
        try:
            assert isinstance(source, SourceFeatures), name
            assert not source.finished, name  # nothing started, nothing played yet
            assert input_kind(name) in ("hand", "webcam", "gamepad", "xr"), name
        finally:
            source.close()
