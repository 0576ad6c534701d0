"""The fault injectors: what each changes, what it leaves, and that a seed fixes the result bit for bit."""

import numpy as np
import pytest

from asami_prob import Log
from asami_prob.sims import DOMAINS
from asami_prob.sims.faults import (
    DETERMINISTIC,
    FAULTS,
    bias_jump,
    late_commands,
    quantised_readings,
    reading_clock_drift,
    reading_step,
    replayed_segment,
    Fault,
    blackout,
    clock_faults,
    command_range,
    dead_sensor,
    drop_frames,
    frozen_sensor,
    gross_outliers,
    out_of_range_command,
    out_of_range_readings,
    reading_range,
)

SEED = 3


@pytest.fixture(scope="module", params=sorted(DOMAINS))
def domain_log(request):
    """A short clean log of each domain (a tenth of its trial)."""
    domain = DOMAINS[request.param]()
    return domain.simulate(domain.trial_duration / 10, seed=11)


@pytest.fixture(scope="module")
def aibo_log():
    return DOMAINS["aibo"]().simulate(30.0, seed=5)


def same(a: Log, b: Log) -> bool:
    return all(
        np.array_equal(getattr(a, n), getattr(b, n), equal_nan=True) for n in ("t", "command", "observation", "state")
    )


def readings(log):
    mask = ~np.isnan(log.observation)
    return log.t[mask], log.observation[mask]


@pytest.mark.parametrize("name", list(FAULTS))
def test_every_fault_applies_to_every_domain_deterministically(name, domain_log):
    fault = FAULTS[name]
    first = fault(domain_log, SEED)
    assert isinstance(first, Log) and first.has_state
    assert same(first, fault(domain_log, SEED))  # bit for bit
    assert same(first, fault(domain_log, np.random.default_rng(SEED)))  # a Generator from the same seed
    assert not same(first, domain_log)  # the fault did something


@pytest.mark.parametrize("name", [n for n in FAULTS if "blackout" not in n and n not in DETERMINISTIC])
def test_a_different_seed_gives_a_different_fault(name, aibo_log):
    assert not same(FAULTS[name](aibo_log, 1), FAULTS[name](aibo_log, 2))


def test_registry_is_read_only_and_names_its_parameters():
    with pytest.raises(TypeError):
        FAULTS["new"] = FAULTS["dead sensor"]
    with pytest.raises(TypeError):
        FAULTS["5 % outliers"].parameters["fraction"] = 0.5
    assert FAULTS["5 % outliers"].parameters["fraction"] == 0.05
    assert Fault("f", drop_frames, {"fraction": 0.1})(DOMAINS["aibo"]().simulate(5.0, 1), 0).n_observations > 0


def test_drop_frames(aibo_log):
    out = drop_frames(aibo_log, SEED, fraction=0.3)
    assert out.n_observations == aibo_log.n_observations - round(0.3 * aibo_log.n_observations)
    # every command is kept, at its time; every kept reading is one of the log's, at its time
    assert np.array_equal(out.command[~np.isnan(out.command)], aibo_log.command[~np.isnan(aibo_log.command)])
    t_in, o_in = readings(aibo_log)
    t_out, o_out = readings(out)
    idx = np.searchsorted(t_in, t_out)
    assert np.array_equal(t_in[idx], t_out) and np.array_equal(o_in[idx], o_out)
    assert not (np.isnan(out.command) & np.isnan(out.observation)).any()  # no empty rows
    assert same(drop_frames(aibo_log, SEED, fraction=0.0), aibo_log)


def test_blackout(aibo_log):
    out = blackout(aibo_log, SEED, duration=5.0)
    t_in, _ = readings(aibo_log)
    t_out, _ = readings(out)
    missing = np.setdiff1d(t_in, t_out)
    assert 4.9 < missing[-1] - missing[0] + 0.05 < 5.1  # 5 s of frames, at about 20 Hz
    assert 0.25 * aibo_log.duration <= missing[0] and missing[-1] <= 0.75 * aibo_log.duration
    # the frames missing are exactly those in one interval; commands all kept
    inside = (t_in >= missing[0]) & (t_in <= missing[-1])
    assert np.array_equal(t_in[inside], missing)
    assert np.nansum(out.command) == np.nansum(aibo_log.command)


