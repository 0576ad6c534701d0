"""Shape constraints: the constrained fit from running sums against independent solves on the explicit data."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import minimize

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.models import RBF, Bounds, FixedValue, Monotone, Polynomial
from asami_prob.models.constraints import (
    LinearConstraints,
    constrained_least_squares,
    linear_constraints,
    project_gaussian,
)
from asami_prob.models.regressions import DirectRegression, IntegratedRegression
from asami_prob.sims import Aibo

#: Agreement with an independent solve: both are interior-point (Clarabel) solutions at 1e-10 gaps,
#: of problems scaled differently; 1e-6 relative to the coefficients' size leaves room for that.
AGREE = 1e-6


def _noisy_points(seed, n=40):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 4.0, n)
    y = np.sin(1.5 * x) + 0.4 * rng.normal(size=n)  # not monotone: the constraint binds
    return x, y


def _explicit_direct(basis, x, y, gamma, constraints):
    """The constrained weighted fit on the explicit points, in cvxpy's own formulation."""
    n = x.size
    w = gamma ** np.arange(n - 1, -1, -1.0)  # D_kk = gamma**(n-k)
    design = np.column_stack([np.ones(n), basis.features(x)])
    theta = cp.Variable(design.shape[1])
    rows = linear_constraints(constraints, basis)
    cons = []
    if rows.upper.size:
        cons.append(rows.inequality @ theta <= rows.upper)
    if rows.value.size:
        cons.append(rows.equality @ theta == rows.value)
    cp.Problem(cp.Minimize(cp.sum(cp.multiply(w, cp.square(y - design @ theta)))), cons).solve(solver="CLARABEL")
    return theta.value


@pytest.mark.parametrize(
    "constraints",
    [Monotone("increasing"), [Monotone("decreasing", n_points=20), FixedValue(2.0, 0.1)], Bounds(-0.5, 0.6)],
    ids=["increasing", "decreasing+fixed", "bounds"],
)
@pytest.mark.parametrize("basis", [Polynomial(3, domain=(0.0, 4.0)), RBF(4, domain=(0.0, 4.0))], ids=["poly", "rbf"])
def test_direct_regression_agrees_with_cvxpy_on_the_explicit_weighted_data(basis, constraints):
    x, y = _noisy_points(7000)
    reg = DirectRegression(basis, gamma=0.97, constraints=constraints)
    for xi, yi in zip(x, y):
        reg.update(xi, yi)
    model = reg.model()
    got = np.r_[model.intercept, model.coefficients]
    want = _explicit_direct(basis, x, y, 0.97, constraints)
    assert reg.n_solves == 1
    assert np.max(np.abs(got - want)) <= AGREE * max(1.0, np.max(np.abs(want)))
    assert linear_constraints(constraints, basis).violation(got) < 1e-7


