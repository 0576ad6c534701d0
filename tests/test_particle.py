"""ParticleASAMI (issue 28): against the Kalman filter, its resampling, its seeds, its options."""

import math

import numpy as np
import pytest

from asami_prob.estimators import (GrossOutliers, KalmanASAMI, ParticleASAMI, Quantisation, Resampling, StudentT,
                                   replay)
from asami_prob.estimators.base import data_domains
from asami_prob.estimators.kernels import particle as steps
from asami_prob.estimators.kernels.jit import readable
from asami_prob.models import AutoPolynomial, Polynomial
from asami_prob.sims import Aibo

NOISE = dict(measurement_noise=0.2, process_noise=0.05)  # fixed: both filters run on the same linear-Gaussian model


@pytest.fixture(scope="module")
def short_log():
    return Aibo().simulate(20.0, seed=11)


def kalman_posterior(log, **noise):
    kf = KalmanASAMI(Polynomial(3), Polynomial(4), measurement="state", **noise).fit(log)
    return kf.joint_posterior()


def test_without_state_noise_it_is_the_kalman_filter(short_log):
    """q_W -> 0: every particle has the same noise path (0) and carries the Kalman posterior itself."""
    noise = dict(measurement_noise=0.2, process_noise=1e-12)
    mean, cov = kalman_posterior(short_log, **noise)
    pf = ParticleASAMI(Polynomial(3), Polynomial(4), n_particles=5, seed=1, **noise).fit(short_log)
    p_mean, p_cov = pf.joint_posterior()
    scale = np.sqrt(np.diag(cov))
    np.testing.assert_allclose(p_mean, mean, rtol=0, atol=1e-8 * scale.max())
    np.testing.assert_allclose(p_cov, cov, rtol=0, atol=1e-8 * cov.max())


def test_equal_to_the_kalman_filter_within_the_monte_carlo_error(short_log):
    """The linear-Gaussian case: the particle mixture is an exact Monte Carlo representation of the Kalman posterior.

    M = 8 independent runs of N = 200 particles (seeds 0-7). The Monte Carlo error of one run's mean is
    estimated from the spread of the M runs (it includes what resampling adds, which sigma / sqrt(N) alone
    does not); the mean over the runs must lie within 4 standard errors of the Kalman mean, coordinate by
    coordinate (a two-sided 4-sigma band: a false failure about 6e-5 per coordinate), and that error must be
    small against the posterior itself: at most 6 sigma_j / sqrt(N), sigma_j the Kalman posterior's standard
    deviation (the 6 allows the resampling's variance inflation, which sigma_j / sqrt(N), the error of N
    independent draws, leaves out: measured 0.9-3.8 over the coordinates here, each estimated from 8 runs to
    about 25 %). The covariance: the
    mixture's diagonal within 10 % of the Kalman's (its Monte Carlo error is of order 1 / sqrt(N) = 7 %
    relative, averaged over the 8 runs: 2.5 %).
    """
    mean, cov = kalman_posterior(short_log, **NOISE)
    sigma = np.sqrt(np.diag(cov))
    keep = sigma > 1e-9 * sigma.max()  # the two coordinates the references pin are exact in both
    n, m = 200, 8
    runs = [ParticleASAMI(Polynomial(3), Polynomial(4), n_particles=n, seed=s, **NOISE).fit(short_log).joint_posterior()
            for s in range(m)]
    means = np.array([r[0] for r in runs])
    stds = np.array([np.sqrt(np.diag(r[1])) for r in runs])
    standard_error = means.std(axis=0, ddof=1) / math.sqrt(m)
    assert np.all(np.abs(means.mean(axis=0) - mean)[keep] <= 4.0 * standard_error[keep] + 1e-12)
    assert np.all(means.std(axis=0, ddof=1)[keep] <= 6.0 * sigma[keep] / math.sqrt(n))
    np.testing.assert_allclose(stds.mean(axis=0)[keep], sigma[keep], rtol=0.10)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_systematic_resampling_is_unbiased(engine):
    """Over u ~ U(0, 1) particle i is copied N w_i times on average, and floor(N w_i) or ceil(N w_i) times each time.

    Each count takes two neighbouring values, so its variance is at most 1/4: over M = 4000 draws the mean
    count lies within 4 * 0.5 / sqrt(M) = 0.032 of N w_i (4 sigma).
    """
    systematic = steps.systematic if engine == "compiled" else readable(steps.systematic)
    rng = np.random.default_rng(28)
    n, m = 50, 4000
    weights = rng.gamma(0.3, size=n)  # very uneven weights, some near 0
    weights /= weights.sum()
    counts = np.zeros((m, n))
    out = np.empty(n)
    for k, u in enumerate(rng.random(m)):
        systematic(weights, u, out)
        counts[k] = np.bincount(out.astype(int), minlength=n)
    expected = n * weights
    assert np.all(counts >= np.floor(expected) - 1e-9) and np.all(counts <= np.ceil(expected) + 1e-9)
    assert np.all(np.abs(counts.mean(axis=0) - expected) <= 4 * 0.5 / math.sqrt(m))
    assert np.all(counts.sum(axis=1) == n)


