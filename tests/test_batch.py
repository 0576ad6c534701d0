"""BatchASAMI: the MAP against the Kalman filter it is the batch form of, a case with a known answer,
constraints, the robust loss, decimation, and the estimator conventions."""

from __future__ import annotations

import numpy as np
import pytest

from asami_prob import Events
from asami_prob.estimators import BatchASAMI, KalmanASAMI, clone
from asami_prob.models import FixedValue, Monotone, Polynomial
from asami_prob.sims import Aibo, Temperature, Throttle

#: Batch against filter. Both compute the exact solution of one least-squares problem: the filter
#: recursively (filterpy, double precision), the batch with Clarabel stopped at its default relative
#: duality gap and feasibility of 1e-8. For this strongly convex QP the primal error is of that order
#: at most in whitened units; 1e-7 relative to each vector's size bounds it with room. (Measured on
#: the logs below: 3e-12 to 4e-11.)
AGREE = 1e-7
NOISE = {"measurement_noise": 0.05, "process_noise": 0.02}


def _kalman_twin(**kw):
    return KalmanASAMI(Polynomial(3), Polynomial(4), measurement="state", coefficient_noise=0.0, **NOISE, **kw)


def _close(a, b, tol=AGREE):
    a, b = np.atleast_1d(a), np.atleast_1d(b)
    return float(np.max(np.abs(a - b))) <= tol * max(1.0, float(np.max(np.abs(b))))


@pytest.mark.parametrize(
    "domain, duration",
    [(Aibo(), 30.0), (Temperature(), 300.0), (Throttle(), 30.0)],
    ids=["aibo", "temperature", "throttle"],
)
def test_batch_equals_the_kalman_filters_final_posterior(domain, duration):
    log = domain.simulate(duration, seed=7100)
    kf = _kalman_twin().fit(log)
    batch = BatchASAMI(Polynomial(3), Polynomial(4), **NOISE).fit(log)
    x, layout = kf.filter_.x[:, 0], kf._layout
    assert batch.references_ == kf.references_
    assert _close(batch.final_state_, x[0])
    assert _close(batch.sensor_model.coefficients, kf.sensor_model.coefficients)
    assert _close(batch.sensor_model.intercept, kf.sensor_model.intercept)
    assert _close(np.r_[batch.action_model.intercept, batch.action_model.coefficients], x[layout.ia])
    # and the posterior covariance of the coefficients: the filter's P against the inverse Hessian
    assert np.allclose(batch.action_model.covariance, kf.action_model.covariance, rtol=1e-6, atol=1e-12)
    assert np.allclose(batch.sensor_model.covariance, kf.sensor_model.covariance, rtol=1e-6, atol=1e-12)


def test_batch_with_exact_process_equals_the_filter_with_no_process_noise():
    log = Aibo().simulate(20.0, seed=7101)
    kf = KalmanASAMI(Polynomial(2), Polynomial(2), measurement="state", measurement_noise=0.05, process_noise=0.0).fit(log)
    batch = BatchASAMI(Polynomial(2), Polynomial(2), measurement_noise=0.05, process_noise=0.0).fit(log)
    x, layout = kf.filter_.x[:, 0], kf._layout
    assert _close(batch.final_state_, x[0], 1e-6)
    assert _close(np.r_[batch.action_model.intercept, batch.action_model.coefficients], x[layout.ia], 1e-6)


def _exact_log():
    """W(t) = 2 + int 0.5 C, readings o = 10 + 4 W exactly; commands held, readings every 0.1 s."""
    t = np.arange(0.0, 20.0, 0.1)
    command = np.full(t.size, np.nan)
    command[::25] = [1.0, -1.0, 0.5, -0.5, 1.0, 0.25, -1.0, 0.75]
    held = command.copy()
    for i in range(1, held.size):
        if np.isnan(held[i]):
            held[i] = held[i - 1]
    w = 2.0 + np.r_[0.0, np.cumsum(0.5 * held[:-1] * 0.1)]
    return Events(t, command, 10.0 + 4.0 * w)


