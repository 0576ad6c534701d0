"""The oracle ratio reported by the trials, the protocols and the sweeps (issue 23).

The oracle is the learned models' bases fitted by least squares to the same log with the true
state known (``asami_prob.evaluation.oracle_fit``); these tests check that the experiments
compute it for each trial from the right bases and log, carry it through the summaries, the
store (inf kept) and the sweep's random-machine domains, and that an older store still opens.
"""

from __future__ import annotations

import math
import sqlite3
from functools import partial

import numpy as np
import pandas as pd
import pytest

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import evaluate, oracle_fit
from asami_prob.experiments import ResultStore
from asami_prob.experiments.protocol import oracle_figures, oracle_pair
from asami_prob.experiments.store import ADDED_TRIAL_COLUMNS
from asami_prob.experiments.sweep import Sweep, format_summary, load_sweep, summarise_sweep, sweep_from_config
from asami_prob.experiments.sweep_core import random_machines
from asami_prob.experiments.trials import TrialSpec, median, quantile, run_trial
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo, RandomMachine, Temperature

S, A = Polynomial(3), Polynomial(4)


# ---- the trial's oracle ---------------------------------------------------------------------
@pytest.mark.parametrize("make", [partial(KalmanASAMI, S, A), partial(KalmanASAMI, S, A, drift=Polynomial(1))])
def test_a_trial_is_evaluated_with_the_oracle_of_its_own_log(make):
    """The trial's oracle figures are those of oracle_fit on the same log and bases, to the bit."""
    domain = Temperature(state_dependent=True)
    result = run_trial(TrialSpec(domain, make, 1200.0, seed=3))
    assert result.oracle_reason == ""
    log = domain.simulate(1200.0, 3)
    estimator = make().fit(log)
    drift = estimator.get_params()["drift"]
    oracle = oracle_fit(log, estimator.sensor_model.basis, estimator.action_model.basis, drift)
    expected = evaluate(estimator.sensor_model, estimator.action_model, domain.ground_truth(), oracle=oracle)
    assert result.evaluation == expected
    assert math.isfinite(expected.sensor_oracle_ratio) and expected.sensor_oracle_ratio > 0


def test_a_log_without_its_state_gives_no_oracle_and_says_why():
    from asami_prob.experiments.trials import trial_oracle
    from asami_prob.log import Log

    log = Aibo().simulate(30.0, 1)
    estimator = KalmanASAMI(S, A).fit(log)
    bare = Log(t=log.t, command=log.command, observation=log.observation)
    oracle, reason = trial_oracle(bare, estimator)
    assert oracle is None and "no true state" in reason


# ---- quantiles ---------------------------------------------------------------------------------
def test_quantile_is_numpys_on_finite_values_and_reads_inf_as_inf():
    rng = np.random.default_rng(5)
    for n in (1, 2, 7, 40):
        values = rng.lognormal(size=n)
        for q in (0.0, 0.1, 0.5, 0.9, 1.0):
            assert quantile(values, q) == pytest.approx(float(np.quantile(values, q)), rel=1e-12)
    assert median([1.0, 2.0, math.inf]) == 2.0
    assert quantile([1.0, 2.0, math.inf], 0.9) == math.inf  # numpy gives NaN here
    assert median([1.0, math.nan, 3.0]) == 2.0  # NaN (no oracle) is left out
    assert math.isnan(median([math.nan]))
    with pytest.raises(ValueError, match="q must lie"):
        quantile([1.0], 1.5)


def _result(sensor_ratio, action_ratio, reason=""):
    from types import SimpleNamespace

    return SimpleNamespace(evaluation=SimpleNamespace(sensor_oracle_ratio=sensor_ratio,
                                                      action_oracle_ratio=action_ratio), oracle_reason=reason)


