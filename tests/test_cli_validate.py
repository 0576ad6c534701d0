"""asami-prob validate and asami-prob fit --holdout."""

import matplotlib
import pytest

matplotlib.use("Agg")

from asami_prob.cli import main
from asami_prob.sims import Aibo


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("validate")
    log = Aibo().simulate(duration=60.0, seed=6020)
    log.to_csv(folder / "log.csv")
    return folder


def test_fit_holdout_then_validate(files, capsys):
    models, plot = files / "m.json", files / "v.png"
    assert main(["fit", str(files / "log.csv"), "--holdout", "0.3", "--out", str(models),
                 "--validation-plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "held out: the last 0.3 of the log" in out and "Validation on" in out and "fit %" in out
    assert models.exists() and plot.stat().st_size > 1000
    assert main(["validate", str(models), str(files / "log.csv"), "--plot", str(files / "w.png"),
                 "--time-unit", "min", "--k", "1.5"]) == 0
    out = capsys.readouterr().out
    assert "1.5 min ahead" in out and "in sample" in out and (files / "w.png").exists()
    assert main(["validate", str(models), str(files / "log.csv"), "--train", str(files / "log.csv")]) == 0
    assert "the training log" in capsys.readouterr().out


def test_bad_holdout_and_missing_files_fail_cleanly(files, capsys):
    with pytest.raises(SystemExit):
        main(["fit", str(files / "log.csv"), "--holdout", "1.5"])
    assert "fraction" in capsys.readouterr().err
    assert main(["validate", str(files / "nothing.json"), str(files / "log.csv")]) == 2


def test_fit_takes_screening_noise_and_time_unit(files, capsys):
    assert main(["fit", str(files / "log.csv"), "--screening", "stuck_readings=50,gap=none",
                 "--noise", "reading_noise=0.5", "--time-unit", "min"]) == 0
    out = capsys.readouterr().out
    assert "fit used" in out and "held levels" in out and " min ahead" in out and "reading_noise=0.5" in out
    with pytest.raises(SystemExit):
        main(["fit", str(files / "log.csv"), "--noise", "reading_noise=-1"])
    with pytest.raises(SystemExit):
        main(["fit", str(files / "log.csv"), "--screening", "nonsense=1"])
