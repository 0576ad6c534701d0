"""The models file (asami_prob.io) and the power-basis export (LinearModel.to_polynomial)."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from numpy.polynomial import polynomial as power_series

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.io import FORMAT, READABLE_VERSIONS, LearnedModels, ModelFileError, load_models, save_models
from asami_prob.models import RBF, AutoPolynomial, GaussianLinearModel, LinearModel, Polynomial
from asami_prob.sims import Aibo

BACKENDS = {
    "polynomial": lambda: (Polynomial(3), Polynomial(4), {}),
    "rbf": lambda: (RBF(5), RBF(5), {}),
    "auto": lambda: (AutoPolynomial(4), AutoPolynomial(4), {}),
    "drift": lambda: (Polynomial(3), Polynomial(4), {"drift": Polynomial(1)}),
}
ESTIMATORS = {"classic": ClassicASAMI, "kalman": KalmanASAMI}


@pytest.fixture(scope="module")
def log():
    return Aibo().simulate(30.0, seed=1)


_FITTED = {}


def fitted(log, estimator: str, backend: str):
    key = (estimator, backend)
    if key not in _FITTED:
        sensor, action, kwargs = BACKENDS[backend]()
        _FITTED[key] = ESTIMATORS[estimator](sensor, action, **kwargs).fit(log)
    return _FITTED[key]


def grid_over(model, n=201):
    """Inputs over the model's domain and as far again on each side (extrapolation)."""
    low, high = model.basis.domain
    width = high - low
    return np.linspace(low - width, high + width, n)


def assert_same_model(loaded, original):
    assert type(loaded) is type(original)
    x = grid_over(original)
    np.testing.assert_allclose(loaded(x), original(x), rtol=1e-12, atol=0)
    np.testing.assert_allclose(loaded.basis.features(x), original.basis.features(x), rtol=1e-12, atol=0)
    if isinstance(original, GaussianLinearModel):
        np.testing.assert_allclose(loaded.std(x), original.std(x), rtol=1e-12, atol=0)
        np.testing.assert_array_equal(loaded.covariance, original.covariance)


# ---- round trips ---------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", list(BACKENDS))
@pytest.mark.parametrize("estimator", list(ESTIMATORS))
def test_round_trip_gives_the_fitted_models(tmp_path, log, estimator, backend):
    est = fitted(log, estimator, backend)
    path = tmp_path / "models.json"
    save_models(path, est, log=log)
    learned = load_models(path)
    assert isinstance(learned, LearnedModels)
    assert_same_model(learned.sensor_model, est.sensor_model)
    assert_same_model(learned.action_model, est.action_model)
    if backend == "drift":
        assert_same_model(learned.drift_model, est.drift_model)
    else:
        assert learned.drift_model is None
    # the Kalman models carry their posterior, the classic ones do not
    expected_type = GaussianLinearModel if estimator == "kalman" else LinearModel
    assert type(learned.sensor_model) is expected_type and type(learned.action_model) is expected_type
    assert learned.estimator["class"] == type(est).__name__
    assert learned.format_version == 1 and learned.library_version == __import__("asami_prob").__version__
    assert list(learned.estimator["params"]) == list(est.get_params())
    assert learned.domains == {"observation": (16.0, 30.0), "command": est.action_model.basis.domain}
    assert learned.extra == {}


@pytest.mark.parametrize("estimator", list(ESTIMATORS))
def test_bit_identical_coefficients(tmp_path, log, estimator):
    est = fitted(log, estimator, "polynomial")
    save_models(tmp_path / "m.json", est)
    learned = load_models(tmp_path / "m.json")
    for name in ("sensor_model", "action_model"):
        a, b = getattr(learned, name), getattr(est, name)
        assert a.basis == b.basis
        assert a.intercept == b.intercept and a.coefficients.tobytes() == b.coefficients.tobytes()


