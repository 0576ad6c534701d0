"""The plant structure chosen from the log (asami_prob.structure)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import drift_time_constant
from asami_prob.models import Polynomial
from asami_prob.sims import Temperature
from asami_prob.structure import (
    CandidateScore,
    Structure,
    StructureChoice,
    choose_structure,
    default_candidates,
    parse_structure,
    structure_of,
)

COMMAND, DRIFT = Structure(), Structure(drift=Polynomial(1))


@pytest.fixture(scope="module")
def plain_log():
    """The temperature block without drift and without lags: dW/dt = A(c) exactly."""
    return Temperature(lag=0.0).simulate(1800.0, seed=6101)


@pytest.fixture(scope="module")
def cooling_log():
    """The temperature block with Newton cooling (tau 253 s) and no lag, long enough to tell (3600 s)."""
    return Temperature(state_dependent=True, lag=0.0).simulate(3600.0, seed=6102)


@pytest.fixture(scope="module")
def drift_fit(cooling_log):
    return KalmanASAMI(Polynomial(3), Polynomial(4), **DRIFT.options()).fit(cooling_log)


@pytest.fixture(scope="module")
def auto_plain(plain_log):
    return choose_structure(plain_log)


@pytest.fixture(scope="module")
def auto_cooling(cooling_log):
    return choose_structure(cooling_log)


# ---- the Structure object ----------------------------------------------------------------------


def test_structure_names_options_and_parsing():
    assert COMMAND.name == "command" and str(DRIFT) == "drift:poly:1"
    assert COMMAND.options() == {"drift": None} and DRIFT.options()["drift"] == Polynomial(1)
    assert COMMAND.n_parameters == 0 and Structure(drift=Polynomial(2)).n_parameters == 2
    assert parse_structure("drift") == DRIFT == parse_structure(" Drift:poly:1 ")
    assert parse_structure("command") == COMMAND
    assert structure_of(KalmanASAMI(Polynomial(3), Polynomial(4), drift=Polynomial(1))) == DRIFT
    assert default_candidates() == (COMMAND, DRIFT)
    with pytest.raises(dataclasses_frozen()):
        DRIFT.drift = None


def dataclasses_frozen():
    import dataclasses

    return dataclasses.FrozenInstanceError


@pytest.mark.parametrize("text", ["auto", "drift:poly:0", "drift:poly:9", "drift:rbf:3", "linear", ""])
def test_parse_structure_refuses_other_forms(text):
    with pytest.raises(ValueError, match="plant must be"):
        parse_structure(text)


def test_structure_refuses_a_drift_that_is_not_a_basis():
    with pytest.raises(TypeError, match="drift must be a Basis"):
        Structure(drift=1)


# ---- each structure recovers its own simulated truth ----------------------------------------------


def test_command_only_recovers_a_command_only_truth(plain_log):
    from asami_prob.evaluation import evaluate

    truth = Temperature(lag=0.0).ground_truth()
    fit = KalmanASAMI(Polynomial(3), Polynomial(4), **COMMAND.options()).fit(plain_log)
    e = evaluate(fit.sensor_model, fit.action_model, truth)
    assert e.success
    assert e.sensor_error < 0.02 * truth.state_range  # 2 % of the range (the success rule allows 10 %)


def test_drift_recovers_newton_cooling(drift_fit):
    """The drift structure on a cooling log without lag: the time constant within 10 % of the truth's 253 s."""
    domain = Temperature(state_dependent=True, lag=0.0)
    fit = drift_fit
    tau = drift_time_constant(fit.drift_model, fit.drift_model.basis.domain)
    assert abs(tau / domain.time_constant - 1.0) < 0.10


# ---- auto ----------------------------------------------------------------------------------------


def test_auto_keeps_command_only_on_a_command_only_log(auto_plain):
    assert auto_plain.plant_ == COMMAND
    assert auto_plain.get_params()["drift"] is None
    assert set(auto_plain.structure_scores_) == {"command", "drift:poly:1"}


def test_auto_picks_drift_on_a_log_long_enough_to_tell(auto_cooling):
    assert auto_cooling.plant_ == DRIFT
    choice = auto_cooling.structure_choice_
    assert choice.best == DRIFT
    # the command-only plant's free run is beyond the statistics (the rule's threshold)
    assert choice.score_of("command").z > choice.threshold


