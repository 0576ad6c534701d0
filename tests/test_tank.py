"""The water tank (``asami_prob.sims.Tank``): its physics, its sensor, its lags and its registration."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from asami_prob.sims import DOMAINS, Constant, Domain, RandomLevels, Tank, get_domain, plant
from asami_prob.sims.plant import sense_step


def test_registered_and_a_domain():
    assert isinstance(Tank(), Domain) and isinstance(get_domain("tank"), Tank) and DOMAINS["tank"] is Tank
    from asami_prob.experiments.domains import DOMAIN_SETTINGS

    assert ("tank", Tank()) in DOMAIN_SETTINGS
    assert Tank().state_dependent  # the outflow: always


def test_action_curve_dead_band_power_law_and_saturation():
    tank = Tank()
    full = tank.max_flow * 1000.0 / tank.area  # mm/s
    c = np.array([-50.0, 0.0, 10.0, 25.0, 50.0, 90.0, 95.0, 100.0])
    u = np.clip((c / 100.0 - 0.25) / (0.9 - 0.25), 0.0, 1.0)
    np.testing.assert_allclose(tank.state_velocity(c), full * u**0.8, rtol=1e-15, atol=1e-15)
    assert np.all(np.diff(tank.state_velocity(np.linspace(-10.0, 100.0, 500))) >= 0)


def test_drift_is_torricelli():
    tank = Tank()
    h = np.array([0.0, 150.0, 900.0])
    orifice = math.pi * 0.0025**2
    # m/s at h metres: -C_d a sqrt(2 g h) / area; in mm/s at h mm
    expected = -0.61 * orifice * np.sqrt(2 * 9.80665 * h / 1000.0) / tank.area * 1000.0
    np.testing.assert_allclose(tank.drift(h), expected, rtol=1e-12)
    assert tank.full_pump_level == pytest.approx((tank.state_velocity(100.0) / tank.outflow_coefficient) ** 2)


def test_sensor_is_the_divider_and_monotone():
    tank = Tank()
    h = np.linspace(0.0, 1300.0, 27)
    x = 0.2 + 2.5 * h / 1000.0
    np.testing.assert_allclose(tank.raw_response(h), 1024.0 * x / (1.0 + x), rtol=1e-13)
    truth = tank.ground_truth()
    assert np.all(np.diff(truth.observations) > 0)
    assert truth.drift_states is not None and np.array_equal(truth.drift_rates, tank.drift(truth.states))


def test_readings_average_to_the_mean_reading():
    """400 readings at each of three levels: their mean within 4 sigma / sqrt(400) of mean_reading.

    A reading's standard deviation is at most sqrt(1.5^2 + 1/12) counts (noise and rounding)."""
    tank, rng = Tank(), np.random.default_rng(3)
    for level in (150.0, 500.0, 900.0):
        readings = np.array([tank.read(level, rng) for _ in range(400)])
        assert np.all(readings == np.round(readings))
        bound = 4 * math.sqrt(1.5**2 + 1 / 12) / math.sqrt(400)
        assert abs(readings.mean() - float(tank.mean_reading(level))) < bound


def test_held_command_settles_where_inflow_meets_outflow():
    """Noise off, 40 % held 30 minutes (over ten time constants): the level is (A / k)^2 to 1e-6 mm."""
    tank = Tank(policy=Constant(40.0), rate_noise=0.0)
    log = tank.simulate(1800.0, 0)
    target = (float(tank.state_velocity(40.0)) / tank.outflow_coefficient) ** 2
    assert abs(log.state[-1] - target) < 1e-6


def test_rate_is_action_plus_drift():
    """Noise off: central differences of the level match A(c) + D(h) at the midpoints to 1e-4 mm/s.

    The RK4 error with 0.05 s substeps is far below; the central difference's dt^2 h''' / 24 over
    at most 1.05 s, with |h'''| < 1e-3 mm/s^3 here, is below 1e-4."""
    tank = Tank(policy=Constant(70.0), rate_noise=0.0, initial_level=(200.0, 200.0))
    log = tank.simulate(600.0, 1)
    dt = np.diff(log.t)
    slope = np.diff(log.state) / dt
    middle = 0.5 * (log.state[1:] + log.state[:-1])
    expected = tank.state_velocity(70.0) + tank.drift(middle)
    assert np.max(np.abs(slope - expected)) < 1e-4
    assert np.ptp(expected) > 1.0  # the drift matters


