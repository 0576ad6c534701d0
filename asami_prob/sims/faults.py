"""Faults injected into a log: what a real machine's log may suffer, as pure seeded functions Log -> Log.

Each injector takes a :class:`~asami_prob.Log` and a seed (an int, a
``numpy.random.SeedSequence`` or a ``numpy.random.Generator``) and returns a
new log; the same log and seed give the same faulty log bit for bit, and the
input is never changed. The ``state`` column (the truth, for evaluation) is
carried along row for row: a fault damages what the robot *logged*, not what
it did.

Every band is relative to the log's own ranges, so that each fault applies to
every domain: a value "outside the sensor's range" is so by a multiple of the
span of the log's readings, whether they are pixels, ADC counts or timer
ticks. Readings that are all integers (the Aibo's pixels, the temperature
block's counts, the throttle's ticks) stay integers.

The faults (:data:`FAULTS`, the issue's list, with their parameters):

==========================  ===========================================================
``30 % dropouts``           :func:`drop_frames`: 30 % of the readings lost
``5 s blackout``            :func:`blackout`: no reading for 5 s (commands go on)
``20 s blackout``           :func:`blackout`: no reading for 20 s
``1 % outliers``            :func:`gross_outliers`: 1 % wrong detections, anywhere in range
``5 % outliers``            :func:`gross_outliers`: 5 %
``0.5 % out of range``      :func:`out_of_range_readings`: 0.5 % of the readings 1-2 spans
                            above the top of the range
``clock jitter + repeats``  :func:`clock_faults`: times jittered by a quarter of the
                            median interval, 5 % of the events stamped with the previous
                            event's time
``frozen sensor``           :func:`frozen_sensor`: from a time in 50-70 % of the run to its
                            end, the last reading repeated
``dead sensor``             :func:`dead_sensor`: from a time in 50-70 % of the run, no reading
``out-of-range command``    :func:`out_of_range_command`: one command, in the middle half of
                            the run, 2-3 spans of the command range beyond it
``30 s replayed``           :func:`replayed_segment`: a logger's buffer flushed twice: the
                            readings of 30 s logged again over the next 30 s
``reading clock 2 % fast``  :func:`reading_clock_drift`: the readings' clock runs 2 % fast
                            against the commands'
``4 x coarser readings``    :func:`quantised_readings`: readings rounded to 4 times the
                            log's own reading step
``10 % bias jump``          :func:`bias_jump`: from a time in 40-60 % of the run, every
                            reading offset by 10 % of the reading span
``commands a frame late``   :func:`late_commands`: each command logged one event late
==========================  ===========================================================

A log of several sensors (:attr:`~asami_prob.Log.sensor_names`) takes a fault on one sensor
only: every injector takes ``sensor=`` (a sensor's name; required when the log has several),
and ``fault(log, seed, sensor="camera")`` for a :class:`Fault`. The fault is applied to that
sensor's readings (with the commands, the times and the state) as if it were the log's only
sensor; the other sensors' readings are kept as they were. A fault that changes the log's times
or commands (clock faults, a replayed segment, late commands) is refused there.

Blackout lengths are in seconds, as the issue states them (on the temperature
block, read at 1 Hz for 1800 s, they are mild); the other faults scale with
the log.

Examples
--------
>>> from asami_prob.sims import Aibo
>>> log = Aibo().simulate(duration=10.0, seed=1)
>>> faulty = FAULTS["30 % dropouts"](log, seed=7)
>>> round(1 - faulty.n_observations / log.n_observations, 2)
0.3
>>> np.array_equal(FAULTS["30 % dropouts"](log, seed=7).t, faulty.t)
True
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from ..log import Log
from .base import as_generator

__all__ = [
    "Fault",
    "FAULTS",
    "DETERMINISTIC",
    "drop_frames",
    "blackout",
    "gross_outliers",
    "out_of_range_readings",
    "clock_faults",
    "frozen_sensor",
    "dead_sensor",
    "out_of_range_command",
    "replayed_segment",
    "reading_clock_drift",
    "quantised_readings",
    "bias_jump",
    "late_commands",
    "reading_step",
    "per_sensor",
    "reading_range",
    "command_range",
]


# ---- helpers -----------------------------------------------------------------
def _range(values: np.ndarray, what: str) -> tuple[float, float]:
    values = values[~np.isnan(values)]
    low, high = float(values.min()), float(values.max())
    if not high > low:
        raise ValueError(f"the log's {what} are a single value, {low!r}: a band relative to their range is undefined")
    return low, high


def reading_range(log: Log) -> tuple[float, float]:
    """(lowest, highest) reading of the log: the range the reading bands are relative to."""
    return _range(log.observation, "readings")


def command_range(log: Log) -> tuple[float, float]:
    """(lowest, highest) command of the log: the range the command band is relative to."""
    return _range(log.command, "commands")


def _like_readings(log: Log, values: np.ndarray) -> np.ndarray:
    """``values`` rounded to integers where the log's readings are all integers."""
    seen = log.observation[~np.isnan(log.observation)]
    return np.round(values) if np.all(seen == np.round(seen)) else values


