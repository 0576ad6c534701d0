"""Self-tuned noise and a gauge that stray readings do not move."""

from __future__ import annotations

import math

import numpy as np
import pytest

import asami_prob.estimators.noise as noise_module
from asami_prob import Log
from asami_prob.estimators import KalmanASAMI, default_references
from asami_prob.estimators.gauge import robust_reading_range
from asami_prob.estimators.noise import FALLBACK_Q, FALLBACK_R, NoiseSettings
from asami_prob.evaluation import evaluate
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo, get_domain


def feed(settings, times, readings):
    for t, o in zip(times, readings):
        settings.observe(t, o)


def test_fixed_settings_are_used_as_given():
    s = NoiseSettings(0.3, 0.02, 1.5, secant=0.1)
    feed(s, np.arange(50.0), np.random.default_rng(0).normal(size=50))
    s.match(9.0, True)
    assert (s.r, s.q, s.reading_std()) == (0.3, 0.02, 1.5)


def test_tuned_settings_follow_the_reading_noise():
    """r = R_RATIO sigma_o |secant|, q = Q_RATIO sigma_o |secant| / sqrt(mean interval), once sigma_o is known."""
    rng = np.random.default_rng(1)
    t = np.arange(400) * 0.5
    o = 3.0 * t + rng.normal(0.0, 2.0, t.size)  # constant speed: the triples see only the noise
    s = NoiseSettings(None, None, None, secant=-0.25)
    assert (s.r, s.q) == (FALLBACK_R, FALLBACK_Q)
    feed(s, t, o)
    sigma = s.reading_std()
    # 398 triples: the std's relative standard error is about 1/sqrt(2 n) = 3.5 %; 4 sigma: 14 %
    assert sigma == pytest.approx(2.0, rel=0.14)
    # set once, from the first estimate (after the minimum of 20 triples), then left to the matching
    assert s.r > 0 and s.q > 0
    first = NoiseSettings(None, None, None, secant=-0.25)
    feed(first, t[:22], o[:22])
    sigma_w = first.reading_std() * 0.25
    assert first.r == pytest.approx(noise_module.R_RATIO * sigma_w, rel=1e-12)
    assert first.q == pytest.approx(noise_module.Q_RATIO * sigma_w / math.sqrt(0.5), rel=1e-12)


def test_matching_moves_q_towards_an_nis_of_one():
    s = NoiseSettings(0.1, None, 1.0, secant=1.0)
    feed(s, np.arange(30.0), np.zeros(30))
    q = s.q
    s.match(4.0, reading_update=True)  # innovations too large: more process noise
    assert s.q == pytest.approx(q * math.exp(noise_module.ADAPT_RATE * 3.0), rel=1e-12)
    q = s.q
    s.match(0.2, reading_update=True)
    assert s.q < q
    q = s.q
    s.match(1e9, reading_update=True)  # a gross outlier counts as NIS 9 at most
    assert s.q == pytest.approx(q * math.exp(noise_module.ADAPT_RATE * (noise_module.NIS_CLIP - 1.0)), rel=1e-12)
    q = s.q
    s.match(4.0, reading_update=False)  # pseudo-measurement updates do not move it
    assert s.q == q


def test_tuned_process_noise_is_equivariant_in_the_time_unit():
    """Times x 60: the same sigma_o and r, q divided by sqrt(60), exactly (to rounding)."""
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.04, 0.06, 200))
    o = 20.0 + 5.0 * t + rng.normal(0.0, 0.7, t.size)
    a, b = NoiseSettings(None, None, None, 0.05), NoiseSettings(None, None, None, 0.05)
    feed(a, t, o)
    feed(b, 60.0 * t, o)
    assert b.r == pytest.approx(a.r, rel=1e-9)
    assert b.q == pytest.approx(a.q / math.sqrt(60.0), rel=1e-9)


