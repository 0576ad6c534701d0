"""The log as event arrays: :class:`Log`, the :class:`Events` an estimator sees, the checks every log passes.

The CSV form and the column names are described in :mod:`asami_prob.log`; reading a file is
:mod:`asami_prob.log.reading`'s.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from .errors import LogFormatError
from .runs import segment_starts

__all__ = ["Log", "Events", "SensorEvents", "held_commands", "validate_events", "is_sensor_name"]


def held_commands(command) -> np.ndarray:
    """The command in force at each row: a NaN command means "unchanged", so each is forward-filled.

    Parameters
    ----------
    command : array_like, shape (n,)
        A log's command column (NaN: no new command at that row).

    Returns
    -------
    ndarray, shape (n,)
        The last command given at or before each row; NaN before the first.

    Examples
    --------
    >>> held_commands([np.nan, 1.0, np.nan, 2.0, np.nan])
    array([nan,  1.,  1.,  2.,  2.])
    """
    command = np.asarray(command, dtype=float)
    index = np.maximum.accumulate(np.where(np.isnan(command), -1, np.arange(command.size)))
    held = np.full(command.size, np.nan)
    given = index >= 0
    held[given] = command[index[given]]
    return held


_ASCII_LOWER = str.maketrans("ABCDEFGHIJKLMNOPQRSTUVWXYZ", "abcdefghijklmnopqrstuvwxyz")


def _fold(name: str) -> str:
    """``name`` with the ASCII letters A-Z lowered and nothing else changed (no Unicode case folding:
    ``"ſtate"`` stays itself, where ``casefold`` makes it ``"state"``)."""
    return name.translate(_ASCII_LOWER)

COLUMNS = ("t", "command", "observation", "state", "segment")
REQUIRED = ("t", "command", "observation")
#: The key of a ``columns=`` mapping that names several sensors' file columns.
SENSORS_KEY = "observations"
#: Names a sensor may not have.
RESERVED = COLUMNS + (SENSORS_KEY,)
_SENSOR_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def is_sensor_name(name) -> bool:
    """Whether ``name`` may name a sensor: an ASCII identifier, not a reserved column name (ignoring case)."""
    return isinstance(name, str) and bool(_SENSOR_NAME.fullmatch(name)) and _fold(name) not in RESERVED


def _check_sensor_names(names, error) -> None:
    """Refuse names that are not sensor names or that repeat ignoring case; ``error(message)`` makes the exception."""
    bad = [name for name in names if not is_sensor_name(name)]
    if bad:
        raise error(
            f"sensor name(s) {bad} refused: a sensor's name is an ASCII identifier (letters, digits, '_', not"
            f" starting with a digit) other than {list(RESERVED)}"
        )
    folded = [_fold(name) for name in names]
    twice = sorted({name for name, low in zip(names, folded) if folded.count(low) > 1})
    if twice:
        raise error(f"duplicated sensor name(s) {twice} (names are matched ignoring case)")


class Events(NamedTuple):
    """The part of a log an estimator may see: times, commands, observations.

    There is no state field: an estimator handed ``Events`` cannot read the
    ground truth.
    """

    t: np.ndarray
    command: np.ndarray
    observation: np.ndarray


class SensorEvents(NamedTuple):
    """A log's events one reading at a time, with the sensor that read (no state field either).

    Row ``j`` is the event at ``t[j]``: the command ``command[j]`` (NaN: none) issued first, then
    the reading ``observation[j]`` of the sensor ``names[sensor[j]]`` (``sensor[j]`` = -1 and
    ``observation[j]`` NaN: no reading). A log row where several sensors read becomes as many rows
    at its time, in the order of ``names``, the command on the first.

    Attributes
    ----------
    t, command, observation : ndarray, shape (m,)
    sensor : ndarray of int, shape (m,)
        Index into ``names``; -1 where no sensor read.
    names : tuple of str
        The sensors, in the log's order.
    """

    t: np.ndarray
    command: np.ndarray
    observation: np.ndarray
    sensor: np.ndarray
    names: tuple

    def of(self, name: str) -> Events:
        """The events of one sensor: every row, the others' readings left out (NaN)."""
        if name not in self.names:
            raise KeyError(f"no sensor {name!r}; the sensors are {list(self.names)}")
        k = self.names.index(name)
        return Events(self.t, self.command, np.where(self.sensor == k, self.observation, np.nan))


