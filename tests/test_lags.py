"""First-order lags as states of the Kalman filter (issue 22): the option, the exact transition, the
engines, each structure recovering its simulated truth, and the structures of ``choose_structure``.

Seeds: 301-304 here (the benchmark reports on 100-104; the prior's default was chosen on 1-3); the
crash regression on tuning machine 5020 (tuning seeds 5000-5999, where the crash was found).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.linalg import expm

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.estimators.kernels import kalman as steps
from asami_prob.estimators.options import Lag
from asami_prob.models import AutoPolynomial, Polynomial
from asami_prob.sims import RandomMachine, Temperature, Throttle
from asami_prob.structure import Structure, choose_structure, parse_structure, structure_of

SEEDS = (301, 302, 303, 304)


def _kalman(**kwargs):
    return KalmanASAMI(Polynomial(3), Polynomial(4), **kwargs)


# ---- the option --------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, error, match", [
    ({"actuation": -1.0}, ValueError, "actuation"),
    ({"sensing": "learned"}, ValueError, "sensing"),
    ({"actuation": math.inf}, ValueError, "actuation"),
    ({"sensing": True}, TypeError, "sensing"),
    ({"prior_tau": 0.0}, ValueError, "prior_tau"),
    ({"prior_log_std": -1.0}, ValueError, "prior_log_std"),
])
def test_a_bad_lag_is_refused_naming_the_field(kwargs, error, match):
    with pytest.raises(error, match=match):
        Lag(**kwargs)


def test_lag_with_what_the_steps_do_not_cover_is_refused():
    log = Throttle().simulate(10.0, 1)
    with pytest.raises(ValueError, match="drift"):
        _kalman(drift=Polynomial(1), lag=Lag(actuation="learn")).fit(log)
    with pytest.raises(ValueError, match="degree selection"):
        KalmanASAMI(AutoPolynomial(4), Polynomial(4), lag=Lag(sensing=0.2)).fit(log)
    with pytest.raises(TypeError, match="lag must be a Lag"):
        _kalman(lag=0.25).fit(log)


# ---- the exact transition ----------------------------------------------------------------------
@pytest.mark.parametrize("ta, ts, dt", [
    (0.25, 0.1, 0.05), (0.3, 0.3, 0.05), (0.3, 0.3 * (1 + 1e-9), 0.05), (8.0, 0.5, 1.0), (0.01, 5.0, 1.0),
    (0.5, 0.2, 40.0), (0.0, 0.5, 0.3), (0.5, 0.0, 0.3), (2.0, 3.0, 0.001),
])
def test_the_transition_is_the_matrix_exponential_of_the_lagged_plant(ta, ts, dt):
    """Against scipy's expm of z' = M z, z = [W, r, L, A] (A held): the discretisation is exact."""
    m = np.zeros((4, 4))
    if ta > 0:
        m[0, 1], m[1, 1], m[1, 3] = 1.0, -1.0 / ta, 1.0 / ta  # W' = r, r' = (A - r) / tau_a
    else:
        m[0, 3] = 1.0  # W' = A
    if ts > 0:
        m[2, 0], m[2, 2] = 1.0 / ts, -1.0 / ts  # L' = (W - L) / tau_s
    e = expm(m * dt)
    c = np.zeros(8)
    steps._lag_coefficients.py_func(dt, ta, ts, c)
    np.testing.assert_allclose([e[0, 0], e[0, 1], e[0, 3]], [1.0, c[0], c[1]], rtol=1e-9, atol=1e-12)
    if ta > 0:
        np.testing.assert_allclose([e[1, 1], e[1, 3]], [c[2], c[3]], rtol=1e-9, atol=1e-12)
    if ts > 0:
        np.testing.assert_allclose([e[2, 0], e[2, 2], e[2, 1], e[2, 3]], [c[4], c[5], c[6], c[7]], rtol=1e-8,
                                   atol=1e-12)


# ---- lag off: the default path; the engines ----------------------------------------------------
def test_without_a_lag_the_fit_is_the_lag_free_fit_bit_for_bit():
    log = Throttle().simulate(30.0, 5)
    default = _kalman().fit(log)
    for other in (_kalman(lag=None).fit(log), _kalman(lag=Lag()).fit(log)):
        assert other.filter_.x.tobytes() == default.filter_.x.tobytes()
        assert other.filter_.P.tobytes() == default.filter_.P.tobytes()
        assert other.history.buffer.tobytes() == default.history.buffer.tobytes()
        assert other.time_constants_ == {} and other.lag_ is None


@pytest.mark.parametrize("lag", [Lag(actuation="learn"), Lag(sensing="learn"), Lag(actuation="learn", sensing=0.1),
                                 Lag(actuation=0.25, sensing="learn")], ids=repr)
def test_the_two_engines_are_one_computation_with_lags(lag):
    log = Throttle(sensor_lag=0.1).simulate(20.0, 7)
    readable, compiled = _kalman(lag=lag, engine="python").fit(log), _kalman(lag=lag, engine="compiled").fit(log)
    assert not readable._kernel and compiled._kernel
    assert readable.filter_.x.tobytes() == compiled.filter_.x.tobytes()
    assert readable.filter_.P.tobytes() == compiled.filter_.P.tobytes()
    assert readable.history.buffer.tobytes() == compiled.history.buffer.tobytes()
    assert readable.time_constants_ == compiled.time_constants_


def test_streaming_is_fit_with_lags():
    log = Throttle().simulate(15.0, 8)
    lag = Lag(actuation="learn", prior_tau=0.1)
    fitted = _kalman(lag=lag).fit(log)
    stream = _kalman(lag=lag, references=fitted.references_)
    stream.reset(fitted.sensor_model.basis.domain, fitted.action_model.basis.domain)
    for t, c, o in zip(log.t, log.command, log.observation):
        if not math.isnan(c):
            stream.on_command(t, c)
        if not math.isnan(o):
            stream.on_observation(t, o)
    assert stream.filter_.x.tobytes() == fitted.filter_.x.tobytes()


# ---- each structure recovers its own truth -----------------------------------------------------
# Tolerances: measured on SEEDS with this code (relative errors of the learned tau, posterior sd in brackets):
# throttle actuation +38.1 (6.7), +2.9, -1.8, -3.7 %; throttle sensing +8.6, +2.1, +9.8, -2.7 % (sd ~6 %);
# temperature sensing -5.5, -1.7, +7.6 % (sd ~11 %) and one run away (seed 302: tau -> 3e7 s). Each bound is
# about 1.5 x the largest error of the runs counted; a run off by 5.7 sds (throttle, seed 301) and the runaway
# are the ones allowed to miss, so the posterior sd is not the tolerance.
@pytest.mark.parametrize("name, domain, kind, truth, tolerance, needed", [
    ("throttle actuation", Throttle(), "actuation", 0.25, 0.06, 3),
    ("throttle sensing", Throttle(lag=0.0, sensor_lag=0.25), "sensing", 0.25, 0.15, 4),
    ("temperature sensing", Temperature(lag=0.0, sensor_lag=8.0), "sensing", 8.0, 0.12, 3),
])
def test_a_learned_lag_recovers_the_simulated_time_constant(name, domain, kind, truth, tolerance, needed):
    errors = []
    for seed in SEEDS:
        est = _kalman(lag=Lag(**{kind: "learn"})).fit(domain.simulate(domain.trial_duration, seed))
        tau, sd = est.time_constants_[kind]
        assert sd > 0 and est.lag_.learned == () and getattr(est.lag_, kind) == tau
        errors.append(abs(tau / truth - 1.0))
    assert sum(e <= tolerance for e in errors) >= needed, (name, errors)


def test_a_fixed_lag_is_reported_with_no_spread():
    est = _kalman(lag=Lag(actuation=0.25)).fit(Throttle().simulate(10.0, 9))
    assert est.time_constants_ == {"actuation": (0.25, 0.0)}


# ---- the range of a learned tau (the crashes on random machines) -------------------------------
def test_a_learned_log_tau_is_projected_onto_the_range_the_log_can_tell():
    """_bound_log_taus: [log(0.1 mean reading interval), log(10 elapsed)]; inside it, and before it is known, no change."""
    x = np.zeros(3)
    st = steps.new_state(x, np.eye(3), np.zeros(4), np.array([0.0, 1.0, -1.0, 1.0]), np.zeros(2), np.zeros((2, 1)),
                         1.0, 1.0, False, False, lag_slots=(0, 1, None, 2, None),
                         **{name: None for name in steps.SETTINGS})
    bound = getattr(steps._bound_log_taus, "py_func", steps._bound_log_taus)
    x[2] = -50.0
    bound(st, x, 0.0)  # no readings yet, no time elapsed: no bound known
    assert x[2] == -50.0
    st[steps.N_READINGS], st[steps.FIRST_T], st[steps.LAST_T] = 11.0, 0.0, 5.0  # mean interval 0.5 s
    bound(st, x, 5.0)
    assert x[2] == math.log(0.05)
    x[2] = 50.0
    bound(st, x, 5.0)
    assert x[2] == math.log(50.0)
    x[2] = 1.0
    bound(st, x, 5.0)
    assert x[2] == 1.0


def _crashing_log():
    """Tuning machine 5020's first 20 s: quantised readings (the self-tuned noise collapses, P loses
    PSD); without the range every learned lag overflowed (exp of log tau) before 7 s."""
    machine = RandomMachine(5020)
    return machine.simulate(20.0, seed=[5020, 1])


@pytest.mark.parametrize("lag", [Lag(actuation="learn"), Lag(sensing="learn"), Lag(actuation="learn", sensing="learn")],
                         ids=repr)
def test_a_learned_lag_does_not_overflow_on_the_machine_it_crashed_on(lag):
    log = _crashing_log()
    est = _kalman(lag=lag).fit(log)
    t = log.t[np.isfinite(log.observation)]
    low, high = 0.1 * (t[-1] - t[0]) / (t.size - 1), 10.0 * (log.t[-1] - log.t[0])
    assert np.all(np.isfinite(est.filter_.x)) and np.all(np.isfinite(est.filter_.P))
    for tau, _ in est.time_constants_.values():
        assert low * (1 - 1e-12) <= tau <= high * (1 + 1e-12)


@pytest.mark.parametrize("lag", [
    Lag(actuation="learn"),
    Lag(actuation="learn", sensing="learn"),
    Lag(sensing="learn"),  # failed before the triple residual was exact on equal readings (P lost PSD)
    Lag(),
], ids=repr)
def test_the_two_engines_are_one_computation_on_the_machine_it_crashed_on(lag):
    log = _crashing_log()
    readable, compiled = _kalman(lag=lag, engine="python").fit(log), _kalman(lag=lag, engine="compiled").fit(log)
    assert readable.filter_.x.tobytes() == compiled.filter_.x.tobytes()
    assert readable.filter_.P.tobytes() == compiled.filter_.P.tobytes()
    assert readable.history.buffer.tobytes() == compiled.history.buffer.tobytes()


# ---- structures --------------------------------------------------------------------------------
@pytest.mark.parametrize("text, structure", [
    ("lag", Structure(actuation_lag="learn")),
    ("sensor-lag", Structure(sensing_lag="learn")),
    ("lag:0.25", Structure(actuation_lag=0.25)),
    ("lag+sensor-lag:8", Structure(actuation_lag="learn", sensing_lag=8.0)),
    ("drift:poly:1+lag", Structure(drift=Polynomial(1), actuation_lag="learn")),
    ("command", Structure()),
])
def test_lag_structures_have_short_forms(text, structure):
    assert parse_structure(text) == structure
    assert parse_structure(structure.name) == structure


@pytest.mark.parametrize("text", ["lag+lag", "lag:-1", "lag:x", "command+lag", "sensor-lag:0", "lags"])
def test_a_bad_lag_short_form_is_refused(text):
    with pytest.raises(ValueError, match="plant must be"):
        parse_structure(text)


def test_a_lag_structure_builds_and_is_read_back_from_the_estimator():
    structure = Structure(sensing_lag="learn")
    est = _kalman(**structure.options())
    assert est.lag == Lag(sensing="learn") and structure_of(est) == structure
    assert structure.n_parameters == 1 and Structure(actuation_lag=0.3).n_parameters == 0
    assert structure_of(_kalman()) == Structure()


def test_choose_structure_scores_lag_candidates():
    log = Throttle().simulate(Throttle().trial_duration, 301)
    lagged = _kalman(lag=Lag(actuation="learn"))  # an estimator with a lag: the command candidate has none
    fitted = choose_structure(log, candidates=["command", "lag", "drift:poly:1+lag"], estimator=lagged)
    scores = fitted.structure_scores_
    assert math.isfinite(scores["command"].loss) and math.isfinite(scores["lag"].loss)
    assert "drift" in scores["drift:poly:1+lag"].error and not math.isfinite(scores["drift:poly:1+lag"].loss)
    assert fitted.plant_ in (Structure(), Structure(actuation_lag="learn"))
    assert (fitted.lag is None) == (fitted.plant_ == Structure())
    with pytest.raises(ValueError, match="only the Kalman"):
        choose_structure(log, candidates=["command", "lag"], estimator="classic")
    with pytest.raises(ValueError, match="only the Kalman"):
        choose_structure(log, candidates=["lag"], estimator=ClassicASAMI(Polynomial(3), Polynomial(4)))


def test_fit_plant_lag_from_the_command_line(tmp_path, capsys):
    from asami_prob.cli import main

    csv, out = tmp_path / "throttle.csv", tmp_path / "models.json"
    Throttle().simulate(20.0, 3).to_csv(csv)
    assert main(["fit", str(csv), "--plant", "lag+sensor-lag:0.1", "--out", str(out)]) == 0
    params = json.loads(out.read_text())["estimator"]["params"]
    assert params["lag"]["actuation"] == "learn" and params["lag"]["sensing"] == 0.1
    assert main(["fit", str(csv), "--plant", "lag", "--estimator", "classic"]) == 2
    assert "for --estimator kalman" in capsys.readouterr().err
