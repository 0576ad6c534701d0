"""The engines: one source of steps run compiled and uncompiled, and the extended object path.

* The readable engine (``engine="python"``) runs the very functions the compiled engine runs
  (:mod:`asami_prob.estimators.kernels.jit`), uncompiled: the same operations in the same
  order, so the two agree to the bit (tested over every configuration and domain below).
* The extended object path (drift, shape constraints, degree selection, robust classic ASAMI,
  subclasses that change a step) is a second implementation of the same algorithms; forced on
  a configuration the steps cover (a subclass that re-declares a step unchanged), it agrees
  with them to rounding, which the run then carries. Measured tolerances (seeds 11-12):
  the Kalman filter contracts rounding away: 5e-13..2e-11 of a model's scale on the Aibo and
  the throttle, up to 6.5e-8 on the temperature block; held to ``KALMAN_RTOL`` = 1e-6.
  Classic ASAMI feeds W_a back into both regressions, which amplifies rounding: 2e-16..7e-10
  on the Aibo and the throttle, up to 3.1e-5 on the temperature block, where the paper's
  per-observation settings at 1 Hz learn poorly; held to ``CLASSIC_RTOL`` = 1e-4. (The scale
  is a model's range plus its largest magnitude over its domain.)
* The compiled engine against itself (fit, streaming, ``fit_many``): identical, to the bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from asami_prob import Log
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.models import RBF, AutoPolynomial, Polynomial
from asami_prob.sims import Aibo, Temperature, Throttle

KALMAN_RTOL = 1e-6
CLASSIC_RTOL = 1e-4

DOMAINS = {"aibo": (Aibo, 60.0), "temperature": (Temperature, 900.0), "throttle": (Throttle, 60.0)}

class ObjectClassic(ClassicASAMI):
    """Classic ASAMI forced onto the extended object path (a step re-declared, unchanged)."""

    def _combine(self, w_a, w_s, lam):
        return super()._combine(w_a, w_s, lam)


class ObjectKalman(KalmanASAMI):
    """The Kalman estimator forced onto the extended object path."""

    def _predict(self, t):
        return super()._predict(t)


OBJECT_PATH = {ClassicASAMI: ObjectClassic, KalmanASAMI: ObjectKalman}

CONFIGS = {
    "classic": (lambda e: ClassicASAMI(Polynomial(3), Polynomial(4), engine=e), CLASSIC_RTOL),
    "classic-time-form-rbf": (
        lambda e: ClassicASAMI(Polynomial(2), RBF(5), a0="sign", half_life=30.0, pull_rate=0.7, engine=e),
        CLASSIC_RTOL,
    ),
    "kalman": (lambda e: KalmanASAMI(Polynomial(3), Polynomial(4), engine=e), KALMAN_RTOL),
    "kalman-state-fixed": (
        lambda e: KalmanASAMI(Polynomial(3), Polynomial(4), measurement="state", measurement_noise=0.2,
                              process_noise=0.01, engine=e),
        KALMAN_RTOL,
    ),
    "kalman-robust-rbf-wandering": (
        lambda e: KalmanASAMI(RBF(5), Polynomial(3), robust=True, coefficient_noise=1e-3, engine=e),
        KALMAN_RTOL,
    ),
}


def _log(domain: str, seed: int) -> Log:
    cls, duration = DOMAINS[domain]
    return cls().simulate(duration, seed)


def _points(est):
    """Inputs over each model's domain."""
    sensor = est.sensor_model.basis.domain
    action = est.action_model.basis.domain
    return np.linspace(*sensor, 9), np.linspace(*action, 9)


def _assert_models_close(a, b, rtol):
    x, c = _points(a)
    for f, g, v in ((a.sensor_model, b.sensor_model, x), (a.action_model, b.action_model, c)):
        scale = np.ptp(f(v)) + np.max(np.abs(f(v)))
        np.testing.assert_allclose(g(v), f(v), rtol=0, atol=rtol * scale)


def _objects(est):
    """The same configuration on the extended object path."""
    return OBJECT_PATH[type(est)](**est.get_params())