OPTIONS = [{}, {"likelihood": GrossOutliers(0.05)}, {"likelihood": StudentT(4.0)}, {"quantisation": Quantisation(4.0)},
           {"resampling": Resampling(1.0)}]


@pytest.mark.parametrize("options", OPTIONS, ids=["gaussian", "outliers", "student-t", "quantised", "always"])
def test_same_seed_same_models_bit_for_bit_on_both_engines_and_streaming(options):
    log = Aibo().simulate(8.0, seed=3)
    make = lambda **kw: ParticleASAMI(Polynomial(3), Polynomial(4), n_particles=16, seed=7, **options, **kw)
    first, second = make().fit(log), make().fit(log)
    readable_run = make(engine="python").fit(log)
    streamed = make(references=first.references_)
    events = log.events()
    streamed.reset(*data_domains(events))
    replay(streamed, events)
    other_seed = ParticleASAMI(Polynomial(3), Polynomial(4), n_particles=16, seed=8, **options).fit(log)
    for est in (second, readable_run, streamed):
        for name in ("sensor_model", "action_model"):
            a, b = getattr(first, name), getattr(est, name)
            assert a.coefficients.tobytes() == b.coefficients.tobytes() and a.intercept == b.intercept
            assert a.covariance.tobytes() == b.covariance.tobytes()
        assert est.history.buffer.tobytes() == first.history.buffer.tobytes()
    assert other_seed.action_model.coefficients.tobytes() != first.action_model.coefficients.tobytes()


def test_history_and_snapshots(short_log):
    pf = ParticleASAMI(Polynomial(3), Polynomial(4), n_particles=30, seed=2).fit(short_log)
    h = pf.history
    n_obs = int(np.count_nonzero(~np.isnan(short_log.observation)))
    assert len(h) == n_obs and set(ParticleASAMI.history_columns) <= set(h.columns)
    assert np.all((h.ess >= 1.0 - 1e-9) & (h.ess <= 30 + 1e-9)) and np.all(h.state_std > 0)
    assert int(h.resampled.sum()) == pf.resamples_
    assert [s.t for s in h.snapshots][:2] == [0.0, pytest.approx(10.0, abs=0.1)]
    assert pf.sensor_model.std(np.array([30.0, 50.0])).shape == (2,)


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        (dict(n_particles=0), ValueError, "n_particles"),
        (dict(n_particles=2.5), ValueError, "n_particles"),
        (dict(resampling=0.5), TypeError, "resampling"),
        (dict(likelihood="t"), TypeError, "likelihood"),
        (dict(quantisation=4.0), TypeError, "quantisation"),
        (dict(seed=-1), TypeError, "seed"),
        (dict(seed="a"), TypeError, "seed"),
        (dict(prior_std=0.0), ValueError, "prior_std"),
        (dict(engine="gpu"), ValueError, "engine"),
    ],
)
def test_bad_arguments_name_themselves(kwargs, error, message, short_log):
    with pytest.raises(error, match=message):
        ParticleASAMI(Polynomial(3), Polynomial(4), **kwargs).fit(short_log)


@pytest.mark.parametrize("make, message", [(lambda: Resampling(1.5), "threshold"), (lambda: StudentT(0.0), "dof"),
                                           (lambda: GrossOutliers(1.0), "fraction"), (lambda: Quantisation(-1.0), "step")])
def test_bad_options_name_their_field(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_degree_selection_is_refused(short_log):
    with pytest.raises(ValueError, match="Polynomial or RBF"):
        ParticleASAMI(AutoPolynomial(max_degree=4), Polynomial(4)).fit(short_log)


def test_a_run_pickled_halfway_goes_on_bit_for_bit():
    """The random streams travel with the estimator: unpickled mid-run, it draws what the original draws."""
    import pickle

    events = Aibo().simulate(6.0, seed=2).events()
    half = len(events.t) // 2

    def feed(est, part):
        for t, c, o in zip(events.t[part], events.command[part], events.observation[part]):
            if not np.isnan(c):
                est.on_command(t, c)
            if not np.isnan(o):
                est.on_observation(t, o)

    runs = []
    for _ in range(2):
        est = ParticleASAMI(Polynomial(3), Polynomial(4), n_particles=12, seed=1, references=(30.0, 50.0))
        est.reset((20.0, 60.0), (-300.0, 300.0))
        feed(est, slice(0, half))
        runs.append(est)
    runs[1] = pickle.loads(pickle.dumps(runs[1]))
    for est in runs:
        feed(est, slice(half, None))
    assert runs[0].sensor_model.coefficients.tobytes() == runs[1].sensor_model.coefficients.tobytes()
