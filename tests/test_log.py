import math

import numpy as np
import pytest

from asami_prob import Log, LogFormatError, read_log
from asami_prob.sims import Aibo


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
