"""Fuzzing :func:`asami_prob.read_log`: a mangled file is read right or refused with ``LogFormatError``.

A seeded mutator (numpy ``Generator``, fixed seeds) makes mangled copies of one valid log: bit
flips, inserted bytes (non-UTF-8 bytes, NUL, quotes, byte-order marks, non-ASCII digits, ...),
deletions, truncations, duplicated and swapped lines, huge fields, other line endings. For each,
``read_log`` must either return a ``Log`` that validates or raise ``LogFormatError`` (with the
file's path and, where the problem is in a line, that line) -- nothing else. A second family of
changes keeps the file valid (other line endings, a byte-order mark, header case, a trailing comma,
blank lines, spaces, quoted cells): those must read the very same values. With ``hypothesis``:
``Log.to_csv`` -> ``read_log`` is bit-exact for random valid logs, and random bytes are read or
refused the same way as the mutants.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest

from asami_prob import Log, LogFormatError, read_log
from asami_prob.log import MAX_MAGNITUDE, LogFormatWarning, _fold

# --- the valid log every mutant starts from ------------------------------------------------


def _base_log() -> Log:
    rng = np.random.default_rng(20240611)
    n = 40
    t = np.round(np.cumsum(rng.uniform(0.0, 0.2, n)), 3)
    t[5] = t[4]  # two events at one time is valid
    command = np.full(n, np.nan)
    command[[0, 7, 15, 22, 31]] = [150.0, -120.0, 1e-05, 0.0, -3.25e3]
    observation = np.round(rng.normal(30.0, 2.0, n), 2)
    observation[[3, 10, 11, 30]] = np.nan
    state = rng.normal(30.0, 2.0, n)
    state[-1] = np.nan
    return Log(t, command, observation, state)


BASE_LOG = _base_log()
NAMES = ("t", "command", "observation", "state")


def _base_bytes(tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("base") / "base.csv"
    BASE_LOG.to_csv(path)
    return path.read_bytes()


# --- mutations that may break the file -----------------------------------------------------

BOM = b"\xef\xbb\xbf"
INSERTS = [
    b"\x00",
    b"\xff",
    b"\xfe",
    b"\x80",
    b"\xc3",  # a lone UTF-8 lead byte
    b"\xe2\x82",  # a cut three-byte sequence
    b"\xc3\xa9",  # valid UTF-8 (e acute)
    "\u0663".encode(),  # ARABIC-INDIC DIGIT THREE
    "\uff15".encode(),  # FULLWIDTH DIGIT FIVE
    "\u00a0".encode(),  # no-break space
    "\u2212".encode(),  # minus sign
    BOM,
    b'"',
    b",",
    b"\n",
    b"\r",
    b"\r\n",
    b"_",
    b" ",
    b"\t",
    b"e",
    b"-",
    b".",
    b"0",
    b"9",
    b"nan",
    b"inf",
    b"\x0c",
    b"\x1c",
]
HUGE = [b"9" * 140_000, b"x" * 200_000, b'"' + b"1" * 150_000 + b'"', b"1" * 60_000, b"0." + b"0" * 50_000 + b"1"]


def _pos(rng, data: bytes) -> int:
    return int(rng.integers(0, len(data) + 1))


def _lines(data: bytes) -> list[bytes]:
    return data.splitlines(keepends=True)


def flip(rng, data):
    if not data:
        return data
    i = int(rng.integers(0, len(data)))
    return data[:i] + bytes([data[i] ^ (1 << int(rng.integers(0, 8)))]) + data[i + 1 :]


def insert(rng, data):
    i = _pos(rng, data)
    if rng.random() < 0.3:
        token = bytes(rng.integers(0, 256, int(rng.integers(1, 4))).astype(np.uint8))
    else:
        token = INSERTS[int(rng.integers(0, len(INSERTS)))]
    return data[:i] + token + data[i:]


def delete(rng, data):
    i = _pos(rng, data)
    return data[:i] + data[i + int(rng.integers(1, 5)) :]


def truncate(rng, data):
    return data[: _pos(rng, data)]


def duplicate_line(rng, data):
    lines = _lines(data)
    if not lines:
        return data
    i = int(rng.integers(0, len(lines)))
    return b"".join(lines[: i + 1] + [lines[i]] + lines[i + 1 :])


def swap_lines(rng, data):
    lines = _lines(data)
    if len(lines) < 2:
        return data
    i, j = (int(k) for k in rng.choice(len(lines), 2, replace=False))
    lines[i], lines[j] = lines[j], lines[i]
    return b"".join(lines)


def huge_field(rng, data):
    i = _pos(rng, data)
    return data[:i] + HUGE[int(rng.integers(0, len(HUGE)))] + data[i:]


def quote(rng, data):
    i = _pos(rng, data)
    return data[:i] + b'"' + data[i:]


def bom_inside(rng, data):
    i = int(rng.integers(1, len(data) + 1)) if data else 0
    return data[:i] + BOM + data[i:]


def line_endings(rng, data):
    return data.replace(b"\n", [b"\r\n", b"\r"][int(rng.integers(0, 2))])


MUTATIONS = [
    flip, insert, delete, truncate, duplicate_line, swap_lines, huge_field, quote, bom_inside, line_endings
]


def mutate(rng, data: bytes) -> tuple[bytes, list[str]]:
    """One to three random mutations of ``data``; returns the mangled bytes and their names."""
    names = []
    for _ in range(int(rng.integers(1, 4))):
        mutation = MUTATIONS[int(rng.integers(0, len(MUTATIONS)))]
        data = mutation(rng, data)
        names.append(mutation.__name__)
    return data, names


# --- changes that keep the file valid ------------------------------------------------------


def valid_variant(rng, data: bytes) -> tuple[bytes, list[str]]:
    """The same log written another valid way; returns the bytes and the changes made."""
    rows = [line.split(",") for line in data.decode().splitlines()]
    changes = []
    if rng.random() < 0.5:
        changes.append("header case")
        rows[0] = ["".join(c.upper() if rng.random() < 0.5 else c for c in name) for name in rows[0]]
    if rng.random() < 0.4:
        changes.append("quoted cells")
        rows = [[f'"{cell}"' if rng.random() < 0.5 else cell for cell in row] for row in rows]
    if rng.random() < 0.4:
        changes.append("spaces")

        def pad(cell):
            before = " " * int(rng.integers(0, 3))
            if cell.startswith('"'):
                return before + cell  # nothing may follow a closing quote
            return before + cell + ["", " ", "\t", " \t"][int(rng.integers(0, 4))]

        rows = [[pad(cell) for cell in row] for row in rows]
    if rng.random() < 0.3:
        changes.append("trailing comma")
        rows = [row + [""] for row in rows]
    ending = ["\n", "\r\n", "\r"][int(rng.integers(0, 3))]
    changes.append(f"ending {ending!r}")
    lines = [",".join(row) for row in rows]
    if rng.random() < 0.3:
        changes.append("blank lines")
        for _ in range(3):
            lines.insert(int(rng.integers(0, len(lines) + 1)), ["", " ", ",,,"][int(rng.integers(0, 3))])
    text = ending.join(lines) + ending
    out = text.encode()
    if rng.random() < 0.3:
        changes.append("BOM")
        out = BOM + out
    if rng.random() < 0.2:
        changes.append("no final line ending")
        out = out[: -len(ending)]
    return out, changes


# --- checks --------------------------------------------------------------------------------


def check_valid_log(log: Log) -> None:
    """What any log read must satisfy."""
    assert isinstance(log, Log)
    n = len(log)
    assert n >= 1
    for name in NAMES:
        array = getattr(log, name)
        if array is None:
            continue
        assert array.dtype == np.float64 and array.shape == (n,), name
        assert not np.isinf(array).any(), name
    assert np.isfinite(log.t).all()
    assert (np.diff(log.t) >= 0).all()
    assert not np.isnan(log.command).all()
    assert not np.isnan(log.observation).all()
    Log(log.t, log.command, log.observation, log.state)  # validates again


LINELESS = re.compile(r"the file is empty|no command at all|no observation at all")


IDENTITY = {name: name for name in NAMES}


def read_or_refuse(path, data: bytes, columns=None):
    """Read ``path`` (holding ``data``); returns ``(log or error, warnings)``, failing on anything else."""
    path.write_bytes(data)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = read_log(path, columns=columns)
        except LogFormatError as exc:
            result = exc
    log_warnings = [w for w in caught if issubclass(w.category, LogFormatWarning)]
    others = [w for w in caught if not issubclass(w.category, LogFormatWarning)]
    assert not others, [str(w.message) for w in others]
    if isinstance(result, LogFormatError):
        assert result.path == path
        assert str(path) in str(result)
        assert result.line is not None or LINELESS.search(str(result)), str(result)
        assert "np.float64" not in str(result)
        assert not log_warnings  # no warning on top of an error
        return result, log_warnings
    check_valid_log(result)
    tail = re.split(rb"\r\n|\r|\n", data)[-1]
    if data.endswith((b"\n", b"\r")):
        assert not log_warnings
    elif tail.strip(b" \t,") and not tail.rstrip(b" \t").endswith(b","):
        # The last cell is not empty, so it is in a column that is read (an unnamed column's cells
        # are all empty): it may have been cut.
        assert len(log_warnings) == 1, "no warning for a last line without a line ending"
        assert "may be incomplete" in str(log_warnings[0].message)
    return result, log_warnings


def _describe(seed, names, exc):
    return f"seed {seed} ({'+'.join(names)}): {type(exc).__name__}: {str(exc)[:200]}"


# --- the fuzz tests ------------------------------------------------------------------------

BLOCKS = 10
PER_BLOCK = 100  # 1000 mangled files in all


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return _base_bytes(tmp_path_factory)


@pytest.mark.parametrize("block", range(BLOCKS))
def test_mangled_logs_are_read_or_refused_with_log_format_error(tmp_path, base, block):
    failures = []
    outcomes = {"read": 0, "refused": 0}
    for k in range(PER_BLOCK):
        seed = 1000 * block + k
        data, names = mutate(np.random.default_rng(seed), base)
        try:
            result, _ = read_or_refuse(tmp_path / f"m{k}.csv", data)
            read_or_refuse(tmp_path / f"m{k}.csv", data, columns=IDENTITY)  # the mapping's path
        except Exception as exc:  # noqa: BLE001 -- collected and reported below
            failures.append(_describe(seed, names, exc))
            continue
        outcomes["refused" if isinstance(result, LogFormatError) else "read"] += 1
    assert not failures, f"{len(failures)} of {PER_BLOCK} mangled files:\n" + "\n".join(failures[:20])
    assert outcomes["refused"] > 0  # the mutator does break files


@pytest.mark.parametrize("block", range(2))
def test_valid_rewrites_of_a_log_read_the_same_values(tmp_path, base, block):
    failures = []
    for k in range(100):
        seed = 50_000 + 1000 * block + k
        data, changes = valid_variant(np.random.default_rng(seed), base)
        try:
            result, caught = read_or_refuse(tmp_path / f"v{k}.csv", data)
            assert not isinstance(result, LogFormatError), str(result)
            for name in NAMES:
                assert getattr(result, name).tobytes() == getattr(BASE_LOG, name).tobytes(), name
            # With a trailing comma the last cell is in an unnamed, ignored column: a cut there
            # cannot change a value read, so there is nothing to warn about.
            assert len(caught) == ("no final line ending" in changes and "trailing comma" not in changes)
        except Exception as exc:  # noqa: BLE001
            failures.append(_describe(seed, changes, exc))
    assert not failures, f"{len(failures)} of 100 valid rewrites:\n" + "\n".join(failures[:20])


def test_every_truncation_is_read_whole_warned_about_or_refused(tmp_path, base):
    # Cut the file at every byte of its last three lines: a cut just after a line ending is a
    # shorter valid log; a cut inside a line is warned about (the value may be cut) or refused.
    start = len(b"".join(_lines(base)[:-3]))
    for i in range(start, len(base) + 1):
        data = base[:i]
        result, caught = read_or_refuse(tmp_path / "cut.csv", data)
        if isinstance(result, Log):
            n_lines = len(_lines(data)) - 1  # data lines
            assert len(result) == n_lines
            np.testing.assert_array_equal(result.t, BASE_LOG.t[:n_lines])
            assert bool(caught) == (not data.endswith(b"\n"))


# --- hypothesis: round trip and random bytes -----------------------------------------------

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

# every finite value a log may hold (beyond MAX_MAGNITUDE a value is refused: test_log.py)
finite = st.floats(min_value=-MAX_MAGNITUDE, max_value=MAX_MAGNITUDE, allow_nan=False)
maybe = st.one_of(st.just(math.nan), finite)
column_name = st.text(
    st.characters(codec="utf-8", exclude_characters=",\r\n\ufeff", exclude_categories=("Cs",)),
    min_size=1,
    max_size=8,
).filter(lambda s: s.strip() and not s.strip().startswith('"'))


@st.composite
def logs(draw):
    n = draw(st.integers(1, 25))
    t = sorted(draw(st.lists(finite, min_size=n, max_size=n)))
    command = draw(st.lists(maybe, min_size=n, max_size=n))
    observation = draw(st.lists(maybe, min_size=n, max_size=n))
    command[draw(st.integers(0, n - 1))] = draw(finite)
    observation[draw(st.integers(0, n - 1))] = draw(finite)
    state = draw(st.one_of(st.none(), st.lists(maybe, min_size=n, max_size=n)))
    return Log(t, command, observation, state)


@settings(max_examples=100, deadline=None)
@given(log=logs(), names=st.one_of(st.none(), st.lists(column_name, min_size=4, max_size=4)))
def test_to_csv_then_read_log_is_bit_exact(tmp_path_factory, log, names):
    path = tmp_path_factory.mktemp("rt") / "log.csv"
    columns = None
    if names is not None:
        columns = dict(zip(NAMES[: 3 + log.has_state], names))
        # Names that differ only in ASCII case or surrounding spaces are one column to the reader.
        assume(len({_fold(name.strip()) for name in columns.values()}) == len(columns))
    log.to_csv(path, columns=columns)
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogFormatWarning)  # to_csv ends the file with a line ending
        back = read_log(path, columns=columns)
    assert back.has_state is log.has_state
    for name in NAMES[: 3 + log.has_state]:
        assert getattr(back, name).tobytes() == getattr(log, name).tobytes(), name


@settings(max_examples=200, deadline=None)
@given(data=st.one_of(st.binary(max_size=200), st.binary(max_size=40).map(b"t,command,observation\n".__add__)))
def test_random_bytes_are_read_or_refused_with_log_format_error(tmp_path_factory, data):
    read_or_refuse(tmp_path_factory.mktemp("rb") / "log.csv", data)
