import math

import numpy as np
import pytest

from asami_prob.evaluation import (
    SuccessCriteria,
    action_error,
    evaluate,
    floors,
    scale_consistency,
    sensor_error,
)
from asami_prob.models import RBF, Polynomial
from asami_prob.sims import Aibo

TRUTH = Aibo().ground_truth()


def true_sensor(o):
    return np.interp(o, TRUTH.observations[::-1], TRUTH.states[::-1])


def true_action(c):
    return np.interp(c, TRUTH.commands, TRUTH.velocities)


@pytest.mark.parametrize("a, b", [(0.0, 1.0), (500.0, -0.01), (-3.0, 250.0)])
def test_errors_are_invariant_to_the_gauge(a, b):
    """Models learned in other units (S' = (S - a) / b, A' = A / b) score as the truth does."""
    s_err, a_fit, b_fit = sensor_error(lambda o: (true_sensor(o) - a) / b, TRUTH)
    a_err, k = action_error(lambda c: true_action(c) / b, TRUTH)
    assert s_err == pytest.approx(0.0, abs=1e-9) and a_err == pytest.approx(0.0, abs=1e-9)
    assert b_fit == pytest.approx(b) and k == pytest.approx(b)
    assert scale_consistency(k, b_fit) == pytest.approx(0.0, abs=1e-12)
    assert evaluate(lambda o: (true_sensor(o) - a) / b, lambda c: true_action(c) / b, TRUTH).success


def test_action_error_matches_a_direct_computation():
    learned = lambda c: np.asarray(c, dtype=float)
    err, k = action_error(learned, TRUTH)
    ks = np.linspace(k - 0.05, k + 0.05, 2001)
    brute = np.sqrt(np.mean((TRUTH.velocities[None] - ks[:, None] * TRUTH.commands[None]) ** 2, axis=1))
    assert err == pytest.approx(brute.min(), rel=1e-6)


def test_divergence_is_detected():
    # opposite signs: the action model says the state moves the other way
    e = evaluate(true_sensor, lambda c: -true_action(c), TRUTH)
    assert not e.success and "opposite signs" in e.reason
    # a constant sensor model carries no information
    e = evaluate(lambda o: np.zeros_like(o), true_action, TRUTH)
    assert not e.success and math.isinf(e.sensor_error)
    # a non-finite model
    e = evaluate(true_sensor, lambda c: np.full_like(c, np.nan), TRUTH)
    assert not e.success and math.isinf(e.action_error)
    # a scale mismatch: k = b / 1.9 passes (| |k|/|b| - 1 | = 0.47), b / 2.1 does not
    e = evaluate(true_sensor, lambda c: 1.9 * true_action(c), TRUTH)
    assert e.scale_consistency == pytest.approx(1 - 1 / 1.9) and e.success
    e = evaluate(true_sensor, lambda c: 2.1 * true_action(c), TRUTH)
    assert not e.success and "scale consistency" in e.reason
    # thresholds come from the criteria
    noisy = lambda o: true_sensor(o) + 100 * np.sin(o)
    assert evaluate(noisy, true_action, TRUTH).success
    assert not evaluate(noisy, true_action, TRUTH, SuccessCriteria(sensor_fraction=0.01)).success


@pytest.mark.parametrize("sensor, action", [(Polynomial(3), Polynomial(4)), (RBF(6), RBF(9))], ids=str)
def test_floors_are_the_least_squares_fits(sensor, action):
    f = floors(sensor, action, TRUTH)
    for basis, x, y, floor in ((sensor, TRUTH.observations, TRUTH.states, f.sensor), (action, TRUTH.commands, TRUTH.velocities, f.action)):
        basis = basis.with_domain((x.min(), x.max()))
        design = np.column_stack([np.ones_like(x), basis.features(x)])
        rmse = np.sqrt(np.mean((y - design @ np.linalg.lstsq(design, y, rcond=None)[0]) ** 2))
        assert floor == pytest.approx(rmse, rel=1e-9)
    # a learned model of the basis can reach the floor but never beat it
    assert sensor_error(true_sensor, TRUTH)[0] < f.sensor
