"""asami_prob.predict: free run and k-step prediction against independent hand integrations."""

import math
import warnings

import numpy as np
import pytest

from asami_prob import Events
from asami_prob.models import GaussianLinearModel, LinearModel, Polynomial
from asami_prob.prediction import Plant, predict, reading_noise_estimate

# S(o) = (o - 10) / 2 on readings 0..100; A(c) = 0.5 c on commands -2..2
SENSOR = LinearModel(Polynomial(1, domain=(0.0, 100.0)), 20.0, np.array([25.0]))
ACTION = LinearModel(Polynomial(1, domain=(-2.0, 2.0)), 0.0, np.array([1.0]))
TAU = 50.0
DRIFT = LinearModel(Polynomial(1, domain=(-50.0, 50.0)), 0.0, np.array([-50.0 / TAU]))  # D(w) = -w / tau


def _s(o):
    return (o - 10.0) / 2.0


def _s_inv(w):
    return 2.0 * w + 10.0


def _a(c):
    return 0.5 * c


def test_models_are_what_the_tests_say():
    o = np.array([0.0, 30.0, 100.0])
    assert np.allclose(SENSOR(o), _s(o)) and np.allclose(ACTION(np.array([-2.0, 1.0])), [-1.0, 0.5])
    assert np.allclose(DRIFT(np.array([10.0])), [-10.0 / TAU])


