import math
from dataclasses import replace

import numpy as np
import pytest

from asami_prob.cli import main
from asami_prob.evaluation import floors
from asami_prob.models import Polynomial
from asami_prob.sims import BackAndForth, Constant, Domain, Throttle, get_domain
from asami_prob.sims.throttle import TIMER_MAX_TICKS, _drag_step, motor_acceleration


def test_is_a_domain():
    assert isinstance(Throttle(), Domain) and isinstance(get_domain("throttle"), Throttle)
    assert Throttle().name == "throttle" and Throttle.trial_duration == 150.0
    assert Throttle().state_unit == "m/s" and Throttle().velocity_unit == "m/s^2"


def test_encoder_reads_the_pulse_period():
    cart = Throttle()
    assert cart.tooth_pitch == pytest.approx(2 * math.pi * 0.14 / 36)
    v = np.linspace(0.5, 20.0, 40)
    assert np.allclose(cart.period_ticks(v) * v, cart.tooth_pitch * 250_000.0, rtol=1e-12)  # counts ∝ 1/v
    truth = cart.ground_truth()
    assert truth.states.tolist() == [4.0 + 0.5 * k for k in range(17)]
    assert truth.observations[0] == pytest.approx(1527.16, abs=0.01)
    assert truth.observations[-1] == pytest.approx(509.05, abs=0.01)


def test_sensor_is_strictly_monotone_over_the_explored_range():
    speeds = np.linspace(3.5, 12.5, 901)  # every 0.01 m/s
    assert np.all(np.diff(Throttle().mean_reading(speeds)) < 0)


def test_low_speeds_saturate_at_the_timer_overflow_never_nan():
    cart = Throttle()
    assert cart.overflow_speed == pytest.approx(cart.tooth_pitch * 250_000.0 / 65535)
    assert 0.09 < cart.overflow_speed < 0.1
    rng = np.random.default_rng(1)
    for v in (0.0, 0.01, cart.overflow_speed):
        assert cart.read(v, rng) == TIMER_MAX_TICKS
    assert cart.read(0.2, rng) < TIMER_MAX_TICKS
    # a full brake held at standstill: the cart stops, stays at 0, and reads the overflow value
    stop = replace(cart, policy=Constant(-1.0)).simulate(10.0, 2)
    assert np.all(stop.state >= 0.0) and stop.state[-1] == 0.0
    obs = stop.observation[~np.isnan(stop.observation)]
    assert np.all(np.isfinite(obs)) and obs[-1] == TIMER_MAX_TICKS


def test_mean_reading_is_the_expectation_of_a_reading():
    cart = Throttle()
    rng = np.random.default_rng(0)
    readings = np.array([cart.read(7.3, rng) for _ in range(20000)])
    assert np.all(readings == np.round(readings))
    expected = float(cart.mean_reading(7.3))
    assert abs(readings.mean() - expected) < 4 * readings.std() / math.sqrt(readings.size)


def test_throttle_and_brake_curve():
    cart = Throttle()
    assert motor_acceleration(7.0, 4.0, 0.14, 200.0) == pytest.approx(1.0)
    full_drive, full_brake = float(cart.acceleration(1.0)), float(cart.acceleration(-1.0))
    assert full_drive == pytest.approx(1.0) and full_brake == pytest.approx(-2.5)
    assert -full_brake > 2 * full_drive  # the brake is stronger than the motor
    # the motor's torque curve saturates: the last quarter of travel adds little
    a = lambda c: float(cart.acceleration(c))  # noqa: E731
    assert a(1.0) - a(0.75) < 0.2 * (a(0.5) - a(0.25))
    assert a(0.5) > 0.7 * a(1.0)
    # the brake does not: it is progressive
    assert a(-1.0) - a(-0.75) < a(-0.5) - a(-0.25) < 0
    # dead band and monotonicity
    assert np.all(cart.acceleration(np.linspace(-0.05, 0.05, 21)) == 0.0)
    c = np.linspace(-1.0, 1.0, 2001)
    steps = np.diff(cart.acceleration(c))
    assert np.all(steps >= 0) and np.all(steps[np.abs(c[1:]) > 0.0505] > 0)


def test_cubic_sensor_and_quartic_action_floors():
    """Measured: 0.056 m/s of 8 m/s (0.69 %) and 0.051 m/s^2 of 3.5 m/s^2 (1.46 %)."""
    f = floors(Polynomial(3), Polynomial(4), Throttle().ground_truth())
    assert f.sensor == pytest.approx(0.05553, rel=1e-3)
    assert f.action == pytest.approx(0.05105, rel=1e-3)


