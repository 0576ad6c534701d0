"""Divergence detection and restart (both estimators), and the robust classic estimator."""

import math
import warnings

import numpy as np
import pytest

from asami_prob import Log

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.estimators import divergence as dv
from asami_prob.estimators.divergence import DivergenceDetector, DivergenceWarning, RunningVariance
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo
from asami_prob.sims.faults import gross_outliers


@pytest.fixture(scope="module")
def log():
    return Aibo().simulate(150.0, seed=3)


def test_detector_follows_its_recurrence():
    rng = np.random.default_rng(0)
    z = rng.chisquare(1, 500) * np.r_[np.ones(250), 6 * np.ones(250)]
    c, alpha, p, m = 2.0, 0.05, 20, 30
    d = DivergenceDetector(c, alpha, p, m)
    fired = [d.update(v) for v in z]
    # the recurrence, written out
    level, over, expected = z[0], 0, []
    for k, v in enumerate(z, 1):
        level = v if k == 1 else (1 - alpha) * level + alpha * v
        over = over + 1 if (k > m and level > c) else 0
        expected.append(over == p)
    assert fired == expected and sum(fired) == 1 and np.flatnonzero(fired)[0] > 250
    assert math.isclose(d.level, level, rel_tol=1e-12)
    d.reset()
    assert d.n == 0 and math.isnan(d.level) and not d.update(math.nan) and d.n == 0


@pytest.mark.parametrize("kwargs", [{"threshold": 0.0}, {"threshold": 1.0, "smoothing": 0.0}, {"threshold": 1.0, "patience": 0},
                                    {"threshold": 1.0, "warmup": -1}])
def test_detector_refuses_bad_settings(kwargs):
    with pytest.raises(ValueError):
        DivergenceDetector(**kwargs)


def test_running_variance_of_a_stationary_stream():
    # N(3, 2**2), weight 1/200: the estimate's relative sd is about sqrt(alpha) = 0.07; 4 sd band
    rng = np.random.default_rng(1)
    r = RunningVariance(1 / 200)
    for x in rng.normal(3.0, 2.0, 5000):
        r.update(x)
    assert abs(r.mean - 3.0) < 4 * 2.0 * math.sqrt(1 / 400)
    assert abs(r.variance / 4.0 - 1) < 4 * math.sqrt(1 / 200)


@pytest.mark.parametrize("cls", [ClassicASAMI, KalmanASAMI])
def test_detect_on_a_clean_run_changes_nothing_and_is_silent(cls, log):
    readable = {"engine": "python"} if "engine" in cls(Polynomial(3), Polynomial(4)).get_params() else {}
    plain = cls(Polynomial(3), Polynomial(4), **readable).fit(log)  # the divergence option runs the readable code
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        watched = cls(Polynomial(3), Polynomial(4), divergence="detect").fit(log)
    assert np.array_equal(plain.sensor_model.coefficients, watched.sensor_model.coefficients)
    assert np.array_equal(plain.action_model.coefficients, watched.action_model.coefficients)
    assert np.array_equal(plain.history.t, watched.history.t)
    assert watched.history.diverged.dtype == bool and not watched.history.diverged.any()
    assert np.isfinite(watched.history.divergence[-1]) and watched.restarts_ == []
    with pytest.raises(ValueError, match="divergence must be"):
        cls(Polynomial(3), Polynomial(4), divergence="yes").fit(log)


@pytest.mark.parametrize("cls, settings", [(ClassicASAMI, "CLASSIC_SETTINGS"), (KalmanASAMI, "KALMAN_SETTINGS")])
def test_a_forced_divergence_is_recorded_warned_and_restarts(cls, settings, log, monkeypatch):
    # a threshold far below the statistic's level: the detector fires after its warm-up and patience
    monkeypatch.setitem(getattr(dv, settings), "threshold", 1e-9)
    with pytest.warns(DivergenceWarning, match="divergence at t ="):
        detected = cls(Polynomial(3), Polynomial(4), divergence="detect").fit(log)
    assert detected.history.diverged.sum() == 1 and len(detected.restarts_) == 1
    with pytest.warns(DivergenceWarning, match="restarting"):
        restarted = cls(Polynomial(3), Polynomial(4), divergence="restart").fit(log)
    h = restarted.history
    assert len(h) == log.n_observations and np.all(np.diff(h.t) > 0)  # the history's time goes on
    assert h.diverged.sum() == len(restarted.restarts_) >= 1  # after each restart the detector starts again
    assert restarted.restarts_[0] == detected.restarts_[0]
    assert not np.allclose(restarted.sensor_model.coefficients, detected.sensor_model.coefficients)
    times = [s.t for s in h.snapshots]
    assert times == sorted(times) and len(times) == len(detected.history.snapshots)


