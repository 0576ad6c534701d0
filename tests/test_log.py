import csv
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from asami_prob import Log, LogFormatError, read_log
from asami_prob.estimators.base import replay
from asami_prob.log import LogFormatWarning, parse_column_mapping
from asami_prob.sims import Aibo

HEATER_LOG = Path(__file__).parent / "data" / "heater_log.csv"
HEATER_COLUMNS = {"t": "Time", "command": "Q1", "observation": "T1"}


def write(tmp_path, text, name="log.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("with_state", [True, False])
def test_round_trip_is_bit_exact(tmp_path, with_state):
    log = Aibo().simulate(20.0, seed=3)
    if not with_state:
        log = Log(log.t, log.command, log.observation)
    path = tmp_path / "log.csv"
    log.to_csv(path)
    back = read_log(path)
    for name in ("t", "command", "observation") + (("state",) if with_state else ()):
        a, b = getattr(log, name), getattr(back, name)
        assert a.tobytes() == b.tobytes(), name
    assert back.has_state is with_state


def test_reads_documented_example_in_any_column_order(tmp_path):
    path = write(tmp_path, "observation,t,command\n31,0.0,150.0\n31,0.05,\n,3.0,-120.0\n\n")
    log = read_log(path)
    np.testing.assert_array_equal(log.t, [0.0, 0.05, 3.0])
    np.testing.assert_array_equal(log.command, [150.0, np.nan, -120.0])
    np.testing.assert_array_equal(log.observation, [31.0, 31.0, np.nan])
    assert not log.has_state


@pytest.mark.parametrize(
    "text, line, message",
    [
        ("", None, "empty"),
        ("\n\n", None, "empty"),
        ("t,command,observation\n", 1, "no events"),
        ("t,command\n0,1\n", 1, "missing column"),
        ("t,command,observation,speed\n0,1,2,3\n", 1, "unknown column"),
        ("t,command,observation,t\n0,1,2,3\n", 1, "duplicated"),
        ("t,command,observation\n0,1,2\n0.1,abc,3\n", 3, "non-numeric command cell 'abc'"),
        ("t,command,observation\n0,1,2\n0.1,,nan\n", 3, "not a finite number"),
        ("t,command,observation\n0,1,2\n0.1,,inf\n", 3, "not a finite number"),
        ("t,command,observation\n0,1,2\n,,3\n", 3, "time cell is empty"),
        ("t,command,observation\n0,1,2\n0.1,2\n", 3, "expected 3 cells"),
        ("t,command,observation\n0,1,2\n0.2,,3\n0.1,,4\n", 4, "time goes backwards"),
        ("t,command,observation\n0,,2\n0.1,,3\n", None, "no command at all"),
        ("t,command,observation\n0,1,\n0.1,2,\n", None, "no observation at all"),
    ],
)
def test_bad_files_name_the_line_and_the_problem(tmp_path, text, line, message):
    path = write(tmp_path, text)
    with pytest.raises(LogFormatError, match=message) as info:
        read_log(path)
    assert info.value.line == line
    assert str(path) in str(info.value)
    if line is not None:
        assert f":{line}:" in str(info.value)


def test_backwards_time_reports_the_file_line_past_blank_lines(tmp_path):
    path = write(tmp_path, "t,command,observation\n\n0,1,2\n\n0.2,,3\n0.1,,4\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    assert info.value.line == 6


def test_log_validation():
    with pytest.raises(LogFormatError, match="entries"):
        Log([0.0, 1.0], [1.0], [2.0, 3.0])
    with pytest.raises(LogFormatError, match="backwards"):
        Log([1.0, 0.0], [1.0, np.nan], [2.0, 3.0])
    with pytest.raises(LogFormatError, match="finite"):
        Log([0.0, np.nan], [1.0, np.nan], [2.0, 3.0])
    with pytest.raises(LogFormatError, match="infinite"):
        Log([0.0, 1.0], [1.0, np.inf], [2.0, 3.0])
    with pytest.raises(LogFormatError, match="no events"):
        Log([], [], [])
    with pytest.raises(LogFormatError, match="no command"):
        Log([0.0], [np.nan], [1.0])


def test_log_arrays_are_read_only_and_events_carry_no_state():
    log = Aibo().simulate(2.0, seed=1)
    with pytest.raises(ValueError):
        log.t[0] = 5.0
    events = log.events()
    assert events._fields == ("t", "command", "observation")
    assert not hasattr(events, "state")
    assert math.isclose(log.duration, log.t[-1] - log.t[0])


# --- columns=: reading logs written by other software -------------------------------------


def test_no_mapping_is_the_default_and_an_identity_mapping_reads_the_same(tmp_path):
    log = Aibo().simulate(5.0, seed=2)
    path = tmp_path / "log.csv"
    log.to_csv(path)
    default, explicit_none = read_log(path), read_log(path, columns=None)
    identity = read_log(path, columns={name: name for name in ("t", "command", "observation", "state")})
    for name in ("t", "command", "observation", "state"):
        expected = getattr(default, name).tobytes()
        assert getattr(explicit_none, name).tobytes() == expected, name
        assert getattr(identity, name).tobytes() == expected, name


def test_mapping_reads_renamed_columns_and_ignores_the_others(tmp_path):
    path = write(
        tmp_path,
        "note,Time,Heater,Temp,Truth\n"
        "start,0.0,150.0,31,30.5\nanything goes,0.05,,31,\n,3.0,-120.0,,29\n",
    )
    log = read_log(path, columns={"t": "Time", "command": "Heater", "observation": "Temp"})
    np.testing.assert_array_equal(log.t, [0.0, 0.05, 3.0])
    np.testing.assert_array_equal(log.command, [150.0, np.nan, -120.0])
    np.testing.assert_array_equal(log.observation, [31.0, 31.0, np.nan])
    assert not log.has_state  # "Truth" is not mapped, so it is ignored
    with_state = read_log(
        path, columns={"t": "Time", "command": "Heater", "observation": "Temp", "state": "Truth"}
    )
    np.testing.assert_array_equal(with_state.state, [30.5, np.nan, 29.0])


def test_mapped_log_writes_back_in_the_project_names(tmp_path):
    log = read_log(HEATER_LOG, columns=HEATER_COLUMNS)
    out = tmp_path / "out.csv"
    log.to_csv(out)
    assert out.read_text().splitlines()[0] == "t,command,observation"
    back = read_log(out)
    for name in ("t", "command", "observation"):
        assert getattr(back, name).tobytes() == getattr(log, name).tobytes(), name


def test_header_names_are_trimmed_without_a_mapping(tmp_path):
    path = write(tmp_path, " t , command ,observation  \n0,1, 2\n0.5,,3\n")
    log = read_log(path)
    np.testing.assert_array_equal(log.t, [0.0, 0.5])
    np.testing.assert_array_equal(log.command, [1.0, np.nan])
    np.testing.assert_array_equal(log.observation, [2.0, 3.0])


def test_header_names_and_mapping_names_are_trimmed_with_a_mapping(tmp_path):
    path = write(tmp_path, " Time , Q1 ,Q2,  T1\n0,1,0,2\n0.5,,0,3\n")
    for columns in (HEATER_COLUMNS, {"t": " Time", "command": "Q1 ", "observation": " T1 "}):
        log = read_log(path, columns=columns)
        np.testing.assert_array_equal(log.t, [0.0, 0.5])
        np.testing.assert_array_equal(log.command, [1.0, np.nan])
        np.testing.assert_array_equal(log.observation, [2.0, 3.0])


def test_unmapped_columns_are_not_parsed_and_may_be_duplicated_or_unnamed(tmp_path):
    # Two unnamed trailing columns (a trailing comma) and a repeated unused name: all ignored.
    path = write(tmp_path, "Time,Q1,T1,x,x,,\n0,1,2,a,b,,\n1,,3,c,d,,\n")
    log = read_log(path, columns=HEATER_COLUMNS)
    np.testing.assert_array_equal(log.observation, [2.0, 3.0])


def test_a_mapping_still_requires_every_row_to_have_the_header_cell_count(tmp_path):
    path = write(tmp_path, "Time,Q1,T1,extra\n0,1,2,x\n1,,3\n")
    with pytest.raises(LogFormatError, match=r"expected 4 cells \(Time,Q1,T1,extra\), got 3") as info:
        read_log(path, columns=HEATER_COLUMNS)
    assert info.value.line == 3


@pytest.mark.parametrize(
    "columns, message",
    [
        (
            {"time": "Time", "command": "Q1", "observation": "T1"},
            r"columns= has unknown key\(s\) \['time'\];"
            r" the keys are \['t', 'command', 'observation', 'state', 'segment'\]",
        ),
        (
            {"t": "Time", "command": "Q1", "observation": "Q1"},
            "columns= maps both 'command' and 'observation' to the file column 'Q1'",
        ),
        (
            {"t": "Time", "command": "Q1", "observation": " Q1 "},  # the same column once trimmed
            "columns= maps both 'command' and 'observation' to the file column 'Q1'",
        ),
        (
            {"t": "Time", "command": "Q1"},
            r"columns= does not name \['observation'\];"
            r" it must map each of \['t', 'command', 'observation'\]",
        ),
        ({}, r"columns= does not name \['t', 'command', 'observation'\]"),
        (
            {"t": "Time", "command": " ", "observation": "T1"},
            "columns= maps 'command' to an empty column name",
        ),
    ],
)
def test_bad_mappings_are_refused(tmp_path, columns, message):
    path = write(tmp_path, "Time,Q1,T1\n0,1,2\n")
    with pytest.raises(LogFormatError, match=message) as info:
        read_log(path, columns=columns)
    assert info.value.line is None  # a problem of the mapping, not of a line of the file


def test_bad_mapping_is_reported_before_the_file_is_opened(tmp_path):
    with pytest.raises(LogFormatError, match="unknown key"):
        read_log(tmp_path / "does_not_exist.csv", columns={"x": "Time"})


@pytest.mark.parametrize(
    "columns", [["t", "command"], "t=Time", {"t": 0, "command": "Q1", "observation": "T1"}]
)
def test_a_mapping_of_the_wrong_type_is_a_type_error(tmp_path, columns):
    path = write(tmp_path, "Time,Q1,T1\n0,1,2\n")
    with pytest.raises(TypeError):
        read_log(path, columns=columns)


def test_mapped_column_absent_from_the_header_names_it_and_lists_the_header(tmp_path):
    path = write(tmp_path, "\nTime,Q1,Q2,T1,T2\n0,1,0,2,2\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path, columns={"t": "Time", "command": "Q3", "observation": "T1"})
    assert info.value.line == 2
    assert str(info.value) == (
        f"{path}:2: column(s) ['Q3'] named in columns= not in the header;"
        " the header has the columns ['Time', 'Q1', 'Q2', 'T1', 'T2']"
    )


def test_a_used_column_named_twice_in_the_header_is_refused(tmp_path):
    path = write(tmp_path, "Time,Q1,T1, Q1\n0,1,2,3\n")
    with pytest.raises(LogFormatError, match=r"duplicated column\(s\) \['Q1'\]") as info:
        read_log(path, columns=HEATER_COLUMNS)
    assert info.value.line == 1


def test_unknown_column_is_still_an_error_without_a_mapping():
    with pytest.raises(LogFormatError, match=r"unknown column\(s\) \['Time', 'Q1', 'Q2', 'T1', 'T2'\]"):
        read_log(HEATER_LOG)


@pytest.mark.parametrize(
    "text, line, message",
    [
        ("Time,Q1,T1\n0,1,2\n1,abc,3\n", 3, "non-numeric command cell 'abc' in column 'Q1'"),
        ("Time,Q1,T1\n0,1,2\n,,3\n", 3, "the time cell in column 'Time' is empty"),
        (
            "Time,Q1,T1\n0,1,2\n1,,inf\n",
            3,
            "observation cell 'inf' in column 'T1' is not a finite number",
        ),
        ("Time,Q1,T1\n0,1,2\n2,,3\n1,,4\n", 4, "time goes backwards"),
        ("Time,Q1,T1\n0,,2\n1,,3\n", None, "no command at all"),
    ],
)
def test_bad_cells_under_a_mapping_name_the_line_and_the_file_column(tmp_path, text, line, message):
    path = write(tmp_path, text)
    with pytest.raises(LogFormatError, match=message) as info:
        read_log(path, columns=HEATER_COLUMNS)
    assert info.value.line == line


# --- heater-board logs: a command and a reading in every row ----------------------------


def test_reads_a_heater_board_log():
    with open(HEATER_LOG, newline="") as handle:
        rows = list(csv.DictReader(handle))
    log = read_log(HEATER_LOG, columns=HEATER_COLUMNS)
    assert len(log) == len(rows) == 20
    assert not log.has_state
    np.testing.assert_array_equal(log.t, np.arange(20.0))  # 1 s apart
    np.testing.assert_array_equal(log.command, [float(r["Q1"]) for r in rows])
    np.testing.assert_array_equal(log.observation, [float(r["T1"]) for r in rows])
    assert not np.isnan(log.command).any() and log.n_observations == 20
    assert len(set(log.command.tolist())) > 1  # the heater setting changes every few rows
    assert ((0 <= log.command) & (log.command <= 100)).all()
    assert ((20 <= log.observation) & (log.observation <= 31)).all()


def test_same_row_command_is_issued_before_the_reading_is_taken():
    calls = []

    class Recorder:
        def on_command(self, t, command):
            calls.append(("command", t, command))

        def on_observation(self, t, observation):
            calls.append(("observation", t, observation))

    log = read_log(HEATER_LOG, columns=HEATER_COLUMNS)
    replay(Recorder(), log.events())
    assert len(calls) == 2 * len(log)
    for i in range(len(log)):
        t = float(log.t[i])
        assert calls[2 * i] == ("command", t, float(log.command[i]))
        assert calls[2 * i + 1] == ("observation", t, float(log.observation[i]))


# --- parse_column_mapping ----------------------------------------------------------------


@pytest.mark.parametrize(
    "text, expected",
    [
        ("t=Time,command=Q1,observation=T1", {"t": "Time", "command": "Q1", "observation": "T1"}),
        (
            "  t = Time , command=Q1,observation= T1  ",
            {"t": "Time", "command": "Q1", "observation": "T1"},
        ),
        (
            "t=Time,command=Heater 1,observation=T1,state=truth",
            {"t": "Time", "command": "Heater 1", "observation": "T1", "state": "truth"},
        ),
    ],
)
def test_parse_column_mapping(text, expected):
    mapping = parse_column_mapping(text)
    assert mapping == expected
    assert list(mapping) == list(expected)  # the order given is kept


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "the column mapping is empty"),
        ("   ", "the column mapping is empty"),
        ("t=Time,command", "malformed column mapping item 'command': expected name=column"),
        ("t=Time,command=Q1=x", "malformed column mapping item 'command=Q1=x': expected name=column"),
        ("t=Time,=Q1", r"malformed column mapping item '=Q1': empty name on one side of '='"),
        ("t=Time,command= ", "malformed column mapping item 'command=': empty name on one side"),
        ("t=Time,,command=Q1", "empty item in the column mapping"),
        ("t=Time,command=Q1,", "empty item in the column mapping"),
        ("t=Time,command=Q1, t =T", "'t' is given twice in the column mapping"),
    ],
)
def test_parse_column_mapping_refuses_malformed_text(text, message):
    with pytest.raises(ValueError, match=message):
        parse_column_mapping(text)


