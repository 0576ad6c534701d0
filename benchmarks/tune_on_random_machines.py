"""Defaults chosen on random machines: a small grid of settings over tuning-set machines (issue 23).

Each configuration is run on the same tuning machines (``RandomMachine(seed)``, seeds 5000-5999
only; the report set 6000 and up is never read here), each machine's log ``simulate(trial_duration,
seed=[seed, 1])`` as in ``benchmarks/random_machines.py``; the line per configuration gives the
median and 90th percentile of the sensor and action oracle ratios, the successes and the crashes.

Run::

    python benchmarks/tune_on_random_machines.py --grid classic-start --n 100 --jobs 2
    python benchmarks/tune_on_random_machines.py --grid kalman-noise --n 100 --jobs 2

``--list`` prints the grids. A configuration is a factory ``make(log) -> estimator``: a setting
stated in observations (classic's ramp-up) is emulated per log where the estimator has no such
option yet.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from functools import partial

import numpy as np

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.estimators.options import Lag
from asami_prob.evaluation import evaluate, oracle_fit
from asami_prob.models import Polynomial
from asami_prob.sims import RandomMachine

TUNING = range(5000, 6000)
S, A = Polynomial(3), Polynomial(4)


def _start_at_observation(n: int, log) -> float:
    """The time of the log's n-th reading since its first event (the ramp-up stated in readings)."""
    t = log.t[np.isfinite(log.observation)]
    return float(t[min(n, t.size) - 1] - log.t[0])


def _kalman(**kw):
    return lambda log: KalmanASAMI(S, A, **kw)


def _classic(**kw):
    return lambda log: ClassicASAMI(S, A, **kw)


def _classic_observations(n, **kw):
    return lambda log: ClassicASAMI(S, A, t_start=_start_at_observation(n, log), **kw)


GRIDS = {
    "classic-start": {
        "t_start=20 (log unit)": _classic(t_start=20.0),
        "default (t_start=None)": _classic(),
        "t_start=200 readings": _classic_observations(200),
        "t_start=100 readings": _classic_observations(100),
        "t_start=50 readings": _classic_observations(50),
        "t_start=400 readings": _classic_observations(400),
    },
    "kalman-default": {"default": _kalman()},
    "kalman": {
        "default": _kalman(),
        "switch_ratio=0.5": _kalman(switch_ratio=0.5),
        "switch_ratio=2": _kalman(switch_ratio=2.0),
        "measurement=state": _kalman(measurement="state"),
        "gate=8": _kalman(gate=8.0),
        "prior_std=100": _kalman(prior_std=100.0),
        "references 10/90 %": lambda log: KalmanASAMI(S, A, references=_references(log, 0.1, 0.9)),
        "references 40/60 %": lambda log: KalmanASAMI(S, A, references=_references(log, 0.4, 0.6)),
    },
    "kalman-references": {
        "references 25/75 % (default before)": _kalman(),
        "references 10/90 %": lambda log: KalmanASAMI(S, A, references=_references(log, 0.1, 0.9)),
        "references 5/95 %": lambda log: KalmanASAMI(S, A, references=_references(log, 0.05, 0.95)),
        "references 0/100 %": lambda log: KalmanASAMI(S, A, references=_references(log, 0.0, 1.0)),
        "10/90 % + switch_ratio=0.5": lambda log: KalmanASAMI(S, A, references=_references(log, 0.1, 0.9),
                                                               switch_ratio=0.5),
        "switch_ratio=0.5": _kalman(switch_ratio=0.5),
        "5/95 % + switch_ratio=0.5": lambda log: KalmanASAMI(S, A, references=_references(log, 0.05, 0.95),
                                                              switch_ratio=0.5),
        "10/90 % + switch_ratio=0.25": lambda log: KalmanASAMI(S, A, references=_references(log, 0.1, 0.9),
                                                                switch_ratio=0.25),
        "switch_ratio=0.25": _kalman(switch_ratio=0.25),
        "10/90 % + switch_ratio=0.1": lambda log: KalmanASAMI(S, A, references=_references(log, 0.1, 0.9),
                                                               switch_ratio=0.1),
    },
    "kalman-switch": {
        "default": _kalman(),
        "switch_ratio=1.5": _kalman(switch_ratio=1.5),
        "switch_ratio=2": _kalman(switch_ratio=2.0),
        "switch_ratio=3": _kalman(switch_ratio=3.0),
        "switch_ratio=5": _kalman(switch_ratio=5.0),
        "references 10/90 %": lambda log: KalmanASAMI(S, A, references=_references(log, 0.1, 0.9)),
        "10/90 % + switch_ratio=2": lambda log: KalmanASAMI(S, A, references=_references(log, 0.1, 0.9),
                                                             switch_ratio=2.0),
    },
    "kalman-lags": {
        "default": _kalman(),
        "lag: actuation learned": _kalman(lag=Lag(actuation="learn")),
        "lag: sensing learned": _kalman(lag=Lag(sensing="learn")),
        "lag: both learned": _kalman(lag=Lag(actuation="learn", sensing="learn")),
    },
}


