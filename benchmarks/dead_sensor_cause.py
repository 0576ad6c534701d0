"""Why a dead sensor costs classic ASAMI successes: is it the readings lost, or the blind tail?

    python benchmarks/dead_sensor_cause.py [--jobs 2] [--trials 60]

For the fault suite's dead-sensor fault (the same logs: reported seeds 6000-..., fault seed
``SeedSequence([seed, k])``), robust classic ASAMI is fitted on (a) the faulty log, whose readings
stop at a time drawn in 50-70 % of the run while commands go on, and (b) the clean log cut at that
time (the same readings, no blind tail). If (b) fails as often as (a), what costs the successes is
the shorter run of readings; if (b) succeeds, it is the dead reckoning of the blind tail.
Robust Kalman is shown for comparison. Nothing here chooses a setting.
"""

from __future__ import annotations

import argparse
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from asami_prob import Log
from asami_prob.evaluation import evaluate
from asami_prob.sims import DOMAINS
from asami_prob.sims.faults import FAULTS
from fault_suite import ESTIMATORS as SUITE_ESTIMATORS

#: The fault suite's robust estimators (benchmarks/fault_suite.py, beside this script).
ESTIMATORS = {name: SUITE_ESTIMATORS[name] for name in ("classic robust", "kalman robust")}


def run(job):
    domain_name, seed = job
    domain = DOMAINS[domain_name]()
    truth = domain.ground_truth()
    clean = domain.simulate(domain.trial_duration, seed)
    k = list(FAULTS).index("dead sensor") + 1  # the fault suite's seed: its place after "clean"
    faulty = FAULTS["dead sensor"](clean, np.random.SeedSequence([seed, k]))
    last_reading = faulty.t[~np.isnan(faulty.observation)][-1]
    keep = clean.t <= last_reading
    cut = Log(t=clean.t[keep], command=clean.command[keep], observation=clean.observation[keep])
    out = {}
    for name, make in ESTIMATORS.items():
        for label, log in (("dead", faulty), ("cut", cut), ("clean", clean)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                est = make().fit(log)
            out[(name, label)] = evaluate(est.sensor_model, est.action_model, truth).success
    return domain_name, out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--trials", type=int, default=60)
    args = parser.parse_args(argv)
    jobs = [(d, s) for d in DOMAINS for s in range(6000, 6000 + args.trials)]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(run, jobs, chunksize=2))
    print(f"successes of {args.trials}: dead = readings stop, commands go on; cut = the clean log ended "
          f"at the last reading; clean = the whole clean log")
    print("| domain | estimator | dead | cut | clean |")
    print("|---|---|---|---|---|")
    for d in DOMAINS:
        for name in ESTIMATORS:
            wins = [sum(out[(name, label)] for dd, out in results if dd == d) for label in ("dead", "cut", "clean")]
            print(f"| {d} | {name} | " + " | ".join(map(str, wins)) + " |")


if __name__ == "__main__":
    main()
