"""The models' bands (issue 24): coverage counting, the discrepancy term and its gauge, classic ASAMI's sandwich.

Short logs only (the Aibo's 40 s fits take a fraction of a second): the whole file is a few seconds.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from asami_prob.coverage import BandCoverage, band_coverage, truth_in_gauge, z_value
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.estimators.base import as_events, clone
from asami_prob.estimators.discrepancy import Discrepancy, resolve_bands
from asami_prob.estimators.units import sensor_in_units
from asami_prob.io import load_models, save_models
from asami_prob.models import GaussianLinearModel, Polynomial
from asami_prob.models.gaussian import PinnedDiscrepancy
from asami_prob.models.sandwich import Sandwich, sandwich_covariance
from asami_prob.sims import Aibo
from asami_prob.sims.base import GroundTruth


# ---- coverage.py ---------------------------------------------------------------------------------
def test_z_value_is_the_two_sided_normal_quantile():
    assert z_value(0.95) == pytest.approx(1.959963985, abs=1e-9)
    assert z_value(0.5) == pytest.approx(0.674489750, abs=1e-9)
    for bad in (0.0, 1.0, -0.1, 1.5):
        with pytest.raises(ValueError, match="level must be in"):
            z_value(bad)


def _linear_truth(**extra):
    # W(o) = 2 o + 1 at o = 0..4; commands -1, 1 with rates -2, 2
    o = np.arange(5.0)
    return GroundTruth(commands=np.array([-1.0, 1.0]), velocities=np.array([-2.0, 2.0]), states=2 * o + 1,
                       observations=o, **extra)


def test_truth_in_pinned_gauge_by_hand():
    # references o1 = 1, o2 = 3: W(o1) = 3, W(o2) = 7; span D = 8, so W_g = 8 (W - 3) / 4 = 2 (W - 3), v_g = 2 v
    sensor, action = truth_in_gauge(_linear_truth(), gauge="pinned", references=(1.0, 3.0), span=8.0)
    np.testing.assert_allclose(sensor, [-4.0, 0.0, 4.0, 8.0, 12.0], atol=1e-12)
    np.testing.assert_allclose(action, [-4.0, 4.0], atol=1e-12)


def test_truth_in_affine_gauge_recovers_an_affinely_related_model():
    # S = (W - 1) / 2 exactly: the least-squares map is W = 1 + 2 S, the truth in S's gauge is S itself
    s = GaussianLinearModel(Polynomial(1, domain=(0.0, 4.0)), 2.0, np.array([2.0]), covariance=np.eye(2))
    sensor, action = truth_in_gauge(_linear_truth(), gauge="affine", sensor_model=s)
    np.testing.assert_allclose(sensor, s(np.arange(5.0)), atol=1e-10)
    np.testing.assert_allclose(action, [-1.0, 1.0], atol=1e-10)


def test_truth_in_gauge_with_a_drift_compares_the_shape():
    truth = _linear_truth(drift_states=np.array([0.0, 1.0]), drift_rates=np.array([0.0, -0.1]))
    a = lambda c: 2.0 * np.asarray(c) + 5.0  # noqa: E731 - the level 5 is not identifiable: only the shape is compared
    _, action = truth_in_gauge(truth, gauge="pinned", references=(1.0, 3.0), span=4.0, action_model=a)
    np.testing.assert_allclose(action, [3.0, 7.0], atol=1e-12)
    with pytest.raises(ValueError, match="needs the action model"):
        truth_in_gauge(truth, gauge="pinned", references=(1.0, 3.0), span=4.0)


def test_truth_in_gauge_rejects_bad_inputs():
    truth = _linear_truth()
    with pytest.raises(ValueError, match="gauge must be"):
        truth_in_gauge(truth, gauge="bogus")
    with pytest.raises(ValueError, match="needs the references"):
        truth_in_gauge(truth, gauge="pinned")
    with pytest.raises(ValueError, match="outside the truth's readings"):
        truth_in_gauge(truth, gauge="pinned", references=(1.0, 30.0))


def test_band_coverage_counts_by_hand():
    # truth in gauge (references 0, 4, span 8): W_g = 2 W - 2 = 4 o, v_g = 2 v = -4, 4
    truth = _linear_truth()
    # sensor: S = 4 o + 0.1 (std 0.1 everywhere: |z| = 1: inside 95 %, outside 50 %), pinned-gauge check aside
    s = GaussianLinearModel(Polynomial(1, domain=(0.0, 4.0)), 8.1, np.array([8.0]), covariance=np.diag([0.01, 0.0]))
    # action: A = 4 c + 0.05, std 0.1: |z| = 0.5 <= 0.674: inside both
    a = GaussianLinearModel(Polynomial(1, domain=(-1.0, 1.0)), 0.05, np.array([4.0]), covariance=np.diag([0.01, 0.0]))
    c = band_coverage(s, a, truth, gauge="pinned", references=(0.0, 4.0), span=16.0)
    np.testing.assert_allclose(c.sensor_z, np.ones(5), atol=1e-9)
    np.testing.assert_allclose(c.action_z, [0.5, 0.5], atol=1e-9)
    assert (c.sensor, c.action, c.n_sensor, c.n_action) == ((0, 5), (2, 2), 5, 2)
    assert c.fraction("sensor", 0.95) == 1.0 and c.fraction("sensor", 0.5) == 0.0 and c.fraction("action", 0.5) == 1.0
    assert isinstance(c, BandCoverage)


def test_band_coverage_counts_an_exact_point_with_a_zero_band_as_covered():
    truth = _linear_truth()
    zero = np.zeros((2, 2))
    s = GaussianLinearModel(Polynomial(1, domain=(0.0, 4.0)), 8.0, np.array([8.0]), covariance=zero)
    a = GaussianLinearModel(Polynomial(1, domain=(-1.0, 1.0)), 0.0, np.array([4.0]), covariance=zero)
    c = band_coverage(s, a, truth, gauge="pinned", references=(0.0, 4.0), span=16.0)
    assert c.sensor == (5, 5) and c.action == (2, 2)


# ---- the discrepancy term and the gauge ---------------------------------------------------------
def test_pinned_discrepancy_by_hand():
    d = PinnedDiscrepancy(2.0, (1.0, 3.0), 0.125)
    # b(x) = (x - 1)(3 - x) / 4 inside, |x - nearer| / 2 outside
    x = np.array([1.0, 2.0, 3.0, 0.0, 5.0])
    b = np.array([0.0, 0.25, 0.0, 0.5, 1.0])
    np.testing.assert_allclose(PinnedDiscrepancy.shape(x, (3.0, 1.0)), b)
    np.testing.assert_allclose(d.std(x), 2.0 * np.sqrt(b / 0.125))
    assert float(d) == 2.0 and d > 0
    scaled = -3.0 * d  # the units' map: abs(factor) * level, shape kept
    assert isinstance(scaled, PinnedDiscrepancy) and float(scaled) == 6.0 and scaled.references == d.references
    back = pickle.loads(pickle.dumps(d))
    assert isinstance(back, PinnedDiscrepancy) and back.references == d.references and back.mean_shape == d.mean_shape
    for args, match in (((-1.0, (0, 1), 1.0), "level"), ((1.0, (2.0, 2.0), 1.0), "distinct"),
                        ((1.0, (0, 1), 0.0), "mean_shape")):
        with pytest.raises(ValueError, match=match):
            PinnedDiscrepancy(*args)


def test_gaussian_model_rejects_a_bad_discrepancy():
    basis = Polynomial(1, domain=(0.0, 1.0))
    with pytest.raises(ValueError, match="nonnegative"):
        GaussianLinearModel(basis, 0.0, np.array([1.0]), covariance=np.eye(2), discrepancy=-1.0)
    with pytest.raises(TypeError, match="discrepancy must be a number"):
        GaussianLinearModel(basis, 0.0, np.array([1.0]), covariance=np.eye(2), discrepancy="large")


@pytest.fixture(scope="module")
def aibo_fits():
    log = Aibo().simulate(40.0, seed=32)
    plain = KalmanASAMI(Polynomial(3), Polynomial(4), span=2.5, bands="coefficients").fit(log)
    rich = KalmanASAMI(Polynomial(3), Polynomial(4), span=2.5, bands="discrepancy").fit(log)
    return log, plain, rich


def test_discrepancy_leaves_the_means_bit_identical(aibo_fits):
    log, plain, rich = aibo_fits
    o = np.linspace(*plain.sensor_model.basis.domain, 101)
    c = np.linspace(-1.0, 1.0, 41)
    assert np.array_equal(plain.sensor_model(o), rich.sensor_model(o))
    assert np.array_equal(plain.action_model(c), rich.action_model(c))
    assert np.array_equal(plain.sensor_model.coefficient_std(o), rich.sensor_model.coefficient_std(o))
    assert np.array_equal(plain.sensor_model.std(o), plain.sensor_model.coefficient_std(o))
    assert np.array_equal(plain.history.state, rich.history.state)


def test_discrepancy_widens_the_bands_everywhere(aibo_fits):
    _, _, rich = aibo_fits
    o = np.linspace(*rich.sensor_model.basis.domain, 101)
    c = np.linspace(-1.0, 1.0, 41)
    for model, x in ((rich.sensor_model, o), (rich.action_model, c)):
        assert np.all(model.std(x) >= model.coefficient_std(x))
        assert np.mean(model.std(x) > 1.5 * model.coefficient_std(x)) > 0.5  # not a rounding: the term is there
    assert isinstance(rich.sensor_model.discrepancy, PinnedDiscrepancy) and rich.sensor_model.discrepancy > 0
    assert rich.action_model.discrepancy > 0


def test_discrepancy_is_zero_at_the_pinned_references(aibo_fits):
    """The pinned gauge defines S(o1) = 0, S(o2) = span: no uncertainty there, with or without the term."""
    log, _, rich = aibo_fits
    o1, o2 = rich.references_
    np.testing.assert_allclose(rich.sensor_model(np.array([o1, o2])), [0.0, 2.5], atol=1e-10)
    np.testing.assert_allclose(rich.sensor_model.std(np.array([o1, o2])), [0.0, 0.0], atol=1e-7)
    # and in user units (the units' map scales the term and keeps its zeros)
    inside = log.observation[np.isfinite(log.observation)]
    units = ((float(np.quantile(inside, 0.2)), 100.0), (float(np.quantile(inside, 0.8)), 900.0))
    in_units = KalmanASAMI(Polynomial(3), Polynomial(4), span=2.5, bands="discrepancy", units=units).fit(log)
    np.testing.assert_allclose(in_units.sensor_model.std(np.array([o1, o2])), [0.0, 0.0], atol=1e-5)
    mid = np.array([0.5 * (o1 + o2)])
    assert in_units.sensor_model.std(mid)[0] > in_units.sensor_model.coefficient_std(mid)[0]


def test_bands_option_survives_clone_and_pickle(aibo_fits):
    _, _, rich = aibo_fits
    assert clone(rich).bands == "discrepancy"
    custom = KalmanASAMI(Polynomial(3), Polynomial(4), bands=Discrepancy(extra_degree=2))
    assert clone(custom).bands == Discrepancy(extra_degree=2)
    back = pickle.loads(pickle.dumps(rich))
    o = np.linspace(*rich.sensor_model.basis.domain, 11)
    assert back.bands == "discrepancy"
    assert np.array_equal(back.sensor_model.std(o), rich.sensor_model.std(o))


def test_the_means_never_compute_the_discrepancy(aibo_fits, tmp_path):
    """fit stores what the estimate needs; means, units and pickling leave it uncomputed; saving computes it."""
    log, _, rich = aibo_fits
    o = np.linspace(*rich.sensor_model.basis.domain, 11)
    fresh = KalmanASAMI(Polynomial(3), Polynomial(4), span=2.5, bands="discrepancy").fit(log)
    s, a = fresh.sensor_model, fresh.action_model
    s(o), a(o), s.intercept, s.coefficients, s.coefficient_std(o), a.coefficient_std(o)
    units = ((30.0, 100.0), (50.0, 900.0))
    in_units = KalmanASAMI(Polynomial(3), Polynomial(4), span=2.5, bands="discrepancy", units=units).fit(log)
    in_units.sensor_model(o), in_units.action_model(o)
    back, model_back = pickle.loads(pickle.dumps(fresh)), pickle.loads(pickle.dumps(s))
    assert not fresh._bands_estimate.computed and not in_units._bands_estimate.computed
    assert s.pending_discrepancy is not None and in_units.sensor_model.pending_discrepancy is not None
    # the first band computes it, once for both models, and the numbers are those of the eager estimate
    assert np.array_equal(s.std(o), rich.sensor_model.std(o))
    assert fresh._bands_estimate.computed and a.pending_discrepancy is not None  # a's view resolves from the shared result
    assert np.array_equal(a.std(o), rich.action_model.std(o)) and a.pending_discrepancy is None
    assert np.array_equal(back.sensor_model.std(o), s.std(o)) and np.array_equal(model_back.std(o), s.std(o))
    # the file carries the term: the loaded models' bands are the fitted ones, zero at the references included
    for estimator in (back, in_units):
        save_models(tmp_path / "m.json", estimator, log=log)
        learned = load_models(tmp_path / "m.json")
        assert estimator._bands_estimate.computed
        for loaded, fitted in ((learned.sensor_model, estimator.sensor_model), (learned.action_model, estimator.action_model)):
            assert np.array_equal(loaded(o), fitted(o)) and np.array_equal(loaded.std(o), fitted.std(o))
        assert isinstance(learned.sensor_model.discrepancy, PinnedDiscrepancy)
    assert fresh.bands_estimate_[0] == rich.bands_estimate_[0] == s.discrepancy
    eager = Discrepancy().estimate(rich, as_events(log))
    assert eager[:3] == rich.bands_estimate_[:3]
    # in user units the term is the own-units one scaled by the map's b, as an eager map of the computed model
    b = float(np.diff(in_units.sensor_model(np.array([30.0, 50.0])))[0] / np.diff(s(np.array([30.0, 50.0])))[0])
    np.testing.assert_allclose(float(in_units.sensor_model.discrepancy), abs(b) * float(s.discrepancy), rtol=1e-12)
    assert np.array_equal(in_units.sensor_model.std(o), sensor_in_units(s, *in_units._unit_map()).std(o))


@pytest.mark.filterwarnings("ignore:fit. the action model is not determined")  # 20 s of the Aibo: a short log
def test_a_model_taken_before_streaming_on_keeps_its_band(aibo_fits):
    """Snapshot semantics: the estimate is that of the fit, whenever it is computed."""
    log, _, _ = aibo_fits
    n = len(log.t) // 2
    events = as_events(log)
    head = type(events)(*(column[:n] for column in events))
    reference = KalmanASAMI(Polynomial(3), Polynomial(4), span=2.5, bands="discrepancy").fit(head)
    o = np.linspace(*reference.sensor_model.basis.domain, 11)
    want_s, want_a = reference.sensor_model.std(o), reference.action_model.std(o)
    k = KalmanASAMI(Polynomial(3), Polynomial(4), span=2.5, bands="discrepancy").fit(head)
    s, a = k.sensor_model, k.action_model  # taken now, band not computed yet
    for t, command, observation in zip(events.t[n:], events.command[n:], events.observation[n:]):
        if np.isfinite(command):
            k.on_command(float(t), float(command))
        if np.isfinite(observation):
            k.on_observation(float(t), float(observation))
    assert not np.array_equal(k.sensor_model(o), s(o))  # the estimator has moved on
    assert np.array_equal(s.std(o), want_s) and np.array_equal(a.std(o), want_a)


def test_bad_bands_raise_clear_errors():
    with pytest.raises(TypeError, match="bands must be"):
        resolve_bands("sandwich")
    with pytest.raises(TypeError, match="bands must be"):
        KalmanASAMI(Polynomial(3), Polynomial(4), bands="wide").fit(Aibo().simulate(5.0, seed=1))
    with pytest.raises(ValueError, match="extra_degree must be a positive integer"):
        Discrepancy(extra_degree=0)
    with pytest.raises(ValueError, match="extra_centers must be a positive integer"):
        Discrepancy(extra_centers=True)
    with pytest.raises(TypeError, match="bands must be None, 'sandwich'"):
        ClassicASAMI(Polynomial(3), Polynomial(4), bands="discrepancy").fit(Aibo().simulate(5.0, seed=1))
    with pytest.raises(ValueError, match="blocks must be None or a positive integer"):
        Sandwich(blocks=0)
    with pytest.raises(ValueError, match="shapes do not match"):
        sandwich_covariance(np.ones((3, 2)), np.ones(4), np.ones(4), np.ones(2))
    assert resolve_bands("coefficients") is None and resolve_bands("discrepancy") == Discrepancy()


# ---- classic ASAMI's sandwich --------------------------------------------------------------------
def _numpy_sandwich(x, y, d, groups):
    """An independent sandwich: the WLS solution, then bread (X'DX)^-1, meat sum over groups of s_g s_g'."""
    xtdx = x.T @ (d[:, None] * x)
    b = np.linalg.solve(xtdx, x.T @ (d * y))
    e = y - x @ b
    meat = np.zeros_like(xtdx)
    for g in groups:
        s = (d[g] * e[g]) @ x[g]
        meat += np.outer(s, s)
    bread = np.linalg.inv(xtdx)
    return b, bread @ meat @ bread


def test_sandwich_covariance_against_numpy_on_a_tiny_regression():
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 1.0, 12)
    x = np.column_stack([np.ones(12), t, t * t])
    y = 1.0 + 2.0 * t + rng.normal(0.0, 0.1 + t, 12)
    d = 0.9 ** np.arange(11, -1, -1.0)
    b, hc0 = _numpy_sandwich(x, y, d, [[k] for k in range(12)])
    np.testing.assert_allclose(sandwich_covariance(x, y, d, b), hc0, rtol=1e-10)
    _, block = _numpy_sandwich(x, y, d, [range(0, 4), range(4, 8), range(8, 12)])
    np.testing.assert_allclose(sandwich_covariance(x, y, d, b, blocks=3), block, rtol=1e-10)


def test_classic_sandwich_is_the_sensor_regressions_sandwich():
    log = Aibo().simulate(30.0, seed=3)
    est = ClassicASAMI(Polynomial(3), Polynomial(4), bands=Sandwich(blocks=None)).fit(log)
    plain = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log)
    o = log.observation[np.isfinite(log.observation)]
    assert np.array_equal(est.sensor_model(o), plain.sensor_model(o))  # the bands leave the fit alone
    assert not hasattr(plain.sensor_model, "std") and clone(est).bands == Sandwich(blocks=None)
    assert ClassicASAMI(Polynomial(3), Polynomial(4), bands="sandwich").bands == "sandwich"
    # the sensor regression (Eqs. 1-2): rows [1, psi(obs)], targets W_a after the pull, weights gamma**age
    x = np.column_stack([np.ones(o.size), est.sensor_model.basis.features(o)])
    y = est.history.state
    d = est._forgetting.per_observation ** np.arange(o.size - 1, -1, -1, dtype=float)
    b, expected = _numpy_sandwich(x, y, d, [[k] for k in range(o.size)])
    np.testing.assert_allclose(np.r_[est.sensor_model.intercept, est.sensor_model.coefficients], b, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(est.sensor_model.covariance, expected, rtol=1e-4, atol=1e-12 * np.abs(expected).max())
    assert est.action_model.covariance.shape == (5, 5) and np.all(np.isfinite(est.action_model.std([-1.0, 0.0, 1.0])))


# ---- coverage over short fixed-seed trials ------------------------------------------------------
#: The Aibo's 100 % coverage on report seeds 6000-6099 (docs/uncertainty.md, benchmarks/band_coverage.py):
#: (sensor 50 %, sensor 95 %, action 50 %, action 95 %) of bands="discrepancy" and of the coefficients alone.
AIBO_DISCREPANCY = (0.39, 0.68, 0.41, 0.94)
AIBO_COEFFICIENTS = (0.08, 0.21, 0.09, 0.27)


def test_aibo_coverage_stays_where_the_benchmark_measured_it():
    """Eight Aibo trials (seeds 7000-7007, neither tuning nor report seeds), the full trial each.

    Per trial the covered fraction f_i is in [0, 1] with mean p, so its variance is at most
    p (1 - p) (all or nothing): the mean of n trials is within 3 sqrt(p (1 - p) / n) of p but for
    0.3 % of the draws (Chebyshev would say 11 %; the trials are independent and the mean of eight
    is close to normal). p is the benchmark's measurement on report seeds; the test fails if the
    coverage leaves that band, not if it misses issue 24's targets (which it does for the sensor,
    docs/uncertainty.md).
    """
    aibo = Aibo()
    truth = aibo.ground_truth()
    n = 8
    fractions = {"discrepancy": [], "coefficients": []}
    for seed in range(7000, 7000 + n):
        fit = KalmanASAMI(Polynomial(3), Polynomial(4), bands="discrepancy").fit(
            aibo.simulate(aibo.trial_duration, seed=[seed, 1]))
        gauge = dict(gauge="pinned", references=fit.references_, span=fit.span, domain=aibo)
        s, a = fit.sensor_model, fit.action_model
        for name, (s_, a_) in (("discrepancy", (s, a)), ("coefficients", (
                GaussianLinearModel(s.basis, s.intercept, s.coefficients, covariance=s.covariance),
                GaussianLinearModel(a.basis, a.intercept, a.coefficients, covariance=a.covariance)))):
            c = band_coverage(s_, a_, truth, **gauge)
            fractions[name].append([c.fraction("sensor", 0.5), c.fraction("sensor", 0.95),
                                    c.fraction("action", 0.5), c.fraction("action", 0.95)])
    for name, expected in (("discrepancy", AIBO_DISCREPANCY), ("coefficients", AIBO_COEFFICIENTS)):
        measured = np.mean(fractions[name], axis=0)
        p = np.array(expected)
        tolerance = 3.0 * np.sqrt(p * (1.0 - p) / n)
        assert np.all(np.abs(measured - p) <= tolerance), (name, measured.round(3), p, tolerance.round(3))
    # the discrepancy bands cover more than the coefficients' at every level, trial by trial
    assert np.all(np.array(fractions["discrepancy"]) >= np.array(fractions["coefficients"]))


def test_a_bad_discrepancy_in_a_models_file_is_named(aibo_fits, tmp_path):
    import json

    from asami_prob.io import ModelFileError

    log, _, rich = aibo_fits
    save_models(tmp_path / "m.json", rich, log=log)
    document = json.loads((tmp_path / "m.json").read_text())
    assert document["models"]["sensor"]["discrepancy"]["references"] == list(rich.references_)
    for change, pattern in ((lambda d: d.update(level=-1.0), r"models\.sensor\.discrepancy: level must be"),
                            (lambda d: d.update(mean_shape=0.0), r"models\.sensor\.discrepancy: mean_shape must be"),
                            (lambda d: d.pop("level"), r"missing field 'models\.sensor\.discrepancy\.level'")):
        damaged = json.loads(json.dumps(document))
        change(damaged["models"]["sensor"]["discrepancy"])
        (tmp_path / "bad.json").write_text(json.dumps(damaged))
        with pytest.raises(ModelFileError, match=pattern):
            load_models(tmp_path / "bad.json")


# ---- coverage against issue 24's targets, with a tolerance from the trials' own statistics --------
#: Trials per domain (seeds 7000-7099: neither tuning nor report seeds), the full run each.
TARGET_TRIALS = 100
#: Issue 24's targets: the 50 % bands cover 40-60 % of the points, the 95 % bands 90-98 %.
TARGETS = {0.5: (0.40, 0.60), 0.95: (0.90, 0.98)}


@pytest.fixture(scope="module")
def target_records():
    from asami_prob.experiments.coverage_trials import run_cached

    return {name: [run_cached(name, 7000 + i, fractions=(1.0,)) for i in range(TARGET_TRIALS)]
            for name in ("aibo", "temperature", "throttle")}


def coverage_in_band(records, which: str, level: float, scale: float = 1.0) -> tuple:
    """(whether the pooled coverage is inside the target band widened by the tolerance, coverage, tolerance).

    The trial is the unit (one trial's points are correlated): the tolerance is 3 s / sqrt(n), s the
    standard deviation of the n per-trial covered fractions, floored by the binomial standard
    deviation sqrt(p (1 - p) / m) of one trial's m points at the band's nearer edge p (so that n
    trials that agree exactly are not given a zero tolerance). ``scale`` multiplies every band
    (the check's own test: a shrunk band must fail it).
    """
    from asami_prob.experiments.coverage_trials import pooled_coverage, trial_fractions

    low, high = TARGETS[level]
    options = dict(discrepancy_scale=scale, coefficient_scale=scale)
    p, _, n = pooled_coverage(records, which, 1.0, level, **options)
    per_trial = trial_fractions(records, which, 1.0, level, **options)
    edge = min(max(p, low), high)
    m = len(records[0]["fractions"]["1.0"][which]["error"])
    s = max(float(np.std(per_trial, ddof=1)), np.sqrt(edge * (1.0 - edge) / m))
    tolerance = 3.0 * s / np.sqrt(n)
    return low - tolerance <= p <= high + tolerance, p, tolerance


#: (domain, model, level) where the report seeds meet the target at the end of the run (docs/uncertainty.md)
MET = [("aibo", "action", 0.5), ("aibo", "action", 0.95), ("temperature", "sensor", 0.95),
       ("temperature", "action", 0.95), ("throttle", "action", 0.5)]
#: and where they miss it (the test fails when one of them comes inside: the docs are then out of date)
MISSED = [("aibo", "sensor", 0.95), ("temperature", "sensor", 0.5), ("throttle", "sensor", 0.5)]


@pytest.mark.parametrize("domain, which, level", MET)
def test_coverage_is_inside_issue_24s_band(target_records, domain, which, level):
    inside, p, tolerance = coverage_in_band(target_records[domain], which, level)
    assert inside, (domain, which, level, round(p, 3), TARGETS[level], round(tolerance, 3))


@pytest.mark.parametrize("domain, which, level", MISSED)
def test_known_misses_are_still_outside_the_band(target_records, domain, which, level):
    inside, p, tolerance = coverage_in_band(target_records[domain], which, level)
    assert not inside, f"{domain} {which} {level}: {p:.3f} is inside {TARGETS[level]} +- {tolerance:.3f}: update docs/uncertainty.md"


def test_the_coverage_check_fails_a_shrunk_band(target_records):
    """The check has the power to fail: every band of MET at half its width leaves the tolerance."""
    for domain, which, level in MET:
        inside, p, tolerance = coverage_in_band(target_records[domain], which, level, scale=0.5)
        assert not inside, (domain, which, level, round(p, 3), round(tolerance, 3))