def test_oracle_figures_by_hand():
    results = [_result(1.0, 2.0), _result(3.0, 4.0), _result(math.inf, 1.0), _result(math.nan, math.nan, "none")]
    figures = oracle_figures(results)
    assert figures["sensor_oracle_ratio_median"] == 3.0  # of 1, 3, inf
    assert figures["sensor_oracle_ratio_p90"] == math.inf
    assert figures["action_oracle_ratio_median"] == 2.0
    assert figures["action_oracle_ratio_p90"] == pytest.approx(np.quantile([1.0, 2.0, 4.0], 0.9))
    assert figures["oracle_trials"] == 3
    assert oracle_pair(figures) == "3.00, 2.00"
    assert oracle_pair({}) == "n/a"  # a summary without them (an older JSON)


# ---- the sweep -----------------------------------------------------------------------------------
def test_random_domain_table_expands_into_machines_keyed_by_seed():
    machines = random_machines(6004, 2)
    assert [key for _, key in machines] == ["RandomMachine(6004)", "RandomMachine(6005)"]
    assert machines[0][0].spec == RandomMachine(6004).spec
    for bad, message in [({"name": "random", "first": 6000}, "needs first"),
                         ({"name": "random", "first": 6000, "count": 0}, "count must lie"),
                         ({"name": "random", "first": -1, "count": 2}, "non-negative"),
                         ({"name": "random", "first": 6000, "count": 2, "lag": 1}, "nothing else"),
                         ("random", "is a table")]:
        with pytest.raises(ValueError, match=message):
            Sweep([("k", partial(KalmanASAMI, S, A))], [bad], seeds=1)
    config = {"domains": [{"name": "random", "first": 6000, "count": 2}], "duration": 60.0,
              "configuration": [{"label": "k", "estimator": "kalman"}]}
    with pytest.raises(ValueError, match="duration: random machines run their own"):
        sweep_from_config(config)


def test_a_random_machine_given_as_an_object_is_keyed_by_its_spec():
    sweep = Sweep([("k", partial(KalmanASAMI, S, A))], [RandomMachine(6004), RandomMachine(6005)], seeds=1)
    keys = [key[4] for key in sweep.keys()]
    assert keys[0].startswith("RandomMachine(spec=MachineSpec(") and keys[0] != keys[1]


def test_sweep_on_random_machines_stores_oracle_ratios_and_summarises_by_family(tmp_path):
    """A short sweep: one machine of a small log, two estimators; the oracle figures reach the store."""
    sweep = Sweep([("kalman", partial(KalmanASAMI, S, A)), ("classic", partial(ClassicASAMI, S, A))],
                  [{"name": "random", "first": 6004, "count": 1}, "aibo"], seeds=1, duration=None, snapshots=3)
    store = tmp_path / "r.sqlite"
    frame = sweep.run(store=store)
    finals = frame[frame["final"]]
    machine = finals[finals["domain"] == RandomMachine.name]
    assert set(machine["domain_repr"]) == {"RandomMachine(6004)"}
    assert set(machine["family"]) == {RandomMachine(6004).family}
    assert set(finals[finals["domain"] == "aibo"]["family"]) == {""}
    assert machine["duration"].iloc[0] == pytest.approx(RandomMachine(6004).trial_duration)
    assert finals["sensor_oracle_ratio"].notna().all() and (finals["oracle_reason"] == "").all()
    again = load_sweep(store)  # the store alone gives the same figures
    pd.testing.assert_series_equal(again[again["final"]]["sensor_oracle_ratio"].reset_index(drop=True),
                                   finals["sensor_oracle_ratio"].reset_index(drop=True))
    summary = summarise_sweep(frame)
    rows = summary[summary["domain"] == RandomMachine.name]
    assert sorted(rows["family"]) == sorted([RandomMachine(6004).family, "all"] * 2)
    kalman_all = rows[(rows["configuration"] == "kalman") & (rows["family"] == "all")].iloc[0]
    expected = machine[machine["configuration"] == "kalman"]["sensor_oracle_ratio"].iloc[0]
    assert kalman_all.sensor_oracle_ratio_median == expected and kalman_all.oracle_trials == 1
    text = format_summary(summary)
    assert "S x oracle" in text and f"random-machine, {RandomMachine(6004).family}" in text