def test_a_hand_made_case_with_a_known_answer():
    """Noise-free linear models: with a negligible prior the MAP is the truth in the pinned gauge,
    S(o) = (o - o_1) / (o_2 - o_1), A(c) = 0.5 c * 4 / (o_2 - o_1), W_k = S(o_k)."""
    events = _exact_log()
    o1, o2 = 14.0, 16.0
    batch = BatchASAMI(Polynomial(1), Polynomial(1), references=(o1, o2), prior_std=1e6,
                       measurement_noise=0.01, process_noise=0.0).fit(events)
    obs = np.array([12.0, 15.0, 18.0])
    assert np.allclose(batch.sensor_model(obs), (obs - o1) / (o2 - o1), atol=1e-6)
    c = np.array([-1.0, 0.0, 1.0])
    assert np.allclose(batch.action_model(c), 0.5 * c * 4.0 / (o2 - o1), atol=1e-6)
    assert np.allclose(batch.states_, (events.observation - o1) / (o2 - o1), atol=1e-6)
    assert np.allclose(batch.history.state_from_sensor, batch.history.state, atol=1e-6)


def test_the_constraints_hold_on_the_result():
    log = Aibo().simulate(30.0, seed=7102)
    batch = BatchASAMI(
        Polynomial(3), Polynomial(4), sensor_constraints=Monotone("increasing"),
        action_constraints=[Monotone("increasing"), FixedValue(0.0, 0.0)],
    ).fit(log)
    a, s = batch.action_model, batch.sensor_model
    scale = np.ptp(a(np.linspace(-300.0, 300.0, 64)))
    assert abs(a(np.array([0.0]))[0]) < 1e-7 * scale
    assert np.diff(a(np.linspace(-300.0, 300.0, 64))).min() >= -1e-7 * scale
    grid = np.linspace(*s.basis.domain, 64)
    assert np.diff(s(grid)).min() >= -1e-7 * np.ptp(s(grid))
    assert batch.sensor_model(np.array(batch.references_)) == pytest.approx([0.0, 1.0], abs=1e-9)  # the gauge