def test_rolling_resistance_and_drag():
    cart = Throttle(state_dependent=True)
    g, k = 0.015 * 9.80665, 0.5 * 1.204 * 0.5 / 200.0
    assert cart.drift(np.array([4.0, 12.0])) == pytest.approx([-(g + k * 16), -(g + k * 144)])
    assert cart.drift(0.0) == 0.0  # a stopped cart does not roll backwards
    assert np.all(Throttle().drift(np.array([4.0, 12.0])) == 0.0)


def test_coasting_matches_the_closed_form():
    """With the throttle in its dead band, v' = -(a + k v^2): v = sqrt(a/k) tan(atan(v0 sqrt(k/a)) - sqrt(a k) t)."""
    cart = replace(Throttle(state_dependent=True), accel_noise=0.0, policy=Constant(0.0))
    log = cart.simulate(30.0, 5)
    a, k = 0.015 * 9.80665, 0.5 * 1.204 * 0.5 / 200.0
    v0 = log.state[0]
    expected = math.sqrt(a / k) * np.tan(math.atan(v0 * math.sqrt(k / a)) - math.sqrt(a * k) * log.t)
    assert np.max(np.abs(log.state - expected)) < 1e-9
    assert log.state[-1] < v0 - 5.0  # and the drag does slow it


def test_rk4_step_converges():
    args = (8.0, 0.7, -0.5, 0.25, 0.05, 0.147, 0.0015)
    coarse, fine = _drag_step(*args, max_step=0.05), _drag_step(*args, max_step=0.0005)
    assert abs(_drag_step(*args, max_step=0.01) - fine) < 1e-9 < abs(coarse - fine) * 10


def test_policy_is_tuned_for_each_setting():
    plain, drift = Throttle().exploration_policy, Throttle(state_dependent=True).exploration_policy
    for policy in (plain, drift):
        assert isinstance(policy, BackAndForth) and policy.max_command == 1.0
        assert not policy.positive_raises_reading  # throttle shortens the period
    assert plain != drift and replace(Throttle(), state_dependent=True).exploration_policy == drift


@pytest.mark.parametrize("state_dependent", [False, True])
def test_log_statistics(state_dependent):
    cart = Throttle(state_dependent=state_dependent)
    log = cart.simulate(150.0, seed=21)
    obs = log.observation[~np.isnan(log.observation)]
    assert np.all(obs == np.round(obs)) and obs.max() < TIMER_MAX_TICKS  # never saturated in a trial
    assert log.state.min() > 30 * cart.overflow_speed
    dt = np.diff(log.t[~np.isnan(log.observation)])
    assert 0.045 - 1e-12 <= dt.min() and dt.max() <= 0.055 + 1e-12
    assert 19.5 < obs.size / 150.0 < 20.5  # about 20 Hz
    commands = log.command[~np.isnan(log.command)]
    assert np.all(np.abs(commands) <= 1.0)
    reversals = np.count_nonzero(np.diff(np.sign(commands)) != 0)
    assert 8 <= reversals <= 18  # twice the Aibo's 6-8, with as many commands per traverse


def test_calibrate_prints_the_domains_own_figures(capsys):
    assert main(["calibrate", "throttle"]) == 0
    out = capsys.readouterr().out
    for text in ("0.05105", "0.05553", "quartic", "cubic", "4 to 12 m/s", "range 8 m/s", "-2.5 to 1 m/s^2"):
        assert text in out, text
    assert "paper" not in out


def test_sensing_lag_and_no_actuation_lag():
    """Noise off, no lag, a held throttle: v(t) = v0 + A t; with a 0.2 s sensing lag the encoder reads
    the period of v(t) - A tau (1 - exp(-t / tau))."""
    tau = 0.2
    cart = Throttle(lag=0.0, accel_noise=0.0, period_noise=0.0, sensor_lag=tau, policy=Constant(0.5),
                    initial_speed=(5.0, 5.0))
    log = cart.simulate(3.0, 4)
    slope = np.diff(log.state) / np.diff(log.t)
    np.testing.assert_allclose(slope, cart.acceleration(0.5), rtol=1e-9)
    seen = np.isfinite(log.observation)
    rate = float(cart.acceleration(0.5))
    sensed = log.state[seen] - rate * tau * (1.0 - np.exp(-log.t[seen] / tau))
    expected = np.floor(cart.period_ticks(sensed) + 0.5)
    assert np.max(np.abs(log.observation[seen] - expected)) <= 1.0
    assert np.mean(log.observation[seen] == expected) > 0.95
