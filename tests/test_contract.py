"""The contract every backend meets in every estimator and both regressions.

Backends: Polynomial, RBF, AutoPolynomial. Regressions: direct and integrated.
Estimators: classic, Kalman (both measurements) and scalar-fused ASAMI.
"""

import math

import numpy as np
import pytest

from asami_prob import Log
from asami_prob.estimators import ClassicASAMI, KalmanASAMI, ScalarFusedASAMI
from asami_prob.evaluation import action_error, sensor_error
from asami_prob.models import RBF, AutoPolynomial, DirectRegression, IntegratedRegression, Polynomial
from asami_prob.sims import Aibo, GroundTruth

BACKENDS = {
    "polynomial": lambda domain=None: Polynomial(3, domain=domain),
    "rbf": lambda domain=None: RBF(5, domain=domain),
    "auto": lambda domain=None: AutoPolynomial(max_degree=5, min_points=50, domain=domain),
}
ESTIMATORS = {
    "classic": ClassicASAMI,
    "kalman": KalmanASAMI,
    "kalman-state": lambda s, a: KalmanASAMI(s, a, measurement="state"),
    "scalar-fused": ScalarFusedASAMI,
}


def representable(basis, rng):
    """A function the basis represents exactly: a constant plus a random combination of its functions."""
    coef = rng.normal(size=basis.n_features)
    if isinstance(basis, AutoPolynomial):
        coef[3:] = 0.0  # a cubic, below the largest degree: selection must find it
    return lambda x: 0.7 + basis.features(np.atleast_1d(x)) @ coef


@pytest.mark.parametrize("name", BACKENDS)
def test_direct_regression_recovers_a_representable_function(name):
    rng = np.random.default_rng(1)
    basis = BACKENDS[name]((0.0, 10.0))
    f = representable(basis, rng)
    reg = DirectRegression(basis, gamma=1.0)
    for x in rng.uniform(0.0, 10.0, 600):
        reg.update(x, float(f(x)[0]))
    grid = np.linspace(0.5, 9.5, 17)
    np.testing.assert_allclose(reg.model()(grid), f(grid), rtol=1e-7, atol=1e-7)
    if name == "auto":
        assert reg.model().basis.degree == 3


@pytest.mark.parametrize("name", BACKENDS)
def test_integrated_regression_recovers_a_representable_action_model(name):
    rng = np.random.default_rng(2)
    basis = BACKENDS[name]((-1.0, 1.0))
    a = representable(basis, rng)
    reg = IntegratedRegression(basis, gamma=1.0)
    position = 3.0
    for _ in range(120):
        c = rng.uniform(-1, 1)
        reg.set_command(c)
        for _ in range(25):
            dt = rng.uniform(0.03, 0.07)
            reg.advance(dt)
            position += float(a(c)[0]) * dt
            reg.update(position)
    grid = np.linspace(-0.95, 0.95, 11)
    np.testing.assert_allclose(reg.model()(grid), a(grid), rtol=1e-6, atol=1e-6)
    assert reg.initial_state() == pytest.approx(3.0, rel=1e-7)


@pytest.fixture(scope="module")
def aibo_log():
    return Aibo().simulate(60.0, seed=77)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_every_backend_in_every_estimator(estimator, backend, aibo_log):
    make = lambda: ESTIMATORS[estimator](BACKENDS[backend](), BACKENDS[backend]())
    first, second = make().fit(aibo_log), make().fit(aibo_log)
    # shapes: arrays in, arrays out of the same shape; a scalar gives a 0-d array
    for model, x in ((first.sensor_model, np.array([[20.0, 30.0], [40.0, 50.0]])), (first.action_model, np.array([-200.0, 0.0, 200.0]))):
        assert model(x).shape == x.shape
        assert np.ndim(model(float(x.flat[0]))) == 0
        assert np.all(np.isfinite(model(x)))
    # determinism: the same events give the same models, bit for bit
    for name in ("sensor_model", "action_model"):
        a, b = getattr(first, name), getattr(second, name)
        assert a.intercept == b.intercept and a.coefficients.tobytes() == b.coefficients.tobytes()
    # the models carry information: both vary over the measured range and share a sign convention
    truth = Aibo().ground_truth()
    _, _, b = sensor_error(first.sensor_model, truth)
    _, k = action_error(first.action_model, truth)
    assert math.isfinite(b) and math.isfinite(k) and k * b > 0


