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

Several runs
------------
A log made of several runs of one machine (restarted, or moved by hand, between them) may say so in
an optional ``segment`` column: a number per row, an empty cell continuing the previous row's run; a
run starts wherever the number changes (:attr:`Log.run_starts`, :mod:`asami_prob.log.runs`). It is
mapped like the other columns (``columns={..., "segment": "Run"}``, ``--columns ...,segment=Run``).
``fit`` restarts the state at each run's start; ``predict`` runs each run's free run from its own
first readings.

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

# errors.py: what is wrong with a log; events.py: the Log, its events, the checks every log passes;
# reading.py: the CSV reader and its column mappings. Every name is importable from here, as before.
from .errors import LogFormatError, LogFormatWarning
from .events import (
    COLUMNS,
    REQUIRED,
    RESERVED,
    SENSORS_KEY,
    Events,
    Log,
    SensorEvents,
    _fold,
    held_commands,
    is_sensor_name,
    validate_events,
)
from .reading import MAX_BYTES, MAX_MAGNITUDE, parse_column_mapping, read_log, read_regular_file

__all__ = ["Log", "Events", "SensorEvents", "LogFormatError", "LogFormatWarning", "read_log", "parse_column_mapping", "MAX_BYTES",
           "MAX_MAGNITUDE", "held_commands"]

