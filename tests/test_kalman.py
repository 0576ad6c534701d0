import math

import numpy as np
import pytest
from scipy.stats import chi2

from asami_prob import Log
from asami_prob.estimators import Estimator, KalmanASAMI, default_references
from asami_prob.evaluation import evaluate
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo


@pytest.fixture(scope="module")
def short_log():
    return Aibo().simulate(12.0, seed=31)


def domains(log):
    return (float(np.nanmin(log.observation)), float(np.nanmax(log.observation))), (
        float(np.nanmin(log.command)),
        float(np.nanmax(log.command)),
    )


def legendre(domain, degree):
    """The features of ``Polynomial(degree)`` on ``domain``, from numpy: P_1 .. P_degree of the scaled input."""
    low, high = domain
    return lambda x: np.polynomial.legendre.legvander((2.0 * np.asarray(x, float) - (low + high)) / (high - low),
                                                      degree)[:, 1:]


def pinned_by_hand(features, references, span):
    """The pinned sensor from numpy's SVD: s = s_p + N u with K s = [0, D] for all u, K = [[1, psi(o_1)], [1, psi(o_2)]].

    s_p is K's pseudo-inverse applied to [0, D] (the minimum-norm solution), N the right singular
    vectors of K beyond its rank (an orthonormal basis of its null space).
    """
    k = np.column_stack([np.ones(2), features(np.asarray(references, float))])
    return np.linalg.pinv(k) @ np.array([0.0, span]), np.linalg.svd(k)[2][2:].T


def linear_system(log, est):
    """The estimator's linear-Gaussian model, written out from scratch: F, Q per interval, H, z per observation.

    Returns the steps, n_u, n_a and the hand-made pin (s_p, N).
    """
    sensor_basis, action_basis = est.sensor_model.basis, est.action_model.basis
    sensor = legendre(sensor_basis.domain, sensor_basis.degree)
    action = legendre(action_basis.domain, action_basis.degree)
    offset, null = pinned_by_hand(sensor, est.references_, est.span)
    n_u, n_a = null.shape[1], action_basis.degree + 1
    steps = []  # (dt, integrand or None, observation or None)
    integrand, t_prev = None, None
    for t, c, o in zip(log.t, log.command, log.observation):
        dt = 0.0 if t_prev is None else t - t_prev
        t_prev = t
        steps.append((dt, integrand, None))
        if not np.isnan(c):
            integrand = np.r_[1.0, action(np.array([c]))[0]]
        if not np.isnan(o):
            psi = np.r_[1.0, sensor(np.array([o]))[0]]
            steps.append((0.0, None, (psi @ null, -(psi @ offset))))
    return steps, n_u, n_a, (offset, null)


def the_models(x, p, n_u, pin):
    """What every parametrisation of the gauge agrees on: W, s = s_p + N u, a and their covariances."""
    offset, null = pin
    t = np.zeros((x.size + offset.size - n_u, x.size))  # [W, u, a] -> [W, s, a]
    t[0, 0] = 1.0
    t[1 : 1 + offset.size, 1 : 1 + n_u] = null
    t[1 + offset.size :, 1 + n_u :] = np.eye(x.size - 1 - n_u)
    shift = np.r_[0.0, offset, np.zeros(x.size - 1 - n_u)]
    return t @ x + shift, t @ p @ t.T


def estimator_models(est):
    """The same from the estimator's public models (the sensor's and the action's coefficients and covariances)."""
    s, a = est.sensor_model, est.action_model
    return np.r_[est.history.state[-1], s.intercept, s.coefficients, a.intercept, a.coefficients], s.covariance, a.covariance


def numpy_kalman(steps, n_u, n_a, x0, p0, q, r):
    """A hand-written Kalman filter (standard form) for the same model."""
    dim = 1 + n_u + n_a
    x, p = x0.copy(), p0.copy()
    for dt, integrand, measurement in steps:
        if measurement is None:
            if dt == 0:
                continue
            f = np.eye(dim)
            if integrand is not None:
                f[0, 1 + n_u :] = dt * integrand
            qm = np.zeros((dim, dim))
            qm[0, 0] = q * q * dt
            x = f @ x
            p = f @ p @ f.T + qm
        else:
            h_u, z = measurement
            h = np.r_[-1.0, h_u, np.zeros(n_a)]
            s = h @ p @ h + r * r
            k = p @ h / s
            x = x + k * (z - h @ x)
            p = p - np.outer(k, h @ p)
            p = 0.5 * (p + p.T)
    return x, p