def _trial(**extra):
    key = dict(configuration="c", settings="C()", domain="aibo", state_dependent=False, domain_repr="Aibo()",
               seed="0/0", duration=30.0)
    return dict(key, params="{}", sensor_floor=1.0, action_floor=1.0, fit_seconds=0.1, trial_seconds=0.2,
                n_observations=10, success=False, reason="r", **extra)


SNAP = dict(snapshot=0, final=True, t=30.0, sensor_error=2.0, action_error=1.0, scale_consistency=0.0, success=False)


def test_store_keeps_an_infinite_oracle_ratio_and_nulls_a_missing_one(tmp_path):
    with ResultStore(tmp_path / "s.sqlite") as store:
        store.write_trial(_trial(sensor_oracle_ratio=math.inf, action_oracle_ratio=np.float64(2.5), family="power"),
                          [SNAP])
        store.write_trial(dict(_trial(), seed="0/1"), [SNAP])  # written without the oracle columns
    frame = load_sweep(tmp_path / "s.sqlite")
    assert frame["sensor_oracle_ratio"].iloc[0] == math.inf and frame["action_oracle_ratio"].iloc[0] == 2.5
    assert frame["family"].tolist() == ["power", ""]
    assert math.isnan(frame["sensor_oracle_ratio"].iloc[1])


def test_a_store_written_before_the_oracle_columns_opens_and_reads(tmp_path):
    """The first schema's trials table (no oracle columns): opened, given them, its trials NaN there."""
    from asami_prob.experiments.store import SCHEMA

    path = tmp_path / "old.sqlite"
    old = SCHEMA
    for column in ADDED_TRIAL_COLUMNS:
        old = "\n".join(line for line in old.splitlines() if not line.strip().startswith(column + " "))
    db = sqlite3.connect(path)
    db.executescript(old)
    db.execute("INSERT INTO meta VALUES ('schema_version', '1')")
    db.commit()
    db.close()
    assert "sensor_oracle_ratio" not in {r[1] for r in sqlite3.connect(path).execute("PRAGMA table_info(trials)")}
    with ResultStore(path) as store:
        store.write_trial(_trial(), [SNAP])
    with ResultStore(path) as store:  # a second open finds the columns there
        assert store.count() == 1
    frame = load_sweep(path)
    assert math.isnan(frame["sensor_oracle_ratio"].iloc[0]) and frame["oracle_reason"].iloc[0] == ""
    summary = summarise_sweep(frame)
    assert math.isnan(summary["sensor_oracle_ratio_median"].iloc[0]) and summary["oracle_trials"].iloc[0] == 0


def test_random_machines_are_summarised_by_family_with_convergence_in_fractions_of_each_trial():
    """Two machines of one family, logs of 20 and 100 time units, each converging at half its log."""
    rows = []
    for seed, duration, ratio in (("a", 20.0, 1.0), ("b", 100.0, math.inf)):
        for i, r in enumerate([5.0, 1.5, 1.2]):
            rows.append(dict(configuration="k", settings="K()", domain="random-machine", state_dependent=False,
                             domain_repr=f"RandomMachine({seed})", duration=duration, seed="0/0", snapshot=i,
                             final=i == 2, t=duration * i / 2, sensor_ratio=r, action_ratio=r, success=i == 2,
                             fit_seconds=1.0, family="power", sensor_oracle_ratio=ratio if i == 2 else math.nan,
                             action_oracle_ratio=2.0 if i == 2 else math.nan))
    summary = summarise_sweep(pd.DataFrame(rows))
    assert list(summary["family"]) == ["power", "all"]
    row = summary.iloc[0]
    assert row.trials == 2 and row.converged == 2 and row.convergence_median == 0.5
    assert row.sensor_oracle_ratio_median == math.inf  # of 1 and inf: numpy's linear median, inf read as inf
    assert row.action_oracle_ratio_median == 2.0 and math.isnan(row.duration)
    assert "50% [50-50%]" in format_summary(summary)