def _log(n: int = 200, seed: int = 0, noise: float = 0.0, w0: float = 10.0, drift: bool = False):
    """1 Hz readings, commands changed every 17 s; readings from the exact plant (hand-integrated)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    command = np.full(n, np.nan)
    command[::17] = rng.uniform(-2.0, 2.0, size=command[::17].size)
    w = np.empty(n)
    w[0], c = w0, command[0]
    for i in range(1, n):  # exact for a held command: linear, or exponential towards tau A(c)
        dt = t[i] - t[i - 1]
        if drift:
            eq = TAU * _a(c)
            w[i] = eq + (w[i - 1] - eq) * math.exp(-dt / TAU)
        else:
            w[i] = w[i - 1] + _a(c) * dt
        if not np.isnan(command[i]):
            c = command[i]
    obs = _s_inv(w) + noise * rng.standard_normal(n)
    return Events(t, command, obs), w


def test_free_run_matches_a_hand_integration():
    events, w = _log()
    p = predict(Plant(SENSOR, ACTION, None, (0.0, 100.0), (-2.0, 2.0)), events)
    assert p.start == 0.0 and p.initial_state == pytest.approx(w[0], abs=1e-9)
    assert np.allclose(p.state, w, atol=1e-9)
    assert np.allclose(p.reading, _s_inv(w), atol=1e-6)  # through the grid inverse of a linear S: exact
    assert p.finite and p.k is None and p.k_reading is None


def test_free_run_with_drift_matches_the_closed_form():
    events, w = _log(drift=True, w0=20.0)
    p = predict(Plant(SENSOR, ACTION, DRIFT, (0.0, 100.0), (-2.0, 2.0)), events)
    # Heun with 2 substeps of 0.5 s, tau = 50 s: local error ~ (0.5/50)^3 / 6 per substep, 400 substeps
    assert np.max(np.abs(p.state - w)) < 400 * (0.5 / TAU) ** 3 / 6 * np.max(np.abs(w)) * 10
    assert np.max(np.abs(p.state - w)) > 0  # a numerical integration, not the closed form itself


def test_initial_state_is_the_line_through_the_first_readings():
    events, w = _log(noise=0.5, seed=3)
    p = predict(Plant(SENSOR, ACTION, None, (0.0, 100.0), (-2.0, 2.0)), events, init_readings=5)
    x = events.t[:5]
    slope, intercept = np.polyfit(x, _s(events.observation[:5]), 1)
    assert p.initial_state == pytest.approx(intercept, abs=1e-9)
    assert p.initial_std > 0


def test_k_step_is_a_hand_built_kalman_filter_then_the_plant():
    events, w = _log(noise=1.0, seed=5)
    q, sigma = 0.01, 1.0
    k = 5.0
    p = predict(Plant(SENSOR, ACTION, None, (0.0, 100.0), (-2.0, 2.0)), events, k=k,
                reading_noise=sigma, process_noise=q)
    # the reference: a scalar Kalman filter on z = S(o), r = (S' sigma)^2, written out by hand
    t, obs, command = events.t, events.observation, events.command
    r = (0.5 * sigma) ** 2
    post, c = [], command[0]
    x, P = _s(obs[0]), r
    post.append(x)
    for i in range(1, t.size):
        dt = t[i] - t[i - 1]
        x, P = x + _a(c) * dt, P + q * dt  # c held over (t[i-1], t[i]]
        if not np.isnan(command[i]):
            c = command[i]
        gain = P / (P + r)
        x, P = x + gain * (_s(obs[i]) - x), (1 - gain) * P
        post.append(x)
    post = np.array(post)
    expected = np.full(t.size, np.nan)
    for j in range(t.size):
        i = np.flatnonzero(t <= t[j] - k)
        if i.size == 0:
            continue
        i = i[-1]
        wi, c_held = post[i], command[: i + 1][~np.isnan(command[: i + 1])][-1]
        for m in range(i + 1, j + 1):
            wi += _a(c_held) * (t[m] - t[m - 1])
            if not np.isnan(command[m]):
                c_held = command[m]
        expected[j] = _s_inv(wi)
    assert np.array_equal(np.isnan(p.k_reading), np.isnan(expected))
    assert np.allclose(p.k_reading, expected, atol=1e-6, equal_nan=True)
    assert p.process_noise == q and p.reading_noise == sigma


def test_k_step_on_exact_readings_is_exact_and_beats_the_free_run_after_a_bad_start():
    events, w = _log()
    shifted = Events(events.t, events.command, events.observation.copy())
    shifted.observation[:5] += 20.0  # a bad start: the free run carries the offset, the filter forgets it
    p = predict(Plant(SENSOR, ACTION, None, (0.0, 100.0), (-2.0, 2.0)), shifted, k=3.0)
    late = slice(50, None)
    err_k = np.abs(p.k_reading[late] - events.observation[late])
    err_free = np.abs(p.reading[late] - events.observation[late])
    assert err_k.max() < 1.0 < err_free.min()


def test_bands_hold_the_action_models_covariance():
    cov = np.diag([0.0, 0.01])  # std 0.1 on A's slope coefficient
    action = GaussianLinearModel(Polynomial(1, domain=(-2.0, 2.0)), 0.0, np.array([1.0]), covariance=cov)
    events, w = _log()
    p = predict(Plant(SENSOR, action, None, (0.0, 100.0), (-2.0, 2.0)), events)
    # W(t) = w0 + int (a + b z(C)) ds, z = C/2: var = 0.01 * (int C/2 ds)^2 (+ the initial state's, 0 here)
    held = np.maximum.accumulate(np.where(~np.isnan(events.command), np.arange(events.t.size), 0))
    z = events.command[held] / 2.0
    g = np.concatenate([[0.0], np.cumsum(z[:-1] * np.diff(events.t))])
    assert np.allclose(p.state_std, 0.1 * np.abs(g), atol=1e-6)
    sigma = p.reading_noise
    expected_half = np.sqrt((2 * 2 * p.state_std) ** 2 + (2 * sigma) ** 2)  # dS^-1/dW = 2
    assert np.allclose(p.reading_high - p.reading_low, 2 * expected_half, rtol=1e-6, atol=1e-6)


def test_reading_noise_estimate_recovers_white_noise():
    rng = np.random.default_rng(6000)
    n = 4000
    t = np.arange(n, dtype=float)
    command = np.full(n, np.nan)
    command[::100] = 1.0
    obs = 0.01 * t + 2.0 * rng.standard_normal(n)
    # MAD-based: the relative std of the estimate ~ 1.65 / sqrt(2 n) for normal data; 5 sigma
    assert reading_noise_estimate(t, obs, command) == pytest.approx(2.0, rel=5 * 1.65 / math.sqrt(2 * n))
    quantised = np.round(np.full(n, 5.0) / 0.32) * 0.32
    quantised[::7] += 0.32
    assert reading_noise_estimate(t, quantised, command) > 0


def test_a_fitted_estimator_and_its_saved_models_give_the_same_prediction(tmp_path):
    from asami_prob import load_models, save_models
    from asami_prob.estimators import KalmanASAMI
    from asami_prob.sims import Aibo

    log = Aibo().simulate(duration=40.0, seed=6001)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    save_models(tmp_path / "m.json", est, log=log)
    a = predict(est, log, k=1.0)
    b = predict(load_models(tmp_path / "m.json"), log, k=1.0)
    assert np.allclose(a.reading, b.reading, equal_nan=True) and np.allclose(a.k_reading, b.k_reading, equal_nan=True)
    assert a.finite
    # the models predict: k-step error below the reading spread
    late = ~np.isnan(a.k_reading)
    assert np.sqrt(np.mean((a.k_reading[late] - a.readings[late]) ** 2)) < np.std(a.readings)


def test_a_runaway_drift_is_counted_as_non_finite():
    runaway = LinearModel(Polynomial(1, domain=(-50.0, 50.0)), 0.0, np.array([50.0 * 5.0]))  # D(w) = 5 w
    events, _ = _log(n=400)
    p = predict(Plant(SENSOR, ACTION, runaway, (0.0, 100.0), (-2.0, 2.0)), events, k=50.0)
    assert not p.finite and p.n_nonfinite > 0


@pytest.mark.parametrize(
    "kwargs, match",
    [({"k": 0.0}, "k must be"), ({"k": -1.0}, "k must be"), ({"reading_noise": 0.0}, "reading_noise"),
     ({"process_noise": -1.0, "k": 1.0}, "process_noise"), ({"init_readings": 0}, "init_readings")],
)
def test_bad_arguments_raise_naming_them(kwargs, match):
    events, _ = _log(n=30)
    with pytest.raises(ValueError, match=match):
        predict(Plant(SENSOR, ACTION, None, (0.0, 100.0), (-2.0, 2.0)), events, **kwargs)


def test_bad_models_and_logs_raise():
    events, _ = _log(n=30)
    with pytest.raises(TypeError, match="models must be"):
        predict(object(), events)
    one = Events(np.array([0.0, 1.0]), np.array([1.0, np.nan]), np.array([np.nan, 3.0]))
    with pytest.raises(ValueError, match="at least 2"):
        predict(Plant(SENSOR, ACTION, None, (0.0, 100.0), (-2.0, 2.0)), one)
