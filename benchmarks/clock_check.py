"""The robust option's clock check (``asami_prob.estimators.robust_timing``) against how many refits it may make.

On the fault suite's tuning seeds (``benchmarks/fault_suite.py``: 5000-5019 are tuning, 6000+ reported),
for each domain and seed: the clean log and its readings' clock 2 % fast, fitted by robust classic ASAMI
and the robust Kalman estimator (the fault suite's estimators) with ``MAX_REFITS`` = 0 (no check), 1
and 2. Printed per domain, fault, estimator and refits: successes and the mean fit time (seconds, the
check and refits included; the machine's load adds to it).

Usage: ``python benchmarks/clock_check.py [--jobs 2] [--trials 10] [--domains aibo,temperature,throttle]``
"""

from __future__ import annotations

import argparse
import collections
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from asami_prob.estimators import robust_timing
from asami_prob.evaluation import evaluate
from asami_prob.sims import DOMAINS
from asami_prob.sims.faults import FAULTS
from fault_suite import ESTIMATORS as SUITE_ESTIMATORS

FIRST_SEED = 5000
REFITS = (0, 1, 2)
FAULTS_RUN = ("clean", "reading clock 2 % fast")
#: The fault suite's robust estimators (benchmarks/fault_suite.py, beside this script), not a copy of them.
ESTIMATORS = {name: SUITE_ESTIMATORS[name] for name in ("classic robust", "kalman robust")}


def run(job):
    domain_name, seed = job
    domain = DOMAINS[domain_name]()
    truth = domain.ground_truth()
    clean = domain.simulate(domain.trial_duration, seed)
    rows = []
    for fault in FAULTS_RUN:
        log = clean if fault == "clean" else FAULTS[fault](clean, seed)
        for refits in REFITS:
            robust_timing.MAX_REFITS = refits
            for name, make in ESTIMATORS.items():
                start = time.perf_counter()
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        est = make().fit(log)
                    ok = evaluate(est.sensor_model, est.action_model, truth).success
                except (ValueError, ArithmeticError, np.linalg.LinAlgError):
                    ok = False
                rows.append((domain_name, fault, name, refits, ok, time.perf_counter() - start))
    return rows


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--domains", default="aibo,temperature,throttle")
    args = parser.parse_args()
    jobs = [(d, s) for d in args.domains.split(",") for s in range(FIRST_SEED, FIRST_SEED + args.trials)]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = [row for rows in pool.map(run, jobs) for row in rows]
    cells = collections.defaultdict(list)
    for domain, fault, name, refits, ok, seconds in results:
        cells[domain, fault, name, refits].append((ok, seconds))
    print("| domain | fault | estimator | refits | successes | mean fit (s) |")
    print("|---|---|---|---|---|---|")
    for key, values in cells.items():
        print("| " + " | ".join(map(str, key)) + f" | {sum(ok for ok, _ in values)}/{len(values)} | "
              f"{np.mean([s for _, s in values]):.3f} |")


if __name__ == "__main__":
    main()
