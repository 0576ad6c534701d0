"""Logs made of several runs (issue 20): the segment column, gaps that restart, fits and predictions run by run."""

from __future__ import annotations

import pickle
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from asami_prob import Log, LogFormatError, diagnose, predict, read_log, validate
from asami_prob.cli import main
from asami_prob.estimators import BatchASAMI, ClassicASAMI, KalmanASAMI, ParticleASAMI
from asami_prob.evaluation import evaluate
from asami_prob.log.runs import labels_from_starts, reading_runs, segment_starts
from asami_prob.models import Polynomial
from asami_prob.screening import Screening, screen_events
from asami_prob.sims import Aibo

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from several_runs import dropout, several_runs, without_segment  # noqa: E402

CSV = "t,command,observation,segment\n0,1,10,0\n1,,11,\n2,,12,0\n3,2,30,1\n4,,31,\n5,,32,1\n"


def kalman():
    return KalmanASAMI(Polynomial(3), Polynomial(4))


def classic():
    return ClassicASAMI(Polynomial(3), Polynomial(4))


# ---- the log -----------------------------------------------------------------------------------
def test_segment_labels_give_the_runs_first_events():
    assert segment_starts([5, np.nan, 5, 7, np.nan, 5], 6).tolist() == [0, 3, 5]
    assert segment_starts([np.nan, np.nan], 2).tolist() == [0]
    assert labels_from_starts([0, 3], 5).tolist() == [0, 0, 0, 1, 1]
    assert labels_from_starts([0], 5) is None
    assert reading_runs([0, 3], np.array([1.0, np.nan, 2.0, 3.0, np.nan, 4.0])).tolist() == [0, 0, 1, 1]


def test_read_log_reads_a_segment_column_and_writes_it_back(tmp_path):
    path = tmp_path / "runs.csv"
    path.write_text(CSV)
    log = read_log(path)
    assert log.run_starts.tolist() == [0, 3]
    assert np.isnan(log.segment[1]) and log.segment[3] == 1.0
    log.to_csv(tmp_path / "back.csv")
    back = read_log(tmp_path / "back.csv")
    assert np.array_equal(back.segment, log.segment, equal_nan=True)
    assert pickle.loads(pickle.dumps(back)).run_starts.tolist() == [0, 3]
    assert read_log(tmp_path / "back.csv").to_dataframe().columns.tolist() == ["t", "command", "observation", "segment"]


def test_a_segment_column_is_mapped_like_the_others_and_old_logs_read_as_before(tmp_path):
    path = tmp_path / "own.csv"
    path.write_text("Time,Q1,T1,Run\n0,1,10,a\n".replace("a", "3"))
    log = read_log(path, columns={"t": "Time", "command": "Q1", "observation": "T1", "segment": "Run"})
    assert log.segment.tolist() == [3.0] and log.run_starts.tolist() == [0]
    plain = tmp_path / "plain.csv"
    plain.write_text("t,command,observation\n0,1,10\n1,,11\n")
    assert read_log(plain).segment is None and read_log(plain).run_starts.tolist() == [0]
    bad = tmp_path / "bad.csv"
    bad.write_text("t,command,observation,segment\n0,1,10,run1\n")
    with pytest.raises(LogFormatError, match="segment"):
        read_log(bad)
    with pytest.raises(LogFormatError, match="segment has 1 entries"):
        Log(t=[0.0, 1.0], command=[1.0, np.nan], observation=[1.0, 2.0], segment=[0.0])


def test_a_gap_restarts_the_run_only_when_asked():
    t = np.r_[np.arange(100.0), 1000.0 + np.arange(100.0)]
    events = Log(t=t, command=np.r_[1.0, np.full(199, np.nan)], observation=np.sin(t)).events()
    _, off = screen_events(events)
    _, on = screen_events(events, Screening(gap_restarts=True))
    assert off.runs.tolist() == [0] and "gap_restarts=true" in off.summary()
    assert on.runs.tolist() == [0, 100] and on.n_runs == 2 and "2 runs" in on.summary()
    assert on.flagged["gap"].size == 0 and on.clean  # a gap where a run starts is nothing to warn about
    assert Screening.from_text("gap_restarts=true").gap_restarts


