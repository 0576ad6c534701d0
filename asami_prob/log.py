"""The log: what a robot records, as events.

A log is a sequence of events in time. At each event the robot may have
issued a command (held until the next command) and may have taken a sensor
reading. Simulated logs also carry the true state, for evaluation only.

CSV form
--------
A header line naming the columns ``t,command,observation`` and, in
simulated logs, ``state`` (any order), then one line per event::

    t,command,observation
    0.0,150.0,31
    0.05,,31
    3.0,-120.0,

An empty cell is an absent value: no new command (the previous one is still
held), no reading. Times are seconds and must not decrease. Header names are
matched after trimming spaces and ignoring ASCII case (``T,Command,Observation``
is a log; only the letters A-Z are folded, so ``ſtate`` is not ``state``).

Only a regular file is read (a FIFO, a device such as ``/dev/urandom`` or a
folder is refused before any byte is read), of at most ``MAX_BYTES`` (256 MiB,
about ten million events; ``read_log(path, max_bytes=...)`` to raise it).

The file is UTF-8 (ASCII is UTF-8); a byte-order mark at its start is
skipped. Lines may end in LF, CRLF or CR; blank lines are skipped. Cells may
be quoted (``"0.05"``); a quote left open, or anything but ``,`` after a
closing quote, is an error. An unnamed column (an empty header name, as a
trailing comma on every line gives) is ignored if all its cells are empty.

A number is what Python's ``float()`` reads, in ASCII: an optional sign,
digits with an optional ``.``, an optional exponent (``-1.5e-3``). Spaces
and tabs around it are trimmed; anything else is refused: non-ASCII digits
(``１５０``, ``٣١``, which ``float()`` would read: in a data file they are a
sign of corruption or of a locale tool), the digit separator ``_``, a
decimal comma, other whitespace, and ``nan`` and ``inf`` (leave a cell empty
for an absent value). A number that underflows to zero (``1e-400``) is
refused, as one that overflows to infinity is; so is any value beyond
``±MAX_MAGNITUDE`` (1e100): the estimators square and sum the values, which
must stay far inside a float's range (rescale such a column; a :class:`Log`
built from arrays is only required to hold finite values). A bad file raises :class:`LogFormatError` naming its
line and, for a cell, the column.

A file whose last line has no line ending is read with a
:class:`LogFormatWarning` (if that line's last cell is read): the file may
have been cut short inside its last line (``0.05,,31`` cut to ``0.05,,3``
reads 3). That cannot be told from a file written by a tool that omits the
final line ending, which is valid, so it is a warning, not an error.
:meth:`Log.to_csv` ends every line, the last too, with a newline.

A command and a reading in one row: the command is issued first, then the
reading is taken, both at that row's time. This is how the estimators replay
such an event (:func:`asami_prob.estimators.base.replay`), so a log with a
command in every row, as a heater board writes (repeated values are the same
command issued again), is a valid log.

A log written by other software names its columns its own way and has more
of them: ``read_log(path, columns={"t": "Time", "command": "Q1",
"observation": "T1"})`` reads those three file columns (``"state"`` may be
mapped too) and ignores the rest. :func:`parse_column_mapping` turns the
command-line form ``t=Time,command=Q1,observation=T1`` into that mapping.

Several sensors
---------------
A machine with several sensors of one state logs one column per sensor, named
by the sensor, each empty where that sensor did not read::

    t,command,camera,ir
    0.0,150.0,31,
    0.05,,31,612.5
    0.08,,,618.0

A header with ``t`` and ``command`` but no ``observation`` names its other
columns as sensors (``state`` stays the truth's). A sensor's name is an ASCII
identifier (letters, digits, ``_``, not starting with a digit) other than the
reserved ``t``, ``command``, ``observation``, ``observations``, ``state``;
names are distinct ignoring case; every sensor reads at least once. The
sensors read at their own rates and times. With a mapping, the sensors are
named under ``"observations"``: ``read_log(path, columns={"t": "time",
"command": "pwm", "observations": {"camera": "cam_px", "ir": "ir_mv"}})``
(on the command line ``observations.camera=cam_px,observations.ir=ir_mv``).
A log knows its sensors (:attr:`Log.sensor_names`); :meth:`Log.sensor_events`
gives its events one reading at a time with the sensor that read. A log of one
sensor is the log of before: its sensor is named ``observation``.
"""

