"""The replay viewer's time slider (console/ui/replay_viewer.py): its last stop is the
run's last moment, never a tick short of it."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from console.recording.recorded_run import PlaybackClock, Track
from console.ui.replay_viewer import slider_end_s


@given(st.floats(0.0, 3600.0, allow_nan=False))
def test_the_sliders_end_is_the_duration_rounded_up_to_its_steps(duration_s):
    end = slider_end_s(duration_s)
    assert end >= duration_s - 1e-9
    assert end - max(duration_s, 0.01) < 0.01 + 1e-9
    assert math.isclose(end * 100, round(end * 100), abs_tol=1e-6)  # on a 0.01 s step


@given(st.lists(st.floats(0.0, 600.0, allow_nan=False), min_size=1, max_size=50))
def test_the_sliders_end_shows_the_last_tick(times):
    """Seeking to the slider's end (End, or the thumb dragged all the way) shows the last
    recorded value, wherever in its 0.01 s step the run ended."""
    track = Track(sorted(times), list(range(len(times))))
    duration_s = max(times)
    clock = PlaybackClock(duration_s, playing=False)
    clock.seek(slider_end_s(duration_s), 0.0)
    assert track.at(clock.position(0.0)) == len(times) - 1
