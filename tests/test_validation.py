"""validate, the baselines and split_log: scores against hand formulas, warnings on models known bad."""

import math
import warnings

import numpy as np
import pytest

from asami_prob import Events
from asami_prob.baselines import ARX, FOPDT, Persistence
from asami_prob.estimators import KalmanASAMI
from asami_prob.models import LinearModel, Polynomial
from asami_prob.prediction import Plant
from asami_prob.sims import Aibo
from asami_prob.validation import score, split_log, validate


def test_score_is_the_system_identification_fit():
    rng = np.random.default_rng(6010)
    y, yhat = rng.normal(size=50), rng.normal(size=50)
    rmse, nrmse, fit = score(y, yhat)
    assert rmse == pytest.approx(math.sqrt(np.mean((y - yhat) ** 2)))
    assert nrmse == pytest.approx(rmse / np.std(y))
    assert fit == pytest.approx(100 * (1 - np.linalg.norm(y - yhat) / np.linalg.norm(y - y.mean())))
    assert score(y, y)[2] == 100.0 and score(y, np.full(50, y.mean()))[2] == pytest.approx(0.0, abs=1e-9)
    assert score(y, np.r_[yhat[:-1], np.inf]) == (math.inf, math.inf, -math.inf)


def test_fopdt_recovers_a_first_order_plant_with_dead_time():
    t = np.arange(600.0)
    command = np.full(600, np.nan)
    command[::60] = np.tile([1.0, -0.5, 0.3, 0.0, 0.8], 2)
    a, b, theta = 0.05, 0.2, 4.0
    y = np.empty(600)
    y[0] = 0.0
    held = np.maximum.accumulate(np.where(~np.isnan(command), np.arange(600), 0))
    u = command[held]
    for i in range(1, 600):  # exact for an input held over each second (the delay a whole number of seconds)
        ui = u[max(i - 1 - int(theta), 0)]
        y[i] = y[i - 1] * math.exp(-a) + b * ui * (1 - math.exp(-a)) / a
    m = FOPDT(max_dead_time=8.0, n_dead_times=9).fit(Events(t, command, y))
    assert m.theta_ == pytest.approx(theta, abs=1.0) and m.a_ == pytest.approx(a, rel=0.05)
    assert m.b_ / m.a_ == pytest.approx(b / a, rel=0.05)


def test_arx_k_step_is_exact_on_its_own_process():
    rng = np.random.default_rng(6011)
    n = 300
    u = rng.uniform(-1, 1, n)
    y = np.zeros(n)
    for i in range(2, n):
        y[i] = 1.2 * y[i - 1] - 0.4 * y[i - 2] + 0.5 * u[i - 1] + 0.1
    ev = Events(np.arange(float(n)), u, y)
    m = ARX(na=2, nb=1, delay=1).fit(ev)
    free, ahead = m.predict(ev, k=5.0)
    assert np.allclose(ahead[~np.isnan(ahead)], y[~np.isnan(ahead)], atol=1e-8)
    assert np.allclose(free, y, atol=1e-6)
    f, a = Persistence().predict(ev, k=5.0)
    assert np.all(f == y[0]) and np.array_equal(a[5:], y[:-5])


def test_split_log_cuts_in_time_and_carries_the_held_command():
    log = Aibo().simulate(duration=30.0, seed=6012)
    train, test = split_log(log, 0.3)
    assert train.t[-1] < test.t[0] and len(train) + len(test) == len(log)
    assert test.t[0] >= log.t[0] + 0.7 * log.duration - 1e-9
    assert not np.isnan(test.command[0])
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(ValueError, match="holdout"):
            split_log(log, bad)


@pytest.fixture(scope="module")
def aibo_fit():
    log = Aibo().simulate(duration=90.0, seed=6013)
    train, test = split_log(log, 0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(train)
    return est, train, test


def test_a_good_fit_beats_persistence_and_says_no_warnings(aibo_fit):
    est, train, test = aibo_fit
    v = validate(est, test, train=train)
    m, p = v.score_of("models"), v.score_of("persistence")
    assert m.k_rmse < p.k_rmse and m.free_rmse < p.free_rmse
    assert "no-skill" not in v.codes and "training log" in v.baselines_fitted_on
    text = str(v)
    assert "fit %" in text and "persistence" in text and "FOPDT" in text and "ARX" in text
    assert v.to_dict()["scores"][0]["name"] == "models"


def test_a_broken_model_has_no_skill(aibo_fit):
    est, train, test = aibo_fit
    a = est.action_model
    reversed_action = LinearModel(a.basis, -a.intercept, -np.asarray(a.coefficients))  # the plant run backwards
    s = est.sensor_model
    plant = Plant(s, reversed_action, None, tuple(s.basis.domain), tuple(a.basis.domain))
    v = validate(plant, test, train=train)
    assert "no-skill" in v.codes
    assert "Next:" in dict(v.warnings)["no-skill"]


def test_a_runaway_plant_is_a_non_finite_prediction(aibo_fit):
    est, train, test = aibo_fit
    s, a = est.sensor_model, est.action_model
    runaway = LinearModel(Polynomial(1, domain=(-1.0, 1.0)), 0.0, np.array([50.0]))  # D(w) = 50 w
    plant = Plant(s, a, runaway, tuple(s.basis.domain), tuple(a.basis.domain))
    v = validate(plant, test, train=train, time_unit=None)
    assert "non-finite-prediction" in v.codes and "time units ahead" in str(v)
