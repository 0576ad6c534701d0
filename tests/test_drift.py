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