def _replace(log: Log, keep: np.ndarray | None = None, **arrays) -> Log:
    """A new log from ``log`` with some arrays replaced, then only the rows ``keep`` (all by default)."""
    columns = {"t": log.t, "command": log.command, "observation": log.observation, "state": log.state}
    columns.update(arrays)
    if keep is not None:
        columns = {k: (None if v is None else np.asarray(v)[keep]) for k, v in columns.items()}
    return Log(**columns)


def _empty_rows(command: np.ndarray, observation: np.ndarray) -> np.ndarray:
    """Rows with neither a command nor a reading (a logger writes no line for them)."""
    return np.isnan(command) & np.isnan(observation)


def _time_in(log: Log, rng: np.random.Generator, fractions: tuple[float, float]) -> float:
    """A time drawn uniformly between the given fractions of the run."""
    t0, span = float(log.t[0]), log.duration
    return t0 + span * rng.uniform(*fractions)


def _readings(log: Log) -> np.ndarray:
    return np.flatnonzero(~np.isnan(log.observation))


def _pick(rng: np.random.Generator, indices: np.ndarray, fraction: float) -> np.ndarray:
    """``round(fraction * n)`` of the indices, drawn without replacement, sorted."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction must lie in [0, 1], got {fraction!r}")
    return np.sort(rng.choice(indices, size=int(round(fraction * indices.size)), replace=False))


def per_sensor(injector: Callable[..., Log]) -> Callable[..., Log]:
    """``injector`` with a ``sensor=`` argument: on a log of several sensors, the fault damages that one only.

    ``sensor=None`` on a log of one unnamed sensor: the injector as it is. Otherwise the injector runs on
    the log of that sensor alone (the rows where it read or a command was given, its readings as the
    observations), and its readings, matched back row by row, replace the sensor's own; the other
    sensors' readings, the times, commands and states stay. An injector that changes the times or
    the commands of the rows it keeps, or drops a command, cannot be matched back: a ``ValueError``.
    """

    @functools.wraps(injector)
    def on_sensor(log: Log, seed, *args, sensor: str | None = None, **kwargs) -> Log:
        if log.sensors is None:
            if sensor not in (None, "observation"):
                raise ValueError(f"sensor={sensor!r}: the log has one sensor, 'observation'")
            return injector(log, seed, *args, **kwargs)
        names = log.sensor_names
        if sensor is None and len(names) > 1:
            raise ValueError(f"the log has several sensors: name the faulty one with sensor= (one of {list(names)})")
        sensor = names[0] if sensor is None else sensor
        if sensor not in names:
            raise ValueError(f"sensor={sensor!r} is not one of the log's sensors {list(names)}")
        values = log.readings[sensor]
        rows = np.flatnonzero(~np.isnan(log.command) | ~np.isnan(values))
        alone = Log(log.t[rows], log.command[rows], values[rows], None if log.state is None else log.state[rows])
        faulty = injector(alone, seed, *args, **kwargs)
        matched = _match_rows(alone, faulty, injector.__name__)
        readings = dict(log.readings)
        damaged = np.full(len(log), np.nan)
        damaged[rows[matched]] = faulty.observation
        readings[sensor] = damaged
        empty = np.isnan(log.command) & np.all([np.isnan(v) for v in readings.values()], axis=0)
        # a row the fault emptied is not logged (as the injectors drop theirs); one empty before stays
        keep = ~empty | (np.isnan(log.command) & np.all([np.isnan(v) for v in log.readings.values()], axis=0))
        return Log(log.t[keep], log.command[keep], state=None if log.state is None else log.state[keep],
                   sensors={name: v[keep] for name, v in readings.items()})

    return on_sensor


def _match_rows(alone: Log, faulty: Log, name: str) -> np.ndarray:
    """For each row of ``faulty``, the row of ``alone`` it came from (same time and command, in order)."""
    matched = np.empty(len(faulty), dtype=np.int64)
    i, n = 0, len(alone)
    t, command = alone.t.tolist(), alone.command.tolist()
    for j, (tj, cj) in enumerate(zip(faulty.t.tolist(), faulty.command.tolist())):
        while i < n and not (t[i] == tj and (command[i] == cj or (math.isnan(command[i]) and math.isnan(cj)))):
            if not math.isnan(command[i]):
                i = n  # a command was dropped or moved
                break
            i += 1
        if i >= n:
            raise ValueError(f"{name} changes the log's times or commands: it cannot be applied to one sensor"
                             " of several")
        matched[j] = i
        i += 1
    if np.count_nonzero(~np.isnan(faulty.command)) != np.count_nonzero(~np.isnan(alone.command)):
        raise ValueError(f"{name} changes the log's commands: it cannot be applied to one sensor of several")
    return matched


# ---- the injectors -----------------------------------------------------------
@per_sensor
def drop_frames(log: Log, seed, fraction: float = 0.3) -> Log:
    """Lose a fraction of the readings (frames), drawn at random.

    A frame's reading is removed; a row left with neither command nor reading
    is removed too (a logger writes no line for it), a row with a command keeps
    it. Times, commands and the other readings are unchanged.

    Parameters
    ----------
    log : Log
    seed : int, SeedSequence or Generator
    fraction : float
        Of the readings, in [0, 1].

    Returns
    -------
    Log
        ``round(fraction * n_observations)`` fewer readings.
    """
    rng = as_generator(seed)
    hit = _pick(rng, _readings(log), fraction)
    observation = log.observation.copy()
    observation[hit] = np.nan
    return _replace(log, keep=~_empty_rows(log.command, observation), observation=observation)


@per_sensor
def blackout(log: Log, seed, duration: float = 5.0, where: tuple[float, float] = (0.25, 0.75)) -> Log:
    """No reading for ``duration`` seconds; commands go on being logged.

    The blackout starts at a time drawn uniformly so that it lies within the
    ``where`` fractions of the run (a blackout longer than that stretch
    starts at its beginning). Readings in [start, start + duration) are
    removed, as are rows left empty.

    Parameters
    ----------
    log : Log
    seed : int, SeedSequence or Generator
    duration : float
        Seconds, nonnegative.
    where : (float, float)
        Fractions of the run the blackout lies within.
    """
    if not duration >= 0:
        raise ValueError(f"duration must be nonnegative, got {duration!r}")
    rng = as_generator(seed)
    t0, span = float(log.t[0]), log.duration
    earliest, latest = t0 + where[0] * span, t0 + where[1] * span - duration
    start = earliest + max(latest - earliest, 0.0) * rng.uniform()
    observation = log.observation.copy()
    observation[(log.t >= start) & (log.t < start + duration)] = np.nan
    return _replace(log, keep=~_empty_rows(log.command, observation), observation=observation)


@per_sensor
def gross_outliers(log: Log, seed, fraction: float = 0.01) -> Log:
    """Wrong detections: a fraction of the readings replaced by values uniform over the log's reading range.

    Each such reading is plausible on its own (it lies within the range) but
    unrelated to the state: the Aibo's camera seeing the wrong object.
    Times, commands and the other readings are unchanged.
    """
    rng = as_generator(seed)
    hit = _pick(rng, _readings(log), fraction)
    observation = log.observation.copy()
    observation[hit] = _like_readings(log, rng.uniform(*reading_range(log), hit.size))
    return _replace(log, observation=observation)


@per_sensor
def out_of_range_readings(log: Log, seed, fraction: float = 0.005, band: tuple[float, float] = (1.0, 2.0)) -> Log:
    """A fraction of the readings replaced by values beyond the top of the sensor's range.

    With (low, high) the log's reading range and s = high - low, each is
    uniform in [high + band[0] s, high + band[1] s]: a glitch no state could
    give (on the Aibo, 97-137 px against 17-57 px seen).
    """
    rng = as_generator(seed)
    low, high = reading_range(log)
    hit = _pick(rng, _readings(log), fraction)
    observation = log.observation.copy()
    span = high - low
    observation[hit] = _like_readings(log, rng.uniform(high + band[0] * span, high + band[1] * span, hit.size))
    return _replace(log, observation=observation)


@per_sensor
def clock_faults(log: Log, seed, jitter: float = 0.25, repeats: float = 0.05) -> Log:
    """Clock jitter and repeated timestamps.

    Each time is moved by a normal error of standard deviation ``jitter``
    times the median interval between events, then made nondecreasing (a
    logger's clock may stall but is read in order: each time becomes the
    largest so far); then a fraction ``repeats`` of the events after the first
    are stamped with the previous event's time. Commands, readings and their
    order are unchanged.
    """
    rng = as_generator(seed)
    t = log.t.copy()
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    t = np.maximum.accumulate(t + jitter * step * rng.standard_normal(t.size))
    later = _pick(rng, np.arange(1, t.size), repeats)
    t[later] = t[later - 1]  # each picked event takes its predecessor's (jittered) time
    t = np.maximum.accumulate(t)
    return _replace(log, t=t)


@per_sensor
def frozen_sensor(log: Log, seed, start: tuple[float, float] = (0.5, 0.7), value: float | None = None) -> Log:
    """From a time drawn in the ``start`` fractions of the run to its end, every reading is the same.

    ``value``: that reading (default: the last reading before the freeze, the
    sensor stuck where it was; a value outside the range is a sensor stuck at
    a rail).
    """
    rng = as_generator(seed)
    t_freeze = _time_in(log, rng, start)
    observation = log.observation.copy()
    after = (log.t >= t_freeze) & ~np.isnan(observation)
    if value is None:
        before = np.flatnonzero(~np.isnan(observation) & (log.t < t_freeze))
        value = observation[before[-1]] if before.size else observation[np.flatnonzero(after)[0]]
    observation[after] = value
    return _replace(log, observation=observation)


@per_sensor
def dead_sensor(log: Log, seed, start: tuple[float, float] = (0.5, 0.7)) -> Log:
    """From a time drawn in the ``start`` fractions of the run to its end, no reading at all (commands go on)."""
    rng = as_generator(seed)
    t_dead = _time_in(log, rng, start)
    observation = log.observation.copy()
    observation[log.t >= t_dead] = np.nan
    if np.isnan(observation).all():
        raise ValueError("the sensor would be dead from the first reading on: no log is left")
    return _replace(log, keep=~_empty_rows(log.command, observation), observation=observation)


@per_sensor
def out_of_range_command(
    log: Log, seed, band: tuple[float, float] = (2.0, 3.0), where: tuple[float, float] = (0.25, 0.75)
) -> Log:
    """One logged command far outside the command range.

    One command event among those within the ``where`` fractions of the run
    (drawn uniformly; the whole run if there is none) gets, with equal
    chances, high + u s or low - u s, u uniform in ``band`` and (low, high),
    s the log's command range and its span: a corrupt command field (the
    machine did what it did; the log says otherwise).
    """
    rng = as_generator(seed)
    low, high = command_range(log)
    issued = np.flatnonzero(~np.isnan(log.command))
    rel = (log.t[issued] - log.t[0]) / log.duration if log.duration > 0 else np.zeros(issued.size)
    middle = issued[(rel >= where[0]) & (rel <= where[1])]
    i = rng.choice(middle if middle.size else issued)
    u = rng.uniform(*band) * (high - low)
    command = log.command.copy()
    command[i] = high + u if rng.uniform() < 0.5 else low - u
    return _replace(log, command=command)


@per_sensor
def replayed_segment(log: Log, seed, duration: float = 30.0, where: tuple[float, float] = (0.25, 0.75)) -> Log:
    """A stretch of readings logged twice: a logger's buffer flushed again.

    A stretch of ``duration`` seconds (at most a sixth of the run) is drawn so
    that it and the stretch after it lie within the ``where`` fractions of the
    run; the readings of the second stretch are replaced, in order, by those
    of the first. Times stay as they were (they still increase: the time
    check cannot see this fault), commands and the truth are unchanged: the
    machine moved on, the log repeats what it saw.

    Parameters
    ----------
    log : Log
    seed : int, SeedSequence or Generator
    duration : float
        Seconds, positive.
    where : (float, float)
        Fractions of the run both stretches lie within.
    """
    if not duration > 0:
        raise ValueError(f"duration must be positive, got {duration!r}")
    rng = as_generator(seed)
    t0, span = float(log.t[0]), log.duration
    duration = min(float(duration), span / 6.0)
    earliest, latest = t0 + where[0] * span, t0 + where[1] * span - 2 * duration
    start = earliest + max(latest - earliest, 0.0) * rng.uniform()
    seen = _readings(log)
    first = seen[(log.t[seen] >= start) & (log.t[seen] < start + duration)]
    second = seen[(log.t[seen] >= start + duration) & (log.t[seen] < start + 2 * duration)]
    n = min(first.size, second.size)
    observation = log.observation.copy()
    observation[second[:n]] = log.observation[first[:n]]
    return _replace(log, observation=observation)


@per_sensor
def reading_clock_drift(log: Log, seed, rate: float = 0.02) -> Log:
    """The readings stamped by a clock running ``rate`` fast against the commands' clock.

    A reading taken t seconds into the run is logged at ``t0 + (1 + rate) t``;
    commands keep their times. Rows are merged back in time order (a row that
    held both becomes two; at equal times the command comes first), each
    carrying the true state of the moment it records. ``seed`` is unused
    (the fault is deterministic); it is taken as every injector takes one.
    """
    if not (np.isfinite(rate) and rate > -1.0):
        raise ValueError(f"rate must be a finite number above -1, got {rate!r}")
    t0 = float(log.t[0])
    has_command, has_reading = ~np.isnan(log.command), ~np.isnan(log.observation)
    state = log.state if log.state is not None else np.full(len(log), np.nan)
    t_command, t_reading = log.t[has_command], t0 + (1.0 + rate) * (log.t[has_reading] - t0)
    t = np.concatenate([t_command, t_reading])
    command = np.concatenate([log.command[has_command], np.full(t_reading.size, np.nan)])
    observation = np.concatenate([np.full(t_command.size, np.nan), log.observation[has_reading]])
    truth = np.concatenate([state[has_command], state[has_reading]])
    kind = np.concatenate([np.zeros(t_command.size), np.ones(t_reading.size)])  # commands first at equal times
    order = np.lexsort((kind, t))
    return Log(t[order], command[order], observation[order], truth[order] if log.state is not None else None)


def reading_step(log: Log) -> float:
    """The log's reading step: the smallest gap between two distinct readings (1 for integer readings)."""
    values = np.unique(log.observation[~np.isnan(log.observation)])
    if values.size < 2:
        raise ValueError("the log's readings are a single value: their step is undefined")
    return float(np.diff(values).min())