@pytest.mark.parametrize("backend", ["polynomial", "auto", "drift"])
@pytest.mark.parametrize("estimator", list(ESTIMATORS))
def test_power_coefficients_evaluate_to_the_model(tmp_path, log, estimator, backend):
    est = fitted(log, estimator, backend)
    save_models(tmp_path / "m.json", est)
    with open(tmp_path / "m.json") as handle:
        models = json.load(handle)["models"]
    for name, entry in models.items():
        model = getattr(est, f"{name}_model")
        assert entry["basis"]["type"] == "polynomial"
        assert len(entry["power_coefficients"]) == model.basis.degree + 1
        x = np.linspace(*model.basis.domain, 301)
        f = model(x)
        err = np.max(np.abs(power_series.polyval(x, entry["power_coefficients"]) - f)) / np.max(np.abs(f))
        assert err < 1e-9, (name, err)


def test_rbf_models_have_no_power_coefficients_and_their_width_in_use(tmp_path, log):
    est = fitted(log, "kalman", "rbf")
    save_models(tmp_path / "m.json", est)
    with open(tmp_path / "m.json") as handle:
        document = json.load(handle)
    sensor = document["models"]["sensor"]
    assert sensor["power_coefficients"] is None
    assert sensor["basis"]["width"] == est.sensor_model.basis.resolved_width
    assert document["estimator"]["params"]["sensor"] == {"type": "rbf", "n_centers": 5, "domain": None, "width": None}


def test_params_gauge_and_units_in_json_form(tmp_path, log):
    kalman = fitted(log, "kalman", "auto")
    save_models(tmp_path / "k.json", kalman, extra={"robot": "ers7", "trial": (1, 2.5), "note": None})
    learned = load_models(tmp_path / "k.json")
    params = learned.estimator["params"]
    auto = {f.name: getattr(AutoPolynomial(4), f.name) for f in dataclasses.fields(AutoPolynomial)}
    assert params["sensor"] == dict(type="auto_polynomial", **auto)
    assert params["references"] is None and params["span"] == 1.0 and params["gauge"] == "pinned"
    assert learned.gauge == {"references": kalman.references_, "span": 1.0}
    assert learned.extra == {"robot": "ers7", "trial": [1, 2.5], "note": None}
    # the models of an AutoPolynomial estimator are plain polynomials of the selected degree
    assert learned.sensor_model.basis == kalman.sensor_model.basis
    assert isinstance(learned.sensor_model.basis, Polynomial)

    classic = fitted(log, "classic", "polynomial")
    save_models(tmp_path / "c.json", classic)
    learned = load_models(tmp_path / "c.json")
    assert learned.gauge == {"a0": "identity"}
    assert learned.estimator["params"]["sensor"] == {"type": "polynomial", "degree": 3, "domain": None}
    assert learned.estimator["params"]["drift"] is None


def test_domains_from_the_log_or_from_the_bases(tmp_path, log):
    est = ClassicASAMI(Polynomial(3, (10.0, 70.0)), Polynomial(4, (-300.0, 300.0))).fit(log)
    save_models(tmp_path / "a.json", est)
    assert load_models(tmp_path / "a.json").domains == {"observation": (10.0, 70.0), "command": (-300.0, 300.0)}
    save_models(tmp_path / "b.json", est, log=log)
    observed = load_models(tmp_path / "b.json").domains
    assert observed["observation"] == (16.0, 30.0)
    assert observed["command"] == (float(np.nanmin(log.command)), float(np.nanmax(log.command)))


@pytest.mark.parametrize("cls", [ClassicASAMI, KalmanASAMI])
def test_a_lambda_a0_is_saved_as_its_repr(tmp_path, log, cls):
    a0 = lambda c: c / 300.0  # noqa: E731
    est = cls(Polynomial(3), Polynomial(4), a0=a0).fit(log)
    save_models(tmp_path / "m.json", est)
    learned = load_models(tmp_path / "m.json")
    assert learned.estimator["params"]["a0"] == {"callable": repr(a0)}
    if cls is ClassicASAMI:
        assert learned.gauge == {"a0": {"callable": repr(a0)}}
    assert_same_model(learned.sensor_model, est.sensor_model)