def batch_least_squares(steps, n_u, n_a, x0, p0, q, r):
    """The weighted least-squares problem the filter solves recursively, solved at once.

    Unknowns: W at every event, u, a. Rows: the prior, one process equation per
    interval, one pseudo-measurement per observation, each divided by its std.
    """
    n_w = 1 + sum(1 for dt, _, m in steps[1:] if m is None and dt > 0)
    n = n_w + n_u + n_a
    rows, rhs = [], []
    prior_std = np.sqrt(np.diag(p0))
    for j, col in enumerate([0] + list(range(n_w, n))):  # prior on W_0, u, a
        row = np.zeros(n)
        row[col] = 1.0 / prior_std[j]
        rows.append(row)
        rhs.append(x0[j] / prior_std[j])
    w = 0
    for dt, integrand, measurement in steps[1:]:
        if measurement is None:
            if dt == 0:
                continue
            row = np.zeros(n)
            row[w + 1], row[w] = 1.0, -1.0  # W_{k+1} - W_k - dt g . a = noise
            if integrand is not None:
                row[n_w + n_u :] = -dt * integrand
            sd = q * math.sqrt(dt)
            rows.append(row / sd)
            rhs.append(0.0)
            w += 1
        else:
            h_u, z = measurement
            row = np.zeros(n)
            row[w] = -1.0
            row[n_w : n_w + n_u] = h_u
            rows.append(row / r)
            rhs.append(z / r)
    solution, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    return solution[n_w:]


def test_is_an_estimator_and_fit_equals_streaming(short_log):
    fitted = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(short_log)
    # fit takes its default references from the whole log's robust reading range; streaming, give them
    live = KalmanASAMI(Polynomial(3), Polynomial(4), references=fitted.references_)
    live.reset(*domains(short_log))
    for t, c, o in zip(short_log.t, short_log.command, short_log.observation):
        if not np.isnan(c):
            live.on_command(t, c)
        if not np.isnan(o):
            live.on_observation(t, o)
    assert fitted.filter.x.tobytes() == live.filter.x.tobytes()
    assert isinstance(fitted, Estimator)