def _frozen(values, name: str) -> np.ndarray:
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise LogFormatError(f"{name} must be numeric: {exc}") from None
    if array.ndim != 1:
        raise LogFormatError(f"{name} must be one-dimensional, got shape {array.shape}")
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Log:
    """Event arrays of one run.

    Parameters
    ----------
    t : array_like, shape (n,)
        Event times in seconds, finite and nondecreasing.
    command : array_like, shape (n,)
        Command issued at each event, NaN where unchanged. At least one.
    observation : array_like, shape (n,)
        Sensor reading at each event, NaN where none. At least one.
    state : array_like, shape (n,), optional
        True state at each event (simulated logs only; NaN where unknown).
        Only evaluation code reads it: estimators are handed :meth:`events`.
    segment : array_like, shape (n,), optional
        The run each event belongs to, for a log made of several runs (the machine
        restarted or moved by hand between them): a number per event, NaN where it
        continues the previous event's run. A new run starts at each event whose
        label differs from the previous one's (:attr:`run_starts`); ``fit`` restarts
        the state there and keeps the models learning (:mod:`asami_prob.log.runs`).

    Raises
    ------
    LogFormatError
        For arrays of different lengths, an empty log, non-finite or
        decreasing times, infinite values, or a log without any command or
        without any observation.

    Examples
    --------
    >>> log = Log(t=[0.0, 0.05, 0.1], command=[100.0, np.nan, np.nan],
    ...           observation=[30.0, 31.0, np.nan])
    >>> len(log), log.n_observations, log.duration
    (3, 2, 0.1)
    """

    t: np.ndarray
    command: np.ndarray
    observation: np.ndarray | None = None
    state: np.ndarray | None = None
    sensors: Mapping[str, np.ndarray] | None = None
    segment: np.ndarray | None = None

    def __post_init__(self):
        if self.sensors is not None:
            if self.observation is not None:
                raise LogFormatError("give observation (one sensor) or sensors (several), not both")
            if not isinstance(self.sensors, Mapping) or not self.sensors:
                raise LogFormatError(f"sensors must be a non-empty mapping of names to readings, got {self.sensors!r}")
            names = list(self.sensors)
            _check_sensor_names(names, LogFormatError)
            readings = {name: _frozen(self.sensors[name], name) for name in names}
            object.__setattr__(self, "sensors", MappingProxyType(readings))
            object.__setattr__(self, "observation", readings[names[0]])
        elif self.observation is None:
            raise LogFormatError("a log needs observation (one sensor's readings) or sensors (several)")
        for name in ("t", "command", "observation") + (("state",) if self.state is not None else ()) + (
                ("segment",) if self.segment is not None else ()):
            object.__setattr__(self, name, _frozen(getattr(self, name), name))
        if self.sensors is not None:
            object.__setattr__(self, "observation", self.sensors[names[0]])  # the first sensor's, one array
        n = self.t.size
        for name, array in (("command", self.command), ("state", self.state), ("segment", self.segment),
                            *self.readings.items()):
            if array is not None and array.size != n:
                raise LogFormatError(f"{name} has {array.size} entries but t has {n}")
        validate_events(self.t, self.command, self.observation, self.state,
                        sensors=None if self.sensors is None else dict(self.sensors))
        if self.segment is not None and np.isinf(self.segment).any():
            i = int(np.flatnonzero(np.isinf(self.segment))[0])
            raise LogFormatError(f"segment is infinite at event {i}")

    def __len__(self) -> int:
        return int(self.t.size)

    def __reduce__(self):  # the read-only view of the sensors does not pickle: rebuild from a dict
        if self.sensors is None:
            return (Log, (self.t, self.command, self.observation, self.state, None, self.segment))
        return (Log, (self.t, self.command, None, self.state, dict(self.sensors), self.segment))

    @property
    def run_starts(self) -> np.ndarray:
        """The index of each run's first event: ``[0]`` for a log of one run (no ``segment``, or one label)."""
        return segment_starts(self.segment, len(self))

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """The sensors' names, in the log's order: ``("observation",)`` for a log of one unnamed sensor."""
        return ("observation",) if self.sensors is None else tuple(self.sensors)

    @property
    def readings(self) -> Mapping[str, np.ndarray]:
        """Each sensor's readings by name, shape (n,) each, NaN where it did not read (read-only)."""
        if self.sensors is None:
            return MappingProxyType({"observation": self.observation})
        return self.sensors

    @property
    def n_observations(self) -> int:
        """The number of readings, of all sensors together."""
        return int(sum(np.count_nonzero(~np.isnan(values)) for values in self.readings.values()))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def has_state(self) -> bool:
        return self.state is not None

    def events(self) -> Events:
        """Times, commands and observations: the only view estimators get.

        For a log of several sensors, the observations are the first sensor's (a one-sensor
        estimator learns that sensor); :meth:`sensor_events` has every sensor's.
        """
        return Events(self.t, self.command, self.observation)

    def sensor_events(self) -> SensorEvents:
        """Every sensor's readings one at a time, with the sensor that read (:class:`SensorEvents`).

        Examples
        --------
        >>> log = Log(t=[0.0, 0.05], command=[1.0, np.nan],
        ...           sensors={"camera": [30.0, 31.0], "ir": [np.nan, 600.0]})
        >>> events = log.sensor_events()
        >>> events.names, events.sensor.tolist(), events.observation.tolist()
        (('camera', 'ir'), [0, 0, 1], [30.0, 31.0, 600.0])
        """
        names = self.sensor_names
        values = np.column_stack([self.readings[name] for name in names])  # (n, K)
        read = ~np.isnan(values)
        count = np.maximum(read.sum(axis=1), 1)  # rows per event: one per reading, one if none
        row = np.repeat(np.arange(len(self)), count)
        first = np.concatenate(([0], np.cumsum(count)[:-1]))  # each event's first row
        rank = np.arange(row.size) - first[row]  # 0, 1, ... within an event
        order = np.argsort(~read, axis=1, kind="stable")  # the sensors that read first, in name order
        sensor = order[row, rank]
        has = read[row, sensor]
        sensor = np.where(has, sensor, -1)
        observation = np.where(has, values[row, np.maximum(sensor, 0)], np.nan)
        command = np.where(rank == 0, self.command[row], np.nan)
        return SensorEvents(self.t[row], command, observation, sensor.astype(np.int64), names)

    def _columns_out(self) -> list[tuple[str, str, np.ndarray]]:
        """(kind, project name, array) of each column written: t, command, the readings, state."""
        out = [("t", "t", self.t), ("command", "command", self.command)]
        if self.sensors is None:
            out.append(("observation", "observation", self.observation))
        else:
            out.extend((SENSORS_KEY, name, values) for name, values in self.sensors.items())
        if self.has_state:
            out.append(("state", "state", self.state))
        if self.segment is not None:
            out.append(("segment", "segment", self.segment))
        return out

    def to_csv(self, path, columns=None) -> None:
        """Write the log as CSV; :func:`read_log` reads it back bit for bit (with the same ``columns``).

        The file is UTF-8 and every line ends with a newline, the last one too (so reading it
        gives no :class:`LogFormatWarning`).

        ``columns`` maps the project's names to the file's, as in :func:`read_log`
        (e.g. ``{"t": "Time", "command": "Q1", "observation": "T1"}``); names it leaves
        out keep their own.
        """
        columns_out = self._columns_out()
        arrays = [array for _, _, array in columns_out]
        mapping = dict(columns or {})
        keys = COLUMNS if self.sensors is None else ("t", "command", "state", "segment", SENSORS_KEY)
        unknown = sorted(set(mapping) - set(keys))
        if unknown:
            raise ValueError(f"columns= has unknown key(s) {unknown}; the keys are {list(keys)}")
        named = dict(mapping.pop(SENSORS_KEY, None) or {})
        if set(named) - set(self.sensor_names):
            raise ValueError(f"columns[{SENSORS_KEY!r}] names sensor(s) {sorted(set(named) - set(self.sensor_names))}"
                             f" the log does not have; its sensors are {list(self.sensor_names)}")
        header = [str((named if kind == SENSORS_KEY else mapping).get(name, name)).strip()
                  for kind, name, _ in columns_out]
        # read_log matches names ignoring case and reads the header as CSV: refuse what would not read back.
        if len({_fold(h) for h in header}) != len(header) or any(
            not h or h.startswith('"') or any(c in h for c in ",\r\n") for h in header
        ):
            raise ValueError(
                "the file's column names must be distinct (ignoring case), non-empty, without commas or"
                f" line breaks and not start with a quote, got {header}"
            )
        with open(path, "w", newline="", encoding="utf-8") as handle:
            handle.write(",".join(header) + "\n")
            for row in zip(*(a.tolist() for a in arrays)):
                handle.write(",".join("" if math.isnan(v) else repr(v) for v in row) + "\n")

    def to_dataframe(self):
        """The log as a :class:`pandas.DataFrame`, one row per event.

        Returns
        -------
        pandas.DataFrame, shape (n, 3) or (n, 4)
            Columns ``t``, ``command``, ``observation`` (or one per sensor, named by it) and,
            for a simulated log, ``state``; NaN where a cell is absent. The arrays are copies, so editing
            the frame leaves the log as it was. :meth:`from_dataframe` reads it back.

        Examples
        --------
        >>> log = Log(t=[0.0, 0.05], command=[100.0, np.nan], observation=[30.0, 31.0])
        >>> log.to_dataframe().columns.tolist()
        ['t', 'command', 'observation']
        """
        import pandas as pd

        return pd.DataFrame({name: np.array(array) for _, name, array in self._columns_out()})

    @classmethod
    def from_dataframe(cls, frame, columns: Mapping[str, str] | None = None) -> "Log":
        """A log from a :class:`pandas.DataFrame` (or any mapping of column names to arrays).

        Parameters
        ----------
        frame : pandas.DataFrame
            One row per event. Without ``columns`` it must have exactly the columns
            ``t``, ``command``, ``observation`` and optionally ``state``; missing values
            (NaN, None, ``pd.NA``) are absent cells, as an empty cell in a CSV log.
        columns : mapping of str to str, optional
            The project's names to the frame's, as in :func:`read_log`
            (``{"t": "Time", "command": "Q1", "observation": "T1"}``); the frame's
            other columns are then ignored.

        Returns
        -------
        Log

        Raises
        ------
        LogFormatError
            For a missing or unexpected column, a non-numeric column (named), and
            everything :class:`Log` refuses.

        Examples
        --------
        >>> import pandas as pd
        >>> frame = pd.DataFrame({"Time": [0.0, 0.05], "Q1": [100.0, None], "T1": [30.0, 31.0]})
        >>> log = Log.from_dataframe(frame, columns={"t": "Time", "command": "Q1", "observation": "T1"})
        >>> len(log), log.n_observations
        (2, 2)
        """
        available = [str(name) for name in frame.keys()]
        sensors: list[str] = []  # several sensors: their names, each also a key of mapping
        if columns is None:
            unexpected = sorted(set(available) - set(COLUMNS))
            if unexpected and "observation" not in available and {"t", "command"} <= set(available) and all(
                is_sensor_name(name) for name in unexpected
            ):
                sensors = [name for name in available if name not in COLUMNS]  # t, command, camera, ir
                _check_sensor_names(sensors, LogFormatError)
            elif unexpected:
                raise LogFormatError(
                    f"the frame has column(s) {unexpected} besides {list(COLUMNS)}: name the ones to use"
                    " with columns={'t': ..., 'command': ..., 'observation': ...}"
                )
            mapping = {name: name for name in (*COLUMNS, *sensors) if name in available}
            if sensors:
                mapping["observation"] = sensors[0]  # checked as present below, read as the sensor
        else:
            unknown = sorted(set(columns) - set(RESERVED))
            if unknown:
                raise LogFormatError(f"columns= has unknown key(s) {unknown}; the keys are {list(COLUMNS)}"
                                     f" (and {SENSORS_KEY!r} for several sensors)")
            named = dict(columns.get(SENSORS_KEY) or {})
            if SENSORS_KEY in columns and ("observation" in columns or not named):
                raise LogFormatError("columns= names one sensor ('observation') or several ('observations': a"
                                     " non-empty mapping of sensor names to columns), not both")
            sensors = list(named)
            _check_sensor_names(sensors, LogFormatError)
            mapping = {key: str(value) for key, value in columns.items() if key != SENSORS_KEY}
            mapping.update((name, str(column)) for name, column in named.items())
            if sensors:
                mapping["observation"] = mapping[sensors[0]]  # checked as present below, read as the sensor
        for name in REQUIRED:
            if name not in mapping:
                raise LogFormatError(f"the frame has no {name!r} column (its columns: {available})")
        missing = sorted(value for value in mapping.values() if value not in available)
        if missing:
            raise LogFormatError(f"the frame has no column(s) {missing} (its columns: {available})")
        by_name = dict(zip(available, frame.keys()))
        arrays = {}
        for name, column in mapping.items():
            values = frame[by_name[column]]
            try:
                if hasattr(values, "to_numpy"):
                    arrays[name] = values.to_numpy(dtype=float, na_value=np.nan)
                else:
                    arrays[name] = np.array([np.nan if v is None else v for v in values], dtype=float)
            except (TypeError, ValueError) as exc:
                raise LogFormatError(f"column {column!r} ({name}) must be numeric: {exc}") from None
        if sensors:
            arrays.pop("observation", None)
            arrays["sensors"] = {name: arrays.pop(name) for name in sensors}
        return cls(**arrays)