def test_units_are_saved_when_the_estimator_has_them(tmp_path, log):
    if "units" not in KalmanASAMI._param_names():
        pytest.skip("this version of the estimators has no units parameter")
    units = ((20.0, 2000.0), (30.0, 1500.0))
    est = KalmanASAMI(Polynomial(3), Polynomial(4), units=units, drift=Polynomial(1)).fit(log)
    save_models(tmp_path / "m.json", est)
    learned = load_models(tmp_path / "m.json")
    assert learned.units == units
    assert learned.estimator["params"]["units"] == [[20.0, 2000.0], [30.0, 1500.0]]
    assert_same_model(learned.sensor_model, est.sensor_model)
    assert_same_model(learned.drift_model, est.drift_model)


class _Stub:
    """An estimator-like object without ``units`` (or with models of our choosing)."""

    def __init__(self, sensor, action):
        self.sensor_model, self.action_model = sensor, action

    def get_params(self):
        return {"note": "stub"}


def test_an_estimator_without_units_or_gauge(tmp_path):
    model = LinearModel(Polynomial(2, (0.0, 1.0)), 1.0, [2.0, 3.0])
    save_models(tmp_path / "m.json", _Stub(model, model))
    learned = load_models(tmp_path / "m.json")
    assert learned.units is None and learned.gauge == {}
    assert learned.estimator == {"class": "_Stub", "params": {"note": "stub"}}


def test_the_file_is_plain_json(tmp_path, log):
    path = tmp_path / "m.json"
    save_models(path, fitted(log, "kalman", "drift"), log=log)

    def refuse(constant):
        raise AssertionError(f"{constant} in the file")

    with open(path, encoding="utf-8") as handle:
        document = json.load(handle, parse_constant=refuse)
    assert list(document) == [
        "format", "version", "library_version", "estimator", "models", "gauge", "units", "domains", "extra"
    ]
    assert document["format"] == FORMAT and document["version"] == 1
    assert list(document["models"]) == ["sensor", "action", "drift"]
    members = ["basis", "intercept", "coefficients", "covariance", "power_coefficients"]
    for name in ("sensor", "action"):  # KalmanASAMI's default bands="discrepancy" adds its term, last
        assert list(document["models"][name]) == members + ["discrepancy"]
    assert list(document["models"]["drift"]) == members
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]  # no temporary file left


def test_learned_models_are_frozen(tmp_path, log):
    save_models(tmp_path / "m.json", fitted(log, "classic", "polynomial"))
    learned = load_models(tmp_path / "m.json")
    with pytest.raises(dataclasses.FrozenInstanceError):
        learned.sensor_model = None


# ---- errors when saving --------------------------------------------------------------------------


def test_saving_an_unfitted_estimator_fails(tmp_path):
    with pytest.raises(ValueError, match="cannot save the models of this ClassicASAMI.*not been started"):
        save_models(tmp_path / "m.json", ClassicASAMI(Polynomial(3), Polynomial(4)))
    assert not (tmp_path / "m.json").exists()


def test_non_finite_numbers_are_never_written(tmp_path, log):
    good = LinearModel(Polynomial(2, (0.0, 1.0)), 1.0, [2.0, 3.0])
    bad = LinearModel(Polynomial(2, (0.0, 1.0)), 1.0, [2.0, math.nan])
    with pytest.raises(ValueError, match=r"models\.action\.coefficients\[1\] is not finite \(nan\)"):
        save_models(tmp_path / "m.json", _Stub(good, bad))
    with pytest.raises(ValueError, match=r"models\.sensor\.intercept is not finite \(inf\)"):
        save_models(tmp_path / "m.json", _Stub(LinearModel(good.basis, math.inf, [1.0, 1.0]), good))
    with pytest.raises(ValueError, match=r"extra\.scores\[1\] is not finite"):
        save_models(tmp_path / "m.json", fitted(log, "classic", "polynomial"), extra={"scores": [1.0, -math.inf]})
    assert list(tmp_path.iterdir()) == []


def test_unsaveable_values_fail_by_name(tmp_path, log):
    est = fitted(log, "classic", "polynomial")
    with pytest.raises(TypeError, match=r"extra\.when: object has no JSON form"):
        save_models(tmp_path / "m.json", est, extra={"when": object()})

    class Custom:
        domain = (0.0, 1.0)
        n_features = 1

        def features(self, x):
            return np.atleast_1d(x)[:, None]

    model = LinearModel(Custom(), 0.0, [1.0])
    with pytest.raises(ValueError, match="models.sensor.basis: a Custom basis has no form in the models file"):
        save_models(tmp_path / "m.json", _Stub(model, model))
    assert list(tmp_path.iterdir()) == []