# ---- the fits ----------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [kalman, classic])
def test_one_label_is_one_run_bit_for_bit(make):
    log = Aibo().simulate(30.0, 1)
    labelled = Log(t=log.t, command=log.command, observation=log.observation, segment=np.ones(len(log)))
    a, b = make().fit(log), make().fit(labelled)
    assert b.runs_.tolist() == [0]
    for x in (np.linspace(20, 50, 7),):
        assert np.array_equal(a.sensor_model(x), b.sensor_model(x))
    assert np.array_equal(a.action_model(np.array([-200.0, 300.0])), b.action_model(np.array([-200.0, 300.0])))


def _errors(estimator, truth):
    e = evaluate(estimator.sensor_model, estimator.action_model, truth)
    return np.array([e.sensor_error, e.action_error])


@pytest.mark.filterwarnings("ignore")
def test_three_runs_fit_about_as_well_as_one_run_and_far_better_than_their_concatenation():
    """benchmarks/several_runs.py --trials 10 (Kalman): runs / one run of 150 s, sensor error median 1.01 (max
    1.89), action 1.13 (max 1.48); the concatenation fitted as one run: median sensor 87.8 against 51.2 run by
    run, action 52.3 against 21.8. Over trials 0-2: the summed errors within 1.3 of one run's, and the
    concatenation's at least 1.5 times the runs'."""
    truth = Aibo().ground_truth()
    runs, single, flat = np.zeros(2), np.zeros(2), np.zeros(2)
    for seed in range(3):
        log = several_runs(seed)
        fitted = kalman().fit(log)
        assert fitted.runs_.size == 3 and fitted.fit_report_.n_runs == 3
        runs += _errors(fitted, truth)
        single += _errors(kalman().fit(Aibo().simulate(150.0, 10 * seed)), truth)
        flat += _errors(kalman().fit(without_segment(log)), truth)
    assert np.all(runs <= 1.3 * single), (runs, single)
    assert np.all(flat >= 1.5 * runs), (flat, runs)


@pytest.mark.filterwarnings("ignore")
def test_classic_three_runs_learn_the_action_model_as_one_run_does():
    """benchmarks/several_runs.py --trials 10 (classic): the action error run by run / one run's, median 0.88
    (max 1.54); the concatenation as one run: action 67.6 against 23.7 (medians). The sensor error is
    noisier (runs / one run: median 1.17, max 3.45), so only the action model is held here."""
    truth = Aibo().ground_truth()
    runs, single, flat = 0.0, 0.0, 0.0
    for seed in range(3):
        log = several_runs(seed)
        runs += _errors(classic().fit(log), truth)[1]
        single += _errors(classic().fit(Aibo().simulate(150.0, 10 * seed)), truth)[1]
        flat += _errors(classic().fit(without_segment(log)), truth)[1]
    assert runs <= 1.3 * single and flat >= 2.0 * runs, (runs, single, flat)


def test_gap_restarts_fit_the_runs_as_the_segment_column_does():
    log = several_runs(0)
    by_segment = kalman().fit(log)
    with warnings.catch_warnings():
            by_gap = kalman().fit(without_segment(log), screening=Screening(gap_restarts=True))
    assert by_gap.runs_.tolist() == by_segment.runs_.tolist()
    x = np.linspace(20.0, 50.0, 5)
    assert np.array_equal(by_gap.sensor_model(x), by_segment.sensor_model(x))


def test_estimators_that_cannot_restart_say_so():
    log = Log(t=np.arange(40.0), command=np.r_[1.0, np.full(19, np.nan), -1.0, np.full(19, np.nan)],
              observation=np.r_[np.arange(20.0), 40 - np.arange(20.0)], segment=np.r_[np.zeros(20), np.ones(20)])
    with pytest.raises(ValueError, match="2 runs.*ParticleASAMI does not restart"):
        ParticleASAMI(Polynomial(1), Polynomial(1)).fit(log)
    with pytest.raises(ValueError, match="several runs.*BatchASAMI"):
        BatchASAMI(Polynomial(1), Polynomial(1)).fit(log)
    with pytest.raises(ValueError, match="2 runs.*filterpy path"):
        KalmanASAMI(Polynomial(1), Polynomial(1), drift=Polynomial(1)).fit(log)
    with pytest.raises(ValueError, match="2 runs.*object path"):
        ClassicASAMI(Polynomial(1), Polynomial(1), robust=True).fit(log)


