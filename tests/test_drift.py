"""Rates that depend on the state: dW/dt = A(c) + D(W), the ``drift`` option of both estimators."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asami_prob import Log
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.models import AutoPolynomial, Polynomial

TAU = 120.0  # s: the plant's time constant
RATE = 0.05  # state units per second per unit of command
AMBIENT = 20.0


def newton_plant_log(seed: int, duration: float = 3600.0, reading_noise: float = 0.05) -> Log:
    """dW/dt = RATE c - (W - AMBIENT) / TAU, integrated exactly; readings o = 3 W + noise at 1 Hz.

    Commands uniform in [-1, 1], held 30 s; the truth lies in every basis used below
    (linear sensor, linear action, linear drift), so the only error is the noise.
    """
    rng = np.random.default_rng(seed)
    t, w = 0.0, AMBIENT
    times, commands, readings, states = [], [], [], []
    command = math.nan
    for k in range(int(duration)):
        t = float(k)
        if k % 30 == 0:
            command = float(rng.uniform(-1.0, 1.0))
            if w > AMBIENT + 4.0:  # keep the state in a band, from the readings alone
                command = -abs(command)
            elif w < AMBIENT - 4.0:
                command = abs(command)
            commands.append(command)
        else:
            commands.append(math.nan)
        times.append(t)
        readings.append(3.0 * w + reading_noise * rng.standard_normal())
        states.append(w)
        # exact over the next second: W_eq = AMBIENT + RATE c TAU
        w_eq = AMBIENT + RATE * command * TAU
        w = w_eq + (w - w_eq) * math.exp(-1.0 / TAU)
    return Log(t=times, command=commands, observation=readings, state=states)


def time_constant(drift_model) -> float:
    """-1 / D' for a linear drift model (its slope over its domain)."""
    low, high = drift_model.basis.domain
    rise = float(drift_model(np.array([high]))[0] - drift_model(np.array([low]))[0])
    return -(high - low) / rise


@pytest.fixture(scope="module")
def logs():
    return [newton_plant_log(seed) for seed in (11, 12, 13)]


def test_kalman_recovers_the_time_constant(logs):
    """Measured on seeds 21-25 (not these): tau within 0.05 % of 120 s, spread 0.04 % (plain Euler
    steps gave +0.4 %). Band 5 %: a wrong Jacobian or a missing drift term misses it by far more."""
    for log in logs:
        est = KalmanASAMI(Polynomial(1), Polynomial(1), drift=Polynomial(1), measurement="state").fit(log)
        assert time_constant(est.drift_model) == pytest.approx(TAU, rel=0.05)
        assert est.drift_model.std(np.array([0.0])).shape == (1,)


def test_classic_recovers_the_time_constant(logs):
    """Measured on seeds 21-25: 0.6 % above 120 s, spread 0.6 %. Band 8 % (over 10 sigma)."""
    for log in logs:
        est = ClassicASAMI(Polynomial(1), Polynomial(1), drift=Polynomial(1), gamma=1.0, t_start=60.0).fit(log)
        assert time_constant(est.drift_model) == pytest.approx(TAU, rel=0.08)


def test_the_time_constant_is_gauge_free(logs):
    """Other references and another span rescale and shift W; D's slope (1/s) does not change."""
    log = logs[0]
    a = KalmanASAMI(Polynomial(1), Polynomial(1), drift=Polynomial(1), measurement="state").fit(log)
    b = KalmanASAMI(
        Polynomial(1), Polynomial(1), drift=Polynomial(1), measurement="state", references=(55.0, 65.0), span=-3.0
    ).fit(log)
    assert time_constant(a.drift_model) == pytest.approx(time_constant(b.drift_model), rel=0.02)


def test_without_the_option_the_action_model_absorbs_the_drift(logs):
    """The command-only model cannot represent D: its action slope is biased (seeds 21-25: -18 to -28 %)."""
    log = logs[0]
    with_drift = KalmanASAMI(Polynomial(1), Polynomial(1), drift=Polynomial(1), measurement="state").fit(log)
    without = KalmanASAMI(Polynomial(1), Polynomial(1), measurement="state").fit(log)

    def slope_in_true_units(est):
        b = est.sensor_model(np.array([3.0]))[0] - est.sensor_model(np.array([0.0]))[0]  # W units per true unit
        a = est.action_model(np.array([1.0]))[0] - est.action_model(np.array([0.0]))[0]
        return a / b

    assert slope_in_true_units(with_drift) == pytest.approx(RATE, rel=0.05)
    assert abs(slope_in_true_units(without) / RATE - 1.0) > 0.15


def test_no_drift_model_without_the_option(logs):
    for est in (KalmanASAMI(Polynomial(1), Polynomial(1)), ClassicASAMI(Polynomial(1), Polynomial(1))):
        est.fit(logs[0])
        with pytest.raises(ValueError, match="construct the estimator with drift"):
            est.drift_model


def test_drift_and_degree_selection_do_not_mix(logs):
    for est in (
        KalmanASAMI(AutoPolynomial(3), Polynomial(1), drift=Polynomial(1)),
        ClassicASAMI(Polynomial(1), AutoPolynomial(3), drift=Polynomial(1)),
    ):
        with pytest.raises(ValueError, match="degree selection"):
            est.fit(logs[0])