from __future__ import annotations

import codecs
import csv
import io
import math
import os
import re
import stat
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

__all__ = ["Log", "Events", "SensorEvents", "LogFormatError", "LogFormatWarning", "read_log", "parse_column_mapping", "MAX_BYTES",
           "MAX_MAGNITUDE", "held_commands"]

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


#: The largest file :func:`read_log` reads by default (bytes): 256 MiB, about ten million events.
MAX_BYTES = 256 * 1024 * 1024

#: The largest magnitude of a time, command, reading or state: the estimators square and sum these,
#: so they must stay far inside a float's range (about 1.8e308).
MAX_MAGNITUDE = 1e100

_ASCII_LOWER = str.maketrans("ABCDEFGHIJKLMNOPQRSTUVWXYZ", "abcdefghijklmnopqrstuvwxyz")


def _fold(name: str) -> str:
    """``name`` with the ASCII letters A-Z lowered and nothing else changed (no Unicode case folding:
    ``"ſtate"`` stays itself, where ``casefold`` makes it ``"state"``)."""
    return name.translate(_ASCII_LOWER)

COLUMNS = ("t", "command", "observation", "state")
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


def _where(path, line, column=None) -> str:
    """``path:line: column K`` (the parts that are known) for a message's prefix."""
    where = "" if path is None else f"{path}"
    if line is not None:
        where = f"{where}:{line}" if where else f"line {line}"
    if column is not None:
        where = f"{where}: column {column}" if where else f"column {column}"
    return where


class LogFormatError(ValueError):
    """A log file or log arrays that cannot be read as a log.

    The message starts with where the problem is: ``path:line:`` and, for a
    problem in one cell, ``column K:`` (the cell's column, 1-based).

    Attributes
    ----------
    line : int or None
        1-based line of the file where the problem is (the header is line 1).
    path : path-like or None
        The file.
    column : int or None
        1-based number of the file column where the problem is, if it is in
        one column.
    column_name : str or None
        That column's name in the file's header (``""`` for an unnamed one).
    """

    def __init__(
        self,
        message: str,
        line: int | None = None,
        path=None,
        column: int | None = None,
        column_name: str | None = None,
    ):
        where = _where(path, line, column)
        super().__init__(f"{where}: {message}" if where else message)
        self.line = line
        self.path = path
        self.column = column
        self.column_name = column_name


class LogFormatWarning(UserWarning):
    """A log file that was read but may be damaged: its last line has no line ending.

    Such a file may have been cut short inside its last line, which would make
    that line's last value wrong (``31`` cut to ``3``); or it was written by a
    tool that omits the final line ending, which is valid. Nothing in the file
    tells the two apart, so :func:`read_log` warns rather than refuses.
    ``line`` and ``path`` are as in :class:`LogFormatError`.
    """

    def __init__(self, message: str, line: int | None = None, path=None):
        where = _where(path, line)
        super().__init__(f"{where}: {message}" if where else message)
        self.line = line
        self.path = path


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
        for name in ("t", "command", "observation") + (("state",) if self.state is not None else ()):
            object.__setattr__(self, name, _frozen(getattr(self, name), name))
        if self.sensors is not None:
            object.__setattr__(self, "observation", self.sensors[names[0]])  # the first sensor's, one array
        n = self.t.size
        for name, array in (("command", self.command), ("state", self.state), *self.readings.items()):
            if array is not None and array.size != n:
                raise LogFormatError(f"{name} has {array.size} entries but t has {n}")
        validate_events(self.t, self.command, self.observation, self.state,
                        sensors=None if self.sensors is None else dict(self.sensors))

    def __len__(self) -> int:
        return int(self.t.size)

    def __reduce__(self):  # the read-only view of the sensors does not pickle: rebuild from a dict
        if self.sensors is None:
            return (Log, (self.t, self.command, self.observation, self.state))
        return (Log, (self.t, self.command, None, self.state, dict(self.sensors)))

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
        keys = COLUMNS if self.sensors is None else ("t", "command", "state", SENSORS_KEY)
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


