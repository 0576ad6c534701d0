"""Sweeps: the tidy frame, the SQLite store (resume, kill, concurrent writers), executors, statistics, the CLI."""

from __future__ import annotations

import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from asami_prob.cli import main
from asami_prob.estimators import ClassicASAMI, KalmanASAMI, ScalarFusedASAMI
from asami_prob.experiments import ResultStore, Sweep, learning_curves, load_sweep, summarise_sweep, wilson_interval
from asami_prob.experiments.sweep import FRAME_COLUMNS, convergence_time, load_config
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo, Temperature

ROOT = Path(__file__).resolve().parents[1]
S, A = Polynomial(3), Polynomial(4)
TIMING = ["fit_seconds", "trial_seconds"]


class CubicClassic(ClassicASAMI):
    """A class as a factory: every argument has a default."""

    def __init__(self, sensor=Polynomial(3), action=Polynomial(4), a0="identity", snapshot_interval=10.0):
        super().__init__(sensor, action, a0=a0, snapshot_interval=snapshot_interval)


def small_sweep(**kw):
    kw.setdefault("seeds", 2)
    kw.setdefault("duration", 30.0)
    kw.setdefault("snapshots", 3)
    return Sweep(
        [("classic", lambda: ClassicASAMI(S, A)), ("fused", partial(ScalarFusedASAMI, S, A))], ["aibo"], **kw
    )


def test_frame_shape_and_columns():
    frame = small_sweep().run()
    assert list(frame.columns) == list(FRAME_COLUMNS)
    # 2 configurations x 1 domain x 2 seeds, 3 snapshots (0, 10, 20 s) + the final models each
    assert len(frame) == 2 * 2 * 4
    assert frame["final"].sum() == 4
    assert set(frame["seed"]) == {"0/0", "0/1"}
    for _, trial in frame.groupby(["configuration", "seed"]):
        assert list(trial["snapshot"]) == [0, 1, 2, 3] and list(trial["final"]) == [False, False, False, True]
        assert trial["t"].is_monotonic_increasing and trial["t"].iloc[-1] > 29.0
    final = frame[frame["final"]]
    assert np.allclose(final["sensor_ratio"], final["sensor_error"] / final["sensor_floor"], equal_nan=True)
    assert (final["sensor_floor"].round(1) == 48.8).all() and (final["action_floor"].round(1) == 17.2).all()
    assert (final["success"] == final["trial_success"]).all()
    assert (frame["fit_seconds"] > 0).all()
    settings = frame.groupby("configuration")["settings"].first()
    assert settings["classic"].startswith("ClassicASAMI(") and "snapshot_interval=10.0" in settings["classic"]
    assert settings["fused"].startswith("ScalarFusedASAMI(")
    assert frame["state_dependent"].dtype == bool and all(isinstance(s, str) for s in frame["seed"])


def test_any_factory_domains_and_seeds():
    sweep = Sweep(
        [("lambda", lambda: ClassicASAMI(S, A)), ("partial", partial(ClassicASAMI, S, A)), ("class", CubicClassic)],
        ["aibo", Temperature(state_dependent=True), {"name": "temperature"}],
        seeds=[3, 5],
        duration=30.0,
        snapshots=15.0,
    )
    frame = sweep.run()
    final = frame[frame["final"]]
    assert len(final) == 3 * 3 * 2
    assert set(final["seed"]) == {"3", "5"}
    pairs = set(zip(final["domain"], final["state_dependent"]))
    assert pairs == {("aibo", False), ("temperature", True), ("temperature", False)}
    # the same factory three ways gives the same numbers
    a = final[final["configuration"] == "lambda"]["sensor_error"].to_numpy()
    b = final[final["configuration"] == "partial"]["sensor_error"].to_numpy()
    c = final[final["configuration"] == "class"]["sensor_error"].to_numpy()
    assert np.array_equal(a, b, equal_nan=True) and np.array_equal(a, c, equal_nan=True)
    # domain default duration
    assert next(Sweep([("c", CubicClassic)], ["aibo"], seeds=1).tasks()).duration == 150.0


def test_bad_factories_fail_before_any_trial():
    with pytest.raises(TypeError, match="'bad'"):
        Sweep([("bad", lambda: 3)], ["aibo"], seeds=1)
    with pytest.raises(ValueError, match="unique"):
        Sweep([("a", CubicClassic), ("a", CubicClassic)], ["aibo"], seeds=1)
    with pytest.raises(ValueError, match="unknown domain"):
        Sweep([("a", CubicClassic)], ["mars"], seeds=1)