@pytest.mark.parametrize("config", list(CONFIGS))
@pytest.mark.parametrize("domain", list(DOMAINS))
@pytest.mark.parametrize("seed", [11, 12])
def test_the_two_engines_are_one_computation(config, domain, seed):
    make, _ = CONFIGS[config]
    log = _log(domain, seed)
    readable, compiled = make("python").fit(log), make("compiled").fit(log)
    assert not readable._kernel and compiled._kernel
    for name in ("sensor_model", "action_model"):
        a, b = getattr(readable, name), getattr(compiled, name)
        assert a.intercept == b.intercept and a.coefficients.tobytes() == b.coefficients.tobytes(), name
    assert readable.history.buffer.tobytes() == compiled.history.buffer.tobytes()
    assert [s.t for s in readable.history.snapshots] == [s.t for s in compiled.history.snapshots]


@pytest.mark.parametrize("config", list(CONFIGS))
@pytest.mark.parametrize("domain", list(DOMAINS))
@pytest.mark.parametrize("seed", [11])
def test_the_object_path_agrees_with_the_steps(config, domain, seed):
    make, rtol = CONFIGS[config]
    log = _log(domain, seed)
    steps = make("compiled").fit(log)
    objects = _objects(make("auto")).fit(log)
    assert objects._steps is None
    _assert_models_close(steps, objects, rtol)
    assert len(steps.history) == len(objects.history)
    for column in steps.history.columns:
        a, b = getattr(objects.history, column), getattr(steps.history, column)
        if a.dtype == bool:
            assert np.mean(a != b) <= 0.001, column  # a decision at its threshold may flip, rarely
        else:
            scale = np.nanmax(np.abs(objects.history.state)) + 1.0
            np.testing.assert_allclose(b, a, rtol=0, atol=1e3 * rtol * scale, equal_nan=True, err_msg=column)
    times = [s.t for s in objects.history.snapshots]
    assert times == [s.t for s in steps.history.snapshots]
    last_a, last_b = objects.history.snapshots[-1], steps.history.snapshots[-1]
    x, _ = _points(objects)
    scale = np.ptp(last_a.sensor_model(x)) + np.max(np.abs(last_a.sensor_model(x)))
    np.testing.assert_allclose(last_b.sensor_model(x), last_a.sensor_model(x), rtol=0, atol=rtol * scale)


@pytest.mark.parametrize("config", ["classic", "kalman"])
def test_streaming_fit_and_fit_many_are_one_computation(config):
    make, _ = CONFIGS[config]
    logs = [_log("aibo", seed) for seed in (21, 22, 23)]
    fitted = make("compiled").fit_many(logs)
    for log, many in zip(logs, fitted):
        one = make("compiled").fit(log)
        streamed = make("compiled")
        if isinstance(streamed, KalmanASAMI):
            streamed.set_params(references=one.references_)
        elif streamed.t_start is None:  # fit knows the log's length, and sets t_start from it
            streamed.set_params(t_start=one.t_start_)
        streamed.reset(one.sensor_model.basis.domain, one.action_model.basis.domain)
        events = log.events()
        for t, c, o in zip(events.t.tolist(), events.command.tolist(), events.observation.tolist()):
            if not math.isnan(c):
                streamed.on_command(t, c)
            if not math.isnan(o):
                streamed.on_observation(t, o)
        for other in (many, streamed):
            assert np.array_equal(other.sensor_model.coefficients, one.sensor_model.coefficients)
            assert np.array_equal(other.action_model.coefficients, one.action_model.coefficients)
            assert np.array_equal(other.history.state, one.history.state)
            assert [s.t for s in other.history.snapshots] == [s.t for s in one.history.snapshots]


def test_fit_many_gives_one_fitted_clone_per_log_in_order():
    logs = [_log("aibo", seed) for seed in (31, 32)]
    prototype = ClassicASAMI(Polynomial(3), Polynomial(4), lam=0.05)
    fitted = prototype.fit_many(logs)
    assert len(fitted) == 2 and all(f is not prototype and f.lam == 0.05 for f in fitted)
    assert not prototype._started  # the prototype itself is left unfitted
    assert not np.array_equal(fitted[0].sensor_model.coefficients, fitted[1].sensor_model.coefficients)
    done = []
    prototype.fit_many(logs, progress=done.append)
    assert done == [0.5, 1.0]


def test_the_object_path_runs_where_the_steps_do_not_cover_the_configuration():
    log = _log("aibo", 41)
    auto = KalmanASAMI(AutoPolynomial(max_degree=5), Polynomial(4)).fit(log)
    assert not auto._kernel and auto._steps is None
    drift = ClassicASAMI(Polynomial(3), Polynomial(4), drift=Polynomial(1)).fit(log)
    assert not drift._kernel and drift._steps is None
    with pytest.raises(ValueError, match="engine='compiled' does not cover degree selection"):
        KalmanASAMI(AutoPolynomial(max_degree=5), Polynomial(4), engine="compiled").fit(log)
    with pytest.raises(ValueError, match="does not cover a drift basis"):
        ClassicASAMI(Polynomial(3), Polynomial(4), drift=Polynomial(1), engine="compiled").fit(log)
    with pytest.raises(ValueError, match="engine must be one of"):
        ClassicASAMI(Polynomial(3), Polynomial(4), engine="numba").fit(log)


