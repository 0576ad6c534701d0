import math

import numpy as np
import pytest

from asami_prob.experiments.degree import PAPER_DEGREE, best_quartic_action_model, run_degree_trial
from asami_prob.models import AutoPolynomial, DirectRegression, IntegratedRegression, Polynomial, WeightedLeastSquares
from asami_prob.sims import Aibo


def cubic(x):
    return 2.0 - 3.0 * x + 1.5 * x**2 + 4.0 * x**3


def test_noise_criterion_stops_at_the_true_degree():
    rng = np.random.default_rng(3)
    reg = DirectRegression(AutoPolynomial(max_degree=7, domain=(-1.0, 1.0)), gamma=1.0)
    for x in rng.uniform(-1, 1, 3000):
        reg.update(x, cubic(x) + 0.05 * rng.standard_normal())
    degrees = [d for _, d in reg.selection.changes]
    assert degrees == [2, 3]  # raised one at a time, never lowered, stopped at 3
    assert reg.model().basis == Polynomial(3, (-1.0, 1.0))


@pytest.mark.parametrize("criterion", ["aic", "bic"])
def test_information_criteria_match_a_brute_force_computation(criterion):
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, 800)
    y = cubic(x) + 0.3 * rng.standard_normal(800)
    spec = AutoPolynomial(max_degree=6, criterion=criterion, min_points=1, check_every=1, domain=(-1.0, 1.0))
    reg = DirectRegression(spec, gamma=1.0)
    for xi, yi in zip(x, y):
        reg.update(xi, yi)
    values = reg.selection.criterion_values()
    n = x.size
    for d in range(1, 7):
        rss = np.sum((y - np.polyval(np.polyfit(x, y, d), x)) ** 2)
        p = d + 1
        expected = n * math.log(rss / n) + (2 * p if criterion == "aic" else p * math.log(n))
        assert values[d] == pytest.approx(expected, rel=1e-9)
    assert reg.model().basis.degree == min(values, key=values.get)


def test_leading_blocks_of_the_running_sums_are_the_lower_degree_fits():
    rng = np.random.default_rng(5)
    x = rng.uniform(0, 1, 400)
    y = np.sin(3 * x) + 0.1 * rng.standard_normal(400)
    full = Polynomial(5, (0.0, 1.0))
    learner = WeightedLeastSquares(5, gamma=0.99)
    for row, target in zip(full.features(x), y):
        learner.update(row, target)
    for d in range(1, 6):
        own = WeightedLeastSquares(d, gamma=0.99)
        for row, target in zip(Polynomial(d, (0.0, 1.0)).features(x), y):
            own.update(row, target)
        a1, b1 = learner.solve(d)
        a2, b2 = own.solve()
        np.testing.assert_allclose(np.r_[a1, b1], np.r_[a2, b2], rtol=1e-9, atol=1e-12)
        assert learner.residual_sum_of_squares(d) == pytest.approx(own.residual_sum_of_squares(), rel=1e-8)
    with pytest.raises(ValueError, match="n_active"):
        learner.solve(6)


def test_integrated_regression_is_judged_in_velocity_space():
    """A quadratic velocity curve with noisy positions: the segments' velocities choose degree 2."""
    rng = np.random.default_rng(6)
    reg = IntegratedRegression(AutoPolynomial(max_degree=6, domain=(-1.0, 1.0)), gamma=1.0)
    position = 0.0
    for _ in range(300):
        c = rng.uniform(-1, 1)
        reg.set_command(c)
        for _ in range(40):
            dt = 0.05
            reg.advance(dt)
            position += (0.5 + c + 2.0 * c * c) * dt
            reg.update(position + 0.01 * rng.standard_normal())
    assert reg.model().basis.degree == 2
    np.testing.assert_allclose(reg.model()(np.array([-0.5, 0.5])), [0.5 - 0.5 + 0.5, 0.5 + 0.5 + 0.5], atol=0.02)


def test_paper_experiment_trial_reports_degree_settling_and_error():
    trial = run_degree_trial((Aibo(), AutoPolynomial(max_degree=7), 60.0, 11, 0.999))
    assert 1 <= trial.final_degree <= 7
    assert trial.settled_at == (trial.changes[-1][0] if trial.changes else 0.0)
    assert 0 < trial.sensor_error < 1000
    assert PAPER_DEGREE["final_degree"] == (3.33, 1.29)
    quartic = best_quartic_action_model(Aibo())
    assert quartic.basis.degree == 4