def test_parse_column_mapping_feeds_read_log():
    log = read_log(HEATER_LOG, columns=parse_column_mapping("t=Time, command=Q1, observation=T1"))
    assert len(log) == 20


def test_to_csv_writes_the_files_own_names_and_reads_back(tmp_path):
    from asami_prob.sims import Temperature

    log = Temperature().simulate(60.0, seed=3)
    names = {"t": "Time", "command": "Q1", "observation": "T1", "state": "T_true"}
    log.to_csv(tmp_path / "h.csv", columns=names)
    assert (tmp_path / "h.csv").read_text().splitlines()[0] == "Time,Q1,T1,T_true"
    again = read_log(tmp_path / "h.csv", columns=names)
    for name in ("t", "command", "observation", "state"):
        assert getattr(again, name).tobytes() == getattr(log, name).tobytes()
    with pytest.raises(ValueError, match="unknown key"):
        log.to_csv(tmp_path / "x.csv", columns={"time": "T"})
    with pytest.raises(ValueError, match="distinct"):
        log.to_csv(tmp_path / "x.csv", columns={"t": "A", "command": "A"})


# --- robustness: what a damaged or unusual file gives ------------------------------------

HEADER = b"t,command,observation\n"


def write_bytes(tmp_path, data, name="log.csv"):
    path = tmp_path / name
    path.write_bytes(data)
    return path