# Unambiguous, so that a long cell that does not match fails in linear time (no backtracking).
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_LINE_BREAK = re.compile(r"\r\n|\r|\n")
_TRIM = " \t"  # what is trimmed around a cell's value


def _show(text: str, limit: int = 40) -> str:
    """``repr(text)``, shortened for a message if ``text`` is long."""
    if len(text) <= limit:
        return repr(text)
    return f"{text[: limit - 10]!r}... ({len(text)} characters)"


def _parse_cell(
    text: str, column: str, line: int, path, where: str = "", number=None, header_name=None
) -> float:
    """One cell as a float (NaN if empty).

    ``where`` names the file column in messages; ``number`` and ``header_name`` locate it
    (:attr:`LogFormatError.column`, :attr:`LogFormatError.column_name`).
    """
    text = text.strip(_TRIM)

    def error(message):
        return LogFormatError(message, line, path, number, header_name)

    if text == "":
        if column == "t":
            raise error(f"the time cell{where} is empty")
        return math.nan
    cell = f"{column} cell {_show(text)}{where}"
    if _NUMBER.fullmatch(text):
        value = float(text)
        if math.isinf(value):
            raise error(f"{cell} is too large for a float (it reads as infinity)")
        if value == 0.0 and re.search(r"[1-9]", re.split(r"[eE]", text)[0]):
            raise error(f"{cell} is too small for a float (it reads as zero)")
        return value
    if not text.isascii():
        char = next(c for c in text if not c.isascii())
        raise error(
            f"{cell} has the non-ASCII character {char!r} (U+{ord(char):04X}): numbers in a log are"
            " ASCII (digits 0-9, '.', '+', '-', 'e'); this is a sign of corruption or of locale formatting"
        )
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is not None and "_" in text:
        raise error(f"{cell} has an underscore: write the number without digit separators")
    if value is not None and not math.isfinite(value):
        raise error(f"{cell} is not a finite number (leave the cell empty for an absent value)")
    hint = ""
    if "\n" in text or "\r" in text:
        hint = " (a quoted cell that runs over a line end: is a quote left open?)"
    elif re.fullmatch(r"[+-]?[0-9]+,[0-9]+", text):
        hint = " (the decimal separator is '.', not ',')"
    raise error(f"non-numeric {cell}{hint}")


