"""How BatchASAMI's cost grows with the log's length, and what decimation saves and costs.

Simulated Aibo logs (20 Hz readings) of growing duration, cubic sensor and quartic action bases,
default settings (noise derived from the log). For each length: the wall time of ``fit`` (building
the cvxpy problem and solving it with Clarabel, median of ``--repeats`` runs), the number of
readings, and the final sensor and action errors against the truth (the evaluation's mm and mm/s).
Then, on the longest log, ``decimate`` = 1, 2, 4, 8, 16: the time, the errors, and how far the
decimated sensor model is from the full one (RMS over 50 readings in the central range, in units
of the span D between the references).

Seeds: reported on 7100-7102 (no setting of BatchASAMI was chosen on any seed; the noise rule is
the Kalman estimator's, chosen on its own tuning seeds).

    .venv/bin/python benchmarks/batch_scaling.py [--repeats 3] [--seeds 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from asami_prob.estimators import BatchASAMI
from asami_prob.evaluation import evaluate
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo

DURATIONS = (75.0, 150.0, 300.0, 600.0, 1200.0)
DECIMATION = (1, 2, 4, 8, 16)


def timed_fit(estimator, log, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        estimator.fit(log)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args(argv)
    domain = Aibo()
    truth = domain.ground_truth()
    seeds = [7100 + i for i in range(args.seeds)]
    BatchASAMI(Polynomial(3), Polynomial(4)).fit(domain.simulate(10.0, seed=0))  # warm up imports
    print(f"BatchASAMI on the simulated Aibo, seeds {seeds[0]}-{seeds[-1]}, median of {args.repeats} fits each; "
          "means over seeds")
    print(f"{'duration (s)':>12}{'readings':>10}{'fit (s)':>10}{'s / 1000 readings':>19}{'sensor (mm)':>13}{'action (mm/s)':>15}")
    for duration in DURATIONS:
        rows = []
        for seed in seeds:
            log = domain.simulate(duration, seed=seed)
            est = BatchASAMI(Polynomial(3), Polynomial(4))
            seconds = timed_fit(est, log, args.repeats)
            e = evaluate(est.sensor_model, est.action_model, truth)
            rows.append((log.n_observations, seconds, e.sensor_error, e.action_error))
        n, s, es, ea = (float(np.mean(c)) for c in zip(*rows))
        print(f"{duration:>12.0f}{n:>10.0f}{s:>10.3f}{1000 * s / n:>19.3f}{es:>13.1f}{ea:>15.1f}")
    duration = DURATIONS[-1]
    print()
    print(f"decimation on the {duration:.0f} s logs (every k-th reading kept)")
    print(f"{'k':>4}{'readings used':>15}{'fit (s)':>10}{'sensor (mm)':>13}{'action (mm/s)':>15}{'|S_k - S_1| (D)':>17}")
    logs = [domain.simulate(duration, seed=seed) for seed in seeds]
    full = [BatchASAMI(Polynomial(3), Polynomial(4)).fit(log) for log in logs]
    for k in DECIMATION:
        rows = []
        for log, reference in zip(logs, full):
            est = BatchASAMI(Polynomial(3), Polynomial(4), decimate=k)
            seconds = timed_fit(est, log, args.repeats)
            e = evaluate(est.sensor_model, est.action_model, truth)
            low, high = np.quantile(log.events().observation[~np.isnan(log.events().observation)], [0.05, 0.95])
            grid = np.linspace(low, high, 50)
            gap = float(np.sqrt(np.mean((est.sensor_model(grid) - reference.sensor_model(grid)) ** 2)))
            rows.append((est.states_.size, seconds, e.sensor_error, e.action_error, gap))
        n, s, es, ea, gap = (float(np.mean(c)) for c in zip(*rows))
        print(f"{k:>4}{n:>15.0f}{s:>10.3f}{es:>13.1f}{ea:>15.1f}{gap:>17.2e}")


if __name__ == "__main__":
    main()