def test_restart_runs_the_ramp_up_again(log, monkeypatch):
    # after a restart classic ASAMI integrates A_0 again: W_s is not used for t_start seconds
    monkeypatch.setitem(dv.CLASSIC_SETTINGS, "threshold", 1e-9)
    with pytest.warns(DivergenceWarning):
        est = ClassicASAMI(Polynomial(3), Polynomial(4), divergence="restart", t_start=20.0).fit(log)
    h, first = est.history, est.restarts_[0]
    after = (h.t > first) & (h.t <= first + est.t_start)
    assert after.any() and np.isnan(h.state_from_sensor[after]).all()
    assert np.isfinite(h.state_from_sensor[(h.t > first + est.t_start + 1)][:10]).all()


def test_restart_counts_the_ramp_up_in_readings_again(log, monkeypatch):
    # t_start stated in readings (the default): after a restart the count starts again, so the
    # START_READINGS readings after it have no W_s, and the next one has
    from asami_prob.estimators.classic import START_READINGS

    monkeypatch.setitem(dv.CLASSIC_SETTINGS, "threshold", 1e-9)
    with pytest.warns(DivergenceWarning):
        est = ClassicASAMI(Polynomial(3), Polynomial(4), divergence="restart").fit(log)
    h, first = est.history, est.restarts_[0]
    after = np.flatnonzero(h.t > first)
    assert np.isnan(h.state_from_sensor[after[:START_READINGS]]).all()
    assert np.isfinite(h.state_from_sensor[after[START_READINGS : START_READINGS + 10]]).all()


def test_robust_classic_refuses_mostly_outliers_and_leaves_a_clean_run_alone(log):
    faulty = gross_outliers(log, 5, fraction=0.05)
    est = ClassicASAMI(Polynomial(3), Polynomial(4), robust=True).fit(faulty)
    refused = est.history.rejected
    observed = np.flatnonzero(~np.isnan(faulty.observation))
    outlier = (faulty.observation != log.observation)[observed]
    # the reading gate works from the start, the disagreement gate after 3 t_start
    assert refused.sum() > 0
    assert (outlier & refused).sum() / refused.sum() > 0.5  # most refused readings are outliers
    assert (outlier & refused).sum() / outlier.sum() > 0.5  # most outliers refused
    clean = ClassicASAMI(Polynomial(3), Polynomial(4), robust=True).fit(log)
    plain = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log)
    # a clean run: few refused (3 running mean |r| is about 2.4 sigma for Gaussian residuals: ~1.6 %)
    assert clean.history.rejected.mean() < 0.03
    assert np.allclose(clean.sensor_model(np.array([20.0, 50.0])), plain.sensor_model(np.array([20.0, 50.0])), rtol=0.05)


def test_the_reading_gate_refuses_an_early_outlier_before_any_model_exists():
    """A wrong detection 5 s into the run, before W_s exists (t_start = 20 s): the disagreement gate
    cannot see it, the model-free reading gate refuses it, and the plain run learns from it."""
    from asami_prob import Log
    from asami_prob.estimators import ClassicASAMI
    from asami_prob.models import Polynomial
    from asami_prob.sims import Aibo

    clean = Aibo().simulate(60.0, 3151)
    readings = clean.observation.copy()
    rows = np.flatnonzero(~np.isnan(readings))
    i = int(rows[100])  # about 5 s in
    readings[i] += 15.0
    dirty = Log(t=clean.t, command=clean.command, observation=readings)
    robust = ClassicASAMI(Polynomial(3), Polynomial(4), robust=True).fit(dirty)
    assert robust.history.rejected[100] and robust.history.t[100] < 20.0
    assert robust.history.rejected.mean() < 0.03  # clean readings are kept (about 1.6 % refused, as above)


def test_robust_classic_never_refuses_two_readings_in_a_row(log):
    """The run limit is the estimator's, over both gates: before it was, each gate kept its own and
    they could refuse alternately (871 refused pairs over 60 fault-suite logs). The limit is one
    (the documented setting, ``divergence.MAX_RUN``, chosen on tuning seeds): the literal here, so
    that a change of the constant fails this test."""
    faulty = gross_outliers(log, 6, fraction=0.05)
    refused = ClassicASAMI(Polynomial(3), Polynomial(4), robust=True).fit(faulty).history.rejected
    assert refused.any()
    longest = run = 0
    for r in refused:
        run = run + 1 if r else 0
        longest = max(longest, run)
    assert longest == 1


def _burst(log, start: int, length: int, offset: float):
    """``length`` consecutive readings from the ``start``-th moved by ``offset``: a burst of gross outliers."""
    readings = log.observation.copy()
    rows = np.flatnonzero(~np.isnan(readings))[start : start + length]
    readings[rows] += offset
    return Log(t=log.t, command=log.command, observation=readings), rows


@pytest.mark.parametrize("start", [600, 1200, 2000])
def test_robust_classic_takes_the_second_of_two_outliers_in_a_row(start):
    """Two outliers in a row (15 mm off, 30, 60 or 100 s in): the first refused, the second taken,
    whatever it is, as the limit of one refusal in a row says."""
    dirty, _ = _burst(Aibo().simulate(150.0, 7), start, 2, 15.0)
    refused = ClassicASAMI(Polynomial(3), Polynomial(4), robust=True).fit(dirty).history.rejected
    assert refused[start] and not refused[start + 1]