def read_quietly(path, columns=None):
    """``read_log``, failing on any LogFormatWarning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogFormatWarning)
        return read_log(path, columns=columns)


def test_log_format_error_constructor_is_backwards_compatible():
    assert str(LogFormatError("bad")) == "bad"
    assert str(LogFormatError("bad", 3)) == "line 3: bad"
    assert str(LogFormatError("bad", 3, "x.csv")) == "x.csv:3: bad"
    assert str(LogFormatError("bad", None, "x.csv")) == "x.csv: bad"
    error = LogFormatError("bad", line=3, path="x.csv", column=2, column_name="Q1")
    assert str(error) == "x.csv:3: column 2: bad"
    assert (error.line, error.path, error.column, error.column_name) == (3, "x.csv", 2, "Q1")
    old_style = LogFormatError("bad", 3, "x.csv")
    assert old_style.column is None and old_style.column_name is None
    assert isinstance(error, ValueError)
    assert issubclass(LogFormatWarning, UserWarning)
    import asami_prob.log

    assert "LogFormatWarning" in asami_prob.log.__all__


def test_a_utf8_byte_order_mark_is_skipped(tmp_path):
    path = write_bytes(tmp_path, b"\xef\xbb\xbf" + HEADER + b"0,1,2\n0.5,,3\n")
    log = read_quietly(path)
    np.testing.assert_array_equal(log.t, [0.0, 0.5])
    mapped = write_bytes(tmp_path, b"\xef\xbb\xbfTime,Q1,T1\n0,1,2\n", "mapped.csv")
    assert read_quietly(mapped, columns=HEATER_COLUMNS).command.tolist() == [1.0]


def test_a_byte_order_mark_inside_the_file_is_refused(tmp_path):
    path = write_bytes(tmp_path, HEADER + b"0,1,2\n0.5,\xef\xbb\xbf3,2\n")
    with pytest.raises(LogFormatError, match=r"non-ASCII character '\\ufeff' \(U\+FEFF\)") as info:
        read_log(path)
    assert (info.value.line, info.value.column) == (3, 2)


def test_a_utf16_file_is_refused_saying_so(tmp_path):
    path = write_bytes(tmp_path, "t,command,observation\n0,1,2\n".encode("utf-16"))
    with pytest.raises(LogFormatError, match="the file is UTF-16 text") as info:
        read_log(path)
    assert info.value.line == 1


@pytest.mark.parametrize(
    "data, line, offset, in_line",
    [
        (HEADER + b"0,1,2\n0.5,\xff,3\n", 3, 32, 5),
        (b"t,comm\xe9nd,observation\n0,1,2\n", 1, 6, 7),  # Latin-1, not UTF-8
        (b"\xef\xbb\xbf" + HEADER + b"0,1,2\r\n0.5,1,\xc3", 3, 38, 7),  # a cut UTF-8 sequence
        (HEADER.replace(b"\n", b"\r") + b"0,1,2\r\x80", 3, 28, 1),
    ],
)
def test_bytes_that_are_not_utf8_give_the_line_and_the_byte_offset(tmp_path, data, line, offset, in_line):
    path = write_bytes(tmp_path, data)
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    assert info.value.line == line
    assert str(info.value) == (
        f"{path}:{line}: byte {data[offset]:#04x} at byte offset {offset} of the file (byte {in_line} of the"
        " line) is not UTF-8: a log is UTF-8 (or ASCII) text; the file is damaged or in another encoding"
    )


@pytest.mark.parametrize(
    "header", ["T,Command,Observation", "t,COMMAND,Observation,State", " T , command,OBSERVATION "]
)
def test_header_names_are_matched_ignoring_case_without_a_mapping(tmp_path, header):
    cells = ",1" if "State" in header else ""
    path = write(tmp_path, f"{header}\n0,150,31{cells}\n0.05,,31{cells}\n")
    log = read_quietly(path)
    np.testing.assert_array_equal(log.command, [150.0, np.nan])
    np.testing.assert_array_equal(log.observation, [31.0, 31.0])
    assert log.has_state is ("State" in header)


def test_header_and_mapping_names_are_matched_ignoring_case(tmp_path):
    path = write(tmp_path, "TIME,q1,T1,x,X\n0,1,2,a,b\n1,,3,c,d\n")  # x, X: unused, ignored
    log = read_quietly(path, columns={"t": "Time", "command": "Q1", "observation": "t1"})
    np.testing.assert_array_equal(log.t, [0.0, 1.0])
    np.testing.assert_array_equal(log.observation, [2.0, 3.0])


def test_two_header_names_differing_only_in_case_are_one_column_twice(tmp_path):
    path = write(tmp_path, "t,T,command,observation\n0,0,1,2\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    assert str(info.value) == f"{path}:1: duplicated column(s) ['T', 't'] (names are matched ignoring case)"


def test_a_mapped_name_matching_two_header_names_differing_in_case_is_ambiguous(tmp_path):
    path = write(tmp_path, "Time,TIME,Q1,T1\n0,0,1,2\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path, columns={"t": "time", "command": "Q1", "observation": "T1"})
    assert info.value.line == 1
    assert str(info.value) == (
        f"{path}:1: columns= names the file column 'time', which is ambiguous: the header has"
        " ['TIME', 'Time'], names that differ only in case (names are matched ignoring case)"
    )


def test_a_mapping_naming_one_file_column_in_two_cases_is_refused(tmp_path):
    path = write(tmp_path, "Time,Q1,T1\n0,1,2\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path, columns={"t": "Time", "command": "Q1", "observation": "q1"})
    assert info.value.line is None
    assert str(info.value) == (
        f"{path}: columns= maps both 'command' and 'observation' to the file column 'Q1'"
        " (as 'Q1' and 'q1': names are matched ignoring case)"
    )


def test_a_trailing_comma_on_every_line_is_an_ignored_unnamed_column(tmp_path):
    path = write(tmp_path, "t,command,observation,\n0,150,31,\n0.05,,31, \n\n3.0,-120.0,,\n")
    log = read_quietly(path)
    np.testing.assert_array_equal(log.t, [0.0, 0.05, 3.0])
    np.testing.assert_array_equal(log.observation, [31.0, 31.0, np.nan])
    # ... wherever the unnamed column is, and without a final line ending nothing read can be cut
    path = write(tmp_path, "t,,command,observation,\n0,,150,31,\n0.05,,,31,", "two.csv")
    np.testing.assert_array_equal(read_quietly(path).command, [150.0, np.nan])


def test_an_unnamed_column_with_a_value_is_refused_unless_a_mapping_ignores_it(tmp_path):
    path = write(tmp_path, "t,command,observation,\n0,150,31,\n0.05,,31,x\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    assert (info.value.line, info.value.column, info.value.column_name) == (3, 4, "")
    assert str(info.value) == (
        f"{path}:3: column 4: cell 'x' in a column without a name in the header: name the column"
        " (read_log(path, columns=...) ignores the columns it does not map)"
    )
    log = read_quietly(path, columns={"t": "t", "command": "command", "observation": "observation"})
    assert len(log) == 2


@pytest.mark.parametrize(
    "text, hint",
    [
        ("t,command,observation,\n0,1,2\n", "(the header ends with a comma and this line does not)"),
        ("t,command,observation\n0,1,2,\n", "(this line ends with a comma and the header does not)"),
    ],
)
def test_a_trailing_comma_on_some_lines_only_is_refused_with_a_hint(tmp_path, text, hint):
    path = write(tmp_path, text)
    with pytest.raises(LogFormatError, match="expected . cells") as info:
        read_log(path)
    assert info.value.line == 2
    assert str(info.value).endswith(hint)


@pytest.mark.parametrize(
    "cell, char, code",
    [
        ("１５０", "１", "FF11"),  # float() reads 150.0
        ("٣١", "٣", "0663"),  # float() reads 31.0
        ("\u221231", "\u2212", "2212"),  # a minus sign, not a hyphen
        ("3\u00a01", "\\xa0", "00A0"),  # a no-break space as a thousands separator
    ],
)
def test_non_ascii_digits_and_signs_are_refused_saying_why(tmp_path, cell, char, code):
    assert float("１５０") == 150.0 and float("٣١") == 31.0  # what Python would read
    path = write(tmp_path, f"t,command,observation\n0,1,2\n0.5,,{cell}\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    assert (info.value.line, info.value.column, info.value.column_name) == (3, 3, "observation")
    assert str(info.value) == (
        f"{path}:3: column 3: observation cell {cell!r} has the non-ASCII character '{char}' (U+{code}):"
        " numbers in a log are ASCII (digits 0-9, '.', '+', '-', 'e'); this is a sign of corruption or"
        " of locale formatting"
    )


def test_non_ascii_digits_under_a_mapping_name_the_file_column(tmp_path):
    path = write(tmp_path, "Time,Q1,T1\n0,１５０,2\n")
    with pytest.raises(LogFormatError, match="command cell '１５０' in column 'Q1' has the non-ASCII") as info:
        read_log(path, columns=HEATER_COLUMNS)
    assert (info.value.column, info.value.column_name) == (2, "Q1")


def test_underscores_in_numbers_are_refused_saying_why(tmp_path):
    assert float("1_5_0") == 150.0  # what Python would read
    path = write(tmp_path, "t,command,observation\n0,1_5_0,2\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    assert str(info.value) == (
        f"{path}:2: column 2: command cell '1_5_0' has an underscore: write the number without digit separators"
    )


@pytest.mark.parametrize(
    "cell, message",
    [
        ("1e999", r"command cell '1e999' is too large for a float \(it reads as infinity\)"),
        ('"3,5"', r"non-numeric command cell '3,5' \(the decimal separator is '.', not ','\)"),
        ("Infinity", "command cell 'Infinity' is not a finite number"),
        ("-NaN", "command cell '-NaN' is not a finite number"),
        ("3\x0c", r"non-numeric command cell '3\\x0c'"),
        ("0x10", "non-numeric command cell '0x10'"),
        ("9" * 60, r"non-numeric command cell '9{30}'\.\.\. \(61 characters\)"),
    ],
)
def test_other_cells_that_are_not_numbers(tmp_path, cell, message):
    if cell.startswith("9"):
        cell += "x"
    path = write(tmp_path, f"t,command,observation\n0,{cell},2\n")
    with pytest.raises(LogFormatError, match=message) as info:
        read_log(path)
    assert (info.value.line, info.value.column) == (2, 2)


@pytest.mark.parametrize(
    "cell, value",
    [
        (" 31 ", 31.0),
        ("\t31\t", 31.0),
        ("+31", 31.0),
        (".5", 0.5),
        ("5.", 5.0),
        ("-1.5E-3", -1.5e-3),
        ('"31"', 31.0),
        (' "31"', 31.0),
        ("-0.0", -0.0),
        ("5e-324", 5e-324),
    ],
)
def test_numbers_python_reads_in_ascii_are_read_with_spaces_and_tabs_trimmed(tmp_path, cell, value):
    path = write(tmp_path, f"t,command,observation\n0,1,{cell}\n")
    assert read_quietly(path).observation.tobytes() == np.array([value]).tobytes()


def test_quoted_cells_are_read(tmp_path):
    path = write(tmp_path, '"t","command","observation"\n"0","150",""\n"0.05", , "31"\n')
    log = read_quietly(path)
    np.testing.assert_array_equal(log.command, [150.0, np.nan])
    np.testing.assert_array_equal(log.observation, [np.nan, 31.0])


@pytest.mark.parametrize(
    "text",
    [
        't,command,observation\n0,1,2\n0.05,,"31\n',  # the last line: would read 31
        't,command,observation\n0,1,2\n0.05,,"31\n0.1,,32\n0.2,,33\n',  # swallows the rest
        't,command,observation\n0,1,2\n0.05,,"31',
    ],
)
def test_an_unclosed_quote_is_refused_naming_its_line(tmp_path, text):
    path = write(tmp_path, text)
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    assert info.value.line == 3
    assert str(info.value) == (
        f"{path}:3: unclosed quote: a quoted cell in the row that starts on this line is not closed"
        " by the end of the file"
    )


def test_a_quote_closed_on_a_later_line_is_refused(tmp_path):
    path = write(tmp_path, 't,command,observation\n0,1,2\n0.05,,"31\n0.1,,"32\n')
    with pytest.raises(LogFormatError, match="malformed quoting") as info:
        read_log(path)
    assert info.value.line == 4
    path = write(tmp_path, 't,command,observation\n0,1,2\n0.05,,"31\n0.1"\n', "b.csv")
    with pytest.raises(LogFormatError, match=r"non-numeric observation cell '31\\n0.1' \(a quoted cell") as info:
        read_log(path)
    assert info.value.line == 3


@pytest.mark.parametrize("cell", ['"3"1', '"31" ', '"31"x'])
def test_anything_after_a_closing_quote_is_refused(tmp_path, cell):
    path = write(tmp_path, f"t,command,observation\n0,1,2\n0.05,,{cell}\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    assert info.value.line == 3
    assert str(info.value) == (
        f"{path}:3: malformed quoting: nothing may follow a quoted cell's closing quote but ',' or the line end"
    )


def test_a_cell_longer_than_the_csv_field_limit_is_refused_naming_its_line(tmp_path):
    limit = csv.field_size_limit()
    path = write(tmp_path, f"t,command,observation\n0,1,2\n0.5,{'9' * (limit + 10)},3\n1,,4\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    assert info.value.line == 3
    assert str(info.value) == (
        f"{path}:3: a cell longer than {limit} characters (the csv module's limit): the file is damaged"
    )
    quoted = write(tmp_path, 't,command,observation\n0,1,2\n0.5,"' + "9\n" * limit + '",3\n', "q.csv")
    with pytest.raises(LogFormatError, match=r"the row runs from line 3 to line \d+: is a quote left") as info:
        read_log(quoted)
    assert info.value.line == 3
    assert csv.field_size_limit() == limit  # the reader does not change the process-wide limit


def test_a_last_line_without_a_line_ending_is_read_with_a_warning(tmp_path):
    path = write(tmp_path, "t,command,observation\n0.0,150.0,31\n0.05,,3")  # 0.05,,31 cut short?
    with pytest.warns(LogFormatWarning) as caught:
        log = read_log(path)
    assert len(caught) == 1
    warning = caught[0].message
    assert (warning.line, warning.path) == (3, path)
    assert str(warning) == (
        f"{path}:3: the file's last line has no line ending: if the file was cut short, this line's last"
        " value ('3' in column 3, 'observation') may be incomplete"
    )
    assert caught[0].filename == __file__  # it points at the caller
    np.testing.assert_array_equal(log.observation, [31.0, 3.0])  # read as written


@pytest.mark.parametrize(
    "text",
    [
        "t,command,observation\n0.0,150.0,31\n0.05,,31\n",
        "t,command,observation\r\n0.0,150.0,31\r\n0.05,,31\r\n",
        "t,command,observation\r0.0,150.0,31\r0.05,,31\r",
        "t,command,observation\n0.0,150.0,31\n0.05,,31\n  ",  # a last line of spaces has no value
    ],
)
def test_no_warning_when_the_last_line_ends_with_a_line_ending(tmp_path, text):
    path = tmp_path / "log.csv"
    path.write_bytes(text.encode())
    log = read_quietly(path)
    np.testing.assert_array_equal(log.observation, [31.0, 31.0])


def test_no_warning_when_the_last_cell_is_in_a_column_not_read(tmp_path):
    path = write(tmp_path, "Time,Q1,T1,note\n0,1,2,a\n1,,3,b")
    assert len(read_quietly(path, columns=HEATER_COLUMNS)) == 2


def test_a_warning_is_not_given_on_top_of_an_error(tmp_path):
    path = write(tmp_path, "t,command,observation\n0,1,2\n0.1,abc,3")
    with warnings.catch_warnings():
        warnings.simplefilter("error", LogFormatWarning)
        with pytest.raises(LogFormatError, match="non-numeric"):
            read_log(path)


def test_to_csv_files_end_with_a_newline_and_read_without_warning(tmp_path):
    log = Aibo().simulate(3.0, seed=4)
    log.to_csv(tmp_path / "log.csv")
    assert (tmp_path / "log.csv").read_bytes().endswith(b"\n")
    read_quietly(tmp_path / "log.csv")


def test_time_going_backwards_is_reported_in_plain_numbers(tmp_path):
    path = write(tmp_path, "t,command,observation\n0,1,2\n0.2,,3\n0.1,,4\n")
    with pytest.raises(LogFormatError) as info:
        read_log(path)
    assert (info.value.line, info.value.column, info.value.column_name) == (4, 1, "t")
    assert str(info.value) == f"{path}:4: column 1: time goes backwards: 0.1 s after 0.2 s on line 3 (event 2)"
    mapped = write(tmp_path, "Q1,Time,T1\n1,0,2\n,2e-7,3\n,1.5e-7,4\n", "mapped.csv")
    with pytest.raises(LogFormatError) as info:
        read_log(mapped, columns=HEATER_COLUMNS)
    assert (info.value.column, info.value.column_name) == (2, "Time")
    assert str(info.value).endswith("time goes backwards: 1.5e-07 s after 2e-07 s on line 3 (event 2)")
    with pytest.raises(LogFormatError) as info:
        Log(np.array([1.0, 0.0]), [1.0, np.nan], [2.0, 3.0])
    assert str(info.value) == "time goes backwards: 0.0 s after 1.0 s (event 1)"
    with pytest.raises(LogFormatError) as info:
        Log([0.0, np.inf], [1.0, np.nan], [2.0, 3.0])
    assert str(info.value) == "time must be finite, got inf at event 1"


@pytest.mark.parametrize("ending", ["\r\n", "\r"])
def test_crlf_and_cr_line_endings_read_the_same(tmp_path, ending):
    log = Aibo().simulate(3.0, seed=5)
    log.to_csv(tmp_path / "lf.csv")
    text = (tmp_path / "lf.csv").read_text()
    (tmp_path / "other.csv").write_bytes(text.replace("\n", ending).encode())
    back = read_quietly(tmp_path / "other.csv")
    for name in ("t", "command", "observation", "state"):
        assert getattr(back, name).tobytes() == getattr(log, name).tobytes(), name


def test_to_csv_writes_utf8_and_refuses_names_read_log_would_not_read_back(tmp_path):
    log = Aibo().simulate(2.0, seed=6)
    names = {"t": "Zeit", "command": "Leistung", "observation": "T °C", "state": "T_wahr µ"}
    log.to_csv(tmp_path / "u.csv", columns=names)
    assert (tmp_path / "u.csv").read_bytes().splitlines()[0] == "Zeit,Leistung,T °C,T_wahr µ".encode()
    assert read_quietly(tmp_path / "u.csv", columns=names).t.tobytes() == log.t.tobytes()
    for bad in ({"command": "T"}, {"command": "a\nb"}, {"command": '"q"'}):
        with pytest.raises(ValueError, match="distinct"):
            log.to_csv(tmp_path / "x.csv", columns=bad)


# --- what is read at all: regular files, a size limit, ASCII names, the float range ------------------
def test_only_regular_files_are_read(tmp_path):
    """A FIFO would block forever and /dev/urandom read until memory runs out: both refused unread."""
    import os
    import time

    from asami_prob.log import LogFormatError

    fifo = tmp_path / "log.csv"
    os.mkfifo(fifo)
    start = time.perf_counter()
    with pytest.raises(LogFormatError, match="a FIFO, not a regular file"):
        read_log(fifo)
    with pytest.raises(LogFormatError, match="a device, not a regular file"):
        read_log("/dev/urandom")
    with pytest.raises(LogFormatError, match="a folder, not a regular file"):
        read_log(tmp_path)
    assert time.perf_counter() - start < 5.0


def test_the_size_limit(tmp_path):
    from asami_prob.log import MAX_BYTES, LogFormatError

    path = tmp_path / "log.csv"
    path.write_text("t,command,observation\n0,1,2\n")
    assert MAX_BYTES == 256 * 1024 * 1024
    assert len(read_log(path, max_bytes=28)) == 1
    with pytest.raises(LogFormatError, match="more than the 27 read"):
        read_log(path, max_bytes=27)
    with pytest.raises(TypeError, match="max_bytes"):
        read_log(path, max_bytes=-1)


@pytest.mark.parametrize("header", ["t,command,\u017ftate,observation", "t,command,ob\u017fervation",
                                    "\u212a,command,observation"])
def test_header_names_are_matched_in_ascii_only(tmp_path, header):
    """casefold() makes 'ſ' (U+017F) an 's' and the Kelvin sign a 'k': a header with them is not a log's."""
    from asami_prob.log import LogFormatError

    path = tmp_path / "log.csv"
    path.write_text(header + "\n" + "0,1,2" + ",3" * (header.count(",") - 2) + "\n", encoding="utf-8")
    with pytest.raises(LogFormatError, match="unknown column|missing column"):
        read_log(path)
    # ASCII case is still folded
    path.write_text("T,Command,OBSERVATION\n0,1,2\n")
    assert len(read_log(path)) == 1


