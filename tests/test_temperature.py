import math
from dataclasses import replace

import numpy as np
import pytest

from asami_prob.cli import main
from asami_prob.evaluation import floors
from asami_prob.models import Polynomial
from asami_prob.sims import BackAndForth, Constant, Domain, Temperature, get_domain
from asami_prob.sims.temperature import (
    ADC_MAX,
    TEC_DT_MAX_K,
    TEC_I_MAX_A,
    TEC_T_HOT_K,
    TEC_V_MAX_V,
    _newton_step,
    ntc_resistance,
    tec_parameters,
)


def test_is_a_domain():
    assert isinstance(Temperature(), Domain) and isinstance(get_domain("temperature"), Temperature)
    assert Temperature().name == "temperature" and Temperature.trial_duration == 1800.0
    assert Temperature().state_unit == "°C" and Temperature().velocity_unit == "°C/s"


def test_thermistor_is_the_named_part():
    """103AT-2: 10 kΩ at 25 °C and B25/85 = ln(R25 / R85) / (1/T25 - 1/T85) = 3435 K."""
    r25, r85 = ntc_resistance(25.0), ntc_resistance(85.0)
    assert r25 == pytest.approx(10_000.0, rel=1e-12)
    beta = math.log(r25 / r85) / (1 / 298.15 - 1 / 358.15)
    assert beta == pytest.approx(3435.0, rel=1e-12)
    assert np.all(np.diff(ntc_resistance(np.linspace(-20, 80, 101))) < 0)  # an NTC


def test_peltier_parameters_from_the_ratings():
    alpha, r, k = tec_parameters(TEC_I_MAX_A, TEC_V_MAX_V, TEC_DT_MAX_K, TEC_T_HOT_K)
    assert alpha == pytest.approx(TEC_V_MAX_V / TEC_T_HOT_K)
    # consistency of the conversion: at I_max the module reaches dT_max with no load ...
    t_cold = TEC_T_HOT_K - TEC_DT_MAX_K
    assert alpha * t_cold * TEC_I_MAX_A - 0.5 * r * TEC_I_MAX_A**2 - k * TEC_DT_MAX_K == pytest.approx(0, abs=1e-9)
    # ... and I_max is the current of the largest dT (d/dI of the cooling is 0 there)
    assert alpha * t_cold - r * TEC_I_MAX_A == pytest.approx(0, abs=1e-12)
    # the implied Q_max (dT = 0) is the 50-60 W such 6 A modules are sold with
    q_max = alpha * TEC_T_HOT_K * TEC_I_MAX_A - 0.5 * r * TEC_I_MAX_A**2
    assert 50.0 < q_max < 60.0


def test_peltier_action_curve():
    block = Temperature()
    full = block.heating_rate(100.0)
    assert full == pytest.approx(0.3193, abs=1e-4) and block.heating_rate(-100.0) == pytest.approx(-0.2207, abs=1e-4)
    # heating at +100 % is stronger than cooling at -100 %, by the Joule heat
    assert full > -block.heating_rate(-100.0) * 1.4
    c = np.linspace(0.0, 100.0, 201)
    i = block.current(c)
    joule = block.peltier_resistance * i * i / block.heat_capacity
    assert np.allclose(block.heating_rate(c) + block.heating_rate(-c), joule, rtol=1e-12, atol=1e-15)
    # the driver's dead band: no current within 5 % of 0, current just outside it
    assert np.all(block.heating_rate(np.linspace(-5.0, 5.0, 41)) == 0.0)
    assert block.heating_rate(5.5) > 0 and block.heating_rate(-5.5) < 0
    # monotone, strictly outside the dead band
    c = np.linspace(-100.0, 100.0, 2001)
    steps = np.diff(block.heating_rate(c))
    assert np.all(steps >= 0) and np.all(steps[np.abs(c[1:]) > 5.05] > 0)
    # nonlinear: the rate at half command is not half the full rate
    assert block.heating_rate(50.0) < 0.5 * full


def test_sensor_is_strictly_monotone_and_far_from_the_adc_limits():
    block = Temperature()
    t = np.linspace(9.0, 41.0, 3201)  # every 0.01 °C over the explored range
    mean = block.mean_reading(t)
    assert np.all(np.diff(mean) > 0)
    counts = block.adc_value(np.array([-20.0, 80.0]))
    assert counts[0] > 150 * block.adc_noise and ADC_MAX - counts[1] > 150 * block.adc_noise
    truth = block.ground_truth()
    assert truth.states.tolist() == [10.0 + 2.5 * k for k in range(13)]
    assert truth.observations[0] == pytest.approx(1441.72, abs=0.01)
    assert truth.observations[-1] == pytest.approx(2599.19, abs=0.01)


def test_mean_reading_is_the_expectation_of_a_reading():
    block = Temperature()
    rng = np.random.default_rng(0)
    readings = np.array([block.read(23.456, rng) for _ in range(20000)])
    assert np.all(readings == np.round(readings))
    expected = float(block.mean_reading(23.456))
    assert abs(readings.mean() - expected) < 4 * readings.std() / math.sqrt(readings.size)


def test_cubic_sensor_and_quartic_action_floors():
    """Measured: 0.0038 °C of 30 °C (0.013 %) and 0.0049 °C/s of 0.54 °C/s (0.90 %)."""
    f = floors(Polynomial(3), Polynomial(4), Temperature().ground_truth())
    assert f.sensor == pytest.approx(0.003848, rel=1e-3)
    assert f.action == pytest.approx(0.004866, rel=1e-3)