@per_sensor
def quantised_readings(log: Log, seed, factor: float = 4.0) -> Log:
    """Readings rounded to ``factor`` times the log's own step (:func:`reading_step`).

    A coarser converter or a sensor reporting fewer digits: the Aibo's pixels
    in steps of 4. Readings are rounded to the nearest multiple of the new
    step; times, commands and the truth are unchanged. ``seed`` is unused (the
    fault is deterministic).
    """
    if not (np.isfinite(factor) and factor >= 1.0):
        raise ValueError(f"factor must be at least 1, got {factor!r}")
    step = factor * reading_step(log)
    observation = np.round(log.observation / step) * step
    return _replace(log, observation=observation)


@per_sensor
def bias_jump(log: Log, seed, size: float = 0.1, start: tuple[float, float] = (0.4, 0.6)) -> Log:
    """From a time drawn in the ``start`` fractions of the run to its end, every reading offset.

    The offset is ``size`` times the log's reading span, up or down with equal
    chances: a sensor knocked, recalibrated or swapped mid-run. Integer readings
    stay integers.
    """
    rng = as_generator(seed)
    low, high = reading_range(log)
    t_jump = _time_in(log, rng, start)
    offset = size * (high - low) * (1.0 if rng.uniform() < 0.5 else -1.0)
    observation = log.observation.copy()
    after = log.t >= t_jump
    observation[after] = _like_readings(log, observation[after] + offset)
    return _replace(log, observation=observation)


