"""The compiled simulators give the Python loop's logs bit for bit (``asami_prob.sims.compiled``).

Every comparison is of the bits (``float64`` viewed as ``uint64``): the same numbers, the NaNs
in the same places, the same signs of zero. The reference is ``engine="python"``, the readable
:func:`asami_prob.sims.base.explore` with the domain's own methods.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from asami_prob.sims import Aibo, BackAndForth, Constant, Ramp, RandomLevels, Tank, Temperature, Throttle, compiled
from asami_prob.sims.temperature import _newton_step
from asami_prob.sims.throttle import _drag_step

DOMAINS = {
    "aibo": Aibo(),
    "aibo-creep": Aibo(slow_commands="creep"),
    "temperature": Temperature(),
    "temperature-drift": Temperature(state_dependent=True),
    "throttle": Throttle(),
    "throttle-drag": Throttle(state_dependent=True),
    "tank": Tank(),
    "temperature-sensor-lag": Temperature(state_dependent=True, sensor_lag=140.0),
    "throttle-no-lag-sensor-lag": Throttle(lag=0.0, sensor_lag=0.1),
    "tank-lags": Tank(lag=2.0, sensor_lag=15.0),
}
COLUMNS = ("t", "command", "observation", "state")
#: Durations as fractions of the domain's trial: a single event, a few, a few commands, longer.
FRACTIONS = (1e-9, 2e-4, 3e-3, 0.03, 0.1, 0.3)


def assert_same_log(a, b):
    """The two logs' columns are the same bits."""
    for name in COLUMNS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        assert np.array_equal(x.view(np.uint64), y.view(np.uint64)), name


def both(domain, duration, seed_factory):
    """The compiled and the Python log from two fresh copies of one seed."""
    return (domain.simulate(duration, seed_factory(), engine="compiled"),
            domain.simulate(duration, seed_factory(), engine="python"))


@pytest.mark.parametrize("name", DOMAINS)
def test_fifty_seeds_bit_identical(name):
    domain = DOMAINS[name]
    for seed in range(50):
        duration = domain.trial_duration * FRACTIONS[seed % len(FRACTIONS)]
        assert_same_log(*both(domain, duration, lambda: seed))


@pytest.mark.parametrize("name", DOMAINS)
def test_full_trials_bit_identical(name):
    domain = DOMAINS[name]
    for seed in range(4):
        compiled_log, python_log = both(domain, domain.trial_duration, lambda: seed)
        assert_same_log(compiled_log, python_log)
        assert compiled_log.n_observations > 100


@pytest.mark.parametrize("name", DOMAINS)
def test_generator_and_seed_sequence_seeds(name):
    domain = DOMAINS[name]
    duration = 0.05 * domain.trial_duration
    # a Generator advances exactly as it does in the Python loop
    rngs = np.random.default_rng(7), np.random.default_rng(7)
    assert_same_log(domain.simulate(duration, rngs[0], engine="compiled"),
                    domain.simulate(duration, rngs[1], engine="python"))
    assert rngs[0].bit_generator.state == rngs[1].bit_generator.state
    assert_same_log(*both(domain, duration, lambda: np.random.SeedSequence(11)))
    # the same seed twice, and the default engine
    assert_same_log(domain.simulate(duration, 3), domain.simulate(duration, 3, engine="compiled"))


def test_a_longer_log_begins_with_the_shorter_one():
    short, long = Aibo().simulate(10.0, 5), Aibo().simulate(20.0, 5)
    n = len(short)
    for name in COLUMNS:
        assert np.array_equal(getattr(long, name)[:n], getattr(short, name), equal_nan=True)


@pytest.mark.parametrize("domain", [
    Aibo(policy=Constant(200.0)),
    Aibo(policy=BackAndForth(low_reading=20.0, high_reading=45.0, max_command=250.0, hold=1.0)),
    Throttle(policy=Constant(0.5, hold=2.0)),
    Throttle(policy=BackAndForth(low_reading=600.0, high_reading=1200.0, max_command=1.0, hold=0.7,
                                 positive_raises_reading=False)),
    Temperature(sample_jitter=0.0),  # readings at whole seconds: command draws fall on readings
    Aibo(velocity_noise_time=0.0, lag=0.0),
    Temperature(lag=0.0),
    Throttle(policy=Ramp(low_reading=500.0, high_reading=1480.0, max_command=1.0, hold=0.3, step=0.1,
                         positive_raises_reading=False)),
    Temperature(policy=RandomLevels(-100.0, 100.0, hold=60.0), state_dependent=True),
    Tank(policy=Constant(60.0)),
    Tank(policy=Ramp(low_reading=400.0, high_reading=700.0, max_command=100.0, hold=10.0, step=5.0)),
], ids=["aibo-constant", "aibo-other-thresholds", "throttle-constant", "throttle-other-thresholds",
        "temperature-no-jitter", "aibo-no-lag", "temperature-no-lag", "throttle-ramp", "temperature-random-levels",
        "tank-constant", "tank-ramp"])
