"""Settings that mean the same on any machine: the time unit and the frame rate.

A log whose times are multiplied by 60 is the same motion in another time unit. Estimators whose
settings are all stated in time (or derived from the log) must give the same sensor model, and an
action model divided by 60, in any fixed gauge.
"""

from __future__ import annotations

import numpy as np
import pytest

from asami_prob import Log
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import evaluate, floors
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo

SCALE = 60.0


@pytest.fixture(scope="module")
def log():
    return Aibo().simulate(120.0, seed=41)


def rescaled(log: Log, factor: float) -> Log:
    return Log(t=log.t * factor, command=log.command, observation=log.observation, state=log.state)


def test_classic_in_time_form_is_invariant_to_the_time_unit(log):
    """half_life, pull_rate and t_start in the log's unit: the same fit, to rounding.

    The ramp-up integrates A0(c) = c per time unit, so W itself comes out 60 times larger in the
    slower unit (the classic estimator's gauge is set by A0): S' = 60 S and A' = 60 A / 60 = A,
    which in any fixed unit is the same sensor model and the action model divided by 60.
    """
    a = ClassicASAMI(Polynomial(3), Polynomial(4), t_start=20.0, half_life=34.6, pull_rate=0.678).fit(log)
    b = ClassicASAMI(
        Polynomial(3), Polynomial(4), t_start=20.0 * SCALE, half_life=34.6 * SCALE, pull_rate=0.678 / SCALE,
        snapshot_interval=10.0 * SCALE,
    ).fit(rescaled(log, SCALE))
    obs = np.linspace(20.0, 50.0, 7)
    commands = np.linspace(-300.0, 300.0, 7)
    np.testing.assert_allclose(b.sensor_model(obs), SCALE * a.sensor_model(obs), rtol=1e-8)
    np.testing.assert_allclose(b.action_model(commands), a.action_model(commands), rtol=1e-8, atol=1e-8)


def test_classic_in_the_papers_form_depends_on_the_frame_rate_not_the_unit(log):
    """gamma and lam are per observation: free of the time unit (t_start scaled), tied to the frame rate."""
    a = ClassicASAMI(Polynomial(3), Polynomial(4), t_start=20.0).fit(log)
    b = ClassicASAMI(Polynomial(3), Polynomial(4), t_start=20.0 * SCALE).fit(rescaled(log, SCALE))
    obs = np.linspace(20.0, 50.0, 7)
    np.testing.assert_allclose(b.sensor_model(obs), SCALE * a.sensor_model(obs), rtol=1e-8)


def test_classic_default_ramp_up_is_stated_in_readings_so_any_unit_fits():
    """Issue 23's classic crashes: the default t_start (then 20, read in the log's unit) was 20
    minutes on a log in minutes, and a log shorter than that had no action model. The default is
    now the time of the START_READINGS-th reading: a 3-minute log in minutes fits, with the same
    sensor model as in seconds, and the old setting still says why it cannot."""
    from asami_prob.estimators.classic import START_READINGS

    log = Aibo().simulate(180.0, seed=41)
    minutes = rescaled(log, 1.0 / SCALE)
    with pytest.raises(ValueError, match="no action model yet"):
        ClassicASAMI(Polynomial(3), Polynomial(4), t_start=20.0).fit(minutes).action_model
    a = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log)
    b = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(minutes)
    t = log.t[np.isfinite(log.observation)]
    assert a.t_start_ == t[START_READINGS - 1] - log.t[0]
    np.testing.assert_allclose(b.t_start_ * SCALE, a.t_start_, rtol=1e-12)
    obs = np.linspace(20.0, 50.0, 7)
    # times divided by 60 are not exact in floating point: rounding's 1e-7 (the test above multiplies)
    np.testing.assert_allclose(b.sensor_model(obs), a.sensor_model(obs) / SCALE, rtol=1e-6)
    commands = np.linspace(-300.0, 300.0, 7)
    np.testing.assert_allclose(b.action_model(commands), a.action_model(commands), rtol=1e-6, atol=1e-8)  # (W / 60) per minute


