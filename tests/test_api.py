"""The top-level API: the main names importable from ``asami_prob``, lazily; logs to and from DataFrames."""

import importlib
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import asami_prob
from asami_prob import Log, LogFormatError

#: Where each top-level name lives; the top-level one must be the same object.
HOMES = {
    "KalmanASAMI": "asami_prob.estimators",
    "ClassicASAMI": "asami_prob.estimators",
    "BatchASAMI": "asami_prob.estimators",
    "ScalarFusedASAMI": "asami_prob.estimators",
    "clone": "asami_prob.estimators",
    "Polynomial": "asami_prob.models",
    "AutoPolynomial": "asami_prob.models",
    "RBF": "asami_prob.models",
    "Monotone": "asami_prob.models",
    "Aibo": "asami_prob.sims",
    "Temperature": "asami_prob.sims",
    "Throttle": "asami_prob.sims",
    "read_log": "asami_prob.log",
    "Log": "asami_prob.log",
    "Events": "asami_prob.log",
    "diagnose": "asami_prob.diagnostics",
    "evaluate": "asami_prob.evaluation",
    "save_models": "asami_prob.io",
    "load_models": "asami_prob.io",
    "Screening": "asami_prob.screening",
    "Sweep": "asami_prob.experiments",
}


@pytest.mark.parametrize("name", sorted(HOMES))
def test_top_level_name_is_the_modules_own(name):
    assert getattr(asami_prob, name) is getattr(importlib.import_module(HOMES[name]), name)
    assert name in asami_prob.__all__ and name in dir(asami_prob)


def test_every_name_in_all_resolves():
    for name in asami_prob.__all__:
        assert getattr(asami_prob, name) is not None, name


def test_from_import_of_the_quick_start_names():
    namespace = {}
    exec("from asami_prob import KalmanASAMI, ClassicASAMI, Polynomial, RBF, Aibo, read_log, diagnose", namespace)
    assert namespace["KalmanASAMI"].__name__ == "KalmanASAMI"


def test_unknown_name_raises_attribute_error():
    with pytest.raises(AttributeError, match="has no attribute 'KalmanAsami'"):
        asami_prob.KalmanAsami  # noqa: B018
    with pytest.raises(ImportError):
        exec("from asami_prob import NoSuchThing", {})


def test_submodules_are_reachable_as_attributes():
    assert asami_prob.planning.time_to_reach is importlib.import_module("asami_prob.planning").time_to_reach
    assert asami_prob.io.load_models is asami_prob.load_models


def test_import_is_cheap():
    """``import asami_prob`` loads none of the package's modules, nor numpy (measured: 0.55 s before, ~0.02 s now)."""
    code = "import sys, asami_prob; print(sorted(m for m in sys.modules if m.startswith(('asami_prob', 'numpy'))))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['asami_prob']"


# ---- Log <-> DataFrame ----


def _log(state=True):
    return Log(
        t=[0.0, 0.05, 0.1, 3.0],
        command=[150.0, np.nan, np.nan, -120.0],
        observation=[31.0, 31.0, np.nan, 29.5],
        state=[1000.0, 1001.0, 1002.5, 980.0] if state else None,
    )


@pytest.mark.parametrize("state", [True, False])
def test_dataframe_round_trip_is_exact(state):
    log = _log(state)
    frame = log.to_dataframe()
    assert list(frame.columns) == ["t", "command", "observation"] + (["state"] if state else [])
    back = Log.from_dataframe(frame)
    for name in ("t", "command", "observation", "state"):
        a, b = getattr(log, name), getattr(back, name)
        assert (a is None and b is None) or np.array_equal(a, b, equal_nan=True)


def test_to_dataframe_is_a_copy():
    log = _log()
    frame = log.to_dataframe()
    frame.loc[0, "t"] = -5.0
    assert log.t[0] == 0.0


def test_from_dataframe_with_other_column_names_and_missing_values():
    frame = pd.DataFrame(
        {"Time": [0.0, 1.0, 2.0], "Q1": pd.array([50, None, 60], dtype="Int64"), "T1": [1600.0, None, 1610.0], "x": 1}
    )
    log = Log.from_dataframe(frame, columns={"t": "Time", "command": "Q1", "observation": "T1"})
    np.testing.assert_array_equal(log.command, [50.0, np.nan, 60.0])
    np.testing.assert_array_equal(log.observation, [1600.0, np.nan, 1610.0])
    assert not log.has_state


@pytest.mark.parametrize(
    "frame, columns, message",
    [
        (pd.DataFrame({"t": [0.0], "command": [1.0]}), None, "no 'observation' column"),
        (pd.DataFrame({"t": [0.0], "command": [1.0], "observation": [2.0], "extra": [0]}), None, r"\['extra'\]"),
        (pd.DataFrame({"t": [0.0], "command": [1.0], "observation": ["a"]}), None, "'observation'.*numeric"),
        (pd.DataFrame({"T": [0.0], "C": [1.0], "O": [2.0]}), {"t": "T", "command": "C", "observation": "Q"}, r"\['Q'\]"),
        (pd.DataFrame({"T": [0.0]}), {"time": "T"}, "unknown key"),
        (pd.DataFrame({"t": [1.0, 0.0], "command": [1.0, 1.0], "observation": [2.0, 2.0]}), None, "backwards"),
    ],
)
def test_from_dataframe_refuses_bad_frames_by_name(frame, columns, message):
    with pytest.raises(LogFormatError, match=message):
        Log.from_dataframe(frame, columns=columns)


def test_a_dataframe_log_fits_like_the_csv_one(tmp_path):
    from asami_prob import ClassicASAMI, Polynomial, Temperature, read_log

    log = Temperature().simulate(600.0, seed=0)
    log.to_csv(tmp_path / "log.csv")
    from_csv = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(read_log(tmp_path / "log.csv"))
    from_frame = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(Log.from_dataframe(log.to_dataframe()))
    np.testing.assert_array_equal(from_csv.sensor_model.coefficients, from_frame.sensor_model.coefficients)


def test_fit_takes_a_dataframe_and_the_history_gives_one_back():
    """A DataFrame log fits as its Log does, to the bit; History.to_frame has every recorded column."""
    import numpy as np

    from asami_prob import Aibo, KalmanASAMI, Polynomial

    log = Aibo().simulate(30.0, seed=3)
    frame = log.to_dataframe()
    from_frame = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(frame)
    from_log = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    assert from_frame.sensor_model.coefficients.tobytes() == from_log.sensor_model.coefficients.tobytes()
    history = from_log.history.to_frame()
    assert list(history.columns) == list(from_log.history.columns) and len(history) == len(from_log.history)
    assert np.array_equal(history["state"].to_numpy(), from_log.history.state)


def test_fit_refuses_what_is_no_log():
    import pytest

    from asami_prob import ClassicASAMI, Polynomial

    with pytest.raises(TypeError, match="expected a Log, its Events or a pandas DataFrame"):
        ClassicASAMI(Polynomial(3), Polynomial(4)).fit([1.0, 2.0])
