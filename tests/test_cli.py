import json

from pathlib import Path

import pytest

from asami_prob import read_log
from asami_prob.cli import main
from asami_prob.sims import Aibo


def test_simulate_writes_the_same_log_as_the_library(tmp_path, capsys):
    out = tmp_path / "log.csv"
    assert main(["simulate", "aibo", "--duration", "12", "--seed", "0", "--out", str(out)]) == 0
    log, expected = read_log(out), Aibo().simulate(12.0, 0)
    assert log.state.tobytes() == expected.state.tobytes()
    assert "wrote" in capsys.readouterr().out


def test_calibrate_prints_the_three_figures(capsys):
    assert main(["calibrate", "aibo"]) == 0
    out = capsys.readouterr().out
    for text in ("17.20", "43.00", "48.80", "quartic", "cubic"):
        assert text in out


def test_table1_json_has_the_documented_form(tmp_path, capsys):
    path = tmp_path / "t1.json"
    assert main(["table1", "--trials", "1", "--seed", "3", "--json", str(path)]) == 0
    data = json.loads(path.read_text())
    assert set(data) == {"protocol", "floors", "units", "conditions"}
    assert data["protocol"]["trials"] == 1 and data["protocol"]["seed"] == 3
    assert [c["a0"] for c in data["conditions"]] == ["identity", "sign", "constant"]
    c = data["conditions"][0]
    for key in ("sensor_error", "action_error", "scale_consistency", "successes", "paper", "per_trial", "curve"):
        assert key in c
    assert len(c["per_trial"]) == 1 and c["duration"] == 150.0
    assert "paper" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "mars", "--seed", "0", "--out", "x.csv"],
        ["simulate", "aibo", "--duration", "-1", "--seed", "0", "--out", "x.csv"],
        ["simulate", "aibo", "--out", "x.csv"],
        ["table1", "--trials", "0"],
    ],
)
def test_bad_arguments_exit_with_usage_errors(argv):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2


def test_unwritable_output_is_reported(tmp_path, capsys):
    code = main(["simulate", "aibo", "--duration", "1", "--seed", "0", "--out", str(tmp_path / "no" / "x.csv")])
    assert code == 2 and "error" in capsys.readouterr().err


def test_compare_runs_every_estimator_on_identical_logs(tmp_path, capsys):
    path = tmp_path / "compare.json"
    assert main(["compare", "--trials", "1", "--seed", "4", "--json", str(path)]) == 0
    data = json.loads(path.read_text())
    assert set(data["estimators"]) == {"classic", "kalman", "scalar-fused", "batch"}
    for entry in data["estimators"].values():
        assert [c["duration"] for c in entry["conditions"]] == [150.0, 150.0, 150.0, 300.0]
        assert entry["conditions"][0]["per_trial"][0]["n_observations"] > 2900
    out = capsys.readouterr().out
    assert "learning curves" in out and "kalman" in out


# ---- asami-prob fit: a log of one's own machine, to saved models ---------------------------------


@pytest.fixture(scope="module")
def heater_csv(tmp_path_factory):
    from asami_prob.sims import Aibo

    path = tmp_path_factory.mktemp("fit") / "robot.csv"
    names = {"t": "Time", "command": "Speed", "observation": "Pixels", "state": "Truth"}
    Aibo().simulate(150.0, seed=62).to_csv(path, columns=names)
    return path


def test_fit_reads_renamed_columns_reports_saves_and_draws(heater_csv, tmp_path, capsys):
    import numpy as np

    from asami_prob import load_models
    from asami_prob.planning import state_from_reading, time_to_reach
    from asami_prob.sims import Aibo

    domain = Aibo()
    known = ",".join(f"{float(domain.mean_reading(d))!r}:{d}" for d in (1400.0, 3400.0))
    out, plot = tmp_path / "models.json", tmp_path / "models.png"
    code = main(["fit", str(heater_csv), "--columns", "t=Time,command=Speed,observation=Pixels",
                 "--units", known, "--out", str(out), "--plot", str(plot)])
    text = capsys.readouterr().out
    assert code == 0
    assert " commands, " in text and " readings " in text
    assert "Diagnosis of KalmanASAMI" in text and "no ground truth used" in text
    assert plot.stat().st_size > 10_000
    models = load_models(out)
    # the round trip answers what the truth answers (bounds as in tests/test_planning.py)
    assert state_from_reading(models, float(domain.mean_reading(2400.0))) == pytest.approx(2400.0, abs=150.0)
    o_far, o_near = (float(domain.mean_reading(d)) for d in (3000.0, 2000.0))
    truth = 1000.0 / abs(float(domain.walking_speed(200.0)))
    assert time_to_reach(models, 200.0, o_far, o_near) == pytest.approx(truth, rel=0.15)
    assert np.all(np.isfinite(models.sensor_model.std(np.array([20.0, 40.0]))))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--sensor", "poly:x"], "bad basis 'poly:x'"),
        (["--sensor", "spline:3"], "use poly:DEGREE"),
        (["--columns", "t=Time,command"], "malformed column mapping item"),
        (["--units", "1:2"], "bad units"),
        (["--estimator", "magic"], "invalid choice"),
    ],
)
def test_fit_refuses_bad_flags_in_one_line(heater_csv, argv, message, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["fit", str(heater_csv), *argv])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_fit_refuses_a_bad_log_in_one_line(heater_csv, tmp_path, capsys):
    assert main(["fit", str(heater_csv)]) == 2  # the file's names need --columns
    err = capsys.readouterr().err.strip()
    assert "unknown column(s)" in err and "--columns" in err and len(err.splitlines()) == 1
    missing = tmp_path / "nope.csv"
    assert main(["fit", str(missing)]) == 2
    assert "No such file" in capsys.readouterr().err


