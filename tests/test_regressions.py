import numpy as np
import pytest

from asami_prob.models import (
    RBF,
    DirectRegression,
    IntegratedRegression,
    LinearModel,
    Polynomial,
    integrated_features,
)


def test_integrated_features_closed_form():
    """C = 1 on [0, 2), -2 on [2, 3), 0.5 on [3, ...): integrals of 1, P1, P2 of c (domain [-2, 2])."""
    basis = Polynomial(2, domain=(-2.0, 2.0))
    t = np.array([0.0, 2.0, 3.0])
    command = np.array([1.0, -2.0, 0.5])
    t_eval = np.array([0.0, 1.0, 2.0, 2.5, 3.0, 5.0])
    z = command / 2.0  # scaled to [-1, 1]
    p1, p2 = z, (3 * z**2 - 1) / 2

    def closed(tau):
        held = np.clip(np.array([min(tau, 2.0), min(max(tau - 2.0, 0), 1.0), max(tau - 3.0, 0)]), 0, None)
        return np.array([held.sum(), held @ p1, held @ p2])

    expected = np.array([closed(tau) for tau in t_eval])
    np.testing.assert_allclose(integrated_features(basis, t, command, t_eval), expected, rtol=1e-14, atol=1e-14)


def test_integrated_features_forward_fill_and_errors():
    basis = Polynomial(1, domain=(-1.0, 1.0))
    a = integrated_features(basis, [0.0, 1.0, 2.0], [1.0, np.nan, -1.0], [3.0])
    np.testing.assert_allclose(a, [[3.0, 1.0]])  # 2 s at +1, 1 s at -1
    with pytest.raises(ValueError, match="first command"):
        integrated_features(basis, [0.0, 1.0], [np.nan, 1.0], [1.0])
    with pytest.raises(ValueError, match="precede"):
        integrated_features(basis, [1.0, 2.0], [1.0, 1.0], [0.5])


@pytest.mark.parametrize("basis", [Polynomial(3, (-300.0, 300.0)), RBF(6, (-300.0, 300.0))], ids=repr)
def test_incremental_integrals_equal_batch_integrals(basis):
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.0, 0.2, 400))
    command = np.where(rng.uniform(size=400) < 0.1, rng.uniform(-300, 300, 400), np.nan)
    command[0] = 50.0
    reg = IntegratedRegression(basis)
    rows, t_prev = [], t[0]
    for ti, ci in zip(t, command):
        if reg.holding_command:
            reg.advance(ti - t_prev)
        t_prev = ti
        if not np.isnan(ci):
            reg.set_command(ci)
        rows.append(reg.integrals.copy())
    np.testing.assert_allclose(rows, integrated_features(basis, t, command, t), rtol=1e-11, atol=1e-9)


@pytest.mark.parametrize("gamma", [1.0, 0.99])
def test_integrated_regression_recovers_a_representable_action_model(gamma):
    """Exact positions from A(c) = 3 - 0.01 c + 2e-5 c^2 (a quadratic) give back A and W(0)."""
    true = lambda c: 3.0 - 0.01 * c + 2e-5 * c**2
    rng = np.random.default_rng(0)
    reg = IntegratedRegression(Polynomial(2, domain=(-300.0, 300.0)), gamma)
    position = 1234.0
    for _ in range(30):
        c = rng.uniform(-300, 300)
        reg.set_command(c)
        for _ in range(20):
            dt = rng.uniform(0.03, 0.07)
            reg.advance(dt)
            position += true(c) * dt
            reg.update(position)
    grid = np.linspace(-300, 300, 13)
    np.testing.assert_allclose(reg.model()(grid), true(grid), rtol=1e-8)
    assert reg.initial_state() == pytest.approx(1234.0, rel=1e-9)


def test_direct_regression_recovers_a_representable_sensor_model():
    basis = Polynomial(3, domain=(10.0, 60.0))
    reg = DirectRegression(basis, gamma=0.999)
    true = lambda o: 5000 - 200 * o + 3 * o**2 - 0.02 * o**3
    for o in np.linspace(10, 60, 500):
        reg.update(o, true(o))
    np.testing.assert_allclose(reg.model()(np.array([12.0, 33.3, 59.0])), true(np.array([12.0, 33.3, 59.0])), rtol=1e-9)


def test_advance_without_command_raises():
    reg = IntegratedRegression(Polynomial(1, domain=(-1.0, 1.0)))
    with pytest.raises(ValueError, match="no command"):
        reg.advance(0.1)


def test_linear_model_shapes_and_validation():
    model = LinearModel(Polynomial(2, domain=(0.0, 1.0)), 1.0, [0.5, 0.25])
    assert model(np.zeros((2, 3))).shape == (2, 3)
    assert np.ndim(model(0.3)) == 0
    assert model.value_one(0.3) == pytest.approx(float(model(0.3)), rel=1e-14)
    with pytest.raises(ValueError, match="coefficients"):
        LinearModel(Polynomial(2, domain=(0.0, 1.0)), 1.0, [0.5])
    with pytest.raises(ValueError, match="no domain"):
        DirectRegression(Polynomial(2))