def parse_column_mapping(text: str) -> dict[str, str]:
    """Parse a command-line column mapping such as ``t=Time,command=Q1``.

    Parameters
    ----------
    text : str
        Comma-separated ``name=column`` items: ``name`` is the project's
        column (``t``, ``command``, ``observation``, ``state``), ``column`` the
        file's. Spaces around names are trimmed; spaces inside a name are kept.

    Returns
    -------
    dict
        ``{name: column}``, in the order given, for ``read_log(path, columns=...)``;
        items ``observations.NAME=column`` (several sensors) gather into
        ``{"observations": {NAME: column, ...}}``.
        The names are not checked here: :func:`read_log` does that.

    Raises
    ------
    ValueError
        For an empty text or item, an item without ``=`` or with more than
        one, an empty name on either side, or the same name given twice.

    Examples
    --------
    >>> parse_column_mapping("t=Time, command=Q1, observation=T1")
    {'t': 'Time', 'command': 'Q1', 'observation': 'T1'}
    >>> parse_column_mapping("t=time,command=pwm,observations.camera=cam_px,observations.ir=ir_mv")
    {'t': 'time', 'command': 'pwm', 'observations': {'camera': 'cam_px', 'ir': 'ir_mv'}}
    >>> parse_column_mapping("t=Time,command")
    Traceback (most recent call last):
    ...
    ValueError: malformed column mapping item 'command': expected name=column
    """
    if not text.strip():
        raise ValueError("the column mapping is empty: expected name=column[,name=column...]")
    mapping: dict[str, str] = {}
    for item in text.split(","):
        if not item.strip():
            raise ValueError(f"empty item in the column mapping {text!r}")
        if item.count("=") != 1:
            raise ValueError(f"malformed column mapping item {item.strip()!r}: expected name=column")
        key, column = (part.strip() for part in item.split("="))
        if not key or not column:
            raise ValueError(
                f"malformed column mapping item {item.strip()!r}: empty name on one side of '='"
            )
        if key in mapping:
            raise ValueError(f"{key!r} is given twice in the column mapping {text!r}")
        if key.startswith(SENSORS_KEY + "."):  # observations.camera=cam_px: a sensor of several
            sensors = mapping.setdefault(SENSORS_KEY, {})
            if not isinstance(sensors, dict):
                raise ValueError(f"{SENSORS_KEY!r} is given both as a column and as sensors in {text!r}")
            name = key[len(SENSORS_KEY) + 1 :].strip()
            if not name or name in sensors:
                raise ValueError(f"malformed column mapping item {item.strip()!r}: name each sensor once"
                                 f" after '{SENSORS_KEY}.'")
            sensors[name] = column
            continue
        mapping[key] = column
    return mapping


def _check_mapping(columns, path) -> dict[str, str]:
    """Validate a ``columns=`` mapping; returns it with the file names trimmed.

    File names are matched ignoring case, so two that differ only in case are one column.
    """
    if not isinstance(columns, Mapping):
        raise TypeError(
            f"columns must be a mapping of names to file columns, got {type(columns).__name__}"
        )
    unknown = [key for key in columns if key not in RESERVED]
    if unknown:
        raise LogFormatError(
            f"columns= has unknown key(s) {unknown}; the keys are {list(COLUMNS)} (and {SENSORS_KEY!r} for several"
            " sensors)", None, path
        )
    columns = dict(columns)
    if SENSORS_KEY in columns:  # several sensors: {"observations": {"camera": "cam_px", "ir": "ir_mv"}}
        named = columns.pop(SENSORS_KEY)
        if not isinstance(named, Mapping) or not named:
            raise TypeError(
                f"columns[{SENSORS_KEY!r}] must be a non-empty mapping of sensor names to file columns, got {named!r}"
            )
        if "observation" in columns:
            raise LogFormatError(
                f"columns= names one sensor ('observation') and several ({SENSORS_KEY!r}): give one of them",
                None, path,
            )
        _check_sensor_names(list(named), lambda message: LogFormatError(f"columns[{SENSORS_KEY!r}]: {message}",
                                                                        None, path))
        columns.update(named)
        columns["observation"] = None  # stands for the sensors in the check of what is named
    mapping: dict[str, str] = {}
    for key, column in columns.items():
        if key == "observation" and column is None:
            continue
        if not isinstance(column, str):
            raise TypeError(f"columns[{key!r}] must be a file column name (str), got {column!r}")
        if not column.strip():
            raise LogFormatError(f"columns= maps {key!r} to an empty column name", None, path)
        mapping[key] = column.strip()
    seen: dict[str, tuple[str, str]] = {}  # file name ignoring case -> (key, file name)
    for key, column in mapping.items():
        if _fold(column) in seen:
            other_key, other_column = seen[_fold(column)]
            case = ""
            if other_column != column:
                case = f" (as {other_column!r} and {column!r}: names are matched ignoring case)"
            raise LogFormatError(
                f"columns= maps both {other_key!r} and {key!r} to the file column {other_column!r}{case}",
                None,
                path,
            )
        seen[_fold(column)] = (key, column)
    missing = [name for name in REQUIRED if name not in mapping and name not in columns]
    if missing:
        raise LogFormatError(
            f"columns= does not name {missing}; it must map each of {list(REQUIRED)}"
            f" (or name the sensors under {SENSORS_KEY!r} instead of 'observation')", None, path
        )
    return mapping


