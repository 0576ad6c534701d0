"""Section 5.2: one model from the other recovers the true model up to its gauge.

Bounds: each figure was measured on tuning seeds 2000-2039 (mean ± sample std
over 40 trials, shown per test); the tests run other fixed seeds, n = 5 each,
and allow the mean 4 standard errors above the tuning mean: mu + 4 sigma / sqrt(5).
"""

import math

import numpy as np
import pytest

from asami_prob.estimators import action_from_sensor, sensor_from_action, sensor_from_constant_action
from asami_prob.evaluation import action_error, floors, sensor_error
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo, Constant

AIBO = Aibo()
TRUTH = AIBO.ground_truth()
FLOORS = floors(Polynomial(3), Polynomial(4), TRUTH)
SEEDS = range(3000, 3005)


def bound(mu, sigma, n=5, k=4.0):
    return mu + k * sigma / math.sqrt(n)


def test_sensor_from_a_constant_action():
    """Figure 7a: walking forwards at one command from 3500 mm, t_k regressed on obs_k (tuning: 55.7 ± 8.4 mm)."""
    walker = Aibo(initial_distance=(3500.0, 3500.0), policy=Constant(250.0))
    errors = []
    for seed in SEEDS:
        log = walker.simulate(8.5, seed)
        errors.append(sensor_error(sensor_from_constant_action(log, Polynomial(3)), TRUTH)[0])
    assert np.mean(errors) < bound(55.7, 8.4)
    assert np.mean(errors) < 1.5 * FLOORS.sensor


def test_constant_action_refuses_a_changing_command():
    with pytest.raises(ValueError, match="constant"):
        sensor_from_constant_action(AIBO.simulate(10.0, 1), Polynomial(3))


def test_sensor_from_an_accurate_action_model():
    """Figure 7b: W_a integrated from the true action model (tuning: 54.0 ± 5.9 mm)."""
    errors = [
        sensor_error(sensor_from_action(AIBO.simulate(150.0, s), Polynomial(3), AIBO.state_velocity), TRUTH)[0]
        for s in SEEDS
    ]
    assert np.mean(errors) < bound(54.0, 5.9)
    assert np.mean(errors) < 1.35 * FLOORS.sensor


def test_action_from_an_accurate_sensor_model():
    """Figure 8: W_s from the inverse of the mean walking reading (tuning: 24.9 ± 5.2 mm/s).

    Not at the floor (17.2): S of a noisy reading is biased where S is curved
    (Jensen), and the actuation lag is not in the model; but far better than
    the starting model A0(c) = c (43.0 mm/s).
    """
    d = np.linspace(1000.0, 4000.0, 301)
    walking_mean = AIBO.mean_reading(d, AIBO.walking_noise)
    sensor = lambda o: np.interp(o, walking_mean[::-1], d[::-1])
    errors, scales = [], []
    for seed in SEEDS:
        model = action_from_sensor(AIBO.simulate(150.0, seed), Polynomial(4), sensor)
        err, k = action_error(model, TRUTH)
        errors.append(err)
        scales.append(k)
    assert np.mean(errors) < bound(24.9, 5.2)
    # learned in the sensor model's units (mm/s): scale k near 1 (tuning: 0.976 ± 0.060)
    assert abs(np.mean(scales) - 0.976) < 4 * 0.060 / math.sqrt(5)
    assert np.mean(errors) < 43.0