def test_store_resume_no_duplicates_and_rebuild(tmp_path):
    path = tmp_path / "r.sqlite"
    calls = []
    first = small_sweep().run(store=path, progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (4, 4)
    calls.clear()
    again = small_sweep().run(store=path, progress=lambda done, total: calls.append((done, total)))
    assert calls == []  # every trial was skipped
    pd.testing.assert_frame_equal(first, again)
    pd.testing.assert_frame_equal(first, load_sweep(path))  # the frame from the store alone
    # a larger sweep runs only the new seeds
    bigger = small_sweep(seeds=3).run(store=path, progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (2, 2) and bigger["final"].sum() == 6
    with ResultStore(path) as store:
        assert store.count() == 6 and store.integrity() == "ok"
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    with pytest.raises(sqlite3.IntegrityError):  # the UNIQUE key
        db.execute("INSERT INTO trials (configuration, settings, domain, state_dependent, domain_repr, seed, duration) "
                   "SELECT configuration, settings, domain, state_dependent, domain_repr, seed, duration FROM trials LIMIT 1")
    db.close()


SCRIPT = """
import sys
from functools import partial
from asami_prob.estimators import KalmanASAMI
from asami_prob.experiments import Sweep
from asami_prob.models import Polynomial
seeds = [int(s) for s in sys.argv[2].split(",")]
Sweep([("kalman", partial(KalmanASAMI, Polynomial(3), Polynomial(4)))], ["aibo"], seeds=seeds,
      duration=float(sys.argv[3]), snapshots=3).run(store=sys.argv[1])
"""


def _start(path, seeds, duration):
    return subprocess.Popen(
        [sys.executable, "-c", SCRIPT, str(path), ",".join(map(str, seeds)), str(duration)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )


def _count(path) -> int:
    try:
        db = sqlite3.connect(path, timeout=10)
        try:
            return db.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
        finally:
            db.close()
    except sqlite3.OperationalError:  # not created yet
        return 0


def test_killed_sweep_loses_no_finished_trial(tmp_path):
    path = tmp_path / "r.sqlite"
    seeds = list(range(20))
    process = _start(path, seeds, 150.0)
    deadline = time.time() + 60
    while _count(path) < 2 and time.time() < deadline and process.poll() is None:
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    killed_at = _count(path)
    assert 2 <= killed_at < len(seeds), "killed mid-sweep"
    with ResultStore(path) as store:
        assert store.integrity() == "ok"
    frame = load_sweep(path)
    assert frame["final"].sum() == killed_at
    assert (frame.groupby("seed").size() == 4).all()  # every stored trial complete: 3 snapshots + final
    process = _start(path, seeds, 150.0)  # resume
    assert process.wait(timeout=120) == 0, process.stderr.read().decode()
    frame = load_sweep(path)
    final = frame[frame["final"]]
    assert len(final) == len(seeds) and not final["seed"].duplicated().any()
    assert _count(path) == len(seeds)


def test_two_concurrent_writers(tmp_path):
    path = tmp_path / "r.sqlite"
    first = _start(path, range(0, 10), 30.0)
    second = _start(path, range(5, 15), 30.0)  # overlapping seeds 5..9
    assert first.wait(timeout=120) == 0, first.stderr.read().decode()
    assert second.wait(timeout=120) == 0, second.stderr.read().decode()
    with ResultStore(path) as store:
        assert store.integrity() == "ok" and store.count() == 15
    frame = load_sweep(path)
    assert sorted(frame[frame["final"]]["seed"].astype(int)) == list(range(15))
    assert (frame.groupby("seed").size() == 4).all()


def _numbers(frame):
    return frame.drop(columns=TIMING).sort_values(["configuration", "seed", "snapshot"]).reset_index(drop=True)


def test_executors_give_the_same_numbers(tmp_path):
    from distributed import Client, LocalCluster

    serial = _numbers(small_sweep().run())
    with ProcessPoolExecutor(2) as pool:
        pd.testing.assert_frame_equal(serial, _numbers(small_sweep().run(executor=pool)))
    # a real cluster of worker processes (tasks and results pickled across), then a scheduler address
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            pd.testing.assert_frame_equal(serial, _numbers(small_sweep().run(executor=client)))
        by_address = small_sweep().run(executor=cluster.scheduler_address, store=tmp_path / "d.sqlite")
        pd.testing.assert_frame_equal(serial, _numbers(by_address))
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        with Client(cluster) as client:  # and threads in this process
            pd.testing.assert_frame_equal(serial, _numbers(small_sweep().run(executor=client)))


def test_wilson_interval_against_its_formula():
    z = 1.959963984540054
    for k, n in [(0, 10), (3, 10), (10, 10), (7, 40)]:
        p = k / n
        centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
        half = z / (1 + z**2 / n) * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
        low, high = wilson_interval(k, n)
        assert low == pytest.approx(max(0.0, centre - half), abs=1e-12)
        assert high == pytest.approx(min(1.0, centre + half), abs=1e-12)
    assert wilson_interval(3, 10) == pytest.approx((0.1078, 0.6032), abs=1e-4)  # the textbook figure


def _hand_frame():
    """4 trials of configuration 'c' on one domain, snapshots at 0, 10, 20 s and the final at 30 s."""
    rows = []
    # (seed, sensor ratios at the 4 steps, final success, final action ratio)
    trials = [
        ("0", [math.nan, 1.5, 1.8, 1.2], True, 2.0),   # within from 10 s on: converges at 10
        ("1", [5.0, 3.0, 1.9, 1.1], True, 4.0),        # at 20
        ("2", [1.0, 3.0, 2.5, 1.9], True, 3.0),        # back within at 30 (final)
        ("3", [1.0, 1.0, 1.0, 9.0], False, 50.0),      # leaves at the end: never
    ]
    for seed, ratios, success, action in trials:
        for i, r in enumerate(ratios):
            final = i == 3
            rows.append(dict(configuration="c", settings="C()", domain="aibo", state_dependent=False,
                             domain_repr="Aibo()", duration=30.0, seed=seed, snapshot=i, final=final, t=10.0 * i,
                             sensor_ratio=r, action_ratio=action if final else math.nan,
                             success=success if final else False, fit_seconds=1.0))
    return pd.DataFrame(rows)


def test_summary_statistics_by_hand():
    summary = summarise_sweep(_hand_frame(), threshold=2.0)
    assert len(summary) == 1
    row = summary.iloc[0]
    assert (row.trials, row.successes, row.divergences) == (4, 3, 1)
    assert row.divergence_rate == 0.25
    assert (row.divergence_low, row.divergence_high) == pytest.approx(wilson_interval(1, 4))
    assert row.converged == 3
    times = np.array([10.0, 20.0, 30.0])
    assert row.convergence_median == 20.0
    assert (row.convergence_q25, row.convergence_q75) == (np.quantile(times, 0.25), np.quantile(times, 0.75))
    assert row.sensor_ratio_mean == pytest.approx((1.2 + 1.1 + 1.9) / 3)
    assert row.sensor_ratio_median == pytest.approx(1.2)
    assert row.action_ratio_mean == pytest.approx(3.0) and row.action_ratio_median == 3.0
    assert math.isnan(convergence_time([0, 10], [1.0, 3.0], 2.0))


def test_learning_curves_by_hand():
    curves = learning_curves(_hand_frame())
    assert list(curves["step"]) == [0, 1, 2, 3] and list(curves["final"]) == [False, False, False, True]
    assert list(curves["n"]) == [3, 4, 4, 4]
    first = curves.iloc[0]
    assert first.sensor_ratio_mean == pytest.approx(7 / 3)
    assert first.sensor_ratio_q10 == pytest.approx(np.quantile([5.0, 1.0, 1.0], 0.1))
    last = curves.iloc[3]
    assert last.sensor_ratio_q90 == pytest.approx(np.quantile([1.2, 1.1, 1.9, 9.0], 0.9))
    assert last.action_ratio_mean == pytest.approx((2 + 4 + 3 + 50) / 4)


TOML = """
domains = ["aibo"]
seeds = 2
duration = 30.0
snapshots = 3

[[configuration]]
label = "classic"
estimator = "classic"
sensor = "poly:3"
action = "poly:4"

[[configuration]]
label = "kalman, constant A0"
estimator = "kalman"
a0 = "constant"
"""


def test_cli_sweep(tmp_path, capsys):
    config = tmp_path / "sweep.toml"
    config.write_text(TOML)
    store = tmp_path / "results.sqlite"
    assert main(["sweep", str(config), "--store", str(store)]) == 0
    out = capsys.readouterr().out
    assert "classic" in out and "kalman, constant A0" in out and "diverged" in out
    assert main(["sweep", str(config), "--store", str(store), "--executor", "process", "--jobs", "2"]) == 0
    assert capsys.readouterr().out.splitlines()[:3] == out.splitlines()[:3]
    frame = load_sweep(store)
    assert frame["final"].sum() == 4  # no duplicates after the second run
    assert set(frame["configuration"]) == {"classic", "kalman, constant A0"}
    assert "a0='constant'" in frame[frame["configuration"] == "kalman, constant A0"]["settings"].iloc[0]


@pytest.mark.parametrize(
    "text, message",
    [
        ('domains = ["aibo"\n', "bad TOML"),
        ('domains = ["aibo"]\n', "configuration"),
        ('domains = ["aibo"]\n[[configuration]]\nlabel = "x"\nestimator = "magic"\n', "unknown estimator"),
        ('domains = ["aibo"]\n[[configuration]]\nlabel = "x"\ngama = 0.9\n', "no setting 'gama'"),
        ('domains = ["aibo"]\n[[configuration]]\nlabel = "x"\ngamma = -1.0\n', "gamma must lie"),
        ('domains = ["aibo"]\n[[configuration]]\nlabel = "x"\nsensor = "poly:x"\n', "bad basis"),
        ('domains = ["mars"]\n[[configuration]]\nlabel = "x"\n', "unknown domain"),
        ('domains = ["aibo"]\nseeds = "many"\n[[configuration]]\nlabel = "x"\n', "seeds"),
        ('domains = ["aibo"]\ntrials = 3\n[[configuration]]\nlabel = "x"\n', "unknown key 'trials'"),
    ],
)
def test_cli_bad_config_one_line(tmp_path, capsys, text, message):
    config = tmp_path / "bad.toml"
    config.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_config(config)
    assert main(["sweep", str(config), "--store", str(tmp_path / "r.sqlite")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("asami-prob sweep: error: ") and message in err and err.count("\n") == 1


def test_a_trial_that_raises_is_a_recorded_failure_and_the_sweep_goes_on(tmp_path):
    """Classic ASAMI on 10 s logs with t_start = 20 s has no action model: each trial fails with its reason."""
    from asami_prob.estimators import ClassicASAMI, KalmanASAMI
    from asami_prob.experiments import Sweep
    from asami_prob.models import Polynomial

    sweep = Sweep(
        configurations=[("classic", lambda: ClassicASAMI(Polynomial(3), Polynomial(4), t_start=20.0)),
                        ("kalman", lambda: KalmanASAMI(Polynomial(3), Polynomial(4)))],
        domains=["aibo"], seeds=2, duration=10.0, snapshots=2,
    )
    frame = sweep.run(store=tmp_path / "s.sqlite")
    classic = frame[(frame.configuration == "classic") & frame.final]
    assert len(classic) == 2 and not classic.trial_success.any()
    assert classic.reason.str.contains("no action model yet").all()
    assert (frame.configuration == "kalman").any()


def test_batched_trials_give_the_numbers_of_single_trials():
    """A task is a batch of seeds fitted by fit_many; one trial per task gives the same numbers."""
    batched = small_sweep()
    assert batched.batch_size > 1
    single = small_sweep()
    single.batch_size = 1
    pd.testing.assert_frame_equal(_numbers(batched.run()), _numbers(single.run()))
    with pytest.raises(ValueError, match="batch_size must be a positive integer"):
        Sweep([("c", CubicClassic)], ["aibo"], seeds=1, batch_size=0)


def test_run_batch_is_run_trial_per_spec():
    from asami_prob.experiments import run_batch, run_trial
    from asami_prob.experiments.protocol import Fresh
    from asami_prob.experiments.trials import TrialSpec

    make = Fresh(ClassicASAMI(S, A))
    specs = [TrialSpec(Aibo(), make, 40.0, seed) for seed in (1, 2, 3)]
    for batched, spec in zip(run_batch(specs), specs):
        single = run_trial(spec)
        assert batched.evaluation == single.evaluation
        assert np.array_equal(batched.curve_sensor, single.curve_sensor, equal_nan=True)
    with pytest.raises(ValueError, match="must share"):
        run_batch([specs[0], TrialSpec(Aibo(), make, 30.0, 4)])
