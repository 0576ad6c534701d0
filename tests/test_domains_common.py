"""What every domain simulator promises, checked on the Aibo, the heater block, the cart and the tank.

The heater block and the cart are run in both settings: ``state_dependent=False`` (the rate
depends on the command only, as on the Aibo) and ``True`` (dW/dt = A(c) + D(W)); the tank's
outflow makes it state-dependent always.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from asami_prob import Events, read_log
from asami_prob.cli import main
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import floors
from asami_prob.models import Polynomial
from asami_prob.sims import DOMAINS, Constant, Domain, GroundTruth, get_domain

CASES = [
    ("aibo", False),
    ("temperature", False),
    ("temperature", True),
    ("throttle", False),
    ("throttle", True),
    ("tank", False),  # state-dependent by its physics
]
IDS = [f"{name}{'-drift' if drift else ''}" for name, drift in CASES]
#: The field holding each domain's process-noise standard deviation.
PROCESS_NOISE = {"aibo": "velocity_noise", "temperature": "rate_noise", "throttle": "accel_noise", "tank": "rate_noise"}


def make(name: str, state_dependent: bool = False):
    domain = get_domain(name)
    return replace(domain, state_dependent=True) if state_dependent else domain


@pytest.fixture(params=CASES, ids=IDS)
def domain(request):
    return make(*request.param)


def _same(a, b) -> bool:
    return a.tobytes() == b.tobytes()  # bit for bit, NaNs included


def test_every_domain_is_registered_and_a_domain(domain):
    assert isinstance(domain, Domain)
    assert isinstance(get_domain(domain.name), DOMAINS[domain.name])
    assert domain.trial_duration > 0 and math.isfinite(domain.trial_duration)
    assert isinstance(domain.state_unit, str) and domain.state_unit
    assert isinstance(domain.velocity_unit, str) and domain.velocity_unit
    assert sorted(DOMAINS) == ["aibo", "tank", "temperature", "throttle"]


def test_same_seed_same_log_bit_for_bit(domain):
    duration = domain.trial_duration / 5
    for seed in (0, np.random.SeedSequence(7)):
        a, b = domain.simulate(duration, seed), domain.simulate(duration, seed)
        for name in ("t", "command", "observation", "state"):
            assert _same(getattr(a, name), getattr(b, name)), name


def test_seed_is_required_generator_accepted_and_seeds_differ(domain):
    duration = domain.trial_duration / 10
    a = domain.simulate(duration, np.random.default_rng(5))
    assert _same(a.state, domain.simulate(duration, 5).state)
    assert not _same(a.state, domain.simulate(duration, 6).state)
    with pytest.raises(ValueError, match="seed"):
        domain.simulate(duration, None)
    with pytest.raises(ValueError, match="duration"):
        domain.simulate(0.0, 1)


def test_longer_log_begins_with_the_shorter_one(domain):
    short = domain.simulate(domain.trial_duration / 3, 11)
    long = domain.simulate(domain.trial_duration / 2, 11)
    n = len(short)
    assert len(long) > n
    for name in ("t", "command", "observation", "state"):
        assert _same(getattr(long, name)[:n], getattr(short, name)), name


#: How far the explored range may fall short of the measurement points, state units.
#: The Aibo's paper thresholds turn it round near 1220 mm: on seeds 0-4 it got to
#: within 15-74 mm of 1200 mm and 27-149 mm beyond 3600 mm. The new domains cover
#: every point on seeds 0-4: temperature by 0.16-1.35 °C below 10 °C and 0.74-1.41 °C
#: above 40 °C (with Newton cooling 0.35-0.75 and 0.77-1.12 °C); the cart by
#: 0.22-0.33 m/s below 4 m/s and 0.24-0.60 m/s above 12 m/s (with drag 0.21-0.59
#: and 0.40-0.46 m/s). The tank's random pump levels do not aim at the ends: on seeds 0-4 its
#: lowest level was 24-246 mm (150 mm the lowest point) and its highest 941-1175 mm (900 mm).
SHORTFALL = {"aibo": 100.0, "temperature": 0.0, "throttle": 0.0, "tank": 100.0}
#: How far beyond the measurement points a trial may go, as a fraction of their range: a fifth,
#: but the tank, whose level at full pump settles at 1279 mm, 0.6 (1350 mm).
OVERSHOOT = {"aibo": 0.2, "temperature": 0.2, "throttle": 0.2, "tank": 0.6}


@pytest.mark.parametrize("seed", range(5))
def test_a_trial_explores_the_measured_range(domain, seed):
    truth = domain.ground_truth()
    log = domain.simulate(domain.trial_duration, seed)
    allowed = SHORTFALL[domain.name]
    assert log.state.min() <= truth.states.min() + allowed
    assert log.state.max() >= truth.states.max() - allowed
    # and stays near it: no more than a fifth of the range beyond either end (the tank: OVERSHOOT)
    assert log.state.min() >= truth.states.min() - OVERSHOOT[domain.name] * truth.state_range
    assert log.state.max() <= truth.states.max() + OVERSHOOT[domain.name] * truth.state_range


def test_mean_reading_is_strictly_monotone_at_the_measurement_points(domain):
    steps = np.diff(domain.ground_truth().observations)
    assert np.all(steps > 0) or np.all(steps < 0)


def test_cubic_sensor_and_quartic_action_floors_are_small(domain):
    """Under 3 % of the ranges everywhere (measured: Aibo 2.0 % and 2.8 %,
    temperature 0.013 % and 0.90 %, throttle 0.69 % and 1.46 %, tank 0.27 % and 2.1 %)."""
    truth = domain.ground_truth()
    f = floors(Polynomial(3), Polynomial(4), truth)
    assert f.sensor < 0.03 * truth.state_range
    assert f.action < 0.03 * truth.velocity_range


def test_ground_truth_velocities_are_the_command_only_part(domain):
    truth = domain.ground_truth()
    assert isinstance(truth, GroundTruth)
    assert np.array_equal(truth.velocities, domain.state_velocity(truth.commands))
    assert truth.state_unit == domain.state_unit and truth.velocity_unit == domain.velocity_unit
    commands = truth.commands
    assert np.allclose(np.diff(commands), commands[1] - commands[0])  # a regular grid
    assert commands[0] in (-commands[-1], 0.0)  # over the whole command range (the tank's pump: 0-100 %)
    if getattr(domain, "state_dependent", False):
        assert truth.drift_states is not None and truth.drift_states.shape == truth.drift_rates.shape
        assert np.array_equal(truth.drift_rates, domain.drift(truth.drift_states))
        assert np.all(np.isfinite(truth.drift_rates)) and np.any(truth.drift_rates != 0)
    else:
        assert truth.drift_states is None and truth.drift_rates is None


def test_ground_truth_drift_fields():
    plain = GroundTruth([-1.0, 1.0], [-2.0, 2.0], [1.0, 2.0], [5.0, 3.0])
    assert plain.drift_states is None and plain.drift_rates is None
    truth = GroundTruth([-1.0, 1.0], [-2.0, 2.0], [1.0, 2.0], [5.0, 3.0], drift_states=[1.0, 2.0], drift_rates=[0.1, 0.2])
    assert truth.drift_rates.dtype == float and not truth.drift_rates.flags.writeable
    with pytest.raises(ValueError, match="both"):
        GroundTruth([-1.0, 1.0], [-2.0, 2.0], [1.0, 2.0], [5.0, 3.0], drift_states=[1.0, 2.0])
    with pytest.raises(ValueError, match="one length"):
        GroundTruth([-1.0, 1.0], [-2.0, 2.0], [1.0, 2.0], [5.0, 3.0], drift_states=[1.0], drift_rates=[0.1, 0.2])


def test_events_carry_no_state(domain):
    log = domain.simulate(domain.trial_duration / 20, 3)
    events = log.events()
    assert isinstance(events, Events) and events._fields == ("t", "command", "observation")
    assert not hasattr(events, "state")
    assert log.has_state and np.all(np.isfinite(log.state))


@pytest.mark.parametrize("name", sorted(DOMAINS))
def test_cli_simulate_writes_a_readable_csv(name, tmp_path, capsys):
    out = tmp_path / f"{name}.csv"
    duration = get_domain(name).trial_duration / 10
    assert main(["simulate", name, "--duration", repr(duration), "--seed", "0", "--out", str(out)]) == 0
    log, expected = read_log(out), get_domain(name).simulate(duration, 0)
    for field in ("t", "command", "observation", "state"):
        assert _same(getattr(log, field), getattr(expected, field)), field
    assert f"simulated {name}" in capsys.readouterr().out


@pytest.mark.parametrize("estimator", [ClassicASAMI, KalmanASAMI], ids=["classic", "kalman"])
def test_estimators_run_unchanged_on_a_trial(domain, estimator):
    """Only that they run and return finite models: model quality is tested elsewhere."""
    log = domain.simulate(domain.trial_duration, 2)
    fitted = estimator(Polynomial(3), Polynomial(4)).fit(log)
    truth = domain.ground_truth()
    assert np.all(np.isfinite(fitted.sensor_model(truth.observations)))
    assert np.all(np.isfinite(fitted.action_model(truth.commands)))


DRIFT_CASES = [("temperature", 50.0, 600.0), ("throttle", 0.3, 20.0)]


def _finite_differences(log):
    """Slopes between consecutive events with the state at each midpoint."""
    dt = np.diff(log.t)
    keep = dt > 0
    slope = np.diff(log.state)[keep] / dt[keep]
    middle = 0.5 * (log.state[1:] + log.state[:-1])[keep]
    return log.t[1:][keep], dt[keep], slope, middle


@pytest.mark.parametrize("name, command, duration", DRIFT_CASES, ids=[c[0] for c in DRIFT_CASES])
def test_state_dependent_rate_is_action_plus_drift(name, command, duration):
    """Noise off: finite differences of the true state match A(c) + D(W) to 1e-5 state units/s.

    The central difference over the <= 1.05 s (temperature) or 0.055 s (cart)
    between events has a truncation error dt^2 W''' / 24, below 2e-7 °C/s and
    1e-8 m/s^2 here; the lag has decayed to below 1e-9 of the step after 20
    time constants.
    """
    base = replace(make(name, True), policy=Constant(command))
    quiet = replace(base, **{PROCESS_NOISE[name]: 0.0})
    log = quiet.simulate(duration, 4)
    t, _, slope, middle = _finite_differences(log)
    settled = t > 20 * quiet.lag
    expected = quiet.state_velocity(command) + quiet.drift(middle)
    assert np.max(np.abs(slope[settled] - expected[settled])) < 1e-5
    # the drift matters: it is a sizeable part of the rate over the run
    assert np.ptp(quiet.drift(log.state[log.t > 20 * quiet.lag])) > 0.05 * abs(quiet.state_velocity(command))
    # and the command-only version has no drift at all
    plain = replace(quiet, state_dependent=False).simulate(duration, 4)
    t, _, slope, _ = _finite_differences(plain)
    assert np.max(np.abs(slope[t > 20 * quiet.lag] - quiet.state_velocity(command))) < 1e-9


@pytest.mark.parametrize("name, command, duration", DRIFT_CASES, ids=[c[0] for c in DRIFT_CASES])
def test_state_dependent_rate_with_process_noise(name, command, duration):
    """With the default process noise the residual of A(c) + D(W) is the noise, mean zero.

    The residual is the Ornstein-Uhlenbeck noise (standard deviation sigma,
    correlation time theta) averaged over each interval; its time average over
    T seconds has a standard deviation of at most sigma sqrt(2 theta / T).
    Three runs are pooled and checked to 4 of those.
    """
    domain = replace(make(name, True), policy=Constant(command))
    sigma = getattr(domain, PROCESS_NOISE[name])
    theta = getattr(domain, PROCESS_NOISE[name] + "_time")
    residuals, weights = [], []
    for seed in (5, 6, 7):
        log = domain.simulate(duration, seed)
        t, dt, slope, middle = _finite_differences(log)
        settled = t > 20 * domain.lag
        residuals.append((slope - domain.state_velocity(command) - domain.drift(middle))[settled])
        weights.append(dt[settled])
    residual, weight = np.concatenate(residuals), np.concatenate(weights)
    mean = float(np.sum(residual * weight) / np.sum(weight))
    bound = 4 * sigma * math.sqrt(2 * theta / np.sum(weight))
    assert abs(mean) < bound
    assert 0.5 * sigma < float(np.std(residual)) < 1.5 * sigma  # the noise is there, about its size