# ---- errors when loading -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def document(log):
    """A valid document (Kalman, polynomial), to damage."""
    return json.loads(_saved_text(fitted(log, "kalman", "polynomial")))


def _saved_text(est) -> str:
    """The text save_models writes for ``est``."""
    with tempfile.TemporaryDirectory() as tmp:
        save_models(Path(tmp) / "m.json", est)
        return (Path(tmp) / "m.json").read_text()


def damaged(document, change):
    doc = json.loads(json.dumps(document))
    change(doc)
    return doc


def expect_error(tmp_path, content, pattern):
    path = tmp_path / "damaged.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, str):
        path.write_text(content)
    else:
        path.write_text(json.dumps(content))
    with pytest.raises(ModelFileError, match=pattern) as info:
        load_models(path)
    assert str(info.value).startswith(f"{path}: ")  # names the file
    assert info.value.path == str(path)
    assert isinstance(info.value, ValueError)
    return info.value


def test_the_valid_document_loads(tmp_path, document):
    path = tmp_path / "ok.json"
    path.write_text(json.dumps(document))
    assert load_models(path).sensor_model.basis.degree == 3


def test_not_json(tmp_path):
    expect_error(
        tmp_path,
        '{"format": "asami-prob-models",\n  "version": 1,,}',
        r"not JSON: Expecting property name enclosed in double quotes at line 2, column 16",
    )
    expect_error(tmp_path, "", r"not JSON: Expecting value at line 1, column 1")
    expect_error(tmp_path, b'{"format": "\xff"}', r"not JSON: not UTF-8")


def test_wrong_format(tmp_path, document):
    expect_error(tmp_path, [1, 2], "not an asami-prob models file: the JSON is an array, not an object")
    expect_error(tmp_path, damaged(document, lambda d: d.pop("format")), "no 'format' field")
    expect_error(
        tmp_path,
        damaged(document, lambda d: d.update(format="asami-prob-log")),
        "format is 'asami-prob-log', expected 'asami-prob-models'",
    )


def test_unknown_versions_say_which_are_read(tmp_path, document):
    readable = ", ".join(map(str, READABLE_VERSIONS))
    expect_error(
        tmp_path,
        damaged(document, lambda d: d.update(version=2)),
        rf"format version 2 is not supported \(written by a newer asami_prob: upgrade to read it\): "
        rf"asami_prob .* reads version {readable}",
    )
    expect_error(tmp_path, damaged(document, lambda d: d.update(version=0)), r"format version 0 is not supported: ")
    expect_error(tmp_path, damaged(document, lambda d: d.update(version="1")), "version must be an integer, got '1'")
    expect_error(tmp_path, damaged(document, lambda d: d.pop("version")), "missing field 'version'")


@pytest.mark.parametrize(
    "where",
    [
        "library_version",
        "estimator",
        "estimator.class",
        "estimator.params",
        "models",
        "models.sensor",
        "models.action",
        "models.sensor.coefficients",
        "models.action.intercept",
        "models.sensor.covariance",
        "models.sensor.power_coefficients",
        "models.action.basis",
        "models.action.basis.type",
        "models.action.basis.domain",
        "models.action.basis.degree",
        "gauge",
        "units",
        "domains",
        "domains.command",
        "extra",
    ],
)
def test_a_missing_field_is_named(tmp_path, document, where):
    *parents, key = where.split(".")

    def drop(doc):
        for part in parents:
            doc = doc[part]
        del doc[key]

    error = expect_error(tmp_path, damaged(document, drop), f"missing field '{re.escape(where)}'")
    assert error.field == where


def test_a_missing_rbf_width_is_named(tmp_path, log):
    doc = json.loads(_saved_text(fitted(log, "classic", "rbf")))
    no_width = damaged(doc, lambda d: d["models"]["sensor"]["basis"].pop("width"))
    expect_error(tmp_path, no_width, "missing field 'models.sensor.basis.width'")