def test_gross_outliers_stay_in_range_and_integer(domain_log):
    out = gross_outliers(domain_log, SEED, fraction=0.05)
    changed = out.observation != domain_log.observation
    changed &= ~np.isnan(domain_log.observation)
    n = domain_log.n_observations
    assert changed.sum() <= round(0.05 * n)  # a draw may hit the same value
    assert changed.sum() >= round(0.05 * n) - 3
    low, high = reading_range(domain_log)
    assert low - 0.5 <= out.observation[changed].min() and out.observation[changed].max() <= high + 0.5
    assert np.all(out.observation[changed] == np.round(out.observation[changed]))  # integers stay integers
    assert np.array_equal(out.t, domain_log.t) and np.array_equal(out.command, domain_log.command, equal_nan=True)


def test_out_of_range_readings_lie_one_to_two_spans_above(domain_log):
    out = out_of_range_readings(domain_log, SEED, fraction=0.05)
    low, high = reading_range(domain_log)
    changed = (out.observation != domain_log.observation) & ~np.isnan(domain_log.observation)
    assert changed.sum() == round(0.05 * domain_log.n_observations)
    values = out.observation[changed]
    assert np.all(values >= high + (high - low) - 0.5) and np.all(values <= high + 2 * (high - low) + 0.5)
    assert np.array_equal(out.t, domain_log.t)


def test_clock_faults(aibo_log):
    out = clock_faults(aibo_log, SEED, jitter=0.25, repeats=0.05)
    # values and order unchanged; times nondecreasing, with about 5 % repeated
    assert np.array_equal(out.observation, aibo_log.observation, equal_nan=True)
    assert np.array_equal(out.command, aibo_log.command, equal_nan=True)
    assert np.all(np.diff(out.t) >= 0)
    repeated = np.count_nonzero(np.diff(out.t) == 0)
    assert round(0.05 * (len(aibo_log) - 1)) <= repeated <= round(0.05 * (len(aibo_log) - 1)) + 10
    # the jitter: a quarter of the median interval (0.0125 s at 20 Hz); the stated band is 3 sd of the sd
    step = np.median(np.diff(aibo_log.t))
    moved = (out.t - aibo_log.t)[1:][np.diff(out.t) > 0]
    assert 0.15 * step < np.std(moved) < 0.35 * step
    assert same(clock_faults(aibo_log, SEED, jitter=0.0, repeats=0.0), aibo_log)


def test_frozen_sensor(aibo_log):
    out = frozen_sensor(aibo_log, SEED)
    t, o = readings(out)
    t_in, o_in = readings(aibo_log)
    frozen = o != o_in
    first = np.flatnonzero(frozen)[0]
    assert 0.5 * aibo_log.duration <= t[first] <= 0.7 * aibo_log.duration + 0.1
    tail = o[t >= t[first] - 0.06]
    assert np.all(tail[1:] == tail[0])  # one value to the end: the last reading before the freeze
    assert np.array_equal(o[t < t[first] - 0.06], o_in[t_in < t[first] - 0.06])
    stuck = frozen_sensor(aibo_log, SEED, value=0.0)
    assert np.all(readings(stuck)[1][readings(stuck)[0] >= t[first]] == 0.0)


def test_dead_sensor(domain_log):
    out = dead_sensor(domain_log, SEED)
    t, _ = readings(out)
    t_in, _ = readings(domain_log)
    assert 0.5 * domain_log.duration <= t[-1] - domain_log.t[0] <= 0.7 * domain_log.duration
    assert np.array_equal(t, t_in[: t.size])  # all readings before death kept
    assert np.array_equal(out.command[~np.isnan(out.command)], domain_log.command[~np.isnan(domain_log.command)])


def test_out_of_range_command(domain_log):
    out = out_of_range_command(domain_log, SEED)
    changed = np.flatnonzero((out.command != domain_log.command) & ~np.isnan(domain_log.command))
    assert changed.size == 1
    low, high = command_range(domain_log)
    value, span = out.command[changed[0]], high - low
    assert value >= high + 2 * span or value <= low - 2 * span
    assert value <= high + 3 * span and value >= low - 3 * span
    assert np.array_equal(out.observation, domain_log.observation, equal_nan=True)


def test_errors():
    log = Log(t=[0.0, 1.0, 2.0], command=[1.0, np.nan, np.nan], observation=[3.0, 3.0, 3.0])
    with pytest.raises(ValueError, match="single value"):
        out_of_range_readings(log, 0)
    with pytest.raises(ValueError, match="single value"):
        out_of_range_command(log, 0)
    with pytest.raises(ValueError, match="fraction"):
        drop_frames(log, 0, fraction=1.5)
    with pytest.raises(ValueError, match="duration"):
        blackout(log, 0, duration=-1.0)
    with pytest.raises(ValueError, match="seed"):
        drop_frames(log, None)