@per_sensor
def late_commands(log: Log, seed, frames: int = 1) -> Log:
    """Every command logged ``frames`` events late (the row after the one it was issued at).

    The command column moves down by ``frames`` rows: a command is logged
    with the time of a later event; the last ``frames`` commands are lost,
    and a row left with neither a command nor a reading is dropped. Times,
    readings and the truth are unchanged. ``seed`` is unused (the fault is
    deterministic).
    """
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise ValueError(f"frames must be a positive integer, got {frames!r}")
    command = np.full(len(log), np.nan)
    command[frames:] = log.command[:-frames] if frames < len(log) else []
    if np.isnan(command).all():
        raise ValueError("every command would be lost: the log is too short")
    return _replace(log, keep=~_empty_rows(command, log.observation), command=command)


# ---- the registry ------------------------------------------------------------
@dataclass(frozen=True)
class Fault:
    """A named fault: an injector and its parameters.

    Calling it, ``fault(log, seed)``, is ``function(log, seed, **parameters)``.

    Examples
    --------
    >>> fault = Fault("10 % dropouts", drop_frames, {"fraction": 0.1})
    >>> fault.parameters["fraction"]
    0.1
    """

    name: str
    function: Callable[..., Log]
    parameters: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "parameters", MappingProxyType(dict(self.parameters)))

    def __call__(self, log: Log, seed, sensor: str | None = None) -> Log:
        """The faulty log; ``sensor``: the sensor it damages, on a log of several (:func:`per_sensor`)."""
        if sensor is None:
            return self.function(log, seed, **self.parameters)
        return self.function(log, seed, sensor=sensor, **self.parameters)


