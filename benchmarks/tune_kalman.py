"""Choose KalmanASAMI's default noise settings on tuning seeds (never the reported seed 0).

    python benchmarks/tune_kalman.py [--seed 1] [--trials 15]

A grid over the measurement noise r and the process noise q (both in units
of the span D between the reference readings); for each, the Table 1
protocol's A0(c) = c condition (150 s; A0 only seeds the Kalman prior) on the
simulated Aibo. Prints mean sensor and action errors as ratios to the floors,
successes and the mean normalised innovation squared over the second half of
each run (1 for a consistent filter), and the sensor error at 60 s.
"""

from __future__ import annotations

import argparse
import itertools
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.evaluation import evaluate, floors
from asami_prob.experiments import trial_seeds
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo


def one(args):
    (r, q, extra), seed = args
    aibo = Aibo()
    truth = aibo.ground_truth()
    est = KalmanASAMI(Polynomial(3), Polynomial(4), measurement_noise=r, process_noise=q, **extra)
    est.fit(aibo.simulate(150.0, seed))
    e = evaluate(est.sensor_model, est.action_model, truth)
    nis = est.history.normalised_innovation_squared()
    at60 = next(snap for snap in est.history.snapshots if snap.t >= 60.0)
    e60 = evaluate(at60.sensor_model, at60.action_model, truth)
    return e.sensor_error, e.action_error, e.success, nis[nis.size // 2 :].mean(), e60.sensor_error


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--trials", type=int, default=15)
    parser.add_argument("--r", type=float, nargs="+", default=[0.02, 0.05, 0.1])
    parser.add_argument("--q", type=float, nargs="+", default=[0.0005, 0.001, 0.002, 0.005])
    parser.add_argument("--extra", default="{}", help="other KalmanASAMI arguments, as a Python dict")
    args = parser.parse_args(argv)
    extra = eval(args.extra)  # noqa: S307 - a developer's tuning script
    f = floors(Polynomial(3), Polynomial(4), Aibo().ground_truth())
    seeds = trial_seeds(args.seed, args.trials)
    print(f"KalmanASAMI on the Aibo, A0 = c, 150 s, {args.trials} trials of seed {args.seed}; extra {extra}")
    print(f"{'r':>6}{'q':>8}{'S/floor':>9}{'A/floor':>9}{'success':>9}{'NIS':>7}{'S60/floor':>11}")
    with ProcessPoolExecutor(2) as pool:
        for r, q in itertools.product(args.r, args.q):
            rows = np.array(list(pool.map(one, [((r, q, extra), s) for s in seeds])))
            print(f"{r:>6g}{q:>8g}{rows[:, 0].mean() / f.sensor:>9.2f}{rows[:, 1].mean() / f.action:>9.2f}"
                  f"{int(rows[:, 2].sum()):>6}/{args.trials}{rows[:, 3].mean():>7.2f}"
                  f"{rows[:, 4].mean() / f.sensor:>11.2f}")


if __name__ == "__main__":
    main()
