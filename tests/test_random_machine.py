"""Random machines (``asami_prob.sims.RandomMachine``, ``random_machine``): reproducible, every family, sane truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asami_prob.sims import Domain, RandomMachine, random_machine
from asami_prob.sims.random_machine import ACTIONS, DRIFTS, POLICIES, RESPONSES, TIME_UNITS

#: Seeds of the fast sweep: tuning seeds, never the benchmark's report seeds (6000+).
SWEEP = range(5000, 5200)


def _same(a, b) -> bool:
    return all(getattr(a, c).tobytes() == getattr(b, c).tobytes() for c in ("t", "command", "observation", "state"))


@pytest.fixture(scope="module")
def machines():
    return [RandomMachine(seed) for seed in SWEEP]


def test_same_seed_same_machine_and_log():
    for seed in (1, 2, 3):
        a, b = RandomMachine(seed), RandomMachine(seed)
        assert a.spec == b.spec and a.params == b.params
        assert np.array_equal(a.machine_parameters(), b.machine_parameters())
        duration = a.trial_duration / 10
        assert _same(a.simulate(duration, 5), b.simulate(duration, 5))
        assert not _same(a.simulate(duration, 5), a.simulate(duration, 6))
    assert RandomMachine(1).spec != RandomMachine(2).spec


def test_factory_draws_from_a_generator_in_turn():
    rng = np.random.default_rng(11)
    drawn = [random_machine(rng) for _ in range(3)]
    again = np.random.default_rng(11)
    assert [m.spec for m in drawn] == [random_machine(again).spec for _ in range(3)]
    assert RandomMachine(np.random.default_rng(11)).spec == drawn[0].spec
    assert len({m.spec for m in drawn}) == 3


def test_every_family_is_drawn_and_simulated(machines):
    """200 machines: every family of every part appears; every log is finite where it must be."""
    seen = {name: set() for name in ("response", "action", "drift", "policy", "time_unit")}
    for machine in machines:
        for name in seen:
            seen[name].add(getattr(machine.spec, name))
        assert isinstance(machine, Domain)
        log = machine.simulate(machine.trial_duration, 0)
        assert log.has_state and np.all(np.isfinite(log.state))
        assert log.n_observations >= 100
        readings = log.observation[np.isfinite(log.observation)]
        raw_max = 2.0 ** machine.spec.adc_bits - 1
        assert np.all((readings >= 0) & (readings <= raw_max))
        assert abs(log.t[-1] - machine.trial_duration) <= 2 * machine.sample_interval + machine.spec.hold / TIME_UNITS[
            machine.spec.time_unit]
    assert seen == {"response": set(RESPONSES), "action": set(ACTIONS), "drift": set(DRIFTS),
                    "policy": set(POLICIES), "time_unit": set(TIME_UNITS)}


def test_the_truth_is_finite_and_monotone(machines):
    for machine in machines:
        truth = machine.ground_truth()
        for values in (truth.commands, truth.velocities, truth.states, truth.observations):
            assert np.all(np.isfinite(values))
        assert np.all(np.diff(truth.velocities) >= 0) and truth.velocities[-1] > 0
        assert machine.state_velocity(0.0) == 0.0
        states = np.linspace(truth.states[0], truth.states[-1], 200)
        raw = machine.raw_response(states)
        assert np.all(np.diff(raw) > 0) or np.all(np.diff(raw) < 0)  # strictly monotone
        steps = np.diff(truth.observations)  # the mean of a quantised reading: monotone (a staircase when coarse)
        assert np.all(steps >= -1e-9 * np.abs(truth.observations).max()) or np.all(
            steps <= 1e-9 * np.abs(truth.observations).max())
        assert np.ptp(truth.observations) > 0
        if machine.spec.drift == "none":
            assert truth.drift_states is None
        else:
            assert np.all(np.isfinite(truth.drift_rates))
            assert np.all(np.diff(truth.drift_rates) < 0)  # a stabilising drift: falls as the state rises
            if machine.spec.drift == "sqrt":
                assert np.all(truth.drift_rates < 0)  # an outflow above an empty tank's level


def test_compiled_and_readable_logs_are_the_same_bits(machines):
    for machine in machines[:40]:
        duration = machine.trial_duration / 30
        assert _same(machine.simulate(duration, 3, engine="compiled"), machine.simulate(duration, 3, engine="python"))


def test_a_time_unit_scales_the_log(machines):
    for unit in ("ms", "min"):
        machine = next(m for m in machines if m.spec.time_unit == unit)
        log = machine.simulate(machine.trial_duration / 10, 0)
        frames = np.diff(log.t[np.isfinite(log.observation)])
        expected = 1.0 / machine.spec.frame_rate / TIME_UNITS[unit]
        assert np.all(frames <= expected * (1 + machine.spec.jitter) * (1 + 1e-9))
        assert machine.velocity_unit.endswith("/" + unit)
        truth = machine.ground_truth()
        assert truth.velocities[-1] == pytest.approx(machine.spec.gain_pos * TIME_UNITS[unit], rel=1e-12)


def test_messy_logs(machines):
    repeated = next(m for m in machines if m.spec.repeat_command)
    log = repeated.simulate(repeated.trial_duration / 5, 0)
    assert np.all(np.isfinite(log.command))
    slow = next(m for m in machines if m.spec.sensor_period > 0)
    log = slow.simulate(slow.trial_duration / 5, 0)
    readings = log.observation[np.isfinite(log.observation)]
    assert np.mean(np.diff(readings) == 0) > 0.4  # held between the sensor's updates
    assert np.all(np.abs(readings / slow.spec.lsb - np.round(readings / slow.spec.lsb)) < 1e-9)


def test_describe_and_params(machines):
    machine = machines[0]
    text = machine.describe()
    for word in (machine.spec.action, machine.spec.response, machine.spec.policy, "Hz"):
        assert word in text
    assert machine.params["response"] == machine.family
    assert "RandomMachine(" in repr(machine)


def test_errors():
    with pytest.raises(ValueError, match="seed"):
        RandomMachine()
    with pytest.raises(ValueError, match="not both"):
        RandomMachine(1, spec=RandomMachine(1).spec)
    with pytest.raises(TypeError, match="Generator"):
        random_machine(3)
    with pytest.raises(ValueError, match="seed is required"):
        RandomMachine(1).simulate(10.0, None)
    assert math.isfinite(RandomMachine(1).trial_duration)