def _registry(*faults: Fault) -> Mapping[str, Fault]:
    return MappingProxyType({fault.name: fault for fault in faults})


#: The issue's faults, by name, in the issue's order (read-only).
FAULTS: Mapping[str, Fault] = _registry(
    Fault("30 % dropouts", drop_frames, {"fraction": 0.3}),
    Fault("5 s blackout", blackout, {"duration": 5.0}),
    Fault("20 s blackout", blackout, {"duration": 20.0}),
    Fault("1 % outliers", gross_outliers, {"fraction": 0.01}),
    Fault("5 % outliers", gross_outliers, {"fraction": 0.05}),
    Fault("0.5 % out of range", out_of_range_readings, {"fraction": 0.005}),
    Fault("clock jitter + repeats", clock_faults, {"jitter": 0.25, "repeats": 0.05}),
    Fault("frozen sensor", frozen_sensor, {}),
    Fault("dead sensor", dead_sensor, {}),
    Fault("out-of-range command", out_of_range_command, {}),
    Fault("30 s replayed", replayed_segment, {"duration": 30.0}),
    Fault("reading clock 2 % fast", reading_clock_drift, {"rate": 0.02}),
    Fault("4 x coarser readings", quantised_readings, {"factor": 4.0}),
    Fault("10 % bias jump", bias_jump, {"size": 0.1}),
    Fault("commands a frame late", late_commands, {"frames": 1}),
)

#: The faults whose injector draws nothing: the same log whatever the seed.
DETERMINISTIC = frozenset({"reading clock 2 % fast", "4 x coarser readings", "commands a frame late"})
