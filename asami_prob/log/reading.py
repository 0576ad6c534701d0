"""Reading a log from a CSV file: :func:`read_log`, and the column mappings of files written by other software.

The format, what is refused and why, is described in :mod:`asami_prob.log`.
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
from pathlib import Path

import numpy as np

from .errors import LogFormatError, LogFormatWarning
from .events import COLUMNS, REQUIRED, RESERVED, SENSORS_KEY, Log, _check_sensor_names, _fold, is_sensor_name, validate_events

__all__ = ["read_log", "parse_column_mapping", "read_regular_file", "MAX_BYTES", "MAX_MAGNITUDE"]

#: The largest file :func:`read_log` reads by default (bytes): 256 MiB, about ten million events.
MAX_BYTES = 256 * 1024 * 1024

#: The largest magnitude of a time, command, reading or state: the estimators square and sum these,
#: so they must stay far inside a float's range (about 1.8e308).
MAX_MAGNITUDE = 1e100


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
        and ``"segment"`` (the run of each row, :mod:`asami_prob.log`) may be mapped too. With a mapping, the file's other columns are
        ignored (not even parsed). Without one, the header must name exactly
        ``t``, ``command``, ``observation`` and optionally ``state`` and ``segment`` (and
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