@pytest.mark.parametrize("name", ["aibo", "temperature", "throttle"])
def test_self_tuned_noise_switches_and_is_consistent_on_every_domain(name):
    """Defaults on a trial of each domain (seed 7, not a tuning seed): the reading measurement is
    reached, and the NIS of the last quarter of the run is within 1 +- 4 sqrt(2 / n); the fixed
    Aibo settings never switch on the 1 Hz temperature block (their NIS there is far below 1)."""
    domain = get_domain(name)
    log = domain.simulate(domain.trial_duration, 7)
    tuned = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    assert tuned.switch_time_ is not None
    nis = tuned.history.normalised_innovation_squared()
    last = nis[3 * nis.size // 4 :][tuned.history.reading_update[3 * nis.size // 4 :]]
    assert abs(last.mean() - 1.0) < 4 * math.sqrt(2.0 / last.size)  # measured 1.07, 1.17, 1.12 (n 754, 436, 735)
    assert evaluate(tuned.sensor_model, tuned.action_model, domain.ground_truth()).success
    if name == "temperature":
        fixed = KalmanASAMI(Polynomial(3), Polynomial(4), measurement_noise=0.2, process_noise=0.01).fit(log)
        assert fixed.switch_time_ is None
        assert fixed.history.normalised_innovation_squared()[nis.size // 2 :].mean() < 0.2


# ---- the gauge under stray readings ----------------------------------------------------------


def with_strays(log: Log, fraction: float, seed: int) -> Log:
    rng = np.random.default_rng(seed)
    observation = log.observation.copy()
    seen = np.flatnonzero(~np.isnan(observation))
    stray = rng.choice(seen, size=int(round(fraction * seen.size)), replace=False)
    observation[stray] = rng.uniform(100.0, 160.0, stray.size)
    return Log(t=log.t, command=log.command, observation=observation, state=log.state)


def test_references_do_not_move_with_stray_readings():
    clean = Aibo().simulate(150.0, 3100)
    dirty = with_strays(clean, 0.005, 3100)
    refs_clean = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(clean).references_
    refs_dirty = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(dirty).references_
    np.testing.assert_allclose(refs_dirty, refs_clean, atol=0.5)  # pixels: within half a pixel
    minmax = default_references((np.nanmin(dirty.observation), np.nanmax(dirty.observation)))
    assert minmax[1] > np.nanmax(clean.observation)  # the former rule put a reference outside the data


def test_robust_range_ignores_under_one_percent_on_each_side():
    values = np.r_[np.linspace(0.0, 1.0, 982), np.full(9, -50.0), np.full(9, 50.0)]  # 0.9 % each side
    low, high = robust_reading_range(values)
    assert 0.0 <= low < 0.05 and 0.95 < high <= 1.0
    assert robust_reading_range(np.full(5, 3.0)) is None


# ---- the robust option --------------------------------------------------------------------------


def test_robust_kalman_refuses_a_gross_outlier_and_is_unmoved_by_it():
    """A wrong detection, 12 px too big (23 -> 35 px) late in a run: the robust filter refuses it and
    leaves W alone; the plain one falls back to the pseudo-measurement, which takes it."""
    clean = Aibo().simulate(60.0, 3150)
    readings = clean.observation.copy()
    i = int(np.flatnonzero(~np.isnan(readings))[-50])
    readings[i] += 12.0
    dirty = Log(t=clean.t, command=clean.command, observation=readings, state=clean.state)
    robust = KalmanASAMI(Polynomial(3), Polynomial(4), robust=True).fit(dirty)
    plain = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(dirty)
    k = int(np.sum(~np.isnan(readings[: i + 1]))) - 1  # the outlier's row in the history
    assert robust.history.rejected[k] and not plain.history.rejected[k]
    jump = lambda est: abs(est.history.state[k] - est.history.state_from_action[k])  # noqa: E731
    assert jump(robust) == 0.0 < jump(plain)
    assert robust.history.rejected.mean() < 0.01  # clean readings are kept


def test_robust_reading_noise_resists_outliers():
    """5 % gross outliers: the plain triple estimate of sigma_o is inflated (measured on this seed 7.6
    times), the clipped one less (4.7 times): each outlier counts at most 3 running sigmas, but the
    estimate still drifts up with them; a streaming median would do better (not done)."""
    rng = np.random.default_rng(5)
    t = np.arange(4000) * 0.05
    o = 3.0 * t + rng.normal(0.0, 0.5, t.size)
    hit = rng.random(t.size) < 0.05
    o[hit] += rng.uniform(-30.0, 30.0, hit.sum())
    plain, robust = NoiseSettings(None, None, None, 1.0), NoiseSettings(None, None, None, 1.0, robust=True)
    feed(plain, t, o)
    feed(robust, t, o)
    assert plain.reading_std() > 7 * 0.5
    assert robust.reading_std() < 0.7 * plain.reading_std()


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_the_robust_gate_never_locks_the_filter_out(engine):
    """A filter whose prediction drifts away from the readings would have its gate refuse every
    reading from then on: on the temperature block (tuning seed 5001) it refused 570 of 1800 in one
    run and the fit failed. The gate refuses at most one reading in a row; the run
    then takes the next whatever its innovation, and the fit succeeds. The limit is one reading
    (``noise.MAX_REJECTIONS``, chosen on tuning seeds): the literal here, so that a change fails."""
    from asami_prob.evaluation import evaluate
    from asami_prob.sims import Temperature

    domain = Temperature()
    log = domain.simulate(domain.trial_duration, 5001)
    est = KalmanASAMI(Polynomial(3), Polynomial(4), robust=True, engine=engine).fit(log)
    rejected = est.history.rejected
    longest = run = 0
    for r in rejected:
        run = run + 1 if r else 0
        longest = max(longest, run)
    assert longest == 1
    assert evaluate(est.sensor_model, est.action_model, domain.ground_truth()).success


@pytest.mark.parametrize("engine", ["python", "compiled"])
def test_the_robust_gate_takes_every_other_reading_of_a_burst(engine):
    """Four outliers in a row (5 mm off) on the Aibo, 100 s in (the reading measurement running):
    refused, taken, refused: the gate never refuses two readings in a row."""
    from asami_prob import Log
    from asami_prob.sims import Aibo

    log = Aibo().simulate(150.0, 7)
    readings = log.observation.copy()
    rows = np.flatnonzero(~np.isnan(readings))[2000:2004]
    readings[rows] += 5.0
    dirty = Log(t=log.t, command=log.command, observation=readings)
    est = KalmanASAMI(Polynomial(3), Polynomial(4), robust=True, engine=engine).fit(dirty)
    pattern = est.history.rejected[2000:2004]
    assert pattern[0] and not pattern[1] and pattern[2]


@pytest.mark.filterwarnings("ignore:fit. the action model is not determined")  # four events: not the point here
def test_equal_readings_leave_exactly_no_reading_noise():
    """Three equal readings (a quantised sensor standing still) carry no noise: the triple residual is 0 exactly,
    not rounding error. Written o1 - (alpha o0 + beta o2), these times gave 1.1e-13 (a sigma_o of about 1e-13,
    which made r collapse and P lose positive-definiteness on random machine 5020); both implementations."""
    from asami_prob.estimators.kernels import kalman as steps
    from asami_prob.estimators.measurements import ReadingNoise

    o, times = 919.2821474398438, (0.8249044607402489, 1.947144520259808, 4.241212935873539)
    alpha, beta = (times[2] - times[1]) / (times[2] - times[0]), (times[1] - times[0]) / (times[2] - times[0])
    assert o - (alpha * o + beta * o) != 0.0  # the old form's rounding, on these very numbers
    noise = ReadingNoise(minimum=1)
    for t in times:
        noise.add(t, o)
    assert noise.count == 1 and noise.std() == 0.0
    log = Log(t=[0.0, *times], command=[1.0, np.nan, np.nan, np.nan], observation=[np.nan, o, o, o])
    est = KalmanASAMI(Polynomial(1, domain=(900.0, 940.0)), Polynomial(1, domain=(0.0, 2.0)), references=(910.0, 930.0)).fit(log)
    assert est._st[steps.NOISE_COUNT] == 1.0 and est._st[steps.NOISE_SUM] == 0.0