def test_other_settings_are_compiled_too(domain):
    for seed in range(5):
        assert_same_log(*both(domain, 0.1 * domain.trial_duration, lambda: seed))


class WiderDraws(BackAndForth):
    def draw(self, direction, rng):
        return 1.5 * super().draw(direction, rng)


class QuietAibo(Aibo):
    def read(self, distance, rng, noise):
        return super().read(distance, rng, 0.0)


class QuietTank(Tank):
    pass


@pytest.mark.parametrize("domain", [
    Aibo(policy=WiderDraws(low_reading=17.0, high_reading=53.0)),
    Temperature(policy=WiderDraws(low_reading=1442.0, high_reading=2592.0, max_command=100.0, hold=30.0)),
    QuietAibo(),
    QuietTank(),
], ids=["aibo-policy-subclass", "temperature-policy-subclass", "aibo-subclass", "tank-subclass"])
def test_what_the_kernel_does_not_cover_runs_the_python_loop(domain):
    duration = 0.05 * domain.trial_duration
    assert_same_log(domain.simulate(duration, 4), domain.simulate(duration, 4, engine="python"))
    with pytest.raises(ValueError, match="does not cover"):
        domain.simulate(duration, 4, engine="compiled")


def test_engine_and_argument_errors():
    with pytest.raises(ValueError, match="engine must be one of"):
        Aibo().simulate(1.0, 0, engine="fast")
    for engine in compiled.ENGINES:
        with pytest.raises(ValueError, match="duration must be positive"):
            Aibo().simulate(-1.0, 0, engine=engine)
        with pytest.raises(ValueError, match="a seed is required"):
            Throttle().simulate(1.0, None, engine=engine)
        with pytest.raises(ValueError, match="sensor_lag"):
            Temperature(sensor_lag=-1.0).simulate(1.0, 0, engine=engine)


@pytest.mark.parametrize("name", ["temperature", "throttle"])
def test_a_ledger_that_does_not_settle_falls_back_to_python(name, monkeypatch):
    # one run only: its first guesses (the C library's exp or tanh) are not all numpy's
    monkeypatch.setattr(compiled, "MAX_LEDGER_RUNS", 1)
    domain = DOMAINS[name]
    rngs = np.random.default_rng(9), np.random.default_rng(9)
    assert_same_log(domain.simulate(0.2 * domain.trial_duration, rngs[0], engine="compiled"),
                    domain.simulate(0.2 * domain.trial_duration, rngs[1], engine="python"))
    assert rngs[0].bit_generator.state == rngs[1].bit_generator.state


@pytest.mark.parametrize("function, low, high", [(np.exp, -2.0, 2.0), (np.tanh, 0.0, 2.0)])
def test_numpy_gives_an_element_alone_the_value_it_gives_it_in_an_array(function, low, high):
    # the ledger's assumption: one vectorised call checks the values of many scalar calls
    x = np.random.default_rng(0).uniform(low, high, 3001)
    alone = np.array([function(np.float64(v)) for v in x])
    assert np.array_equal(function(x), alone)


# ---- the compiled pieces against the Python methods, over many values ---------------------
@pytest.mark.parametrize("aibo", [Aibo(), Aibo(slow_commands="creep")], ids=["dead-zone", "creep"])
def test_aibo_velocity_matches(aibo):
    p = compiled.aibo_parameters(aibo)
    commands = np.concatenate([np.random.default_rng(1).uniform(-300.0, 300.0, 2000), [0.0, -0.0, 300.0, -300.0, 61.8]])
    for c in commands:
        kernel = compiled.aibo_velocity(c, p[0], p[1], p[2], p[3] != 0.0, *p[4:10])
        assert kernel == float(aibo.state_velocity(c))


def test_temperature_velocity_and_step_match():
    block = Temperature(state_dependent=True)
    p = compiled.temperature_parameters(block)
    for c in np.random.default_rng(2).uniform(-100.0, 100.0, 2000):
        assert compiled.temperature_velocity(c, *p[:7]) == float(block.state_velocity(c))
    args = (3.0, 0.1, 0.2, 0.004, 0.97)
    for lag, cooling in [(8.0, 252.5), (50.0, 50.0), (0.0, 50.0), (8.0, math.inf)]:
        assert compiled.newton_step(*args, lag, cooling) == _newton_step(*args, lag, cooling)


def test_throttle_velocity_and_drag_step_match():
    cart = Throttle()
    p = compiled.throttle_parameters(cart)
    for c in np.random.default_rng(3).uniform(-1.0, 1.0, 2000):
        u = float(cart.pedal(c))
        tanh_ku = float(np.tanh(np.float64(p[compiled.V_SHAPE] * u)))
        kernel = compiled.throttle_velocity(c, u, tanh_ku, *p[2:6])
        assert kernel == float(cart.state_velocity(c))
    for dt, v in [(0.05, 8.0), (0.013, 0.001), (0.2, 11.0)]:
        args = (v, 0.4, -0.3, 0.25, dt, p[compiled.V_ROLLING], p[compiled.V_DRAG], 0.01)
        assert compiled.drag_step(*args) == _drag_step(*args)


