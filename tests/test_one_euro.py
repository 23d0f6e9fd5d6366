"""The One Euro filter (pipeline/one_euro.py): the paper's equations, held to the authors'
own implementation (the OneEuroFilter package, by Casiez and Roussel), on SO(3), and the
noise floor's properties."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from OneEuroFilter import OneEuroFilter as Reference

from console.pipeline.one_euro import (
    NoiseEstimate,
    OneEuroRotation,
    OneEuroSettings,
    OneEuroVector,
    output_noise,
    smoothing,
)
from tests.budget import examples

cutoffs = st.floats(0.05, 20.0)
betas = st.floats(0.0, 50.0)


def test_smoothing_is_the_papers_alpha():
    # alpha = 1 / (1 + tau / T_e), tau = 1 / (2 pi f_c): at f_c = 1 Hz, T_e = 0.01 s.
    assert smoothing(1.0, 0.01) == pytest.approx(1.0 / (1.0 + (1.0 / (2 * math.pi)) / 0.01))


@settings(max_examples=examples(60), deadline=None)
@given(min_cutoff=cutoffs, beta=betas, d_cutoff=cutoffs,
       samples=st.lists(st.floats(-100.0, 100.0), min_size=2, max_size=80),
       rate=st.floats(30.0, 200.0))
def test_it_is_the_authors_filter(min_cutoff, beta, d_cutoff, samples, rate):
    """On one axis with no noise floor, sample for sample the authors' implementation."""
    reference = Reference(rate, min_cutoff, beta, d_cutoff)
    ours = OneEuroVector()
    s = OneEuroSettings(min_cutoff, beta, d_cutoff)
    for k, x in enumerate(samples):
        t = 1.0 + k / rate  # (the reference skips timestamps of 0)
        assert ours.step(np.array([x]), t, s)[0] == pytest.approx(reference(x, t),
                                                                  rel=1e-9, abs=1e-9)


@settings(max_examples=examples(40), deadline=None)
@given(value=st.tuples(*[st.floats(-1.0, 1.0)] * 3), start=st.tuples(*[st.floats(-1, 1)] * 3),
       min_cutoff=cutoffs, beta=betas, floor=st.floats(0.0, 4.0))
def test_a_constant_input_converges(value, start, min_cutoff, beta, floor):
    f = OneEuroVector()
    s = OneEuroSettings(min_cutoff, beta, 1.0, floor)
    f.step(np.array(start), 0.0, s)
    out = None
    for k in range(1, 4000):
        out = f.step(np.array(value), k / 110.0, s)
    assert np.allclose(out, value, atol=1e-6 + 1e-3 * np.linalg.norm(np.subtract(start, value)))


@settings(max_examples=examples(40), deadline=None)
@given(samples=st.lists(st.tuples(*[st.floats(-5.0, 5.0)] * 3), min_size=1, max_size=60),
       min_cutoff=cutoffs, beta=betas, floor=st.floats(0.0, 4.0))
def test_a_bounded_input_gives_a_bounded_output(samples, min_cutoff, beta, floor):
    """Each output is a convex combination of the previous one and the sample: it stays
    within the samples' box."""
    f = OneEuroVector()
    s = OneEuroSettings(min_cutoff, beta, 1.0, floor)
    xs = np.array(samples)
    for k, x in enumerate(xs):
        out = f.step(x, k / 110.0, s)
        assert np.all(out >= xs[: k + 1].min(axis=0) - 1e-9)
        assert np.all(out <= xs[: k + 1].max(axis=0) + 1e-9)


def test_reset_never_jumps():
    f = OneEuroVector()
    s = OneEuroSettings(0.2, 10.0)
    for k in range(50):
        f.step(np.array([1.0, 2.0, 3.0]), k / 110, s)
    f.reset()
    # After a reset the filter starts at the new sample, not from its old state.
    assert np.array_equal(f.step(np.array([-4.0, 0.5, 9.0]), 1.0, s), [-4.0, 0.5, 9.0])
    r = OneEuroRotation()
    r.step(pin.exp3(np.array([0.3, 0, 0])), 0.0, s)
    r.reset()
    target = pin.exp3(np.array([0, -1.2, 0.4]))
    assert np.allclose(r.step(target, 1.0, s), target)


@settings(max_examples=examples(30), deadline=None)
@given(angles=st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=60), min_cutoff=cutoffs,
       beta=betas, axis=st.tuples(*[st.floats(-1, 1)] * 3).filter(
           lambda a: np.linalg.norm(a) > 0.1))
def test_on_one_axis_the_rotation_filter_is_the_angle_filter(angles, min_cutoff, beta, axis):
    """Rotations about one axis: the SO(3) filter is the scalar filter on the angle."""
    u = np.array(axis) / np.linalg.norm(axis)
    s = OneEuroSettings(min_cutoff, beta)
    rot, scalar = OneEuroRotation(), OneEuroVector()
    for k, a in enumerate(angles):
        r = rot.step(pin.exp3(a * u), k / 110.0, s)
        x = scalar.step(np.array([a]), k / 110.0, s)[0]
        assert np.allclose(r, pin.exp3(x * u), atol=1e-9)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-9)  # still a rotation


def test_the_noise_estimate_finds_the_noise_and_not_the_motion():
    rng = np.random.default_rng(3)
    s = OneEuroSettings(0.2, 50.0, 1.0, 2.0)
    still, ramp = OneEuroVector(), OneEuroVector()
    for k in range(600):
        t = k / 110.0
        still.step(rng.normal(0.0, 0.002, 3), t, s)
        ramp.step(np.array([0.05 * t, 0.0, 0.0]), t, s)
    assert still.noise.sigma == pytest.approx(0.002, rel=0.25)
    assert ramp.noise.sigma < 1e-4  # a steady motion is not noise
    # The leftover noise a still hand's output keeps, at the minimum cut-off.
    a = smoothing(0.2, 1 / 110)
    assert output_noise(0.002, 0.2, 1 / 110) == pytest.approx(0.002 * math.sqrt(a / (2 - a)))


def test_the_noise_floor_keeps_a_noisy_still_hand_filtered_hard():
    """Without the floor, 1 mm of noise (5 mm at the tool) opens the cut-off as a moving
    hand would; with it the output barely moves."""
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.005, (660, 3))
    paths = {}
    for floor in (0.0, 2.0):
        f = OneEuroVector()
        s = OneEuroSettings(0.2, 250.0, 1.0, floor)
        out = np.array([f.step(x, k / 110.0, s) for k, x in enumerate(noise)])
        paths[floor] = float(np.sum(np.linalg.norm(np.diff(out[110:], axis=0), axis=1)))
    assert paths[2.0] < 0.2 * paths[0.0], paths


def test_the_estimate_starts_at_once():
    est = NoiseEstimate()
    rng = np.random.default_rng(1)
    for _ in range(20):
        est.update(rng.normal(0.0, 1.0, 3), 1 / 110)
    assert 0.5 < est.sigma < 1.6  # a plain mean of the first samples, not a slow start