# ---- predictions, validation, diagnosis --------------------------------------------------------
def test_predict_validate_and_diagnose_run_by_run():
    log = several_runs(0)
    fitted = kalman().fit(log)
    p = predict(fitted, log, k=2.0)
    assert p.run is not None and np.unique(p.run).tolist() == [0, 1, 2]
    for j in range(3):  # each run's free run starts at its own first readings, and no k-step crosses into it
        own = np.flatnonzero(p.run == j)
        assert np.isfinite(p.state[own[0]]) and abs(p.reading[own[0]] - p.readings[own[0]]) < 5.0
        assert np.isnan(p.k_state[own[0]])
    flat = predict(fitted, without_segment(log), k=2.0)
    rmse = lambda q: float(np.sqrt(np.nanmean((q.reading - q.readings) ** 2)))  # noqa: E731
    assert rmse(p) < 0.5 * rmse(flat)
    v = validate(fitted, log)
    assert "free run in 3 runs, each run's free run from its own start" in str(v)
    assert v.n_free == p.readings.size - 3 and v.score_of("models").free_rmse < v.score_of("persistence").free_rmse
    d = diagnose(fitted, log)
    assert d.skill_ratio < 1 and "no-skill" not in d.codes


def test_fit_on_the_command_line_reports_the_runs(tmp_path, capsys):
    path = tmp_path / "runs.csv"
    several_runs(1, each=30.0).to_csv(path)
    assert main(["fit", str(path), "--estimator", "kalman", "--out", str(tmp_path / "m.json")]) == 0
    out = capsys.readouterr().out
    assert "3 runs (the state restarted at t = " in out
    renamed = tmp_path / "renamed.csv"  # a file of other software: the run column named its own way
    several_runs(1, each=30.0).to_csv(renamed, columns={"t": "Time", "segment": "Run"})
    assert main(["fit", str(renamed), "--estimator", "classic",
                 "--columns", "t=Time,command=command,observation=observation,segment=Run"]) == 0
    assert "3 runs (the state restarted at t = " in capsys.readouterr().out


def test_a_run_start_without_a_gap_is_no_sensor_change():
    """The state restarts where the segment changes: without the runs, the restart reads as a step of 39 robust
    sigmas (trial 0, 3 runs 0.05 s apart); with them, 6.0, below STEP_SIGMA (13)."""
    from asami_prob.diagnostics import STEP_SIGMA
    from asami_prob.timing import reading_step_change

    log = several_runs(0, gap=0.05)
    fitted = kalman().fit(log)
    with_runs = reading_step_change(fitted, log.events())[0]
    fitted.runs_ = np.array([0])
    without = reading_step_change(fitted, log.events())[0]
    assert with_runs < STEP_SIGMA < without, (with_runs, without)


@pytest.mark.parametrize("cls", [KalmanASAMI, ClassicASAMI])
def test_both_engines_restart_alike(cls):
    log = several_runs(2, each=15.0)
    auto = cls(Polynomial(3), Polynomial(4)).fit(log)
    readable = cls(Polynomial(3), Polynomial(4), engine="python").fit(log)
    x = np.linspace(20.0, 50.0, 7)
    np.testing.assert_allclose(readable.sensor_model(x), auto.sensor_model(x), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(readable.history.state, auto.history.state, rtol=1e-9, atol=1e-9)


def test_a_robust_fit_of_several_runs_restarts_and_leaves_the_clock_alone():
    """robust=True checks the readings' clock (estimators/robust_timing.py) on a log of one run only: each run's
    clock may have restarted, so a several-run log keeps its times (clock_rate_ None) and its runs."""
    log = several_runs(0)
    fitted = KalmanASAMI(Polynomial(3), Polynomial(4), robust=True).fit(log)
    assert fitted.runs_.size == 3 and fitted.clock_rate_ is None
    assert np.isfinite(fitted.sensor_model.coefficients).all()