@pytest.mark.parametrize("config", ["classic", "kalman"])
def test_streaming_errors_are_those_of_the_readable_code(config):
    make, _ = CONFIGS[config]
    messages = []
    for est in (make("python"), make("compiled"), _objects(make("auto"))):
        est.reset((10.0, 60.0), (-300.0, 300.0))
        est.on_command(0.0, 100.0)
        est.on_observation(0.05, 30.0)
        caught = []
        for call in (lambda: est.on_observation(0.01, 30.0), lambda: est.on_observation(0.1, math.inf),
                     lambda: est.on_command(0.1, math.nan), lambda: est.on_observation(math.nan, 30.0)):
            with pytest.raises(ValueError) as error:
                call()
            caught.append(str(error.value))
        messages.append(caught)
        assert len(est.history) == 1  # a refused event records nothing
    assert messages[0] == messages[1] == messages[2]


@pytest.mark.parametrize("estimator", [ClassicASAMI, KalmanASAMI])
def test_a_fit_that_breaks_in_the_kernel_raises_the_readable_error_naming_the_event(estimator):
    log = _log("aibo", 51)
    observation = log.observation.copy()
    observation[np.flatnonzero(~np.isnan(observation))[700]] = 1e300  # overflows the features
    bad = Log(t=log.t, command=log.command, observation=observation)
    sensor, action = Polynomial(3, domain=(10.0, 60.0)), Polynomial(4, domain=(-300.0, 300.0))
    extra = {"references": (20.0, 40.0)} if estimator is KalmanASAMI else {}
    errors = []
    for est in (estimator(sensor, action, engine="python", **extra), estimator(sensor, action, **extra)):
        with pytest.raises(ValueError, match=r"^event \d+ at t = ") as error:
            est.fit(bad, screening=False)
        errors.append(str(error.value))
    assert errors[0] == errors[1]


@pytest.mark.parametrize("config", ["classic", "kalman"])
def test_without_history_memory_does_not_grow_and_models_are_unchanged(config):
    make, _ = CONFIGS[config]
    log = _log("aibo", 61)
    with_history = make("compiled").fit(log)
    without = make("compiled").set_params(record_history=False).fit(log)
    assert len(without.history) == 0 and without.history.snapshots == []
    assert without.history_._buffer.nbytes == 0
    assert np.array_equal(without.sensor_model.coefficients, with_history.sensor_model.coefficients)
    readable = make("python").set_params(record_history=False).fit(log)
    assert len(readable.history) == 0 and readable.history.snapshots == []


def test_history_rows_are_eight_bytes_a_column():
    est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(_log("aibo", 71))
    history = est.history_
    assert history._buffer.itemsize == 8
    assert history._buffer.shape[1] == len(history.columns) == 9
    assert history._buffer.shape[0] <= 2 * len(history) + 64


def test_progress_is_reported_from_the_compiled_replay():
    seen = []
    ClassicASAMI(Polynomial(3), Polynomial(4)).fit(_log("aibo", 81), progress=seen.append)
    assert 90 <= len(seen) <= 110 and seen[-1] == 1.0 and seen == sorted(seen)


@pytest.mark.parametrize("engine", ["python", "compiled"])
@pytest.mark.parametrize("config", ["classic", "kalman"])
def test_a_fitted_estimator_pickles_and_goes_on_streaming(config, engine):
    """The run's steps and bound event methods are rebuilt on unpickling: the copy goes on as the original."""
    import pickle

    make, _ = CONFIGS[config]
    log = _log("aibo", 91)
    est = make(engine).fit(log)
    del est.fit_report_  # (the screening's report is not this module's)
    again = pickle.loads(pickle.dumps(est))
    for e in (est, again):
        e.on_command(61.0, 50.0)
        e.on_observation(61.05, 30.0)
    assert again.history.buffer.tobytes() == est.history.buffer.tobytes()
    assert again.sensor_model.coefficients.tobytes() == est.sensor_model.coefficients.tobytes()
    assert [s.t for s in again.history.snapshots] == [s.t for s in est.history.snapshots]