def test_huber_resists_outlying_readings():
    log = Aibo().simulate(40.0, seed=7103)
    events = log.events()
    rng = np.random.default_rng(7103)
    obs = events.observation.copy()
    idx = np.flatnonzero(~np.isnan(obs))
    bad = rng.choice(idx, size=idx.size // 20, replace=False)  # 5 % wrong detections
    obs[bad] = rng.uniform(15.0, 60.0, bad.size)
    dirty = Events(events.t, events.command, obs)
    fixed = {"references": (30.0, 45.0), **NOISE}
    clean = BatchASAMI(Polynomial(3), Polynomial(4), **fixed).fit(events)
    squared = BatchASAMI(Polynomial(3), Polynomial(4), **fixed).fit(dirty)
    huber = BatchASAMI(Polynomial(3), Polynomial(4), loss="huber", **fixed).fit(dirty)
    grid = np.linspace(20.0, 55.0, 50)
    err = lambda b: np.sqrt(np.mean((b.sensor_model(grid) - clean.sensor_model(grid)) ** 2))
    assert err(huber) < 0.5 * err(squared)


def test_decimation_shrinks_the_problem_and_stays_close():
    log = Aibo().simulate(40.0, seed=7104)
    full = BatchASAMI(Polynomial(3), Polynomial(4)).fit(log)
    half = BatchASAMI(Polynomial(3), Polynomial(4), decimate=4).fit(log)
    assert half.states_.size == -(-full.states_.size // 4)
    grid = np.linspace(20.0, 55.0, 50)
    assert np.max(np.abs(half.sensor_model(grid) - full.sensor_model(grid))) < 0.05  # units of D


def test_estimator_conventions():
    log = Aibo().simulate(20.0, seed=7105)
    est = BatchASAMI(Polynomial(3), Polynomial(4), loss="huber")
    params = est.get_params()
    assert list(params)[:2] == ["sensor", "action"] and params["loss"] == "huber"
    assert repr(BatchASAMI(**params)) == repr(est)
    with pytest.raises(ValueError, match="not been started"):
        est.sensor_model
    assert est.fit(log) is est
    assert clone(est).get_params() == params
    for name in ("states_", "final_state_", "references_", "measurement_noise_", "process_noise_", "solve_seconds_"):
        assert hasattr(est, name)
    with pytest.raises(NotImplementedError, match="fit"):
        est.on_observation(0.0, 30.0)
    for bad, message in [({"loss": "l1"}, "loss"), ({"decimate": 0}, "decimate"), ({"measurement_noise": -1.0}, "measurement_noise"),
                         ({"action_constraints": "up"}, "linear")]:
        est.set_params(**{**params, **bad})
        with pytest.raises((ValueError, TypeError), match=message):
            est.fit(log)


def test_default_noise_follows_the_kalman_estimators_starting_settings():
    from asami_prob.estimators.batch import batch_noise
    from asami_prob.estimators.gauge import secant_slope
    from asami_prob.estimators.noise import Q_RATIO, R_RATIO

    log = Aibo().simulate(30.0, seed=7106)
    batch = BatchASAMI(Polynomial(3), Polynomial(4)).fit(log)
    secant = abs(secant_slope(batch.references_, 1.0))
    sigma, r, q = batch_noise(log.events(), secant)
    assert batch.measurement_noise_ == pytest.approx(R_RATIO * sigma * secant)
    assert r == batch.measurement_noise_ and q == batch.process_noise_
    assert q == pytest.approx(Q_RATIO * sigma * secant / np.sqrt(0.05), rel=0.05)  # 20 Hz readings


# ---- integration: protocols, command line, plots ------------------------------------------------------
def test_batch_is_a_protocol_estimator_and_a_compare_row():
    from functools import partial

    from asami_prob.experiments.compare import default_estimators
    from asami_prob.experiments.protocol import Condition, build_estimator, run_protocol

    assert "batch" in dict(default_estimators())
    est = build_estimator("batch", partial(BatchASAMI, Polynomial(3), Polynomial(4)), a0="identity")
    runs = run_protocol(Aibo(), [("batch", lambda a0: BatchASAMI(Polynomial(3), Polynomial(4), a0=a0))],
                        [Condition("identity", "A0(c) = c", 30.0)], trials=1, seed=7107)
    (condition, results), = runs["batch"]
    assert isinstance(est, BatchASAMI) and results[0].evaluation.success
    assert results[0].curve_t.tolist() == [pytest.approx(30.0, abs=0.1)]  # the final model only: a line


def test_learning_curve_plot_draws_the_batch_as_a_horizontal_line():
    import matplotlib

    matplotlib.use("Agg")
    from asami_prob.plotting import plot_learning_curves

    ax = plot_learning_curves({"kalman": {"t": [10.0, 20.0, 30.0], "sensor_error": [90.0, 70.0, 60.0]},
                               "batch": {"t": [30.0], "sensor_error": [55.0]}})
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert set(lines) == {"kalman", "batch (whole log)"}
    assert list(lines["batch (whole log)"].get_ydata()) == [55.0, 55.0]
    import matplotlib.pyplot as plt

    plt.close(ax.figure)


def test_cli_fit_offers_the_batch_estimator(tmp_path, capsys):
    from asami_prob.cli import main

    path = tmp_path / "log.csv"
    Aibo().simulate(20.0, seed=7108).to_csv(path)
    assert main(["fit", str(path), "--estimator", "batch", "--out", str(tmp_path / "m.json")]) == 0
    assert "BatchASAMI(" in capsys.readouterr().out
    assert main(["fit", str(path), "--estimator", "batch", "--drift", "poly:1"]) == 2