def _set(path, value):
    *parents, key = path.split(".")

    def change(doc):
        for part in parents:
            doc = doc[int(part)] if isinstance(doc, list) else doc[part]
        doc[int(key) if isinstance(doc, list) else key] = value

    return change


@pytest.mark.parametrize(
    "where, value, pattern",
    [
        ("models.sensor.intercept", "1.0", r"models\.sensor\.intercept must be a number, got a string"),
        ("models.sensor.intercept", True, r"models\.sensor\.intercept must be a number, got a boolean"),
        ("models.sensor.coefficients", 3.0, r"models\.sensor\.coefficients must be an array of numbers, got a number"),
        ("models.sensor.coefficients.1", None, r"models\.sensor\.coefficients\[1\] must be a number, got null"),
        ("models", [], r"models must be an object, got an array"),
        ("estimator.class", 3, r"estimator\.class must be a string, got a number"),
        ("gauge", None, r"gauge must be an object, got null"),
        ("extra", "x", r"extra must be an object, got a string"),
        ("models.sensor.basis.degree", 3.5, r"models\.sensor\.basis\.degree must be an integer, got 3\.5"),
        ("models.sensor.basis.degree", 0, r"models\.sensor\.basis: degree must be at least 1, got 0"),
        ("models.sensor.basis.domain", [30.0, 16.0], r"models\.sensor\.basis\.domain is empty: need low < high"),
        ("models.sensor.basis.domain", [16.0], r"models\.sensor\.basis\.domain must be a pair .*, got 1 entries"),
        ("models.sensor.basis.domain", None, r"models\.sensor\.basis\.domain must be a pair \[low, high\], got null"),
        ("domains.command", "wide", r"domains\.command must be a pair \[low, high\], got a string"),
        ("gauge.references", [20.0], r"gauge\.references has 1 entries; a gauge needs 2"),
        ("models.sensor.basis.type", "spline", r"models\.sensor\.basis\.type is 'spline': an unknown basis type"),
    ],
)
def test_wrong_types_are_named(tmp_path, document, where, value, pattern):
    expect_error(tmp_path, damaged(document, _set(where, value)), pattern)


def test_wrong_shapes_are_named(tmp_path, document, log):
    expect_error(
        tmp_path,
        damaged(document, lambda d: d["models"]["sensor"]["coefficients"].pop()),
        r"models\.sensor\.coefficients has 2 entries; its basis \(polynomial of degree 3\) needs 3",
    )
    expect_error(
        tmp_path,
        damaged(document, lambda d: d["models"]["action"]["basis"].update(degree=5)),
        r"models\.action\.coefficients has 4 entries; its basis \(polynomial of degree 5\) needs 5",
    )
    expect_error(
        tmp_path,
        damaged(document, lambda d: d["models"]["sensor"]["covariance"].pop()),
        r"models\.sensor\.covariance must be a 4 x 4 array \(1 \+ the 3 features of its basis "
        r"\(polynomial of degree 3\)\), got 3 rows",
    )
    expect_error(
        tmp_path,
        damaged(document, lambda d: d["models"]["sensor"]["covariance"][2].append(0.0)),
        r"models\.sensor\.covariance\[2\] has 5 entries; a 4 x 4 covariance needs 4",
    )
    expect_error(
        tmp_path,
        damaged(document, lambda d: d["models"]["sensor"].update(covariance=1.0)),
        r"models\.sensor\.covariance must be a 4 x 4 array .*, got a number",
    )
    expect_error(
        tmp_path,
        damaged(document, lambda d: d["models"]["sensor"]["power_coefficients"].pop()),
        r"models\.sensor\.power_coefficients has 3 entries; a polynomial of degree 3 needs 4",
    )
    rbf = json.loads(_saved_text(fitted(log, "classic", "rbf")))
    expect_error(
        tmp_path,
        damaged(rbf, _set("models.action.power_coefficients", [1.0, 2.0])),
        r"models\.action\.power_coefficients must be null for its basis \(rbf of 5 centres\)",
    )
    negative = damaged(rbf, _set("models.action.basis.width", -1.0))
    expect_error(tmp_path, negative, r"models\.action\.basis: width must be positive")