def validate_events(t, command, observation, state=None, line_of=None, path=None, columns=None,
                    max_magnitude: float = math.inf, sensors=None) -> None:
    """Check event arrays.

    ``sensors``: for a log of several sensors, each sensor's readings by name (``observation`` is
    then the first's); each is checked as ``observation`` is, and must read at least once.

    For messages about a file: ``line_of(i)`` maps an event index to its line, and ``columns``
    maps the project's names to ``(1-based number, header name)`` of the file's columns.
    ``max_magnitude``: the largest absolute value allowed (:func:`read_log` passes ``MAX_MAGNITUDE``;
    arrays given to :class:`Log` are only required to be finite).
    """
    line_of = line_of or (lambda i: None)
    columns = columns or {}

    def error(message, i=None, name=None):
        number, header_name = columns.get(name, (None, None))
        return LogFormatError(message, None if i is None else line_of(i), path, number, header_name)

    n = t.size
    if n == 0:
        raise error("the log has no events")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        i = int(bad[0])
        raise error(f"time must be finite, got {float(t[i])!r} at event {i}", i, "t")
    huge = np.flatnonzero(np.abs(t) > max_magnitude)
    if huge.size:
        i = int(huge[0])
        raise error(f"time {float(t[i])!r} s at event {i} is beyond ±{max_magnitude:g} s: shift the times"
                    " (start the log near 0)", i, "t")
    with np.errstate(over="ignore"):  # times near ±1.8e308: a difference of ±inf keeps its sign
        back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        i = int(back[0]) + 1
        before = line_of(i - 1)
        on_line = "" if before is None else f" on line {before}"
        raise error(
            f"time goes backwards: {float(t[i])!r} s after {float(t[i - 1])!r} s{on_line} (event {i})", i, "t"
        )
    readings = (("observation", observation),) if sensors is None else tuple(sensors.items())
    for name, array in (("command", command), *readings, ("state", state)):
        if array is None:
            continue
        inf = np.flatnonzero(np.isinf(array))
        if inf.size:
            i = int(inf[0])
            raise error(f"{name} is infinite at event {i}", i, name)
        with np.errstate(invalid="ignore"):
            huge = np.flatnonzero(np.abs(array) > max_magnitude)  # NaN compares False
        if huge.size:
            i = int(huge[0])
            raise error(f"{name} {float(array[i])!r} at event {i} is beyond ±{max_magnitude:g}: the estimators"
                        " square and sum the values, so rescale the column (other units)", i, name)
    if np.isnan(command).all():
        raise error("the log has no command at all")
    if sensors is None and np.isnan(observation).all():
        raise error("the log has no observation at all")
    for name, array in (sensors or {}).items():
        if np.isnan(array).all():
            raise error(f"the sensor {name!r} has no reading at all")
