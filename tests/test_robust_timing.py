"""The robust option's clock check (asami_prob.estimators.robust_timing): a reading clock that runs fast is
found from a first fit, and the log refitted on the commands' clock; clean logs and plain fits are left alone."""

import warnings

import numpy as np
import pytest

from asami_prob import Events, diagnose
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.estimators.robust_timing import CLOCK_RATE, clock_rate, on_commands_clock, significant
from asami_prob.evaluation import evaluate
from asami_prob.models import Polynomial
from asami_prob.screening import FitWarning
from asami_prob.sims import DOMAINS, Aibo
from asami_prob.sims.faults import FAULTS


@pytest.fixture(scope="module")
def aibo():
    """The Aibo's tuning seed 5002 (benchmarks/fault_suite.py's tuning range): clean, and its readings' clock 2 % fast."""
    domain = Aibo()
    clean = domain.simulate(domain.trial_duration, 5002)
    return domain, clean, FAULTS["reading clock 2 % fast"](clean, 0)


def _quiet_fit(estimator, log):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return estimator.fit(log)


def test_on_commands_clock_undoes_the_fault(aibo):
    _, clean, drifted = aibo
    back = on_commands_clock(drifted.events(), 0.02)
    c, b = clean.events(), back
    np.testing.assert_allclose(b.t[~np.isnan(b.observation)], c.t[~np.isnan(c.observation)], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(b.observation[~np.isnan(b.observation)], c.observation[~np.isnan(c.observation)])
    np.testing.assert_array_equal(b.t[~np.isnan(b.command)], c.t[~np.isnan(c.command)])
    np.testing.assert_array_equal(b.command[~np.isnan(b.command)], c.command[~np.isnan(c.command)])
    assert on_commands_clock(c, 0.0) is c


def test_clock_rate_finds_the_fast_clock_and_not_a_clean_one(aibo):
    _, clean, drifted = aibo
    fitted = _quiet_fit(KalmanASAMI(Polynomial(3), Polynomial(4)), clean)
    models = fitted.sensor_model, fitted.action_model
    rho, gain = clock_rate(*models, drifted.events())
    assert 0.015 <= rho <= 0.025 and gain < 0.9 and significant((rho, gain))
    assert not significant(clock_rate(*models, clean.events()))
    slow = FAULTS["reading clock 2 % fast"].function(clean, 0, rate=-0.02)
    assert -0.025 <= clock_rate(*models, slow.events())[0] <= -0.015
    one_level = Events(np.arange(100.0), np.r_[1.0, np.full(99, np.nan)], np.arange(100.0))
    assert clock_rate(*models, one_level) is None and not significant(None)


@pytest.mark.parametrize("make", [lambda: KalmanASAMI(Polynomial(3), Polynomial(4), robust=True),
                                  lambda: ClassicASAMI(Polynomial(3), Polynomial(4), robust=True)],
                         ids=["kalman", "classic"])
def test_a_robust_fit_corrects_a_fast_reading_clock(aibo, make):
    domain, clean, drifted = aibo
    truth = domain.ground_truth()
    with pytest.warns(FitWarning, match=r"the readings' clock runs \+1\.\d+ % against the commands'"):
        fitted = make().fit(drifted)
    assert 0.01 <= fitted.clock_rate_ <= 0.025
    assert evaluate(fitted.sensor_model, fitted.action_model, truth).success
    # without the check (the first fit alone) this seed fails: the check is what made it succeed
    first = _quiet_fit(make().set_params(robust=False), drifted)
    assert not evaluate(first.sensor_model, first.action_model, truth).success
    # diagnose reads the log on the clock the fit used (the history lines up with its readings), and says
    # that the fit corrected the clock
    d = diagnose(fitted, drifted)
    assert d.n_readings == drifted.n_observations
    assert "fitted on the readings' times corrected" in dict(d.warnings)["clock-drift"]
    assert "clock-drift" not in diagnose(_quiet_fit(make(), clean), clean).codes


@pytest.mark.parametrize("name", sorted(set(DOMAINS) - {"tank"}))
def test_a_clean_log_is_fitted_once_and_a_plain_fit_is_not_checked(name):
    domain = DOMAINS[name]()
    log = domain.simulate(domain.trial_duration, 5003)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FitWarning)
        robust = KalmanASAMI(Polynomial(3), Polynomial(4), robust=True).fit(log)
    assert robust.clock_rate_ == 0.0
    plain = _quiet_fit(KalmanASAMI(Polynomial(3), Polynomial(4)), FAULTS["reading clock 2 % fast"](log, 0))
    assert plain.clock_rate_ is None
    drift = _quiet_fit(KalmanASAMI(Polynomial(3), Polynomial(4), robust=True, drift=Polynomial(1)), log)
    assert drift.clock_rate_ is None  # the residual leaves int D(W) out: not checked with a drift model