def test_the_two_forms_do_not_mix():
    with pytest.raises(ValueError, match="not both"):
        ClassicASAMI(Polynomial(3), Polynomial(4), gamma=0.99, half_life=10.0).reset((0, 1), (0, 1))
    with pytest.raises(ValueError, match="not both"):
        ClassicASAMI(Polynomial(3), Polynomial(4), lam=0.1, pull_rate=1.0).reset((0, 1), (0, 1))
    with pytest.raises(ValueError, match="half_life"):
        ClassicASAMI(Polynomial(3), Polynomial(4), half_life=-1.0).reset((0, 1), (0, 1))


def test_half_life_at_twenty_hertz_is_the_papers_gamma():
    """At exactly 20 Hz, half_life = 0.05 ln 2 / -ln(0.999) and pull_rate = -ln(1 - 1/30) / 0.05 are the paper's settings."""
    t = np.arange(0.0, 60.0, 0.05)
    rng = np.random.default_rng(3)
    command = np.where(np.arange(t.size) % 60 == 0, rng.uniform(-300, 300, t.size), np.nan)
    observation = 30.0 + 10.0 * np.sin(t / 7.0) + rng.normal(0.0, 0.5, t.size)
    log = Log(t=t, command=command, observation=observation)
    paper = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log)
    timed = ClassicASAMI(
        Polynomial(3), Polynomial(4), half_life=0.05 * np.log(2.0) / -np.log(0.999), pull_rate=-np.log(1 - 1 / 30) / 0.05
    ).fit(log)
    obs = np.linspace(20.0, 40.0, 5)
    np.testing.assert_allclose(timed.sensor_model(obs), paper.sensor_model(obs), rtol=1e-6)


def test_kalman_defaults_are_nearly_invariant_to_the_time_unit(log):
    """The self-tuned noise is equivariant; what is not: the fallback noise of the first ~20 readings
    and the prior on the action coefficients (10 D per time unit). Measured on seeds 41-43: the two
    fits' sensor models differ by at most 6.5e-4 of their range, the action models by 1.8e-3."""
    a = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    b = KalmanASAMI(Polynomial(3), Polynomial(4), snapshot_interval=10.0 * SCALE).fit(rescaled(log, SCALE))
    obs = np.linspace(20.0, 50.0, 7)
    commands = np.linspace(-300.0, 300.0, 7)
    sa, sb = a.sensor_model(obs), b.sensor_model(obs)
    va, vb = a.action_model(commands), SCALE * b.action_model(commands)
    assert np.max(np.abs(sa - sb)) < 1e-3 * np.ptp(sa)
    assert np.max(np.abs(va - vb)) < 5e-3 * np.ptp(va)


@pytest.mark.parametrize(
    "make",
    [
        lambda: KalmanASAMI(Polynomial(3), Polynomial(4)),
        lambda: ClassicASAMI(Polynomial(3), Polynomial(4), half_life=34.6, pull_rate=0.678),
    ],
    ids=["kalman", "classic-timed"],
)
def test_errors_at_10_and_40_hz_agree_within_the_statistics(make):
    """The same robot filmed at 10 Hz and at 40 Hz (6 seeds each, 150 s): mean sensor and action errors
    (ratios to the floors) differ by less than 3 standard errors of the difference."""
    figures = {}
    for hz in (10.0, 40.0):
        domain = Aibo(frame_interval=1.0 / hz)
        truth = domain.ground_truth()
        floor = floors(Polynomial(3), Polynomial(4), truth)
        rows = []
        for seed in range(500, 506):
            est = make().fit(domain.simulate(150.0, seed))
            e = evaluate(est.sensor_model, est.action_model, truth)
            rows.append((e.sensor_error / floor.sensor, e.action_error / floor.action))
        figures[hz] = np.array(rows)
    for column in (0, 1):
        x, y = figures[10.0][:, column], figures[40.0][:, column]
        se = np.sqrt(x.var(ddof=1) / x.size + y.var(ddof=1) / y.size)
        assert abs(x.mean() - y.mean()) < 3 * se, (column, x.mean(), y.mean(), se)