def test_newton_cooling():
    block = Temperature(state_dependent=True)
    assert block.time_constant == pytest.approx(160.0 / (block.peltier_conductance + 0.09))
    assert 200.0 < block.time_constant < 300.0  # a few minutes
    assert block.drift(np.array([22.0, 47.0]))[0] == 0.0
    assert block.drift(47.0) == pytest.approx(-25.0 / block.time_constant)
    assert np.all(Temperature().drift(np.array([10.0, 40.0])) == 0.0)
    # a block left alone (0 % is in the dead band) relaxes exactly exponentially to ambient
    quiet = replace(block, rate_noise=0.0, policy=Constant(0.0))
    log = quiet.simulate(900.0, 3)
    expected = 22.0 + (log.state[0] - 22.0) * np.exp(-log.t / block.time_constant)
    assert np.max(np.abs(log.state - expected)) < 1e-10


def test_exact_step_is_continuous_through_the_resonant_case():
    x, q, target, wobble, dt = 3.0, 0.2, -0.1, 0.01, 7.0
    resonant = _newton_step(x, q, target, wobble, dt, 50.0, 50.0)
    near = _newton_step(x, q, target, wobble, dt, 50.0 * (1 + 1e-7), 50.0)
    assert resonant == pytest.approx(near, rel=1e-6)
    instant = _newton_step(x, q, target, wobble, dt, 0.0, 50.0)
    assert instant == pytest.approx(_newton_step(x, q, target, wobble, dt, 1e-9, 50.0), rel=1e-9)
    # without cooling it is the Aibo's exact lag
    free = _newton_step(x, q, target, wobble, dt, 8.0, math.inf)
    assert free[0] == pytest.approx(x + (target + wobble) * dt + (q - target) * 8.0 * (1 - math.exp(-dt / 8.0)))


def test_policy_is_tuned_for_each_setting():
    plain, drift = Temperature().exploration_policy, Temperature(state_dependent=True).exploration_policy
    for policy in (plain, drift):
        assert isinstance(policy, BackAndForth) and policy.max_command == 100.0 and policy.hold == 30.0
        assert policy.positive_raises_reading  # heating raises the counts
    assert (plain.low_reading, plain.high_reading) != (drift.low_reading, drift.high_reading)
    assert replace(Temperature(), state_dependent=True).exploration_policy == drift
    assert Temperature(policy=Constant(10.0)).exploration_policy == Constant(10.0)


def test_log_statistics():
    log = Temperature().simulate(1800.0, seed=21)
    obs = log.observation[~np.isnan(log.observation)]
    assert np.all(obs == np.round(obs)) and obs.min() >= 0 and obs.max() <= ADC_MAX
    dt = np.diff(log.t[~np.isnan(log.observation)])
    assert 0.95 - 1e-12 <= dt.min() and dt.max() <= 1.05 + 1e-12
    assert 0.98 < obs.size / 1800.0 < 1.02  # about 1 Hz
    commands = log.command[~np.isnan(log.command)]
    assert np.all(np.abs(commands) <= 100.0)
    assert 50 < commands.size < 80  # held 30 s, plus the turns
    reversals = np.count_nonzero(np.diff(np.sign(commands)) != 0)
    assert 4 <= reversals <= 10  # the Aibo's 150 s have 6-8


def test_calibrate_prints_the_domains_own_figures(capsys):
    assert main(["calibrate", "temperature"]) == 0
    out = capsys.readouterr().out
    for text in ("0.004866", "0.003848", "quartic", "cubic", "10 to 40 °C", "range 30 °C", "-0.2207 to 0.3193"):
        assert text in out, text
    assert "paper" not in out


def test_without_the_heater_lag_the_rate_is_the_command_s_at_once():
    block = Temperature(lag=0.0, rate_noise=0.0, policy=Constant(60.0))
    log = block.simulate(120.0, 1)
    slope = np.diff(log.state) / np.diff(log.t)
    np.testing.assert_allclose(slope, block.heating_rate(60.0), rtol=1e-9)


def test_sensing_lag_reads_the_lagged_temperature():
    """Noise off, no heater lag, a held command: T(t) = T0 + A t, and the sensor reads
    T(t) - A tau (1 - exp(-t / tau)), the exact lag of a ramp (rounded to counts)."""
    tau = 140.0
    block = Temperature(lag=0.0, rate_noise=0.0, adc_noise=0.0, sensor_lag=tau, policy=Constant(40.0))
    log = block.simulate(600.0, 2)
    seen = np.isfinite(log.observation)
    rate = float(block.heating_rate(40.0))
    sensed = log.state[seen] - rate * tau * (1.0 - np.exp(-log.t[seen] / tau))
    expected = np.floor(block.adc_value(sensed) + 0.5)
    assert np.max(np.abs(log.observation[seen] - expected)) <= 1.0  # a count where the lag's rounding differs
    assert np.mean(log.observation[seen] == expected) > 0.99
    # the unlagged reading runs ahead: after 600 s by A tau (1 - e^-600/140) = 13 °C, hundreds of counts
    assert block.adc_value(log.state[-1]) - log.observation[seen][-1] > 100
    # the default reads the state itself: the same log as before the setting existed
    plain = replace(block, sensor_lag=0.0).simulate(600.0, 2)
    np.testing.assert_array_equal(plain.observation[seen], np.floor(block.adc_value(log.state[seen]) + 0.5))