def test_auto_refits_the_chosen_structure_on_the_whole_log(auto_cooling, drift_fit):
    direct = drift_fit
    grid = np.linspace(*direct.sensor_model.basis.domain, 7)
    np.testing.assert_array_equal(auto_cooling.sensor_model(grid), direct.sensor_model(grid))


def test_report_lists_every_candidate_and_the_rule(auto_cooling):
    text = str(auto_cooling.structure_choice_)
    lines = text.splitlines()
    assert lines[0].startswith("plant structure chosen from the log: drift:poly:1")
    assert "by the free-run squared error" in lines[0]
    assert any(line.strip().startswith("command") for line in lines[2:])
    assert any("drift:poly:1" in line and "<- chosen" in line for line in lines[2:])
    assert "standard errors" in lines[-1]
    d = auto_cooling.structure_choice_.to_dict()
    assert d["chosen"] == "drift:poly:1" and [s["structure"] for s in d["scores"]] == ["command", "drift:poly:1"]
    for s in auto_cooling.structure_choice_.scores:
        assert isinstance(s, CandidateScore) and s.n_scored > 0 and math.isfinite(s.rmse)


def test_same_log_same_choice_bit_for_bit(plain_log, auto_plain):
    again = choose_structure(plain_log)
    a, b = auto_plain.structure_choice_, again.structure_choice_
    assert a == b  # every score equal (wall times are not compared)
    grid = np.linspace(*again.action_model.basis.domain, 9)
    np.testing.assert_array_equal(again.action_model(grid), auto_plain.action_model(grid))


def test_a_failing_candidate_is_reported_not_raised(plain_log):
    """drift:poly:2 may overflow or run away: the choice goes on with the others and says why."""
    fitted = choose_structure(plain_log, candidates=["command", "drift:poly:2"])
    assert fitted.plant_ == COMMAND
    assert isinstance(fitted.structure_choice_, StructureChoice)


def test_classic_and_a_prototype_estimator(plain_log):
    proto = KalmanASAMI(Polynomial(2), Polynomial(3), gate=5.0)
    fitted = choose_structure(plain_log, candidates=[COMMAND], estimator=proto)
    assert fitted.sensor_model.basis.degree == 2 and fitted.gate == 5.0 and proto.drift is None
    classic = choose_structure(plain_log, candidates=[COMMAND], estimator="classic")
    assert isinstance(classic, ClassicASAMI) and classic.plant_ == COMMAND


# ---- bad arguments -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"holdout": 0.0}, ValueError, "holdout"),
        ({"holdout": 1.5}, ValueError, "holdout"),
        ({"holdout": "a"}, ValueError, "holdout"),
        ({"threshold": -1.0}, ValueError, "threshold"),
        ({"margin": math.nan}, ValueError, "margin"),
        ({"criterion": "aic"}, ValueError, "criterion"),
        ({"estimator": "batch"}, ValueError, "estimator"),
        ({"estimator": 3}, TypeError, "estimator"),
        ({"candidates": []}, ValueError, "candidates"),
        ({"candidates": [COMMAND, COMMAND]}, ValueError, "candidates"),
        ({"candidates": [3]}, TypeError, "candidates"),
        ({"candidates": ["quadratic"]}, ValueError, "plant must be"),
    ],
)
def test_bad_arguments_name_the_parameter(plain_log, kwargs, error, match):
    with pytest.raises(error, match=match):
        choose_structure(plain_log, **kwargs)


def test_bad_log():
    with pytest.raises(TypeError, match="log"):
        choose_structure([1, 2, 3])


# ---- the CLI -------------------------------------------------------------------------------------


def test_cli_plant_flags(tmp_path, plain_log, capsys):
    from asami_prob.cli import main

    path = tmp_path / "log.csv"
    plain_log.to_csv(path)
    assert main(["fit", str(path), "--plant", "auto"]) == 0
    out = capsys.readouterr().out
    assert "plant structure chosen from the log: command" in out
    assert main(["fit", str(path), "--plant", "drift:poly:1"]) == 0
    assert "drift=Polynomial(degree=1" in capsys.readouterr().out
    assert main(["fit", str(path), "--plant", "auto", "--drift", "poly:1"]) == 2
    assert "--plant or --drift, not both" in capsys.readouterr().err
    assert main(["fit", str(path), "--plant", "auto", "--estimator", "batch"]) == 2
    with pytest.raises(SystemExit):
        main(["fit", str(path), "--plant", "cubic"])
