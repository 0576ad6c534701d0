"""Logs made of several runs: fitting them run by run against one run of the same length, and as one run.

A log of three runs of one simulated Aibo (three simulations of ``--each`` seconds, seeds 10 s, 10 s + 1,
10 s + 2 for trial s, started in :data:`STARTS` (mm from the beacon: far, near, middle; the machine is the
same); ``--gap`` seconds between them, a ``segment`` column 0, 1, 2) is fitted three ways: run by run (the segment column), as one run (the segment column
dropped: the state jumps at each restart), and against one simulation of the same total length (seed 10 s).
Then the gap option: the same three runs without the segment column, fitted with and without
``Screening(gap_restarts=True)``; and one continuous run with its events of [60, 70) s dropped (the logging
stopped, the machine did not), with and without it. Errors are the evaluation's (against the truth).

    python benchmarks/several_runs.py --trials 10

prints one line per trial and estimator, and the medians and the largest ratios at the end.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from asami_prob import Log, validate
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import evaluate
from asami_prob.models import Polynomial
from asami_prob.screening import Screening
from asami_prob.sims import Aibo

#: The start states of the three runs: bands of the Aibo's initial distance (its default draws from 1800-3000 mm).
STARTS = ((2800.0, 3000.0), (1800.0, 2000.0), (2300.0, 2500.0))

ESTIMATORS = {"kalman": lambda: KalmanASAMI(Polynomial(3), Polynomial(4)),
              "classic": lambda: ClassicASAMI(Polynomial(3), Polynomial(4))}


def several_runs(seed: int, parts: int = 3, each: float = 50.0, gap: float = 30.0) -> Log:
    """``parts`` simulations of ``each`` seconds, from the bands of :data:`STARTS`, one after the other with ``gap``
    seconds between, a segment column."""
    columns = {"t": [], "command": [], "observation": [], "state": [], "segment": []}
    offset = 0.0
    for k in range(parts):
        log = Aibo(initial_distance=STARTS[k % len(STARTS)]).simulate(each, 10 * seed + k)
        t = log.t - log.t[0] + offset
        for name, values in (("t", t), ("command", log.command), ("observation", log.observation),
                             ("state", log.state), ("segment", np.full(t.size, float(k)))):
            columns[name].append(values)
        offset = float(t[-1]) + gap
    return Log(**{name: np.concatenate(v) for name, v in columns.items()})


def without_segment(log: Log) -> Log:
    return Log(t=log.t, command=log.command, observation=log.observation, state=log.state)


def dropout(log: Log, start: float, stop: float) -> Log:
    """The log without its events in [start, stop) (the logging stopped; the machine ran on)."""
    keep = ~((log.t >= start) & (log.t < stop))
    return Log(t=log.t[keep], command=log.command[keep], observation=log.observation[keep], state=log.state[keep])


def errors(estimator, truth) -> tuple[float, float]:
    e = evaluate(estimator.sensor_model, estimator.action_model, truth)
    return e.sensor_error, e.action_error


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--first", type=int, default=0)
    parser.add_argument("--each", type=float, default=50.0)
    parser.add_argument("--gap", type=float, default=30.0)
    args = parser.parse_args(argv)
    domain = Aibo()
    truth = domain.ground_truth()
    restart = Screening(gap_restarts=True)
    rows = {name: [] for name in ESTIMATORS}
    warnings.simplefilter("ignore")
    for seed in range(args.first, args.first + args.trials):
        log = several_runs(seed, 3, args.each, args.gap)
        flat = without_segment(log)
        single = domain.simulate(3 * args.each, 10 * seed)
        dropped = dropout(single, 60.0, 70.0)
        for name, make in ESTIMATORS.items():
            row = dict(runs=errors(make().fit(log), truth), as_one=errors(make().fit(flat), truth),
                       single=errors(make().fit(single), truth),
                       gaps_restart=errors(make().fit(flat, screening=restart), truth),
                       dropout_on=errors(make().fit(dropped, screening=restart), truth),
                       dropout_off=errors(make().fit(dropped), truth))
            rows[name].append(row)
            print(seed, name, "  ".join(f"{k} {v[0]:.1f}/{v[1]:.1f}" for k, v in row.items()), flush=True)
    print("sensor/action error: medians over trials; ratio = runs / single (median, largest)")
    ratios = {name: np.array([np.divide(r["as_one"], r["runs"]) for r in trials]) for name, trials in rows.items()}
    for name, ratio in ratios.items():
        print(f"{name} as_one / runs: sensor median {np.median(ratio[:, 0]):.2f} (min {ratio[:, 0].min():.2f}),"
              f" action median {np.median(ratio[:, 1]):.2f} (min {ratio[:, 1].min():.2f})")
    for name, trials in rows.items():
        med = {k: np.median([r[k] for r in trials], axis=0) for k in trials[0]}
        ratio = np.array([np.divide(r["runs"], r["single"]) for r in trials])
        print(name, "  ".join(f"{k} {v[0]:.1f}/{v[1]:.1f}" for k, v in med.items()),
              f"  runs/single sensor {np.median(ratio[:, 0]):.2f} (max {ratio[:, 0].max():.2f})"
              f" action {np.median(ratio[:, 1]):.2f} (max {ratio[:, 1].max():.2f})")
    log = several_runs(args.first, 3, args.each, args.gap)  # validate: the Kalman fit's free run, run by run
    for label, fitted_on in (("run by run", log), ("as one run", without_segment(log))):
        v = validate(ESTIMATORS["kalman"]().fit(fitted_on), fitted_on)
        m, p = v.score_of("models"), v.score_of("persistence")
        print(f"trial {args.first}, kalman, {label}: free-run RMSE {m.free_rmse:.3g} (persistence {p.free_rmse:.3g}),"
              f" {v.k:.3g} s ahead {m.k_rmse:.3g} (persistence {p.k_rmse:.3g}); warnings {list(v.codes)}")


if __name__ == "__main__":
    main()