def exact_domain_log(seed, duration=120.0):
    """Noise-free log of a domain every backend can describe well: linear sensor, smooth velocity."""
    rng = np.random.default_rng(seed)
    t, w, c, direction, next_command = 0.0, 1000.0, 100.0, 1, 3.0
    ts, cs, os_ = [0.0], [c], [10.0 + w / 50.0]
    while t < duration:
        dt = rng.uniform(0.04, 0.06)
        w += (0.8 * c + 2e-4 * c * c) * dt
        t += dt
        command = math.nan
        turn = (direction > 0 and w > 3000) or (direction < 0 and w < 1000)
        if t >= next_command or turn:
            direction = -direction if turn else direction
            c = command = direction * rng.uniform(50.0, 300.0)
            next_command = t + 3.0
        ts.append(t)
        cs.append(command)
        os_.append(10.0 + w / 50.0)
    return Log(ts, cs, os_)


EXACT_STATES = np.linspace(1100.0, 2900.0, 10)
EXACT_COMMANDS = np.linspace(-300.0, 300.0, 13)
EXACT_TRUTH = GroundTruth(
    EXACT_COMMANDS, 0.8 * EXACT_COMMANDS + 2e-4 * EXACT_COMMANDS**2, EXACT_STATES, 10.0 + EXACT_STATES / 50.0
)


def exact_kalman(backend):
    return KalmanASAMI(
        BACKENDS[backend](), BACKENDS[backend](), measurement="state", process_noise=1e-6, measurement_noise=1e-4
    ).fit(exact_domain_log(5))


def test_kalman_recovers_an_exactly_representable_domain():
    """Noise-free readings, velocity quadratic in the command, sensor linear: errors vanish up to the gauge."""
    est = exact_kalman("polynomial")
    assert sensor_error(est.sensor_model, EXACT_TRUTH)[0] < 1e-3 * np.ptp(EXACT_STATES)
    assert action_error(est.action_model, EXACT_TRUTH)[0] < 1e-3 * np.ptp(EXACT_TRUTH.velocities)


def test_kalman_with_degree_selection_finds_the_action_degree():
    """AutoPolynomial grows the state from degree 1: the quadratic velocity is found (degree 2).

    Not exact: each new coefficient starts from the broad prior, so what earlier data said about it
    is lost, and the sensor, raised while the action model was still linear, keeps its extra
    degrees (the noise test never lowers one); errors stay under 1 % of the ranges.
    """
    est = exact_kalman("auto")
    assert est.action_model.basis.degree == 2
    assert sensor_error(est.sensor_model, EXACT_TRUTH)[0] < 1e-2 * np.ptp(EXACT_STATES)
    assert action_error(est.action_model, EXACT_TRUTH)[0] < 1e-2 * np.ptp(EXACT_TRUTH.velocities)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Polynomial(0), "at least 1"),
        (lambda: RBF(3, width=0.0), "positive"),
        (lambda: RBF(3, domain=(2.0, 2.0)), "empty"),
        (lambda: AutoPolynomial(max_degree=0), "at least"),
        (lambda: AutoPolynomial(max_degree=3, start_degree=4), "at least start_degree"),
        (lambda: AutoPolynomial(criterion="cv"), "criterion"),
        (lambda: AutoPolynomial(threshold=1.0), "threshold"),
        (lambda: AutoPolynomial(domain=(1.0, 0.0)), "empty"),
        (lambda: AutoPolynomial(max_degree=2.5), "integer"),
    ],
)
def test_bad_backend_arguments_raise_clearly(make, message):
    with pytest.raises((ValueError, TypeError), match=message):
        make()