def test_level_never_negative_and_drains_to_empty():
    tank = Tank(policy=Constant(0.0), rate_noise=0.0, initial_level=(50.0, 50.0))
    log = tank.simulate(200.0, 0)
    assert np.all(log.state >= 0.0)
    # h(t) = (sqrt(h0) - k t / 2)^2 until empty at 2 sqrt(h0) / k = 42 s
    empty = 2 * math.sqrt(50.0) / tank.outflow_coefficient
    early = log.t < empty - 1
    np.testing.assert_allclose(log.state[early], (math.sqrt(50.0) - tank.outflow_coefficient * log.t[early] / 2) ** 2,
                               atol=1e-6)
    assert np.all(log.state[log.t > empty + 1] == 0.0)


def test_sense_step_is_exact_for_a_linear_state():
    # W(t) = 3 + 2 t, W_s(0) = 1, tau = 4: W_s(t) = W(t) - 2 tau + (1 - 3 + 2 tau) exp(-t / tau)
    for dt in (0.1, 1.0, 7.5):
        expected = 3 + 2 * dt - 8 + (1 - 3 + 8) * math.exp(-dt / 4)
        assert sense_step(1.0, 3.0, 3.0 + 2 * dt, dt, 4.0) == pytest.approx(expected, rel=1e-14)
    assert sense_step(1.5, 3.0, 4.0, 0.0, 4.0) == 1.5


def test_sensor_lag_delays_the_readings():
    """The same seed with and without a 60 s sensing lag: the same levels; the lagged readings
    follow a lagged level, so their best time shift against the unlagged ones is near the lag."""
    fast, slow = Tank(), Tank(sensor_lag=60.0)
    a, b = fast.simulate(3600.0, 4), slow.simulate(3600.0, 4)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.t, b.t)
    assert not np.array_equal(a.observation, b.observation)
    ra, rb = a.observation[np.isfinite(a.observation)], b.observation[np.isfinite(b.observation)]
    shifts = np.arange(0, 150)
    errors = [np.mean((ra[: ra.size - s] - rb[s:]) ** 2) for s in shifts]
    assert 30 <= shifts[int(np.argmin(errors))] <= 90  # a first-order lag's delay is about tau for slow signals


def test_lags_compiled_and_readable_agree_and_default_unchanged():
    for tank in (Tank(lag=3.0), Tank(sensor_lag=20.0), Tank(lag=1.0, sensor_lag=5.0)):
        a = tank.simulate(600.0, 2, engine="compiled")
        b = tank.simulate(600.0, 2, engine="python")
        for name in ("t", "command", "observation", "state"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    assert Tank(sensor_lag=0.0).simulate(300.0, 5).observation.tobytes() == Tank().simulate(300.0, 5).observation.tobytes()


def test_policy_holds_random_levels():
    log = Tank().simulate(3600.0, 6)
    issued = log.command[np.isfinite(log.command)]
    assert issued.size == 21  # at 0, 180, ..., 3600 s: 20 levels held, one more at the end
    assert np.all((issued >= 30.0) & (issued <= 100.0))
    times = log.t[np.isfinite(log.command)]
    np.testing.assert_allclose(np.diff(times), 180.0, atol=1e-9)


@pytest.mark.parametrize("bad, match", [
    ({"area": 0.0}, "area"), ({"dead_band": 0.95}, "dead_band"), ({"sensor_lag": -1.0}, "sensor_lag"),
    ({"lag": math.nan}, "lag"), ({"max_step": math.inf}, "max_step"),
])
def test_bad_settings_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        Tank(**bad)


def test_random_levels_policy_errors():
    with pytest.raises(ValueError, match="low_command"):
        RandomLevels(10.0, 5.0)
    with pytest.raises(ValueError, match="hold"):
        RandomLevels(0.0, 5.0, hold=0.0)


def test_machine_parameters_name_every_slot():
    p = Tank().machine_parameters()
    assert p.shape == (len(plant.MACHINE_SLOTS),) and np.all(np.isfinite(p))
    with pytest.raises(ValueError, match="missing"):
        plant.parameters(full_command=1.0)
    assert replace(Tank(), lag=2.0).machine_parameters()[plant.M_LAG] == 2.0
