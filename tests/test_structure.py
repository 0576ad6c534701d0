"""One way through the estimators: parameters, cloning, one history, one regression path, resizing."""

from __future__ import annotations

import pickle
import warnings
from functools import partial

import numpy as np
import pytest

from asami_prob.estimators import (
    ClassicASAMI,
    KalmanASAMI,
    ScalarFusedASAMI,
    StreamingEstimator,
    clone,
)
from asami_prob.estimators.layout import StateLayout, resize_posterior
from asami_prob.experiments.compare import run_compare
from asami_prob.experiments.protocol import Condition, run_protocol
from asami_prob.models import RBF, AutoPolynomial, Polynomial, SelectsDegree
from asami_prob import Log
from asami_prob.sims import Aibo

ESTIMATORS = [ClassicASAMI, KalmanASAMI, ScalarFusedASAMI]


@pytest.fixture(scope="module")
def log():
    return Aibo().simulate(40.0, seed=21)


@pytest.mark.parametrize("cls", ESTIMATORS)
def test_params_round_trip_through_the_constructor(cls):
    est = cls(Polynomial(3), Polynomial(4))
    params = est.get_params()
    assert list(params) == cls._param_names()
    assert params["sensor"] == Polynomial(3)
    again = cls(**params)
    assert again.get_params() == params
    assert repr(again) == repr(est)
    for name, value in params.items():  # the repr names every setting, not a selection of them
        assert f"{name}={value!r}" in repr(est)


@pytest.mark.parametrize("cls", ESTIMATORS)
def test_set_params_takes_effect_at_the_next_fit_and_is_validated_there(cls, log):
    est = cls(Polynomial(3), Polynomial(4))
    assert est.set_params(snapshot_interval=5.0) is est
    est.fit(log)
    assert [round(s.t / 5.0) for s in est.history.snapshots][:3] == [0, 1, 2]
    with pytest.raises(ValueError, match="has no parameter 'gama'"):
        est.set_params(gama=0.9)
    est.set_params(snapshot_interval=-1.0)  # stored as given ...
    with pytest.raises(ValueError, match="snapshot_interval"):
        est.fit(log)  # ... and refused where every run starts


@pytest.mark.parametrize("cls", ESTIMATORS)
def test_clone_is_unfitted_and_fits_identically(cls, log):
    fitted = cls(Polynomial(3), Polynomial(4)).fit(log)
    copy = clone(fitted)
    assert type(copy) is cls and copy.get_params() == fitted.get_params()
    with pytest.raises(ValueError, match="not been started"):
        copy.sensor_model
    copy.fit(log)
    assert copy.sensor_model.coefficients.tobytes() == fitted.sensor_model.coefficients.tobytes()
    assert copy.action_model.coefficients.tobytes() == fitted.action_model.coefficients.tobytes()


def test_an_estimator_without_named_parameters_is_refused():
    class Loose(StreamingEstimator):
        def __init__(self, *args):
            self.args = args

    with pytest.raises(TypeError, match="must name its parameters"):
        Loose(1).get_params()


@pytest.mark.parametrize("cls", ESTIMATORS)
def test_fit_takes_a_log_or_its_events(cls, log):
    a = cls(Polynomial(3), Polynomial(4)).fit(log)
    b = cls(Polynomial(3), Polynomial(4)).fit(log.events())
    assert a.sensor_model.coefficients.tobytes() == b.sensor_model.coefficients.tobytes()
    with pytest.raises(TypeError, match="expected a Log, its Events or a pandas DataFrame of one"):
        cls(Polynomial(3), Polynomial(4)).fit(np.zeros((10, 3)))


@pytest.mark.parametrize("cls", ESTIMATORS)
def test_one_history_recorder_with_the_core_columns(cls, log):
    h = cls(Polynomial(3), Polynomial(4)).fit(log).history
    n = log.n_observations
    for name in ("t", "state_from_action", "state_from_sensor", "state"):
        assert getattr(h, name).shape == (n,)
    assert len(h) == n
    with pytest.raises(AttributeError, match="it has no 'nonsense'"):
        h.nonsense


