"""The contract every backend meets in every estimator and both regressions.

Backends: Polynomial, RBF, AutoPolynomial. Regressions: direct and integrated.
Estimators: classic, Kalman (both measurements), scalar-fused ASAMI and the particle filter.
"""

import math

import numpy as np
import pytest

from asami_prob import Log
from asami_prob.estimators import ClassicASAMI, KalmanASAMI, ParticleASAMI, ScalarFusedASAMI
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
    "particle": lambda s, a: ParticleASAMI(s, a, n_particles=50, seed=3),
}
#: (estimator, backend) pairs the estimator refuses by design: the particle filter's steps take fixed bases
#: (no degree selection), and it says so at reset (tests/test_particle.py).
REFUSED = {("particle", "auto")}


def skip_refused(estimator, backend):
    if (estimator, backend) in REFUSED:
        pytest.skip(f"{estimator} refuses the {backend} backend by design")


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
    skip_refused(estimator, backend)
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


# ---- every estimator x backend on every domain ------------------------------------------------

DOMAIN_NAMES = ("aibo", "temperature", "throttle")


@pytest.fixture(scope="module")
def domain_logs():
    from asami_prob.sims import get_domain

    logs = {}
    for name in DOMAIN_NAMES:
        domain = get_domain(name)
        logs[name] = (domain, domain.simulate(0.5 * domain.trial_duration, seed=77))
    return logs


@pytest.mark.parametrize("domain_name", DOMAIN_NAMES)
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_every_estimator_and_backend_on_every_domain(estimator, backend, domain_name, domain_logs):
    """Unchanged code on each domain: finite models over its measured range, deterministic, no truth read."""
    skip_refused(estimator, backend)
    domain, log = domain_logs[domain_name]
    make = lambda: ESTIMATORS[estimator](BACKENDS[backend](), BACKENDS[backend]())
    first, second = make().fit(log.events()), make().fit(log.events())
    truth = domain.ground_truth()
    assert np.all(np.isfinite(first.sensor_model(truth.observations)))
    assert np.all(np.isfinite(first.action_model(truth.commands)))
    assert first.sensor_model.coefficients.tobytes() == second.sensor_model.coefficients.tobytes()


# Bounds on recovery, per domain: the largest error over the 15 reported trials of `asami-prob domains`
# (seed 0: Kalman 58.6 mm / 22.7 mm/s on the Aibo, 0.365 °C / 0.032 °C/s on the temperature block,
# 0.113 m/s / 0.097 m/s^2 on the throttle; classic on the throttle 0.198 m/s / 0.133 m/s^2) with a
# margin of about 1.4x; checked here on seeds 300-301, which are not among those trials.
RECOVERY_BOUNDS = {
    ("kalman", "aibo"): (80.0, 32.0),
    ("kalman", "temperature"): (0.5, 0.045),
    ("kalman", "throttle"): (0.16, 0.14),
    ("classic", "throttle"): (0.28, 0.19),
}


@pytest.mark.parametrize("estimator, domain_name", list(RECOVERY_BOUNDS))
def test_estimators_recover_each_domains_models(estimator, domain_name):
    from asami_prob.evaluation import evaluate
    from asami_prob.sims import get_domain

    domain = get_domain(domain_name)
    sensor_bound, action_bound = RECOVERY_BOUNDS[estimator, domain_name]
    for seed in (300, 301):
        log = domain.simulate(domain.trial_duration, seed)
        est = ESTIMATORS[estimator](Polynomial(3), Polynomial(4)).fit(log)
        e = evaluate(est.sensor_model, est.action_model, domain.ground_truth())
        assert e.success and e.sensor_error <= sensor_bound and e.action_error <= action_bound, (seed, e)
