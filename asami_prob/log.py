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
held), no reading. Times are seconds and must not decrease.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

__all__ = ["Log", "Events", "LogFormatError", "read_log"]

COLUMNS = ("t", "command", "observation", "state")
REQUIRED = ("t", "command", "observation")


class LogFormatError(ValueError):
    """A log file or log arrays that cannot be read as a log.

    Attributes
    ----------
    line : int or None
        1-based line of the file where the problem is (the header is line 1).
    """

    def __init__(self, message: str, line: int | None = None, path=None):
        where = ""
        if path is not None:
            where = f"{path}"
        if line is not None:
            where = f"{where}:{line}" if where else f"line {line}"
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
    observation: np.ndarray
    state: np.ndarray | None = None

    def __post_init__(self):
        for name in ("t", "command", "observation") + (("state",) if self.state is not None else ()):
            object.__setattr__(self, name, _frozen(getattr(self, name), name))
        n = self.t.size
        for name in ("command", "observation", "state"):
            array = getattr(self, name)
            if array is not None and array.size != n:
                raise LogFormatError(f"{name} has {array.size} entries but t has {n}")
        validate_events(self.t, self.command, self.observation, self.state)

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def n_observations(self) -> int:
        return int(np.count_nonzero(~np.isnan(self.observation)))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def has_state(self) -> bool:
        return self.state is not None

    def events(self) -> Events:
        """Times, commands and observations: the only view estimators get."""
        return Events(self.t, self.command, self.observation)

    def to_csv(self, path) -> None:
        """Write the log as CSV; :func:`read_log` reads it back bit for bit."""
        columns = ["t", "command", "observation"] + (["state"] if self.has_state else [])
        arrays = [getattr(self, name) for name in columns]
        with open(path, "w", newline="") as handle:
            handle.write(",".join(columns) + "\n")
            for row in zip(*(a.tolist() for a in arrays)):
                handle.write(",".join("" if math.isnan(v) else repr(v) for v in row) + "\n")


def validate_events(t, command, observation, state=None, line_of=None, path=None) -> None:
    """Check event arrays; ``line_of(i)`` maps an event index to a file line for messages."""
    line_of = line_of or (lambda i: None)

    def error(message, i=None):
        return LogFormatError(message, None if i is None else line_of(i), path)

    n = t.size
    if n == 0:
        raise error("the log has no events")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        i = int(bad[0])
        raise error(f"time must be finite, got {t[i]!r} at event {i}", i)
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise error(f"time goes backwards: {t[i]!r} s after {t[i - 1]!r} s (event {i})", i)
    for name, array in (("command", command), ("observation", observation), ("state", state)):
        if array is None:
            continue
        inf = np.flatnonzero(np.isinf(array))
        if inf.size:
            i = int(inf[0])
            raise error(f"{name} is infinite at event {i}", i)
    if np.isnan(command).all():
        raise error("the log has no command at all")
    if np.isnan(observation).all():
        raise error("the log has no observation at all")


def _parse_cell(text: str, column: str, line: int, path) -> float:
    text = text.strip()
    if text == "":
        if column == "t":
            raise LogFormatError("the time cell is empty", line, path)
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise LogFormatError(f"non-numeric {column} cell {text!r}", line, path) from None
    if not math.isfinite(value):
        raise LogFormatError(
            f"{column} cell {text!r} is not a finite number (leave the cell empty for an absent value)",
            line,
            path,
        )
    return value


def read_log(path) -> Log:
    """Read a log from a CSV file (see the module docstring for the format).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    Log

    Raises
    ------
    LogFormatError
        Naming the line and the problem: an empty file, a missing or unknown
        column, a row with the wrong number of cells, an empty time, a
        non-numeric or non-finite cell, time going backwards, no command at
        all, no observation at all. Nothing is returned for a bad file.
    """
    path = Path(path)
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        header = None
        for row in reader:
            if any(cell.strip() for cell in row):
                header = [cell.strip() for cell in row]
                header_line = reader.line_num
                break
        if header is None:
            raise LogFormatError("the file is empty", None, path)
        unknown = [name for name in header if name not in COLUMNS]
        if unknown:
            raise LogFormatError(
                f"unknown column(s) {unknown}; a log has the columns {list(COLUMNS)}",
                header_line,
                path,
            )
        duplicated = sorted({name for name in header if header.count(name) > 1})
        if duplicated:
            raise LogFormatError(f"duplicated column(s) {duplicated}", header_line, path)
        missing = [name for name in REQUIRED if name not in header]
        if missing:
            raise LogFormatError(f"missing column(s) {missing} in the header", header_line, path)
        values: dict[str, list[float]] = {name: [] for name in header}
        lines: list[int] = []
        for row in reader:
            line = reader.line_num
            if not any(cell.strip() for cell in row):
                continue  # a blank line carries no event
            if len(row) != len(header):
                raise LogFormatError(
                    f"expected {len(header)} cells ({','.join(header)}), got {len(row)}", line, path
                )
            for name, cell in zip(header, row):
                values[name].append(_parse_cell(cell, name, line, path))
            lines.append(line)
    if not lines:
        raise LogFormatError("the file has a header but no events", header_line, path)
    arrays = {name: np.array(v, dtype=float) for name, v in values.items()}
    validate_events(
        arrays["t"],
        arrays["command"],
        arrays["observation"],
        arrays.get("state"),
        line_of=lambda i: lines[i],
        path=path,
    )
    return Log(**arrays)
