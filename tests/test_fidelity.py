"""How well the tool follows the hand, measured (pipeline/fidelity.py): the lag search on
known shifts, the live figures a running console shows, and the benchmark's own use."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from console.pipeline.fidelity import LiveFidelity, best_lag, best_lag_uniform, path_speed
from tests.budget import examples


@settings(max_examples=examples(30), deadline=None)
@given(lag_ms=st.floats(0.0, 300.0), freq=st.floats(0.2, 2.0))
@example(lag_ms=3.0, freq=1.0)  # under half a tick: once read as no lag at all
@example(lag_ms=0.0, freq=0.2)
def test_the_lag_search_finds_a_known_shift(lag_ms, freq):
    tt = np.arange(0.0, 6.0, 0.001)
    a = 0.01  # a 10 mm sweep and a 10 mm/s drift
    truth = np.stack([a * np.sin(2 * np.pi * freq * tt), np.zeros_like(tt), tt * 0.01], axis=1)
    t = np.arange(1.0, 6.0, 1 / 120)
    lag = lag_ms / 1e3
    actual = np.stack([a * np.sin(2 * np.pi * freq * (t - lag)), np.zeros_like(t),
                       (t - lag) * 0.01], axis=1)
    found, rms = best_lag(t, actual, tt, truth, 0.5)
    assert found == pytest.approx(lag, abs=0.0006) and rms < 1e-4  # the 1 ms grid
    assert best_lag_uniform(t, actual, np.stack(
        [a * np.sin(2 * np.pi * freq * t), np.zeros_like(t), t * 0.01], axis=1), 0.4) == \
        pytest.approx(min(lag, 0.4), abs=0.002)


def test_a_lead_is_found_as_a_negative_lag():
    tt = np.arange(0.0, 4.0, 0.001)
    truth = np.stack([np.sin(tt), np.zeros_like(tt), np.zeros_like(tt)], axis=1)
    t = np.arange(1.0, 3.5, 1 / 120)
    actual = np.stack([np.sin(t + 0.02), np.zeros_like(t), np.zeros_like(t)], axis=1)
    assert best_lag(t, actual, tt, truth, 0.3, min_lag_s=-0.1)[0] == pytest.approx(-0.02,
                                                                                   abs=0.0015)


def test_path_speed():
    t = np.array([0.0, 1.0, 2.0])
    assert path_speed(t, np.array([[0, 0, 0], [0.003, 0.004, 0], [0, 0, 0]])) == \
        pytest.approx(0.005)


def test_the_live_figures_tell_lag_while_moving_and_jitter_while_still():
    live = LiveFidelity()
    assert live.figures().lag_ms is None  # nothing yet
    for k in range(400):
        t = k / 120
        live.add(t, np.array([0.05 * t, 0.0, 0.0]), np.array([0.05 * (t - 0.05), 0.0, 0.0]))
    f = live.figures()
    assert f.lag_ms == pytest.approx(50.0, abs=2.0) and f.jitter_mm_s is None
    live.clear()
    rng = np.random.default_rng(0)
    for k in range(400):
        t = k / 120
        hand = rng.normal(0.0, 0.001, 3)  # a still hand's noisy target
        live.add(t, hand, np.array([0.001 * np.sin(40 * t), 0.0, 0.0]))
    f = live.figures()
    assert f.lag_ms is None
    # The tool's path: |d/dt 0.001 sin(40 t)| averages 2/pi * 0.04 m/s.
    assert f.jitter_mm_s == pytest.approx(1e3 * 0.04 * 2 / np.pi, rel=0.05)
