import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from asami_prob.models import RBF, Polynomial, WeightedLeastSquares


def explicit_weighted_lstsq(features, targets, gamma, weights=None):
    """The independent reference: lstsq on rows scaled by sqrt(gamma**(n-k) w_k)."""
    n = len(targets)
    w = gamma ** np.arange(n - 1, -1, -1.0)
    if weights is not None:
        w = w * weights
    design = np.column_stack([np.ones(n), features]) * np.sqrt(w)[:, None]
    coef, *_ = np.linalg.lstsq(design, targets * np.sqrt(w), rcond=None)
    return coef[0], coef[1:]


def relative_error(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300)


@pytest.mark.parametrize("basis", [Polynomial(4, (-300.0, 300.0)), RBF(7, (-300.0, 300.0))], ids=repr)
@pytest.mark.parametrize("gamma", [1.0, 0.999, 0.95])
def test_agrees_with_lstsq_on_the_explicitly_weighted_problem(basis, gamma):
    rng = np.random.default_rng(12)
    x = rng.uniform(-300, 300, 3000)
    features = basis.features(x)
    y = 0.002 * x**2 - 0.5 * x + 40 + rng.normal(0, 25, x.size)
    learner = WeightedLeastSquares(basis.n_features, gamma)
    for row, target in zip(features, y):
        learner.update(row, target)
    alpha, beta = learner.solve()
    ref_alpha, ref_beta = explicit_weighted_lstsq(features, y, gamma)
    assert relative_error(np.r_[alpha, beta], np.r_[ref_alpha, ref_beta]) < 1e-9
    assert learner.total_weight == pytest.approx(np.sum(gamma ** np.arange(x.size)), rel=1e-12)


@pytest.mark.parametrize("gamma", [1.0, 0.999])
def test_agrees_with_lstsq_on_integrated_features_with_large_means(gamma):
    """Features that grow with time (the action regression's) lose no accuracy in centred form."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.04, 0.06, 6000))
    features = np.column_stack([t, np.cumsum(rng.normal(size=(6000, 4)) * 0.05, axis=0)])
    y = 7.0 + features @ np.array([0.5, 3.0, -2.0, 1.0, 0.25]) + rng.normal(0, 0.1, t.size)
    learner = WeightedLeastSquares(5, gamma)
    for row, target in zip(features, y):
        learner.update(row, target)
    ref_alpha, ref_beta = explicit_weighted_lstsq(features, y, gamma)
    alpha, beta = learner.solve()
    assert relative_error(np.r_[alpha, beta], np.r_[ref_alpha, ref_beta]) < 1e-9


def test_point_weights():
    rng = np.random.default_rng(5)
    features = rng.normal(size=(200, 2))
    y = features @ [1.0, -1.0] + rng.normal(size=200)
    w = rng.uniform(0.1, 3.0, 200)
    learner = WeightedLeastSquares(2, 0.99)
    for row, target, weight in zip(features, y, w):
        learner.update(row, target, weight)
    ref_alpha, ref_beta = explicit_weighted_lstsq(features, y, 0.99, w)
    alpha, beta = learner.solve()
    assert relative_error(np.r_[alpha, beta], np.r_[ref_alpha, ref_beta]) < 1e-9


def test_residual_sum_of_squares():
    rng = np.random.default_rng(8)
    features = rng.normal(size=(300, 3))
    y = features @ [1.0, 2.0, 3.0] + rng.normal(size=300)
    learner = WeightedLeastSquares(3, 0.98)
    for row, target in zip(features, y):
        learner.update(row, target)
    alpha, beta = learner.solve()
    w = 0.98 ** np.arange(299, -1, -1.0)
    assert learner.residual_sum_of_squares() == pytest.approx(np.sum(w * (y - alpha - features @ beta) ** 2), rel=1e-9)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(5, 60))
def test_permuting_points_does_not_change_an_unweighted_fit(seed, n):
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(n, 2))
    y = rng.normal(size=n)
    fits = []
    for order in (np.arange(n), rng.permutation(n)):
        learner = WeightedLeastSquares(2, 1.0)
        for i in order:
            learner.update(features[i], y[i])
        fits.append(np.r_[learner.solve()[0], learner.solve()[1]])
    np.testing.assert_allclose(fits[0], fits[1], rtol=1e-8, atol=1e-10)


def test_singular_problem_gives_minimum_norm_solution():
    learner = WeightedLeastSquares(2, 1.0)
    for x in [1.0, 2.0, 3.0]:
        learner.update([x, 2 * x], 5.0 * x)  # the two features are collinear
    alpha, beta = learner.solve()
    assert np.all(np.isfinite(beta))
    np.testing.assert_allclose(beta, [1.0, 2.0], rtol=1e-8)  # min-norm split of 5 = b1 + 2 b2
    assert alpha == pytest.approx(0.0, abs=1e-9)


def test_errors():
    with pytest.raises(ValueError, match="no data"):
        WeightedLeastSquares(2).solve()
    with pytest.raises(ValueError, match="gamma"):
        WeightedLeastSquares(2, gamma=0.0)
    with pytest.raises(ValueError, match="gamma"):
        WeightedLeastSquares(2, gamma=1.5)
    with pytest.raises(ValueError, match="at least 1"):
        WeightedLeastSquares(0)
    learner = WeightedLeastSquares(2)
    with pytest.raises(ValueError, match="finite"):
        learner.update([1.0, np.nan], 1.0)
    with pytest.raises(ValueError, match="finite"):
        learner.update([1.0, 2.0], np.inf)
    with pytest.raises(ValueError, match="weight"):
        learner.update([1.0, 2.0], 1.0, weight=0.0)
    with pytest.raises(ValueError):
        learner.update([1.0, 2.0, 3.0], 1.0)
    assert learner.n_updates == 0  # a refused point leaves no trace