def test_domains_table_runs_and_has_every_row(tmp_path):
    """The cross-domain command end to end, one trial per cell on short logs (the reported run is 15)."""
    import json
    from dataclasses import replace

    from asami_prob.experiments.domains import DOMAIN_SETTINGS, format_domains, run_domains, write_domains_json
    from asami_prob.sims import Temperature

    short = tuple((label, domain) for label, domain in DOMAIN_SETTINGS if label.startswith("temperature"))
    short = tuple((label, replace(domain)) for label, domain in short)
    table = run_domains(trials=1, seed=4, settings=short)
    assert [r["domain"] for r in table.rows].count("temperature, state-dependent") == 5
    text = format_domains(table)
    assert "kalman+drift" in text and "253" in text  # the true time constant of the state-dependent block
    write_domains_json(table, tmp_path / "d.json")
    rows = json.loads((tmp_path / "d.json").read_text())["rows"]
    with_drift = [r for r in rows if r["estimator"] == "kalman+drift" and r["state_dependent"]]
    assert with_drift[0]["time_constant"]["n"] == 1
    assert Temperature(state_dependent=True).time_constant == pytest.approx(with_drift[0]["true_time_constant"], rel=1e-9)


# ---- the drift prior and fit(passes=): the tank's drift fit ------------------------------------


@pytest.mark.parametrize("passes", [0, -1, 1.5, True, "2"])
def test_passes_must_be_a_positive_integer(logs, passes):
    with pytest.raises(ValueError, match="passes must be None or an integer >= 1"):
        KalmanASAMI(Polynomial(1), Polynomial(1), drift=Polynomial(1), passes=passes).fit(logs[0])


def test_one_pass_is_the_single_replay(logs):
    """passes=1 is fit's single replay, bit for bit: without drift it is the default (main's fit,
    pinned in test_pinned.py); with drift, passes=2 moves the coefficients (its second pass starts from them)."""
    log = logs[0]
    default = KalmanASAMI(Polynomial(1), Polynomial(1)).fit(log)
    one = KalmanASAMI(Polynomial(1), Polynomial(1), passes=1).fit(log)
    np.testing.assert_array_equal(one.filter_.x, default.filter_.x)
    np.testing.assert_array_equal(one.filter_.P, default.filter_.P)
    np.testing.assert_array_equal(one.history.innovation, default.history.innovation)
    drift_one = KalmanASAMI(Polynomial(1), Polynomial(1), drift=Polynomial(1), measurement="state", passes=1).fit(log)
    drift_two = KalmanASAMI(Polynomial(1), Polynomial(1), drift=Polynomial(1), measurement="state").fit(log)
    assert not np.array_equal(drift_one.filter_.x, drift_two.filter_.x)
    assert time_constant(drift_two.drift_model) == pytest.approx(TAU, rel=0.05)


def test_drift_prior_std_is_a_slope_per_reading_interval():
    """1 / (DRIFT_PRIOR_READINGS interval) in D' per unit feature slope; time-equivariant (the doctest too)."""
    import doctest

    from asami_prob.estimators import kalman_extended
    from asami_prob.estimators.kalman_extended import DRIFT_PRIOR_READINGS, drift_prior_std

    failures, _ = doctest.testmod(kalman_extended, verbose=False)
    assert failures == 0
    basis = Polynomial(1, domain=(-1.0, 3.0))  # half-width 2
    np.testing.assert_allclose(drift_prior_std(basis, 1.0), [2.0 / DRIFT_PRIOR_READINGS])
    np.testing.assert_allclose(drift_prior_std(basis, 4.0), drift_prior_std(basis, 1.0) / 4.0)


def test_a_short_tank_drift_fit_has_a_stable_slope():
    """Half an hour of the tank, tuning seed 5002 (main's 2 h fit lost the slope there: D' +0.0069).

    The slope D' of the learned linear drift is negative (a stable plant) and near the oracle's (same
    bases, true state). Measured on 30 min tank logs, tuning seeds 5000-5019
    (``benchmarks/drift_probe.py --slope-only 1800 --n 20``): D'/D'_oracle median 0.95, robust spread (1.4826 MAD) 0.12
    over the 19 stable fits, one fit (5018) unstable; this seed 0.91. Band 1 +- 0.35 (3 spreads): the
    wrong modes seen are D' > 0 or ratio < 0.5; without the drift prior and the second pass this seed
    gives D'/D'_oracle = -1.68 (D' > 0) and only 7/20 seeds fall in the band (17/20 with them).
    """
    from asami_prob.evaluation import oracle_fit
    from asami_prob.sims import Tank

    log = Tank().simulate(1800.0, seed=5002)
    bare = Log(t=log.t, command=log.command, observation=log.observation)
    est = KalmanASAMI(Polynomial(3), Polynomial(4), drift=Polynomial(1)).fit(bare)
    oracle = oracle_fit(log, est.sensor_model.basis, est.action_model.basis, est.drift_model.basis)
    slope = float(np.diff(est.drift_model(np.array([0.0, 1.0])))[0])  # linear: D' (1/s, gauge-free)
    slope_oracle = float(np.diff(oracle.drift_model(np.array([300.0, 700.0])))[0]) / 400.0
    assert slope < 0.0
    assert slope / slope_oracle == pytest.approx(1.0, abs=0.35)


def test_the_earlier_passes_do_not_warn_again(logs):
    """fit's warnings are the last pass's: a flagged reading is reported once with passes=2, as with passes=1."""
    import warnings

    log = logs[0]
    observation = np.array(log.observation, dtype=float)
    observation[100] = 1e9  # out of the readings' range: skipped, with a FitWarning
    bad = Log(t=log.t, command=log.command, observation=observation)
    counts = []
    for passes in (1, 2):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            KalmanASAMI(Polynomial(1), Polynomial(1), drift=Polynomial(1), passes=passes).fit(bad)
        counts.append(sum("skipped 1 value" in str(w.message) for w in caught))
    assert counts == [1, 1]
