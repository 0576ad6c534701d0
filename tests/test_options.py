"""Options as objects (issue 21), basis strings, constructor arguments refused with their name, clone."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from asami_prob import Log
from asami_prob.estimators import ClassicASAMI, KalmanASAMI, ScalarFusedASAMI, clone
from asami_prob.estimators.options import Forgetting, Noise
from asami_prob.models import RBF, AutoPolynomial, Polynomial
from asami_prob.models.spec import MAX_DEGREE, BasisSpecError, as_basis, parse_basis

DOMAINS = ((10.0, 60.0), (-300.0, 300.0))


@pytest.fixture(scope="module")
def log():
    from asami_prob.sims import Aibo

    return Aibo().simulate(40.0, 1)


# ---- forgetting ------------------------------------------------------------------------------
def test_forgetting_object_and_its_shorthands_are_one_configuration(log):
    by_keyword = ClassicASAMI(Polynomial(3), Polynomial(4), half_life=34.6).fit(log)
    by_object = ClassicASAMI(Polynomial(3), Polynomial(4), forgetting=Forgetting(half_life=34.6)).fit(log)
    assert by_keyword.sensor_model.coefficients.tobytes() == by_object.sensor_model.coefficients.tobytes()
    paper = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log)
    explicit = ClassicASAMI(Polynomial(3), Polynomial(4), gamma=0.999).fit(log)
    assert paper.sensor_model.coefficients.tobytes() == explicit.sensor_model.coefficients.tobytes()


@pytest.mark.parametrize("kwargs, match", [
    ({"gamma": 0.999, "half_life": 30.0}, "not both"),  # the paper's value with a half-life: no longer silent
    ({"forgetting": Forgetting(gamma=0.99), "gamma": 0.99}, "not both"),
    ({"forgetting": Forgetting(half_life=30.0), "half_life": 30.0}, "not both"),
])
def test_conflicting_forgetting_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ClassicASAMI(Polynomial(3), Polynomial(4), **kwargs).reset(*DOMAINS)


def test_forgetting_refuses_bad_values():
    with pytest.raises(ValueError, match="not both"):
        Forgetting(gamma=0.9, half_life=3.0)
    with pytest.raises(ValueError, match=r"gamma must lie in \(0, 1\], got 1.5"):
        Forgetting(gamma=1.5)
    with pytest.raises(TypeError, match="half_life must be a number"):
        Forgetting(half_life="30")
    assert Forgetting().per_observation == 0.999 and Forgetting(half_life=3.0).per_observation == 0.999


# ---- noise -------------------------------------------------------------------------------------
def test_noise_object_and_its_shorthands_are_one_configuration(log):
    fixed = KalmanASAMI(Polynomial(3), Polynomial(4), noise=Noise.fixed(0.2, 0.01)).fit(log)
    keywords = KalmanASAMI(Polynomial(3), Polynomial(4), measurement_noise=0.2, process_noise=0.01).fit(log)
    assert fixed.sensor_model.coefficients.tobytes() == keywords.sensor_model.coefficients.tobytes()
    assert fixed.noise_.r == 0.2 and fixed.noise_.q == 0.01
    tuned = KalmanASAMI(Polynomial(3), Polynomial(4), noise=Noise()).fit(log)
    assert Noise().self_tuned and tuned.noise_.r != 0.2


def test_conflicting_noise_is_refused():
    with pytest.raises(ValueError, match="noise= or its shorthands, not both"):
        KalmanASAMI(Polynomial(3), Polynomial(4), noise=Noise(), reading_noise=1.0).reset(*DOMAINS)
    with pytest.raises(TypeError, match="noise must be a Noise"):
        KalmanASAMI(Polynomial(3), Polynomial(4), noise=0.2).reset(*DOMAINS)


# ---- every bad constructor argument, refused with its name, its value and what is accepted ----
@pytest.mark.parametrize("cls, name, value, error", [
    (ClassicASAMI, "gamma", "0.999", TypeError),
    (ClassicASAMI, "gamma", True, TypeError),
    (ClassicASAMI, "gamma", 0.0, ValueError),
    (ClassicASAMI, "t_start", "20", TypeError),
    (ClassicASAMI, "t_start", -1.0, ValueError),
    (ClassicASAMI, "lam", 2.0, ValueError),
    (ClassicASAMI, "snapshot_interval", 0.0, ValueError),
    (ClassicASAMI, "half_life", math.inf, ValueError),
    (ClassicASAMI, "pull_rate", "1", TypeError),
    (ClassicASAMI, "robust", "yes", TypeError),
    (KalmanASAMI, "gate", "4", TypeError),
    (KalmanASAMI, "gate", 0.0, ValueError),
    (KalmanASAMI, "switch_ratio", None, TypeError),
    (KalmanASAMI, "prior_std", math.nan, ValueError),
    (KalmanASAMI, "measurement_noise", "0.2", TypeError),
    (KalmanASAMI, "process_noise", -1.0, ValueError),
    (KalmanASAMI, "coefficient_noise", True, TypeError),
    (KalmanASAMI, "robust", 1, TypeError),
])
def test_a_bad_argument_is_refused_with_its_name_and_value(cls, name, value, error):
    est = cls(Polynomial(3), Polynomial(4), **{name: value})
    with pytest.raises(error) as caught:
        est.reset(*DOMAINS)
    message = str(caught.value)
    assert name in message and repr(float(value) if error is ValueError else value) in message
    assert "must" in message  # what is accepted


# ---- basis strings -----------------------------------------------------------------------------
def test_basis_strings_wherever_a_basis_is(log):
    by_string = ClassicASAMI("poly:3", "poly:4").fit(log)
    by_object = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log)
    assert by_string.sensor_model.coefficients.tobytes() == by_object.sensor_model.coefficients.tobytes()
    assert by_string.get_params()["sensor"] == "poly:3"  # stored as given
    kalman = KalmanASAMI("rbf:5", "auto:3").fit(log)
    assert isinstance(kalman.sensor_model.basis, RBF)
    drift = ClassicASAMI("poly:3", "poly:4", drift="poly:1").fit(log)
    assert drift.drift_model.basis.degree == 1


def test_parse_basis():
    assert parse_basis("poly:3") == Polynomial(3) and parse_basis(" polynomial:2 ") == Polynomial(2)
    assert parse_basis("auto") == AutoPolynomial(max_degree=7) and parse_basis("rbf:9").n_centers == 9
    for bad in ("poly", "poly:x", "spline:3", "rbf:", f"poly:{MAX_DEGREE + 1}", "poly:100000", "poly:0"):
        with pytest.raises(BasisSpecError):
            parse_basis(bad)
    with pytest.raises(ValueError, match="sensor: bad basis 'poly:100000'"):  # refused before any allocation
        as_basis("poly:100000", "sensor")
    with pytest.raises(TypeError, match="action must be a basis"):
        as_basis({"kind": "poly"}, "action")


def test_the_command_line_takes_its_basis_strings_from_the_models():
    from asami_prob import cli
    from asami_prob.models import spec

    assert cli.parse_basis is spec.parse_basis


# ---- parameters, clone -------------------------------------------------------------------------
def sklearn_clone(estimator):
    """scikit-learn's ``clone``, written out (scikit-learn is not a dependency): the constructor's
    arguments, deep-copied, must come back from ``get_params`` as the very objects passed."""
    params = estimator.get_params(deep=False)
    new = type(estimator)(**{name: copy.deepcopy(value) for name, value in params.items()})
    for name, value in new.get_params(deep=False).items():
        assert value is not params[name] or value is None or isinstance(value, (bool, int, float, str))
    return new


@pytest.mark.parametrize("make", [
    lambda: ClassicASAMI("poly:3", Polynomial(4), forgetting=Forgetting(half_life=30.0), a0="sign"),
    lambda: KalmanASAMI(Polynomial(3), "poly:4", noise=Noise.fixed(0.2, 0.01), robust=True),
    lambda: ScalarFusedASAMI(Polynomial(3), Polynomial(4), t_start=10.0),
])
def test_sklearn_style_clone_and_deep_params(make, log):
    est = make()
    twin = sklearn_clone(est)
    assert repr(twin) == repr(est) == repr(clone(est))
    deep = est.get_params(deep=True)
    assert set(est.get_params()) <= set(deep)
    for name, value in est.get_params().items():
        if hasattr(value, "get_params"):
            assert all(deep[f"{name}__{k}"] == v for k, v in value.get_params().items())
    a, b = est.fit(log), twin.fit(log)
    assert a.sensor_model.coefficients.tobytes() == b.sensor_model.coefficients.tobytes()


def test_nested_set_params():
    est = ClassicASAMI(Polynomial(3), Polynomial(4), forgetting=Forgetting(gamma=0.99))
    est.set_params(forgetting__gamma=0.98)
    assert est.forgetting == Forgetting(gamma=0.98)
    with pytest.raises(ValueError, match="has no parameter 'nope'"):
        est.set_params(nope=1)
    with pytest.raises(ValueError, match="has no parameter 'degree'"):
        est.set_params(a0__degree=1)


def test_a_log_in_the_domains_of_string_bases_runs_on_the_compiled_steps(log):
    est = ClassicASAMI("poly:3", "rbf:5").fit(Log(t=log.t, command=log.command, observation=log.observation))
    assert est._kernel and np.isfinite(est.history.state).all()


@pytest.mark.parametrize("make", [
    lambda: ClassicASAMI("poly:3", Polynomial(4), forgetting=Forgetting(half_life=30.0), a0="sign"),
    lambda: KalmanASAMI(Polynomial(3), "poly:4", noise=Noise.fixed(0.2, 0.01), robust=True),
])
def test_scikit_learns_own_clone_and_set_params(make):
    """The written-out clone above, checked against scikit-learn's where it is installed (not a dependency;
    passed with scikit-learn 1.9.1 when written)."""
    base = pytest.importorskip("sklearn.base")
    est = make()
    twin = base.clone(est)
    assert twin is not est and repr(twin) == repr(est)
    nested = {k: v for k, v in est.get_params(deep=True).items() if "__" in k}
    assert nested and twin.set_params(**nested) is twin and repr(twin) == repr(est)