def test_classic_history_state_is_w_a_after_the_pull(log):
    est = ClassicASAMI(Polynomial(3), Polynomial(4), lam=0.1).fit(log)
    h = est.history
    used = ~np.isnan(h.state_from_sensor)
    expected = 0.9 * h.state_from_action[used] + 0.1 * h.state_from_sensor[used]
    np.testing.assert_allclose(h.state[used], expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(h.state[~used], h.state_from_action[~used])


def test_kalman_fitted_attributes_end_in_underscore(log):
    est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    assert est.filter is est.filter_
    assert isinstance(est.references_, tuple) and est.history is est.history_
    assert est.switch_time_ is None or est.switch_time_ > 0
    assert est.history.reading_update.dtype == bool


def test_degree_selection_is_an_explicit_choice():
    assert isinstance(AutoPolynomial(max_degree=5), SelectsDegree)
    assert not isinstance(Polynomial(5), SelectsDegree)

    class LooksAdaptive(Polynomial):  # a selector method alone does not make a basis adaptive
        def selector(self, learner, integrated):
            raise AssertionError("never asked")

    from asami_prob.models.regressions import DirectRegression

    reg = DirectRegression(LooksAdaptive(3, (0.0, 1.0)))
    assert reg.selection.n_active == 3


def test_domain_is_the_second_argument_of_every_basis():
    for basis in (Polynomial(3, (0.0, 2.0)), RBF(3, (0.0, 2.0)), AutoPolynomial(3, (0.0, 2.0))):
        assert basis.domain == (0.0, 2.0)


def test_protocols_accept_any_factory_and_fail_before_running():
    conditions = [Condition("identity", "A0(c) = c", 30.0)]
    lam = lambda a0: ClassicASAMI(Polynomial(3), Polynomial(4), a0=a0)  # noqa: E731
    runs = run_protocol(Aibo(), [("lambda", lam)], conditions, trials=1, seed=3)
    part = run_protocol(Aibo(), [("partial", partial(ClassicASAMI, Polynomial(3), Polynomial(4)))], conditions, 1, 3)
    a, b = runs["lambda"][0][1][0].evaluation, part["partial"][0][1][0].evaluation
    assert a.sensor_error == b.sensor_error

    calls = []

    def counting_map(f, xs):
        calls.append(1)
        return map(f, xs)

    with pytest.raises(TypeError, match="factory of 'bad' must accept a0"):
        run_protocol(Aibo(), [("ok", lam), ("bad", lambda: None)], conditions, 1, 3, map_fn=counting_map)
    with pytest.raises(TypeError, match="not an estimator"):
        run_protocol(Aibo(), [("bad", lambda a0: "estimator")], conditions, 1, 3, map_fn=counting_map)
    assert calls == []  # nothing ran


def test_compare_accepts_a_lambda_factory_and_records_full_settings():
    estimators = [
        ("kalman-state", lambda a0: KalmanASAMI(Polynomial(3), Polynomial(4), measurement="state")),
        ("kalman-reading", lambda a0: KalmanASAMI(Polynomial(3), Polynomial(4))),
    ]
    comparison = run_compare(trials=1, seed=2, estimators=estimators)
    reprs = {name: entry["repr"] for name, entry in comparison.estimators.items()}
    assert "measurement='state'" in reprs["kalman-state"] and "measurement='reading'" in reprs["kalman-reading"]
    assert comparison.protocol["sensor"] == repr(Polynomial(3))


def test_trial_specs_pickle_for_process_executors():
    from asami_prob.experiments.protocol import Fresh

    make = Fresh(KalmanASAMI(Polynomial(3), Polynomial(4), a0="sign"))
    again = pickle.loads(pickle.dumps(make))
    assert again().get_params() == make().get_params()


# ---- resizing the Kalman posterior, a pure function ------------------------------------------


def _layouts(old_degrees, new_degrees):
    old = StateLayout.pinned(Polynomial(old_degrees[0], (0.0, 1.0)), Polynomial(old_degrees[1], (-1.0, 1.0)), (0.25, 0.75), 1.0)
    new = StateLayout.pinned(Polynomial(new_degrees[0], (0.0, 1.0)), Polynomial(new_degrees[1], (-1.0, 1.0)), (0.25, 0.75), 1.0)
    return old, new


def _random_posterior(layout, rng):
    x = rng.standard_normal(layout.dim)
    g = rng.standard_normal((layout.dim, layout.dim))
    return x, g @ g.T + 0.1 * np.eye(layout.dim)


def _explicit(layout, x, p):
    """z = [W, s, a] = M x + m and its covariance, written out independently."""
    m = np.zeros((1 + layout.n_s + layout.n_a, layout.dim))
    m[0, 0] = 1.0
    m[1 : 1 + layout.n_s, layout.iu] = layout.null
    m[1 + layout.n_s :, layout.ia] = np.eye(layout.n_a)
    z = m @ x
    z[1 : 1 + layout.n_s] += layout.offset
    return z, m @ p @ m.T


def test_resize_to_the_same_bases_changes_nothing():
    rng = np.random.default_rng(0)
    old, same = _layouts((3, 4), (3, 4))
    x, p = _random_posterior(old, rng)
    x2, p2 = resize_posterior(x, p, old, same, prior_std=10.0)
    np.testing.assert_allclose(x2, x, atol=1e-12)
    np.testing.assert_allclose(p2, p, atol=1e-12)


def test_growing_keeps_the_old_marginal_and_gives_new_coefficients_the_prior():
    rng = np.random.default_rng(1)
    old, new = _layouts((3, 2), (3, 3))  # the action model gains a coefficient
    x, p = _random_posterior(old, rng)
    prior_std = 7.0
    x2, p2 = resize_posterior(x, p, old, new, prior_std)
    z_old, cz_old = _explicit(old, x, p)
    z_new, cz_new = _explicit(new, x2, p2)
    n_keep = 1 + old.n_s + old.n_a
    np.testing.assert_allclose(z_new[:n_keep], z_old, atol=1e-12)  # W, s, leading a carried over
    np.testing.assert_allclose(cz_new[:n_keep, :n_keep], cz_old, atol=1e-10)
    assert z_new[-1] == pytest.approx(0.0, abs=1e-12)  # the new action coefficient: prior mean 0 ...
    assert cz_new[-1, -1] == pytest.approx(prior_std**2, rel=1e-12)  # ... and variance prior_std**2
    np.testing.assert_allclose(cz_new[-1, :-1], 0.0, atol=1e-12)  # independent of the rest


def test_growing_the_sensor_projects_onto_the_new_pin():
    rng = np.random.default_rng(2)
    old, new = _layouts((2, 3), (3, 3))
    x, p = _random_posterior(old, rng)
    x2, p2 = resize_posterior(x, p, old, new, prior_std=5.0)
    assert x2.shape == (new.dim,) and p2.shape == (new.dim, new.dim)
    s = new.sensor_coefficients(x2[new.iu])
    rows = np.column_stack([np.ones(2), new.sensor.features(np.array([0.25, 0.75]))])
    np.testing.assert_allclose(rows @ s, [0.0, 1.0], atol=1e-12)  # still pinned
    np.testing.assert_allclose(p2, p2.T, atol=1e-12)
    assert np.linalg.eigvalsh(p2).min() > 0


def test_shrinking_marginalises_the_dropped_coefficient():
    rng = np.random.default_rng(3)
    old, new = _layouts((3, 4), (3, 3))
    x, p = _random_posterior(old, rng)
    x2, p2 = resize_posterior(x, p, old, new, prior_std=5.0)
    z_old, cz_old = _explicit(old, x, p)
    z_new, cz_new = _explicit(new, x2, p2)
    np.testing.assert_allclose(z_new, z_old[:-1], atol=1e-12)
    np.testing.assert_allclose(cz_new, cz_old[:-1, :-1], atol=1e-10)


# ---- a bad event is named, never a silent inf or NaN in the models ----------------------------


@pytest.mark.parametrize("cls", [ClassicASAMI, KalmanASAMI])
def test_an_event_that_breaks_the_arithmetic_is_named(cls, log):
    from asami_prob import Log

    times = log.t.copy()
    times[-1] = 1e308  # a gap no arithmetic survives
    with pytest.raises(ValueError, match=r"event \d+ at t = 1e\+308 s \(observation [0-9.]+\): overflow"):
        cls(Polynomial(3), Polynomial(4)).fit(Log(t=times, command=log.command, observation=log.observation))


def test_a_reading_that_overflows_the_basis_is_named(log):
    from asami_prob import Log

    readings = log.observation.copy()
    i = int(np.flatnonzero(~np.isnan(readings))[300])
    readings[i] = 1e308
    import re

    pattern = re.escape(f"event {i} at t = {float(log.t[i])!r} s (observation 1e+308): features and target must be finite")
    with pytest.raises(ValueError, match=pattern):  # the replay's own error: the screening (which skips it) off
        ClassicASAMI(Polynomial(3), Polynomial(4)).fit(
            Log(t=log.t, command=log.command, observation=readings), screening=False
        )


# ---- models the data do not determine --------------------------------------------------------


@pytest.mark.parametrize("estimator", ["classic", "kalman"])
def test_a_model_the_data_cannot_determine_is_said(estimator):
    """Polynomial(50) on the Aibo's integer readings (39 distinct values here): the fit warns and
    names the sensor model in ``undetermined_``; the default bases on the same log do not."""
    from asami_prob.estimators import ClassicASAMI, KalmanASAMI
    from asami_prob.screening import FitWarning

    make = {"classic": ClassicASAMI, "kalman": KalmanASAMI}[estimator]
    log = Aibo().simulate(150.0, 1)
    with pytest.warns(FitWarning, match="the sensor model.* not determined by the data"):
        est = make(Polynomial(50), Polynomial(4)).fit(log)
    assert len(est.undetermined_) == 1 and "sensor" in est.undetermined_[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", FitWarning)
        assert make(Polynomial(3), Polynomial(4)).fit(log).undetermined_ == []


def test_a_kalman_fit_on_a_few_events_is_said_to_be_undetermined():
    from asami_prob.estimators import KalmanASAMI
    from asami_prob.screening import FitWarning

    log = Aibo().simulate(150.0, 1)
    short = Log(t=log.t[:6], command=log.command[:6], observation=log.observation[:6])
    with pytest.warns(FitWarning, match="not determined"):
        est = KalmanASAMI(Polynomial(3, (10.0, 60.0)), Polynomial(4, (-300.0, 300.0))).fit(short)
    assert {m.split(" model")[0] for m in est.undetermined_} == {"the sensor", "the action"}