def test_constrained_least_squares_agrees_with_scipy_slsqp():
    """A second, unrelated solver (SLSQP) on the explicit data: slope and value constraints."""
    x, y = _noisy_points(7001, n=25)
    basis = Polynomial(2, domain=(0.0, 4.0))
    reg = DirectRegression(basis, constraints=[Monotone("increasing", n_points=9), FixedValue(0.0, 0.0)])
    for xi, yi in zip(x, y):
        reg.update(xi, yi)
    design = np.column_stack([np.ones(x.size), basis.features(x)])
    rows = linear_constraints(reg.constraints, basis)
    result = minimize(
        lambda th: float(np.sum((y - design @ th) ** 2)),
        np.zeros(3),
        jac=lambda th: -2.0 * design.T @ (y - design @ th),
        constraints=[
            {"type": "ineq", "fun": lambda th: rows.upper - rows.inequality @ th, "jac": lambda th: -rows.inequality},
            {"type": "eq", "fun": lambda th: rows.equality @ th - rows.value, "jac": lambda th: rows.equality},
        ],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    model = reg.model()
    assert np.allclose(np.r_[model.intercept, model.coefficients], result.x, atol=1e-6)


def test_integrated_regression_agrees_with_cvxpy_on_the_explicit_integrals():
    rng = np.random.default_rng(7002)
    basis = Polynomial(2, domain=(-1.0, 1.0))
    constraints = [Monotone("increasing"), FixedValue(0.0, 0.0)]
    reg = IntegratedRegression(basis, gamma=0.99, constraints=constraints)
    position, rows, targets = 1.0, [], []
    for c in rng.uniform(-1.0, 1.0, 12):
        reg.set_command(c)
        for _ in range(4):
            reg.advance(0.25)
            position += (0.2 + c - 0.6 * c * c) * 0.25 + 0.05 * rng.normal()  # A(0) = 0.2: the value binds
            reg.update(position)
            rows.append(reg.integrals.copy())
            targets.append(position)
    v, y = np.array(rows), np.array(targets)
    w = 0.99 ** np.arange(y.size - 1, -1, -1.0)
    theta = cp.Variable(1 + v.shape[1])  # [W(0), a_0, a_1, a_2]
    lc = linear_constraints(constraints, basis).embed(1 + v.shape[1], 1)
    cp.Problem(
        cp.Minimize(cp.sum(cp.multiply(w, cp.square(y - theta[0] - v @ theta[1:])))),
        [lc.inequality @ theta <= lc.upper, lc.equality @ theta == lc.value],
    ).solve(solver="CLARABEL")
    model = reg.model()
    assert reg.n_solves >= 1
    assert np.allclose(np.r_[reg.initial_state(), model.intercept, model.coefficients], theta.value, atol=AGREE * 10)
    assert abs(model(np.array([0.0]))[0]) < 1e-8
    # the velocity of the held command is the constrained model's
    assert reg.velocity() == pytest.approx(float(model(np.array([c]))[0]), abs=1e-12)


def test_the_constraint_is_not_solved_when_the_unconstrained_fit_meets_it():
    x = np.linspace(0.0, 4.0, 30)
    y = 0.5 + 2.0 * x + 0.01 * np.random.default_rng(7003).normal(size=30)  # clearly increasing
    plain = DirectRegression(Polynomial(3, domain=(0.0, 4.0)))
    constrained = DirectRegression(Polynomial(3, domain=(0.0, 4.0)), constraints=[Monotone(), Bounds(-10.0, 20.0)])
    for xi, yi in zip(x, y):
        plain.update(xi, yi)
        constrained.update(xi, yi)
    assert constrained.value(2.0) == plain.value(2.0)  # bit-identical: the unconstrained solution itself
    assert constrained.n_solves == 0
    assert constrained.model().coefficients.tobytes() == plain.model().coefficients.tobytes()


def test_the_solve_is_cached_until_the_next_update():
    x, y = _noisy_points(7004)
    reg = DirectRegression(Polynomial(3, domain=(0.0, 4.0)), constraints=Monotone())
    for xi, yi in zip(x, y):
        reg.update(xi, yi)
    reg.value(1.0), reg.value(2.0), reg.model()
    solves = reg.n_solves
    reg.value(3.0)
    assert reg.n_solves == solves
    reg.update(1.0, 0.0)
    reg.value(3.0)
    assert reg.n_solves == solves + 1


def test_monotone_grid_holds_between_its_points():
    """The docstring's claim: with the default 64 points a constrained cubic's largest dip on a fine grid
    is below 1e-3 of its range."""
    for seed in range(7000, 7010):
        x, y = _noisy_points(seed)
        reg = DirectRegression(Polynomial(3, domain=(0.0, 4.0)), constraints=Monotone("increasing"))
        for xi, yi in zip(x, y):
            reg.update(xi, yi)
        f = reg.model()(np.linspace(0.0, 4.0, 2001))
        assert -np.diff(f).max() < 1e-3 * (f.max() - f.min())


def test_fixed_value_and_bounds_hold_and_contradictions_raise():
    x, y = _noisy_points(7005)
    reg = DirectRegression(Polynomial(3, domain=(0.0, 4.0)), constraints=[FixedValue(1.0, 3.0), Bounds(None, 3.5)])
    for xi, yi in zip(x, y):
        reg.update(xi, yi)
    model = reg.model()
    assert model(np.array([1.0]))[0] == pytest.approx(3.0, abs=1e-8)
    assert model(np.linspace(0.0, 4.0, 64)).max() <= 3.5 + 1e-8
    bad = DirectRegression(Polynomial(3, domain=(0.0, 4.0)), constraints=[FixedValue(1.0, 3.0), Bounds(None, 2.0, n_points=5)])
    for xi, yi in zip(x, y):
        bad.update(xi, yi)
    with pytest.raises(ValueError, match="no solution"):
        bad.model()


def test_few_points_give_a_defined_constrained_fit():
    reg = DirectRegression(Polynomial(3, domain=(0.0, 4.0)), constraints=Monotone("increasing"))
    reg.update(1.0, 1.0)
    reg.update(3.0, 0.0)  # two points, four unknowns, decreasing data
    f = reg.model()(np.linspace(0.0, 4.0, 64))
    assert np.all(np.isfinite(f)) and np.diff(f).min() >= -1e-8


@pytest.mark.parametrize(
    "make, error, message",
    [
        (lambda: Monotone("up"), ValueError, "direction"),
        (lambda: Monotone(n_points=1), ValueError, "n_points"),
        (lambda: Bounds(), ValueError, "low, high"),
        (lambda: Bounds(2.0, 1.0), ValueError, "low must not exceed"),
        (lambda: FixedValue(float("nan"), 0.0), ValueError, "finite"),
        (lambda: DirectRegression(Polynomial(2, (0.0, 1.0)), constraints=[object()]), TypeError, "linear"),
    ],
)
def test_bad_constraints_raise_clearly(make, error, message):
    with pytest.raises(error, match=message):
        make()


def test_project_gaussian_is_conditioning_for_an_equality():
    """An equality on one coordinate of a Gaussian: the projection in its metric is the conditional mean."""
    rng = np.random.default_rng(7006)
    a = rng.normal(size=(4, 4))
    sigma = a @ a.T + 0.5 * np.eye(4)
    mean = rng.normal(size=4)
    rows = LinearConstraints(np.zeros((0, 4)), np.zeros(0), np.array([[0.0, 1.0, 0.0, 0.0]]), np.array([2.0]))
    got = project_gaussian(mean, sigma, rows)
    want = mean + sigma[:, 1] / sigma[1, 1] * (2.0 - mean[1])  # Gaussian conditioning
    assert np.allclose(got, want, atol=1e-8)


def test_least_squares_from_running_sums_matches_the_explicit_objective_at_its_answer():
    """Eq. C1: the QP's answer minimises the explicit weighted sum of squares over the feasible set."""
    from asami_prob.models import WeightedLeastSquares

    x, y = _noisy_points(7007)
    basis = Polynomial(3, domain=(0.0, 4.0))
    wls = WeightedLeastSquares(3, gamma=0.95)
    for xi, yi in zip(x, y):
        wls.update(basis.features(np.array([xi]))[0], yi)
    rows = linear_constraints(Monotone(), basis)
    alpha, beta, solved = constrained_least_squares(wls, rows)
    assert solved
    want = _explicit_direct(basis, x, y, 0.95, Monotone())
    assert np.allclose(np.r_[alpha, beta], want, atol=AGREE)


# ---- the estimators ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def short_log():
    return Aibo().simulate(40.0, seed=7008)


def test_without_constraints_the_estimators_are_unchanged(short_log):
    for cls in (ClassicASAMI, KalmanASAMI):
        plain = cls(Polynomial(3), Polynomial(4)).fit(short_log)
        none = cls(Polynomial(3), Polynomial(4), sensor_constraints=None, action_constraints=[]).fit(short_log)
        assert none.sensor_model.coefficients.tobytes() == plain.sensor_model.coefficients.tobytes()
        assert none.action_model.coefficients.tobytes() == plain.action_model.coefficients.tobytes()


@pytest.mark.parametrize("cls", [ClassicASAMI, KalmanASAMI])
def test_the_estimators_models_meet_their_constraints(cls, short_log):
    # on the Aibo, in both estimators' own units, S and A increase (A0 = c; the pinned gauge)
    est = cls(
        Polynomial(3), Polynomial(4), sensor_constraints=Monotone("increasing"),
        action_constraints=[Monotone("increasing"), FixedValue(0.0, 0.0)],
    ).fit(short_log)
    s, a = est.sensor_model, est.action_model
    assert a(np.array([0.0]))[0] == pytest.approx(0.0, abs=1e-7 * np.abs(a(np.array([-300.0, 300.0]))).max())
    assert np.diff(a(np.linspace(-300.0, 300.0, 64))).min() >= -1e-7 * np.ptp(a(np.linspace(-300.0, 300.0, 64)))
    grid = np.linspace(*s.basis.domain, 64)
    assert np.diff(s(grid)).min() >= -1e-7 * np.ptp(s(grid))
    for snapshot in est.history.snapshots:  # the snapshots are the constrained models too
        if snapshot.action_model is None:
            continue
        assert abs(snapshot.action_model(np.array([0.0]))[0]) < 1e-6 * max(1.0, abs(snapshot.action_model.intercept) + 1)


def test_kalman_projection_is_not_fed_back(short_log):
    # the readable engine for both (the kernel gives the same: test below)
    plain = KalmanASAMI(Polynomial(3), Polynomial(4), engine="python").fit(short_log)
    constrained = KalmanASAMI(Polynomial(3), Polynomial(4), action_constraints=FixedValue(0.0, 0.0),
                              engine="python").fit(short_log)
    assert constrained.filter_.x.tobytes() == plain.filter_.x.tobytes()  # the filter ran as without
    assert constrained.n_projections_ >= 1
    assert not np.array_equal(constrained.action_model.coefficients, plain.action_model.coefficients)
    assert np.array_equal(constrained.action_model.covariance, plain.action_model.covariance)


def test_estimator_constraints_are_parameters(short_log):
    est = ClassicASAMI(Polynomial(3), Polynomial(4), action_constraints=Monotone())
    assert est.get_params()["action_constraints"] == Monotone()
    assert "action_constraints=Monotone(direction='increasing', n_points=64)" in repr(est)
    est.set_params(action_constraints="increasing")  # stored as given, refused at the fit
    with pytest.raises(TypeError, match="linear"):
        est.fit(short_log)
    kf = KalmanASAMI(Polynomial(3), Polynomial(4), sensor_constraints=[1.0])
    with pytest.raises(TypeError, match="linear"):
        kf.fit(short_log)


def test_constrained_kalman_runs_on_the_kernel_and_agrees_with_the_readable_engine(short_log):
    """The projection only reads the posterior, so the kernel serves a constrained filter: the same
    constrained models and snapshots as the readable engine, to the kernels' tolerance (1e-6 of the
    scale, tests/test_kernels.py)."""
    make = lambda engine: KalmanASAMI(Polynomial(3), Polynomial(4), action_constraints=[Monotone(), FixedValue(0.0, 0.0)],
                                      sensor_constraints=Monotone(), engine=engine)  # noqa: E731
    readable, compiled = make("python").fit(short_log), make("compiled").fit(short_log)
    assert compiled._kernel and not readable._kernel and compiled.n_projections_ >= 1
    c = np.linspace(-300.0, 300.0, 9)
    scale = np.ptp(readable.action_model(c)) + np.abs(readable.action_model(c)).max()
    np.testing.assert_allclose(compiled.action_model(c), readable.action_model(c), rtol=0, atol=1e-6 * scale)
    last_r, last_c = readable.history.snapshots[-1], compiled.history.snapshots[-1]
    np.testing.assert_allclose(last_c.action_model(c), last_r.action_model(c), rtol=0, atol=1e-6 * scale)
    assert abs(last_c.action_model(np.array([0.0]))[0]) < 1e-6 * scale  # the snapshot is constrained too
