"""A fit whose screening skipped values: diagnose, the plots, save and the CLI use the events the fit used."""

import json
import warnings

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from asami_prob import read_log
from asami_prob.cli import main
from asami_prob.diagnostics import diagnose, fitted_events
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.log import Log
from asami_prob.models import Polynomial
from asami_prob.plotting import plot_diagnosis
from asami_prob.screening import FitWarning, screen_events
from asami_prob.sims import Aibo

STUCK = 150  # identical readings in a row: over the default limit of 100, so 149 are skipped


def screened_log(seed: int = 4, duration: float = 60.0) -> Log:
    """An Aibo log with one reading far out of range and a stuck stretch of STUCK readings."""
    log = Aibo().simulate(duration=duration, seed=seed)
    observation = np.array(log.observation)
    readings = np.flatnonzero(~np.isnan(observation))
    observation[readings[200]] = 50.0 * np.nanmax(observation)
    stuck = readings[400 : 400 + STUCK]
    observation[stuck] = observation[stuck[0]]
    return Log(t=log.t, command=log.command, observation=observation)


def test_apply_gives_the_screened_events():
    events = screened_log().events()
    screened, report = screen_events(events)
    applied = report.apply(events)
    assert report.n_skipped == 1 + STUCK - 1
    for name in ("t", "command", "observation"):
        assert np.array_equal(getattr(applied, name), getattr(screened, name), equal_nan=True)
    clean = Aibo().simulate(duration=10.0, seed=1).events()
    _, clean_report = screen_events(clean)
    assert clean_report.apply(clean) is clean


def test_apply_refuses_another_log():
    events = screened_log().events()
    _, report = screen_events(events)
    other = Aibo().simulate(duration=10.0, seed=1).events()
    with pytest.raises(ValueError, match="not the .* events this report screened"):
        report.apply(other)


@pytest.mark.parametrize("cls", [ClassicASAMI, KalmanASAMI])
def test_diagnose_and_plots_run_on_a_screened_fit(cls):
    log = screened_log()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        estimator = cls(Polynomial(3), Polynomial(4)).fit(log)
    assert estimator.fit_report_.n_skipped == STUCK
    kept = fitted_events(estimator, log)
    n_kept = int(np.count_nonzero(~np.isnan(kept.observation)))
    assert len(estimator.history) == n_kept == log.n_observations - STUCK
    d = diagnose(estimator, log)
    assert d.n_readings == n_kept and np.isfinite(d.skill_ratio)
    fig = plot_diagnosis(estimator, log, diagnosis=d)
    assert len(fig.axes) >= 4
    matplotlib.pyplot.close(fig)


def test_diagnose_still_refuses_another_log():
    log = screened_log()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitWarning)
        kalman = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    with pytest.raises(ValueError, match="the log it was fitted on"):
        diagnose(kalman, Aibo().simulate(duration=30.0, seed=9))


def test_cli_fit_of_a_screened_log_writes_its_models_and_plot(tmp_path, capsys):
    path, out, plot = tmp_path / "log.csv", tmp_path / "models.json", tmp_path / "models.png"
    screened_log().to_csv(path)
    assert main(["fit", str(path), "--out", str(out), "--plot", str(plot)]) == 0
    captured = capsys.readouterr()
    assert "Diagnosis of KalmanASAMI" in captured.out and "Traceback" not in captured.err
    assert "sensor" in json.loads(out.read_text())["models"] and plot.stat().st_size > 0
    assert read_log(path).n_observations == screened_log().n_observations


def test_cli_fit_keeps_its_models_when_no_diagnosis_can_be_made(tmp_path, capsys, monkeypatch):
    """The models and the plot are written even when the diagnosis raises; it is a one-line warning."""
    import asami_prob.diagnostics

    def refuse(estimator, log, **kwargs):
        raise ValueError("no reading of the second half has a reading 1 s later: shorten the horizon")

    monkeypatch.setattr(asami_prob.diagnostics, "diagnose", refuse)
    path, out, plot = tmp_path / "log.csv", tmp_path / "models.json", tmp_path / "models.png"
    Aibo().simulate(duration=30.0, seed=4).to_csv(path)
    code = main(["fit", str(path), "--out", str(out), "--plot", str(plot)])
    captured = capsys.readouterr()
    assert code == 0 and out.exists() and plot.stat().st_size > 0
    assert "warning: no diagnosis: no reading of the second half" in captured.err
    assert "(no diagnosis)" not in captured.out and "Traceback" not in captured.err
