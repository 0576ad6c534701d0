import json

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
    assert set(data["estimators"]) == {"classic", "kalman", "scalar-fused"}
    for entry in data["estimators"].values():
        assert [c["duration"] for c in entry["conditions"]] == [150.0, 150.0, 150.0, 300.0]
        assert entry["conditions"][0]["per_trial"][0]["n_observations"] > 2900
    out = capsys.readouterr().out
    assert "learning curves" in out and "kalman" in out