def hand_prior(n_u, n_a, prior_std):
    """The estimator's documented prior: zero mean (W, u about the pinned model, a), prior_std**2 I."""
    dim = 1 + n_u + n_a
    return np.zeros(dim), prior_std**2 * np.eye(dim)


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_agrees_with_a_hand_written_numpy_filter(short_log, engine):
    """Both engines against a plain numpy filter on a pin built by hand (numpy's SVD, not the library's)."""
    kwargs = dict(process_noise=0.01, measurement_noise=0.08, measurement="state", engine=engine)
    est = KalmanASAMI(Polynomial(3), Polynomial(4), **kwargs).fit(short_log)
    steps, n_u, n_a, pin = linear_system(short_log, est)
    x, p = numpy_kalman(steps, n_u, n_a, *hand_prior(n_u, n_a, est.prior_std), 0.01, 0.08)
    models, cov = the_models(x, p, n_u, pin)
    got, s_cov, a_cov = estimator_models(est)
    np.testing.assert_allclose(got, models, rtol=1e-9, atol=1e-11)
    n_s = pin[0].size
    np.testing.assert_allclose(s_cov, cov[1 : 1 + n_s, 1 : 1 + n_s], rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(a_cov, cov[1 + n_s :, 1 + n_s :], rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("prior_std", [10.0, 100.0])
def test_final_coefficients_equal_the_batch_least_squares_solution(short_log, prior_std):
    fixed = dict(prior_std=prior_std, measurement="state", measurement_noise=0.2, process_noise=0.01)
    est = KalmanASAMI(Polynomial(3), Polynomial(4), **fixed).fit(short_log)
    steps, n_u, n_a, pin = linear_system(short_log, est)
    batch = batch_least_squares(steps, n_u, n_a, *hand_prior(n_u, n_a, prior_std), est.process_noise,
                                est.measurement_noise)
    models = the_models(np.r_[0.0, batch], np.eye(1 + batch.size), n_u, pin)[0][1:]  # s and a
    filtered = estimator_models(est)[0][1:]
    assert np.max(np.abs(filtered - models)) / np.max(np.abs(models)) < 1e-8


def test_pinned_gauge_holds_the_references():
    log = Aibo().simulate(40.0, seed=32)
    est = KalmanASAMI(Polynomial(3), Polynomial(4), span=2.5).fit(log)
    o1, o2 = est.references_
    readings = log.observation[~np.isnan(log.observation)]
    assert est.references_ == default_references(tuple(np.quantile(readings, [0.01, 0.99])))
    np.testing.assert_allclose(est.sensor_model(np.array([o1, o2])), [0.0, 2.5], atol=1e-10)
    np.testing.assert_allclose(est.sensor_model.std(np.array([o1, o2])), [0.0, 0.0], atol=1e-7)
    custom = KalmanASAMI(Polynomial(3), Polynomial(4), references=(25.0, 45.0)).fit(log)
    np.testing.assert_allclose(custom.sensor_model(np.array([25.0, 45.0])), [0.0, 1.0], atol=1e-10)


def test_prior_only_gauge_collapses():
    """Guard: with the gauge left to the prior, both models shrink by orders of magnitude within 100 s."""
    aibo = Aibo()
    truth = aibo.ground_truth()
    log = aibo.simulate(100.0, seed=33)
    pinned = KalmanASAMI(Polynomial(3), Polynomial(4), gauge="pinned").fit(log)
    loose = KalmanASAMI(Polynomial(3), Polynomial(4), gauge="prior").fit(log)
    start = np.ptp(loose.history.snapshots[0].sensor_model(truth.observations))
    assert np.ptp(loose.sensor_model(truth.observations)) < 1e-3 * start
    assert np.ptp(loose.action_model(truth.commands)) < 1e-3 * np.ptp(pinned.action_model(truth.commands))
    assert np.ptp(pinned.sensor_model(truth.observations)) > 0.5 * start


def test_independent_of_a0_when_it_only_seeds_a_broad_prior():
    aibo = Aibo()
    truth = aibo.ground_truth()
    log = aibo.simulate(150.0, seed=34)
    errors = []
    for a0 in (None, "identity", "sign", "constant"):
        e = evaluate(*_models(KalmanASAMI(Polynomial(3), Polynomial(4), a0=a0).fit(log)), truth)
        errors.append((e.sensor_error, e.action_error))
    errors = np.array(errors)
    np.testing.assert_allclose(errors, errors[:1].repeat(4, axis=0), rtol=5e-3)


def _models(est):
    return est.sensor_model, est.action_model


def simulate_exact_model(seed, duration=200.0, q=0.002, r=0.04):
    """A domain the filter's model describes exactly: polynomial velocity, white noise, linear sensor.

    W follows dW = A(c) dt + q dB; the reading is o = 10 + 20 W + noise, so
    S(o) = (o - 10) / 20 and S(o) - W ~ N(0, r**2) in the state's units.
    """
    rng = np.random.default_rng(seed)
    true_a = lambda c: 0.2 * c + 0.05 * c**2 - 0.02 * c**3
    t, w, c, direction = 0.0, 0.5, 0.5, 1
    ts, cs, os_, ws = [0.0], [c], [10 + 20 * w + 20 * r * rng.standard_normal()], [w]
    next_command = 3.0
    while t < duration:
        dt = rng.uniform(0.04, 0.06)
        w += true_a(c) * dt + q * math.sqrt(dt) * rng.standard_normal()
        t += dt
        command = math.nan
        if t >= next_command or (direction > 0 and w > 1.6) or (direction < 0 and w < -0.6):
            if (direction > 0 and w > 1.6) or (direction < 0 and w < -0.6):
                direction = -direction
            c = command = direction * rng.uniform(0.2, 1.0)
            next_command = t + 3.0
        ts.append(t)
        cs.append(command)
        os_.append(10 + 20 * w + 20 * r * rng.standard_normal())
        ws.append(w)
    return Log(ts, cs, os_, ws)


@pytest.mark.parametrize(
    "settings",
    [dict(measurement="state", measurement_noise=0.04), dict(measurement="reading", reading_noise=0.8, measurement_noise=0.04)],
    ids=["state", "reading"],
)
def test_innovations_are_consistent_when_the_model_is_right(settings):
    """NIS ~ chi-square(1): its mean over n innovations lies within 4 sigma of 1, sigma = sqrt(2 / n).

    The references are the readings of W = 0 and W = 1, so the filter's units are the simulation's;
    the reading noise is 20 * 0.04 = 0.8 in reading units.
    """
    nis = []
    for seed in range(3):
        log = simulate_exact_model(seed)
        est = KalmanASAMI(Polynomial(1), Polynomial(3), process_noise=0.002, references=(10.0, 30.0), **settings)
        est.fit(log)
        if settings["measurement"] == "reading":
            assert est.history.reading_update[200:].mean() > 0.99
        nis.append(est.history.normalised_innovation_squared()[200:])  # after the prior has washed out
    nis = np.concatenate(nis)
    assert abs(nis.mean() - 1.0) < 4 * math.sqrt(2.0 / nis.size)
    # and the fraction outside the two-sided 95 % chi-square band is about 5 %
    low, high = chi2.ppf([0.025, 0.975], df=1)
    outside = np.mean((nis < low) | (nis > high))
    assert abs(outside - 0.05) < 4 * math.sqrt(0.05 * 0.95 / nis.size)


def test_posterior_band_covers_the_truth_when_the_model_is_right():
    """With the exact model, the action model's 2-sigma band covers the true curve on most of the domain."""
    log = simulate_exact_model(7, duration=300.0)
    est = KalmanASAMI(
        Polynomial(1), Polynomial(3), measurement_noise=0.04, process_noise=0.002, references=(10.0, 30.0), measurement="state"
    ).fit(log)
    c = np.linspace(-0.9, 0.9, 19)
    true = 0.2 * c + 0.05 * c**2 - 0.02 * c**3
    z = np.abs(est.action_model(c) - true) / est.action_model.std(c)
    assert np.mean(z < 2.0) > 0.8
    assert np.all(est.action_model.std(c) > 0)


def test_errors():
    log = Aibo().simulate(5.0, seed=1)
    for kwargs, message in [
        (dict(measurement_noise=0.0), "measurement_noise"),
        (dict(process_noise=-1.0), "process_noise"),
        (dict(prior_std=np.inf), "prior_std"),
        (dict(gauge="none"), "gauge"),
        (dict(references=(30.0, 30.0)), "differ"),
        (dict(span=0.0), "span"),
        (dict(measurement="raw"), "measurement"),
        (dict(reading_noise=0.0), "reading_noise"),
        (dict(gate=0.0), "gate"),
    ]:
        with pytest.raises(ValueError, match=message):
            KalmanASAMI(Polynomial(3), Polynomial(4), **kwargs).fit(log)
    with pytest.raises(ValueError, match="not been started"):
        KalmanASAMI(Polynomial(3), Polynomial(4)).sensor_model
    live = KalmanASAMI(Polynomial(3, (0.0, 60.0)), Polynomial(4, (-300.0, 300.0)))
    live.on_command(1.0, 10.0)
    with pytest.raises(ValueError, match="backwards"):
        live.on_observation(0.5, 20.0)


def test_reading_noise_estimate_from_triples():
    """A state moving at constant speed and noise of known std: the estimate finds the std."""
    from asami_prob.estimators.measurements import ReadingNoise

    rng = np.random.default_rng(0)
    est = ReadingNoise()
    t = np.cumsum(rng.uniform(0.04, 0.06, 4001))
    readings = 30.0 + 40.0 * t + 0.7 * rng.standard_normal(t.size)
    for ti, oi in zip(t[:10], readings[:10]):
        est.add(ti, oi)
    assert math.isnan(est.std())  # too few triples yet
    for ti, oi in zip(t[10:], readings[10:]):
        est.add(ti, oi)
    # the mean of e^2 / c over n (correlated) triples: relative std of the variance about sqrt(2 * 3 / n)
    assert abs(est.std() ** 2 / 0.49 - 1) < 4 * math.sqrt(6.0 / est.count)


def test_reading_measurement_switches_on_and_beats_the_pseudo_measurement_on_the_aibo():
    """On 5 Aibo trials (seeds 3000-3004) the reading measurement's mean sensor error is lower.

    Tuning seeds (benchmarks/tune_kalman.py, seed 1): 1.08 x floor against 1.48 x floor.
    """
    aibo = Aibo()
    truth = aibo.ground_truth()
    reading, state = [], []
    for seed in range(3000, 3005):
        log = aibo.simulate(150.0, seed)
        est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
        assert est.switch_time_ is not None and est.history.reading_update.mean() > 0.5
        reading.append(evaluate(est.sensor_model, est.action_model, truth).sensor_error)
        plain = KalmanASAMI(Polynomial(3), Polynomial(4), measurement="state").fit(log)
        state.append(evaluate(plain.sensor_model, plain.action_model, truth).sensor_error)
    assert np.mean(reading) < np.mean(state)


@pytest.mark.parametrize("engine", ["python", "compiled"])
@pytest.mark.parametrize("measurement", ["reading", "state"])
def test_the_joseph_update_keeps_the_covariance_symmetric_to_the_bit(engine, measurement):
    """The update is the Joseph form P - (K u^T + u K^T) + S K K^T (u = P h), in which entries (i, j) and
    (j, i) add the same numbers, and the prediction changes row and column 0 alike: P stays exactly
    symmetric over a whole run, and positive semi-definite. The short form P - K u^T does not stay
    symmetric (its (i, j) and (j, i) products round differently) and is refused here."""
    log = Aibo().simulate(60.0, seed=33)
    est = KalmanASAMI(Polynomial(3), Polynomial(4), measurement=measurement, engine=engine).fit(log)
    p = est.filter.P
    assert np.array_equal(p, p.T)
    assert np.linalg.eigvalsh(p)[0] > -1e-12 * np.abs(p).max()
    for snapshot in est.history.snapshots[1:]:
        cov = snapshot.action_model.covariance
        assert np.array_equal(cov, cov.T)