def _decode(data: bytes, path) -> str:
    """The file's bytes as text: UTF-8, after a byte-order mark if there is one."""
    skip = 0
    if data.startswith(codecs.BOM_UTF8):
        skip = len(codecs.BOM_UTF8)
    elif data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        raise LogFormatError(
            "the file is UTF-16 text (it starts with a UTF-16 byte-order mark); save it as UTF-8", 1, path
        )
    try:
        return data[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        offset = skip + exc.start
        before = data[skip:offset].decode("utf-8")  # valid up to the bad byte
        breaks = list(_LINE_BREAK.finditer(before))
        in_line = offset - (skip + len(before[: breaks[-1].end()].encode("utf-8")) if breaks else skip)
        raise LogFormatError(
            f"byte {data[offset]:#04x} at byte offset {offset} of the file (byte {in_line + 1} of the line)"
            " is not UTF-8: a log is UTF-8 (or ASCII) text; the file is damaged or in another encoding",
            len(breaks) + 1,
            path,
        ) from None


def _records(text: str, path):
    """``(line, row)`` for each CSV record of ``text``: the line where it starts and its cells."""
    reader = csv.reader(io.StringIO(text, newline=""), strict=True, skipinitialspace=True)
    line = 1
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            end = reader.line_num
            runs = ""
            if end > line:
                runs = f" (the row runs from line {line} to line {end}: is a quote left open?)"
            if "field larger than field limit" in str(exc):
                message = (
                    f"a cell longer than {csv.field_size_limit()} characters (the csv module's limit):"
                    f" the file is damaged{runs}"
                )
            elif "unexpected end of data" in str(exc):
                message = (
                    "unclosed quote: a quoted cell in the row that starts on this line is not closed"
                    " by the end of the file"
                )
            elif "expected after" in str(exc):
                message = (
                    "malformed quoting: nothing may follow a quoted cell's closing quote but ','"
                    " or the line end"
                )
                line = end
            else:
                message = f"cannot be read as CSV: {exc}{runs}"
            raise LogFormatError(message, line, path) from None
        yield line, row
        line = reader.line_num + 1


def _blank(row) -> bool:
    return not any(cell.strip(_TRIM) for cell in row)


def _same_names(header: list[str], indices: list[int]) -> str:
    """The names at ``indices`` for a message, saying so if they differ only in case."""
    names = sorted({header[i] for i in indices})
    return f"{names}" + (" (names are matched ignoring case)" if len(names) > 1 else "")


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "a special file"


def read_regular_file(path, max_bytes: int, error=None) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``; a FIFO, a device or a folder is refused unread.

    ``error(message)`` makes the exception raised (default :class:`LogFormatError` naming ``path``).
    """
    if error is None:
        def error(message):
            return LogFormatError(message, None, path)
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, (int, np.integer)) or max_bytes < 0:
        raise TypeError(f"max_bytes must be a non-negative integer, got {max_bytes!r}")
    # O_NONBLOCK: opening a FIFO with no writer does not wait; a regular file reads as usual
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{_kind(info.st_mode)}, not a regular file: only a regular file is read")
        if info.st_size > max_bytes:
            raise error(f"the file has {info.st_size} bytes, more than the {max_bytes} read (max_bytes=)")
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, min(1 << 24, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    finally:
        os.close(fd)
    if size > max_bytes:  # it grew while being read
        raise error(f"the file has more than the {max_bytes} bytes read (max_bytes=)")
    return b"".join(chunks)


def read_log(path, columns: Mapping[str, str] | None = None, max_bytes: int | None = None) -> Log:
    """Read a log from a CSV file (see the module docstring for the format).

    Parameters
    ----------
    path : str or path-like
    columns : mapping, optional
        The project's column names to the file's, e.g.
        ``{"t": "Time", "command": "Q1", "observation": "T1"}``; ``"state"``
        may be mapped too. With a mapping, the file's other columns are
        ignored (not even parsed). Without one, the header must name exactly
        ``t``, ``command``, ``observation`` and optionally ``state`` (and
        unnamed columns whose cells are all empty). With or without a
        mapping, header names (and the mapping's file names) are matched
        after trimming spaces and ignoring ASCII case.
    max_bytes : int, optional
        The largest file read; default ``MAX_BYTES`` (256 MiB).

    Returns
    -------
    Log

    Raises
    ------
    LogFormatError
        Naming the line and the problem, and for a cell the column (its
        ``column`` and ``column_name``): an empty file, bytes that are not
        UTF-8 (with their byte offset), an unclosed quote or other malformed
        quoting, a cell longer than the csv module's field-size limit, a
        missing or unknown column, a column named twice (also in another
        case), an unnamed column with a value, a row with the wrong number of
        cells, an empty time, a non-numeric (non-ASCII digits and ``_``
        included), non-finite or overflowing cell, time going backwards, no
        command at all, no observation at all. With ``columns``: a key that is
        not ``t``, ``command``, ``observation`` or ``state``, two keys mapped
        to the same file column, a mapping that leaves out ``t``, ``command``
        or ``observation``, or a mapped column absent from the header (the
        header's columns are listed) or matched by two header names that
        differ only in case. A path that is not a regular file (a FIFO, a
        device, a folder) or a file larger than ``max_bytes``. Nothing is
        returned for a bad file.
    TypeError
        If ``columns`` is not a mapping of names to strings.
    OSError
        If the file cannot be opened.

    Warns
    -----
    LogFormatWarning
        If the file's last line has no line ending and its last cell is read:
        the file may have been cut short, and that value with it.

    Notes
    -----
    A command and a reading in one row: the command is issued first, then
    the reading is taken, both at that row's time. A command in every row is
    allowed; a repeated value is the same command issued again.
    """
    path = Path(path)
    mapping = None if columns is None else _check_mapping(columns, path)
    text = _decode(read_regular_file(path, MAX_BYTES if max_bytes is None else max_bytes), path)
    records = _records(text, path)
    header = None
    for header_line, row in records:
        if not _blank(row):
            header = [cell.strip() for cell in row]
            break
    if header is None:
        raise LogFormatError("the file is empty", None, path)
    folded = [_fold(name) for name in header]
    unnamed: list[int] = []  # columns without a name: each cell must be empty
    sensors: list[str] = []  # several sensors: their names, in the header's order
    if mapping is None:
        unknown = [name for name, low in zip(header, folded) if name and low not in COLUMNS]
        if unknown and "observation" not in folded and {"t", "command"} <= set(folded) and all(
            is_sensor_name(name) for name in unknown
        ):  # t,command,camera,ir: the other columns are sensors
            _check_sensor_names(unknown, lambda message: LogFormatError(message, header_line, path))
            sensors = unknown
            unknown = []
        if unknown:
            raise LogFormatError(
                f"unknown column(s) {unknown}; a log has the columns {list(COLUMNS)} (name the file's own "
                "with columns=, or --columns t=...,command=...,observation=... on the command line)",
                header_line,
                path,
            )
        duplicated = [low for low in COLUMNS if folded.count(low) > 1]
        if duplicated:
            indices = [i for i, low in enumerate(folded) if low in duplicated]
            raise LogFormatError(f"duplicated column(s) {_same_names(header, indices)}", header_line, path)
        missing = [name for name in REQUIRED if name not in folded and not (name == "observation" and sensors)]
        if missing:
            raise LogFormatError(f"missing column(s) {missing} in the header", header_line, path)
        unnamed = [i for i, name in enumerate(header) if not name]
        used = [(header[i] if header[i] in sensors else low, i, "") for i, low in enumerate(folded) if low]
    else:
        sensors = [key for key in mapping if key not in COLUMNS]
        matches = {
            key: [i for i, low in enumerate(folded) if low == _fold(column)] for key, column in mapping.items()
        }
        absent = [mapping[key] for key, found in matches.items() if not found]
        if absent:
            raise LogFormatError(
                f"column(s) {absent} named in columns= not in the header;"
                f" the header has the columns {header}",
                header_line,
                path,
            )
        duplicated = [key for key, found in matches.items() if len(found) > 1]
        if duplicated:
            if all(len({header[i] for i in matches[key]}) == 1 for key in duplicated):
                names = [header[matches[key][0]] for key in duplicated]
                raise LogFormatError(f"duplicated column(s) {names}", header_line, path)
            key = next(key for key in duplicated if len({header[i] for i in matches[key]}) > 1)
            raise LogFormatError(
                f"columns= names the file column {mapping[key]!r}, which is ambiguous: the header has"
                f" {sorted({header[i] for i in matches[key]})}, names that differ only in case (names are"
                " matched ignoring case)",
                header_line,
                path,
            )
        used = [(key, found[0], f" in column {header[found[0]]!r}") for key, found in matches.items()]
    values: dict[str, list[float]] = {name: [] for name, _, _ in used}
    lines: list[int] = []
    last_line = None  # the last event's line and row
    for line, row in records:
        if _blank(row):
            last_line = None
            continue  # a blank line carries no event
        if len(row) != len(header):
            hint = ""
            if len(row) == len(header) - 1 and not header[-1]:
                hint = " (the header ends with a comma and this line does not)"
            elif len(row) == len(header) + 1 and not row[-1].strip(_TRIM):
                hint = " (this line ends with a comma and the header does not)"
            raise LogFormatError(
                f"expected {len(header)} cells ({','.join(header)}), got {len(row)}{hint}", line, path
            )
        for i in unnamed:
            if row[i].strip(_TRIM):
                raise LogFormatError(
                    f"cell {_show(row[i].strip(_TRIM))} in a column without a name in the header: name"
                    " the column (read_log(path, columns=...) ignores the columns it does not map)",
                    line,
                    path,
                    i + 1,
                    "",
                )
        for name, index, where in used:
            values[name].append(_parse_cell(row[index], name, line, path, where, index + 1, header[index]))
        lines.append(line)
        last_line = (line, row)
    if not lines:
        raise LogFormatError("the file has a header but no events", header_line, path)
    arrays = {name: np.array(v, dtype=float) for name, v in values.items()}
    if sensors:
        arrays["sensors"] = {name: arrays.pop(name) for name in sensors}
    validate_events(
        arrays["t"],
        arrays["command"],
        arrays["sensors"][sensors[0]] if sensors else arrays["observation"],
        arrays.get("state"),
        line_of=lambda i: lines[i],
        path=path,
        columns={name: (index + 1, header[index]) for name, index, _ in used},
        max_magnitude=MAX_MAGNITUDE,
        sensors=arrays.get("sensors"),
    )
    log = Log(**arrays)
    last_index = len(header) - 1
    if last_line is not None and not text.endswith(("\n", "\r")) and any(i == last_index for _, i, _ in used):
        line, row = last_line
        warnings.warn(
            LogFormatWarning(
                "the file's last line has no line ending: if the file was cut short, this line's last"
                f" value ({_show(row[-1].strip(_TRIM))} in column {len(header)}, {header[-1]!r}) may be"
                " incomplete",
                line,
                path,
            ),
            stacklevel=2,
        )
    return log