def _references(log, f1: float, f2: float) -> tuple[float, float]:
    """References at fractions f1, f2 of the log's robust reading range (the default is 0.25, 0.75)."""
    from asami_prob.estimators.gauge import robust_reading_range

    low, high = robust_reading_range(log.observation)
    return low + f1 * (high - low), low + f2 * (high - low)


def trial(seed: int, grid: str, name: str) -> dict:
    """One configuration on one tuning machine."""
    if seed not in TUNING:
        raise ValueError(f"seed {seed} is not a tuning seed (5000-5999)")
    machine = RandomMachine(seed)
    log = machine.simulate(machine.trial_duration, seed=[seed, 1])
    try:
        estimator = GRIDS[grid][name](log).fit(log)
        oracle = oracle_fit(log, estimator.sensor_model.basis, estimator.action_model.basis)
        e = evaluate(estimator.sensor_model, estimator.action_model, machine.ground_truth(), oracle=oracle)
    except Exception as error:  # a crash, counted
        return {"seed": seed, "name": name, "crashed": True, "error": f"{type(error).__name__}: {error}"}
    return {"seed": seed, "name": name, "crashed": False, "success": bool(e.success),
            "sensor": float(e.sensor_oracle_ratio), "action": float(e.action_oracle_ratio)}


def _stats(values):
    values = np.array([v for v in values if not math.isnan(v)], dtype=float)
    return (float(np.median(values)), float(np.percentile(values, 90))) if values.size else (math.nan, math.nan)


def summary(rows, names) -> list[str]:
    lines = [f"{'configuration':<34}{'n':>4}{'crash':>6}{'success':>9}{'S med':>8}{'S p90':>9}{'A med':>8}{'A p90':>8}"]
    for name in names:
        members = [r for r in rows if r["name"] == name]
        ok = [r for r in members if not r["crashed"]]
        s, a = _stats(r["sensor"] for r in ok), _stats(r["action"] for r in ok)
        lines.append(f"{name:<34}{len(members):>4}{len(members) - len(ok):>6}{sum(r['success'] for r in ok):>5}/"
                     f"{len(members):<3}{s[0]:>8.3g}{s[1]:>9.3g}{a[0]:>8.3g}{a[1]:>8.3g}")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", default="kalman-default", help="which grid (--list)")
    parser.add_argument("--n", type=int, default=100, help="machines (default 100)")
    parser.add_argument("--start", type=int, default=5000, help="first seed (tuning seeds 5000-5999 only)")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--only", nargs="*", help="only these configurations of the grid")
    parser.add_argument("--list", action="store_true", help="print the grids and stop")
    args = parser.parse_args(argv)
    if args.list:
        for grid, configs in GRIDS.items():
            print(f"{grid}: {', '.join(configs)}")
        return 0
    seeds = range(args.start, args.start + args.n)
    if seeds.start < TUNING.start or seeds.stop > TUNING.stop:
        parser.error("tuning seeds are 5000-5999: this script never reads the report set")
    names = args.only or list(GRIDS[args.grid])
    tasks = [(seed, args.grid, name) for seed in seeds for name in names]
    began = time.perf_counter()
    if args.jobs <= 1:
        rows = [trial(*task) for task in tasks]
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(trial, *zip(*tasks), chunksize=4))
    print(f"grid {args.grid} on tuning machines {seeds.start}-{seeds.stop - 1} "
          f"(Polynomial(3) sensor, Polynomial(4) action): {time.perf_counter() - began:.0f} s")
    print("\n".join(summary(rows, names)))
    for r in rows:
        if r["crashed"]:
            print(f"crash: {r['seed']} {r['name']}: {r['error']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