@pytest.mark.parametrize(
    "old, new, pattern",
    [
        ('"intercept": ', '"intercept": NaN, "was": ', r"models\.action\.intercept is not finite \(nan\)"),
        ('"prior_std": 10.0', '"prior_std": Infinity', r"estimator\.params\.prior_std is not finite \(inf\)"),
        ('"span": 1.0', '"span": -Infinity', r"gauge\.span is not finite \(-inf\)"),
        ('"domains": {', '"domains": {"huge": 1e999, ', r"domains\.huge is not finite \(inf\)"),
    ],
)
def test_non_finite_numbers_are_refused_by_name(tmp_path, log, old, new, pattern):
    text = _saved_text(fitted(log, "kalman", "polynomial"))
    if old.startswith('"intercept"'):  # the action model's own (its discrepancy term has intercepts too)
        at = text.index(old, text.index('"action": {', text.index('"models": {')))
        head, found, tail = text[:at], old, text[at + len(old):]
    else:
        head, found, tail = text.rpartition(old)  # the last occurrence: "span" is a setting as well
    assert found
    expect_error(tmp_path, head + new + tail, pattern)


def test_non_finite_coefficient_is_named(tmp_path, log):
    text = _saved_text(fitted(log, "kalman", "polynomial"))
    doc = json.loads(text)
    doc["models"]["action"]["coefficients"][2] = "NAN-PLACEHOLDER"
    broken = json.dumps(doc).replace('"NAN-PLACEHOLDER"', "NaN")
    expect_error(tmp_path, broken, r"models\.action\.coefficients\[2\] is not finite \(nan\)")


def test_a_missing_file_is_an_os_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_models(tmp_path / "absent.json")


# ---- to_polynomial -------------------------------------------------------------------------------