# ---- the faults real logs have (issue 25) ---------------------------------------------------------------
def test_replayed_segment(aibo_log):
    out = replayed_segment(aibo_log, SEED, duration=5.0)
    assert np.array_equal(out.t, aibo_log.t) and np.array_equal(out.command, aibo_log.command, equal_nan=True)
    assert np.array_equal(out.state, aibo_log.state)  # the machine moved on; the log repeats what it saw
    changed = np.flatnonzero(~np.isnan(aibo_log.observation) & (out.observation != aibo_log.observation))
    assert changed.size > 10
    span = aibo_log.t[changed[-1]] - aibo_log.t[changed[0]]
    assert span <= 5.0
    # the changed readings are, in order, the readings of the 5 s before them
    seen = np.flatnonzero(~np.isnan(aibo_log.observation))
    first = seen[np.searchsorted(seen, changed[0]) - changed.size - 5: np.searchsorted(seen, changed[0])]
    block = aibo_log.observation[first]
    replayed = out.observation[seen[np.searchsorted(seen, changed[0]):][:changed.size + 5]]
    assert any(np.array_equal(block[k:k + 20], replayed[:20]) for k in range(block.size - 19))
    # never longer than a sixth of the run
    full = replayed_segment(aibo_log, SEED).observation
    assert np.count_nonzero(~np.isnan(full) & (full != aibo_log.observation)) <= aibo_log.n_observations / 6 + 1


def test_reading_clock_drift(aibo_log):
    out = reading_clock_drift(aibo_log, SEED, rate=0.02)
    t0 = aibo_log.t[0]
    t_in, o_in = readings(aibo_log)
    t_out, o_out = readings(out)
    assert np.array_equal(o_out, o_in)  # the readings, in order
    assert np.allclose(t_out - t0, 1.02 * (t_in - t0), rtol=0, atol=1e-12)
    has = ~np.isnan(out.command)
    assert np.array_equal(out.t[has], aibo_log.t[~np.isnan(aibo_log.command)])  # commands keep the true clock
    assert np.all(np.diff(out.t) >= 0)
    # each reading row carries the state of the moment it was taken
    assert np.array_equal(out.state[~np.isnan(out.observation)], aibo_log.state[~np.isnan(aibo_log.observation)])


def test_quantised_readings(domain_log):
    step = reading_step(domain_log)
    out = quantised_readings(domain_log, SEED, factor=4.0)
    seen = out.observation[~np.isnan(out.observation)]
    assert np.allclose(seen / (4 * step), np.round(seen / (4 * step)))
    assert reading_step(out) >= 4 * step - 1e-9
    assert np.nanmax(np.abs(out.observation - domain_log.observation)) <= 2 * step + 1e-9
    assert np.array_equal(out.t, domain_log.t) and np.array_equal(out.command, domain_log.command, equal_nan=True)


def test_bias_jump(aibo_log):
    low, high = reading_range(aibo_log)
    out = bias_jump(aibo_log, SEED, size=0.1)
    diff = out.observation - aibo_log.observation
    moved = np.flatnonzero(np.abs(diff) > 0)
    assert moved.size > 0
    rel = (aibo_log.t[moved[0]] - aibo_log.t[0]) / aibo_log.duration
    assert 0.4 <= rel <= 0.6 + 0.01
    # from the jump on, every reading offset by 10 % of the span (integers: rounded), the same way
    after = ~np.isnan(diff) & (aibo_log.t >= aibo_log.t[moved[0]])
    assert np.all(np.abs(np.abs(diff[after]) - 0.1 * (high - low)) <= 0.5)
    assert len(set(np.sign(diff[after]))) == 1
    assert np.all(out.observation[~np.isnan(out.observation)] % 1 == 0)


def test_late_commands(aibo_log):
    out = late_commands(aibo_log, SEED)
    issued = np.flatnonzero(~np.isnan(aibo_log.command))
    logged = ~np.isnan(out.command)
    # each command, but the last if it was on the last row, is logged at the next event's time
    expected = [aibo_log.t[i + 1] for i in issued if i + 1 < len(aibo_log)]
    assert np.array_equal(out.t[logged], expected)
    assert np.array_equal(out.command[logged], aibo_log.command[issued][: len(expected)])
    t_in, o_in = readings(aibo_log)
    t_out, o_out = readings(out)
    assert np.array_equal(t_out, t_in) and np.array_equal(o_out, o_in)
    with pytest.raises(ValueError, match="frames must be a positive integer"):
        late_commands(aibo_log, SEED, frames=0)
