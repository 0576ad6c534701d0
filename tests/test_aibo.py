import math

import numpy as np
import pytest

from asami_prob.evaluation import PAPER_CALIBRATION, calibration_figures
from asami_prob.sims import Aibo, BackAndForth, Domain, get_domain
from asami_prob.sims.aibo import FOCAL_LENGTH_PX


def test_is_a_domain():
    assert isinstance(Aibo(), Domain)
    assert isinstance(get_domain("aibo"), Aibo)
    with pytest.raises(ValueError, match="unknown domain"):
        get_domain("mars-rover")


@pytest.mark.parametrize("seed", [0, np.random.SeedSequence(7)])
def test_same_seed_same_log_bit_for_bit(seed):
    a = Aibo().simulate(30.0, seed)
    b = Aibo().simulate(30.0, seed)
    for name in ("t", "command", "observation", "state"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()


def test_generator_is_accepted_and_different_seeds_differ():
    a = Aibo().simulate(10.0, np.random.default_rng(5))
    b = Aibo().simulate(10.0, 5)
    assert a.state.tobytes() == b.state.tobytes()
    c = Aibo().simulate(10.0, 6)
    assert a.state.tobytes() != c.state.tobytes()
    with pytest.raises(ValueError, match="seed"):
        Aibo().simulate(10.0, None)
    with pytest.raises(ValueError, match="duration"):
        Aibo().simulate(0.0, 1)


def test_longer_log_begins_with_the_shorter_one():
    short, long = Aibo().simulate(150.0, 11), Aibo().simulate(300.0, 11)
    n = len(short)
    assert long.t[:n].tobytes() == short.t.tobytes()
    assert long.state[:n].tobytes() == short.state.tobytes()


def test_calibration_within_five_percent_of_the_paper():
    figures = calibration_figures(Aibo())
    for key, paper in PAPER_CALIBRATION.items():
        assert abs(figures[key] / paper - 1) < 0.05, (key, figures[key], paper)


def test_pure_pinhole_cannot_reach_the_measured_sensor_floor():
    """The staircase of separately rounded edges is what lifts the cubic floor to 48.8 mm."""
    from asami_prob.evaluation import floors
    from asami_prob.models import Polynomial
    from asami_prob.sims.base import GroundTruth

    aibo = Aibo()
    d = np.arange(1200.0, 3601.0, 200.0)
    pinhole = FOCAL_LENGTH_PX * (aibo.beacon_top - aibo.beacon_bottom) / d
    truth = GroundTruth(np.array([0.0, 1.0]), np.array([0.0, 1.0]), d, pinhole)
    assert floors(Polynomial(3), Polynomial(1), truth).sensor < 20.0


def test_true_models():
    aibo = Aibo()
    assert float(aibo.walking_speed(300.0)) == pytest.approx(335.0)
    assert float(aibo.walking_speed(-300.0)) == pytest.approx(-280.0)
    assert float(aibo.state_velocity(300.0)) == pytest.approx(-335.0)  # walking forwards closes the distance
    c = np.linspace(-300, 300, 301)
    assert np.all(np.diff(aibo.walking_speed(c)) >= 0)
    assert FOCAL_LENGTH_PX == pytest.approx(80 / math.tan(math.radians(22.6)))
    # the exact expectation of a rounded noisy edge matches brute force
    rng = np.random.default_rng(0)
    readings = [aibo.read(2500.0, rng, 0.5) for _ in range(40000)]
    expected = aibo.mean_reading(2500.0, 0.5)
    assert abs(np.mean(readings) - expected) < 4 * np.std(readings) / math.sqrt(len(readings))


def test_log_statistics():
    log = Aibo().simulate(150.0, seed=21)
    obs = log.observation[~np.isnan(log.observation)]
    assert np.all(obs == np.round(obs))  # pixel heights are integers
    dt = np.diff(log.t[~np.isnan(log.observation)])
    assert 0.04 - 1e-12 <= dt.min() and dt.max() <= 0.06 + 1e-12
    assert 19.0 < obs.size / 150.0 < 21.0  # about 20 Hz
    commands = log.command[~np.isnan(log.command)]
    assert np.all(np.abs(commands) <= 300.0)
    assert 1100.0 < log.state.min() < 1400.0 and 3300.0 < log.state.max() < 3900.0


def test_policy_uses_readings_only():
    policy = BackAndForth(low_reading=18.0, high_reading=53.0)
    assert policy.turn(+1, 53.0) == -1 and policy.turn(+1, 52.0) == +1
    assert policy.turn(-1, 18.0) == +1 and policy.turn(-1, 19.0) == -1
    assert policy.turn(+1, math.nan) == +1
    with pytest.raises(ValueError):
        BackAndForth(low_reading=5.0, high_reading=5.0)