def test_to_polynomial_of_a_known_model():
    # 1 + 2 z + 3 P_2(z), z = x / 5 - 1:  2 - 1.4 x + 0.18 x**2
    model = LinearModel(Polynomial(2, (0.0, 10.0)), 1.0, [2.0, 3.0])
    np.testing.assert_allclose(model.to_polynomial(), [2.0, -1.4, 0.18], rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("degree", [1, 2, 3, 4, 6, 8])
@pytest.mark.parametrize("domain", [(15.0, 60.0), (-300.0, 300.0), (-1.0, 1.0), (0.0, 1e-3), (-5e3, 5e3)])
def test_to_polynomial_evaluates_to_the_model(degree, domain):
    rng = np.random.default_rng(degree)
    model = LinearModel(Polynomial(degree, domain), rng.normal(), rng.normal(size=degree))
    c = model.to_polynomial()
    assert c.shape == (degree + 1,)
    x = np.linspace(*domain, 257)
    f = model(x)
    err = np.max(np.abs(power_series.polyval(x, c) - f)) / np.max(np.abs(f))
    assert err < 1e-9, err


def test_the_power_form_fails_on_a_narrow_domain_far_from_zero():
    """The warning's worst case: the Legendre form is fine, the power form loses everything by degree 6."""
    errors = {}
    for degree in (3, 4, 6):
        model = LinearModel(Polynomial(degree, (1000.0, 1010.0)), 1.0, 1.0 / np.arange(1, degree + 1))
        x = np.linspace(1000.0, 1010.0, 401)
        f = model(x)
        errors[degree] = np.max(np.abs(power_series.polyval(x, model.to_polynomial()) - f)) / np.max(np.abs(f))
    assert errors[3] < 1e-8 and 1e-8 < errors[4] < 1e-5 and errors[6] > 1e-2, errors


def test_to_polynomial_keeps_trailing_zero_powers():
    model = LinearModel(Polynomial(3, (-1.0, 1.0)), 0.0, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(model.to_polynomial(), [0.0, 1.0, 0.0, 0.0])


def test_to_polynomial_is_inherited_by_the_gaussian_model():
    model = GaussianLinearModel(Polynomial(1, (0.0, 2.0)), 1.0, [2.0], covariance=np.eye(2))
    np.testing.assert_allclose(model.to_polynomial(), [-1.0, 2.0])


def test_to_polynomial_refuses_other_bases():
    model = LinearModel(RBF(3, (0.0, 1.0)), 0.0, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="this model's basis is RBF, which has no polynomial form"):
        model.to_polynomial()


def test_the_documented_conditioning_figures():
    """The figures in LinearModel.to_polynomial's docstring (double precision, Horner's rule)."""
    log = Aibo().simulate(600.0, seed=1)
    est = ClassicASAMI(Polynomial(3, (15.0, 60.0)), Polynomial(4, (-300.0, 300.0))).fit(log)
    for model, amplification in ((est.action_model, 1.8), (est.sensor_model, 17.0)):
        c = model.to_polynomial()
        x = np.linspace(*model.basis.domain, 401)
        f = model(x)
        scale = np.max(np.abs(f))
        err = np.max(np.abs(power_series.polyval(x, c) - f)) / scale
        assert err < 2e-15, err
        measured = np.max(power_series.polyval(np.abs(x), np.abs(c))) / scale
        assert measured == pytest.approx(amplification, rel=0.05)


# ---- limits: hostile files are refused with ModelFileError, quickly -------------------------------------
def _saved_document(tmp_path):
    import json

    from asami_prob.estimators import KalmanASAMI
    from asami_prob.io import save_models
    from asami_prob.models import Polynomial
    from asami_prob.sims import Aibo

    estimator = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(Aibo().simulate(40.0, 3))
    path = tmp_path / "m.json"
    save_models(path, estimator)
    return json.loads(path.read_text())


@pytest.mark.parametrize(
    "text, message",
    [
        ("[" * 100_000 + "]" * 100_000, "nested more than 32 deep"),
        ("[" * 40 + "]" * 40, "nested more than 32 deep"),
        ('{"format": "asami-prob-models", "version": 1' + "0" * 5000 + "}", "an integer of 5001 digits"),
        ("[" + "1" * 4400 + "]", "an integer of 4400 digits"),
    ],
)
def test_hostile_json_is_a_model_file_error(tmp_path, text, message):
    from asami_prob.io import ModelFileError, load_models

    path = tmp_path / "m.json"
    path.write_text(text)
    with pytest.raises(ModelFileError, match=message):
        load_models(path)


def test_a_huge_degree_is_refused_before_it_is_built(tmp_path):
    import json
    import time

    from asami_prob.io import ModelFileError, load_models

    document = _saved_document(tmp_path)
    document["models"]["sensor"]["basis"]["degree"] = 10**7
    path = tmp_path / "big.json"
    path.write_text(json.dumps(document))
    start = time.perf_counter()
    with pytest.raises(ModelFileError, match="degree is 10000000: more than the 1000 features") as caught:
        load_models(path)
    assert caught.value.field == "models.sensor.basis.degree" and time.perf_counter() - start < 5.0


def test_only_regular_files_of_a_limited_size_are_read(tmp_path, monkeypatch):
    import os

    import asami_prob.io as io_module
    from asami_prob.io import MAX_BYTES, ModelFileError, load_models

    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    with pytest.raises(ModelFileError, match="a FIFO, not a regular file"):
        load_models(fifo)
    with pytest.raises(ModelFileError, match="a device, not a regular file"):
        load_models("/dev/urandom")
    assert MAX_BYTES == 16 * 1024 * 1024
    monkeypatch.setattr(io_module, "MAX_BYTES", 100)
    path = tmp_path / "m.json"
    path.write_text(" " * 101)
    with pytest.raises(ModelFileError, match="101 bytes, more than the 100"):
        load_models(path)


def test_save_names_a_missing_folder_not_its_temporary_file(tmp_path):
    from asami_prob.estimators import KalmanASAMI
    from asami_prob.io import save_models
    from asami_prob.models import Polynomial
    from asami_prob.sims import Aibo

    estimator = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(Aibo().simulate(40.0, 3))
    with pytest.raises(FileNotFoundError, match=r"the folder .*missing does not exist") as caught:
        save_models(tmp_path / "missing" / "m.json", estimator)
    assert ".tmp" not in str(caught.value)