def test_warmup_compiles_every_kernel_and_says_so(capsys):
    assert main(["warmup"]) == 0
    out = capsys.readouterr().out
    for name in ("aibo", "temperature", "throttle", "tank", "ClassicASAMI", "KalmanASAMI", "s of CPU"):
        assert name in out


@pytest.mark.parametrize("warm", [False, True])
def test_a_first_compile_is_announced_in_one_line(tmp_path, capsys, monkeypatch, warm):
    """Before the kernels' first compile a command (simulate, fit) says so on stderr; with a warm cache it says nothing."""
    import asami_prob.compiling

    monkeypatch.setattr(asami_prob.compiling, "cache_is_warm", lambda source: warm)
    assert main(["simulate", "aibo", "--duration", "30", "--seed", "0", "--out", str(tmp_path / "x.csv")]) == 0
    err = capsys.readouterr().err
    assert ("asami-prob simulate: compiling the numerical kernels on first use" in err) is (not warm)
    assert main(["fit", str(tmp_path / "x.csv")]) == 0
    captured = capsys.readouterr()
    assert ("asami-prob fit: compiling the numerical kernels on first use" in captured.err) is (not warm)
    assert "Diagnosis of KalmanASAMI" in captured.out
    if not warm:
        assert len([line for line in captured.err.splitlines() if "compiling" in line]) == 1  # one line


def test_cache_is_warm_reads_numba_index_files(tmp_path, monkeypatch):
    from asami_prob.compiling import cache_is_warm

    source = tmp_path / "kernel.py"
    source.write_text("")
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert not cache_is_warm(source)
    (tmp_path / "__pycache__").mkdir()
    (tmp_path / "__pycache__" / "kernel.step-12.py311.nbi").write_bytes(b"")
    assert cache_is_warm(source)
    # with NUMBA_CACHE_DIR set numba reads that folder alone: an empty one is a cold cache
    elsewhere = tmp_path / "numba-cache"
    elsewhere.mkdir()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(elsewhere))
    assert not cache_is_warm(source)
    (elsewhere / "some_subpath").mkdir()
    (elsewhere / "some_subpath" / "kernel.step-12.py311.nbi").write_bytes(b"")
    assert cache_is_warm(source)


@pytest.mark.parametrize("words, warm_stems, notice", [
    (["table1"], {"classic", "compiled"}, False),          # the Kalman kernels are not table1's
    (["simulate", "aibo", "--seed", "0", "--out", "x.csv"], {"compiled"}, False),
    (["fit", "log.csv", "--estimator", "classic"], {"classic"}, False),
    (["fit", "log.csv"], {"classic", "compiled"}, True),    # kalman's are cold
    (["compare"], {"classic", "compiled"}, True),
    (["table1"], set(), True),
])
def test_the_compile_notice_looks_at_the_kernels_the_command_runs(words, warm_stems, notice, capsys, monkeypatch):
    """After a table1 (classic kernels and the simulators cached) a later table1 or simulate compiles nothing
    and says nothing; a Kalman fit still compiles and says so."""
    import asami_prob.compiling
    from asami_prob.cli.app import _compile_notice, build_parser

    monkeypatch.setattr(asami_prob.compiling, "cache_is_warm", lambda source: Path(source).stem in warm_stems)
    _compile_notice(build_parser().parse_args(words))
    assert ("compiling the numerical kernels on first use" in capsys.readouterr().err) is notice


def test_protocols_map_through_a_progress_bar():
    """The fixed protocols' map draws a bar and hands back every result, in order."""
    from asami_prob.cli import _executor_map

    with _executor_map(1, "compare") as map_fn:
        assert list(map_fn(lambda x: x * x, range(5))) == [0, 1, 4, 9, 16]