@pytest.mark.parametrize("name", DOMAINS)
def test_steps_match(name):
    domain = DOMAINS[name]
    kind = {"aibo": compiled.AIBO, "temperature": compiled.TEMPERATURE, "throttle": compiled.THROTTLE,
            "tank": compiled.MACHINE}[domain.name]
    p = {"aibo": compiled.aibo_parameters, "temperature": compiled.temperature_parameters,
         "throttle": compiled.throttle_parameters, "tank": Tank.machine_parameters}[domain.name](domain)
    rng = np.random.default_rng(5)
    low, high = {"aibo": (1200.0, 3600.0), "temperature": (10.0, 40.0), "throttle": (3.0, 13.0),
                 "tank": (0.0, 1300.0)}[domain.name]
    scale = float(np.max(np.abs(domain.ground_truth().velocities)))
    near = getattr(domain, "ambient", 0.0)  # half the states near the origin of the motion, where no ulp is absorbed
    for i in range(1000):
        state = rng.uniform(low, high) if i % 2 else near + 1e-3 * rng.standard_normal()
        lagged, target = scale * rng.uniform(-1, 1), scale * rng.uniform(-1, 1)
        wobble, dt = 0.1 * scale * rng.standard_normal(), rng.uniform(0.0, 2.0 * domain.trial_duration / 3000)
        assert compiled._step(kind, p, state, lagged, target, wobble, dt) == domain._step(state, lagged, target, wobble, dt)


def test_reads_match():
    aibo, block, cart = Aibo(), Temperature(), Throttle()
    pa, pt, pv = compiled.aibo_parameters(aibo), compiled.temperature_parameters(block), compiled.throttle_parameters(cart)
    a, b = np.random.default_rng(6), np.random.default_rng(6)
    for d in np.random.default_rng(7).uniform(1000.0, 4000.0, 500):
        kernel = compiled.aibo_read(d, a, *pa[compiled.A_TOP:compiled.A_NOISE + 1])
        assert kernel == aibo.read(d, b, aibo.walking_noise)
    for temperature in np.random.default_rng(8).uniform(5.0, 45.0, 500):
        t = temperature + compiled.ZERO_CELSIUS_K
        exp_x = float(np.exp(np.float64(block.ntc_beta * (1.0 / t - 1.0 / (25.0 + compiled.ZERO_CELSIUS_K)))))
        kernel = compiled.temperature_read(exp_x, a, pt[compiled.T_R25], pt[compiled.T_DIVIDER], pt[compiled.T_NOISE])
        assert kernel == block.read(temperature, b)
    for v in np.concatenate([np.random.default_rng(9).uniform(0.0, 14.0, 500), [0.0, cart.overflow_speed]]):
        kernel = compiled.throttle_read(v, a, *pv[compiled.V_PITCH:compiled.V_NOISE + 1])
        assert kernel == cart.read(v, b)
    assert a.bit_generator.state == b.bit_generator.state


# ---- one source, no circle ------------------------------------------------------------------
def test_the_kernel_runs_the_readable_physics_own_code():
    from asami_prob.sims import physics, plant, policy

    for name in physics.FUNCTIONS:
        assert compiled._PHYSICS[name].py_func.__code__ is getattr(physics, name).__code__, name
    for name in compiled.PLANT_FUNCTIONS:
        assert compiled._PLANT[name].py_func.__code__ is getattr(plant, name).__code__, name
    for name in policy.FUNCTIONS:
        assert compiled._POLICIES[name].py_func.__code__ is getattr(policy, name).__code__, name
    assert "noise_step" in compiled.PLANT_FUNCTIONS  # the rate noise of both loops


def test_base_and_compiled_do_not_import_each_other():
    import ast
    from pathlib import Path

    import asami_prob.sims as sims

    def imported(module: str) -> set:
        tree = ast.parse((Path(sims.__file__).parent / f"{module}.py").read_text())
        names = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                names.update([node.module] if node.module else [alias.name for alias in node.names])
        return names

    assert "compiled" not in imported("base") and "engine" not in imported("base")
    assert "base" not in imported("compiled") and "engine" not in imported("compiled")


class BrokenSensorAibo(Aibo):
    def read(self, distance, rng, noise):
        return math.nan if distance < 2000.0 else super().read(distance, rng, noise)


def test_a_reading_that_is_not_finite_is_an_error_not_a_gap():
    with pytest.raises(ValueError, match="not finite"):
        BrokenSensorAibo(initial_distance=(1900.0, 1900.0)).simulate(1.0, 0)