@pytest.mark.parametrize(
    "row, message",
    [
        ("0,1e-400,2", "command cell '1e-400' is too small for a float (it reads as zero)"),
        ("0,1,-0.00001e-330", "too small for a float"),
        ("0,1,1e299", "observation 1e+299 at event 0 is beyond ±1e+100"),
        ("0,1e300,2", "command 1e+300 at event 0 is beyond ±1e+100"),
        ("1.7e308,1,2", "time -1.7e+308 s at event 0 is beyond ±1e+100 s"),
    ],
)
def test_the_float_range_is_refused_clearly(tmp_path, row, message):
    """Underflow to zero is reported as overflow is; values the estimators' sums of squares cannot hold are refused
    (no numpy warning escapes: the test run turns RuntimeWarning into an error)."""
    from asami_prob.log import LogFormatError

    path = tmp_path / "log.csv"
    path.write_text("t,command,observation\n-1.7e308,1,2\n" if row.startswith("1.7") else "t,command,observation\n")
    with path.open("a") as handle:
        handle.write(row + "\n")
    with pytest.raises(LogFormatError, match=re.escape(message)):
        read_log(path)
    for zero in ("0", "0e-400", "-0.0", "0.000e5"):
        path.write_text(f"t,command,observation\n0,{zero},1\n")
        assert read_log(path).command[0] == 0.0


