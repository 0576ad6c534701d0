import math

import numpy as np
import pytest

from asami_prob.evaluation import PAPER_CALIBRATION, calibration_figures
from asami_prob.sims import Aibo, BackAndForth, Domain, Ramp, get_domain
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


def test_threshold_policies_check_their_settings_alike():
    for policy in (BackAndForth, Ramp):
        with pytest.raises(ValueError, match="need low_reading < high_reading"):
            policy(low_reading=5.0, high_reading=5.0)
    with pytest.raises(ValueError, match="^max_command and hold must be positive$"):
        BackAndForth(low_reading=1.0, high_reading=2.0, hold=0.0)
    with pytest.raises(ValueError, match="^max_command, hold and step must be positive$"):
        Ramp(low_reading=1.0, high_reading=2.0, step=-0.1)


# ---- the shape of the action curve near 0: dead zone (default) or creep -----------------

SHAPES = ("dead-zone", "creep")
MEASURED = np.arange(-300.0, 301.0, 20.0)  # the paper's measured commands

#: sha256 of t, command, observation, state (float64 bytes, in that order) of
#: ``Aibo().simulate(150.0, seed)``, recorded before the ``slow_commands`` option existed.
DEFAULT_LOG_SHA256 = {
    0: "b05f5e4da39c1d8c1419e14c4c62f279403436a15d4ac43d7c451214cbdd21b2",
    1: "91c0f3f13ff370ff17f2d472422cd4d352ebd7fb5ff3770378673b873246d5ba",
    21: "9e0676de020aa97b9b9cb48f535996838e2dc697155cdee269352da7ee653208",
}


def _log_sha256(log) -> str:
    import hashlib

    h = hashlib.sha256()
    for name in ("t", "command", "observation", "state"):
        h.update(getattr(log, name).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("shape", SHAPES)
def test_calibration_within_one_percent_for_both_shapes(shape):
    figures = calibration_figures(Aibo(slow_commands=shape))
    assert set(figures) == set(PAPER_CALIBRATION)
    for key, paper in PAPER_CALIBRATION.items():
        assert abs(figures[key] / paper - 1) < 0.01, (shape, key, figures[key], paper)


def test_sensor_floor_does_not_depend_on_the_action_curve():
    a = calibration_figures(Aibo())["sensor_cubic_floor"]
    b = calibration_figures(Aibo(slow_commands="creep"))["sensor_cubic_floor"]
    assert a == b


def test_creep_moves_on_every_nonzero_command_and_dead_zone_stands_still():
    creep, dead = Aibo(slow_commands="creep"), Aibo()
    v = creep.walking_speed(MEASURED)
    nonzero = MEASURED != 0
    assert np.all(v[nonzero] != 0) and np.all(np.sign(v[nonzero]) == np.sign(MEASURED[nonzero]))
    assert float(creep.walking_speed(0.0)) == 0.0
    assert float(creep.walking_speed(1e-6)) > 0 > float(creep.walking_speed(-1e-6))
    # the dead zone: still for |c| <= 300 * dead_zone (61.8), moving above it
    threshold = dead.full_command * dead.dead_zone
    still = np.abs(MEASURED) <= threshold
    assert set(np.abs(MEASURED[still])) == {0.0, 20.0, 40.0, 60.0}
    assert np.all(dead.walking_speed(MEASURED[still]) == 0)
    assert np.all(dead.walking_speed(MEASURED[~still]) != 0)
    assert float(dead.walking_speed(threshold + 0.5)) > 0 > float(dead.walking_speed(-threshold - 0.5))


def test_creep_speeds_need_the_papers_shorter_distances():
    """|c| = 20, 40, 60 creep so slowly that one 4.2 m timing would take over a minute (< 70 mm/s)."""
    creep = Aibo(slow_commands="creep")
    for c in (20.0, 40.0, 60.0):
        for v in (float(creep.walking_speed(c)), float(creep.walking_speed(-c))):
            assert 0 < abs(v) < 70.0 and 4200.0 / abs(v) > 60.0
    assert float(creep.walking_speed(20.0)) == pytest.approx(6.35, abs=0.01)
    assert float(creep.walking_speed(60.0)) == pytest.approx(19.05, abs=0.01)


@pytest.mark.parametrize("shape", SHAPES)
def test_both_shapes_monotone_continuous_and_end_points_kept(shape):
    aibo = Aibo(slow_commands=shape)
    assert float(aibo.walking_speed(300.0)) == pytest.approx(335.0)
    assert float(aibo.walking_speed(-300.0)) == pytest.approx(-280.0)
    assert float(aibo.walking_speed(0.0)) == 0.0
    # saturation kept: full speed from |c| = 300 * saturation on
    top = np.linspace(aibo.full_command * aibo.saturation, aibo.full_command, 20)
    assert np.all(aibo.walking_speed(top) == 335.0) and np.all(aibo.walking_speed(-top) == -280.0)
    c = np.linspace(-300.0, 300.0, 600001)  # step 0.001
    v = aibo.walking_speed(c)
    step = np.diff(v)
    assert np.all(step >= 0)  # monotone
    assert np.max(step) < 0.01  # continuous: no jump over a 0.001 step (slopes are < 2.1 mm/s per unit)
    if shape == "creep":
        assert np.all(step[np.abs(c[1:]) < 285.0] > 0)  # strictly increasing up to the saturation
        knee = aibo.full_command * aibo.creep_knee
        below, above = aibo.walking_speed([knee - 1e-9, knee + 1e-9])
        assert above - below == pytest.approx(0.0, abs=1e-6)
        assert float(aibo.walking_speed(knee)) == pytest.approx(335.0 * aibo.creep_slope * aibo.creep_knee)


@pytest.mark.parametrize("seed", sorted(DEFAULT_LOG_SHA256))
def test_default_shape_logs_bit_identical(seed):
    log = Aibo().simulate(150.0, seed)
    assert Aibo().slow_commands == "dead-zone"
    assert _log_sha256(log) == DEFAULT_LOG_SHA256[seed]
    explicit = Aibo(slow_commands="dead-zone").simulate(150.0, seed)
    for name in ("t", "command", "observation", "state"):
        assert getattr(log, name).tobytes() == getattr(explicit, name).tobytes()


def test_creep_log_is_deterministic_and_differs_from_the_dead_zone_log():
    a = Aibo(slow_commands="creep").simulate(150.0, 3)
    b = Aibo(slow_commands="creep").simulate(150.0, np.random.default_rng(3))
    for name in ("t", "command", "observation", "state"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
    assert a.state.tobytes() != Aibo().simulate(150.0, 3).state.tobytes()
    obs = a.observation[~np.isnan(a.observation)]
    assert np.all(obs == np.round(obs)) and 1100.0 < a.state.min() and a.state.max() < 3900.0


def test_unknown_slow_commands_shape_is_rejected():
    with pytest.raises(ValueError, match="slow_commands"):
        Aibo(slow_commands="crawl")
    with pytest.raises(ValueError, match="creep"):
        Aibo(slow_commands="creep", creep_knee=0.99)