def test_arrays_need_only_be_finite_and_raise_no_numpy_warning():
    """A Log built from arrays takes any finite values (the estimators name the event they cannot use);
    times near ±1.8e308 raise no overflow warning (the test run turns RuntimeWarning into an error)."""
    from asami_prob.log import MAX_MAGNITUDE, LogFormatError

    Log([0.0, 1.0], [MAX_MAGNITUDE, np.nan], [-MAX_MAGNITUDE, 1e299])
    Log([-1.7e308, 1.7e308], [1.0, np.nan], [1.0, 2.0])
    with pytest.raises(LogFormatError, match="time goes backwards"):
        Log([1.7e308, -1.7e308], [1.0, np.nan], [1.0, 2.0])


def test_held_commands_is_the_command_in_force_at_each_row():
    """Against a plain loop, on random command columns with gaps, a NaN first row and none at all."""
    from asami_prob.log import held_commands

    rng = np.random.default_rng(20261222)
    for n in (0, 1, 5, 200):
        for p_given in (0.0, 0.1, 0.9, 1.0):
            command = np.where(rng.random(n) < p_given, rng.normal(size=n), np.nan)
            expected, last = [], math.nan
            for c in command:
                last = last if math.isnan(c) else c
                expected.append(last)
            np.testing.assert_array_equal(held_commands(command), np.array(expected, dtype=float))
    assert held_commands([1, np.nan]).dtype == float
