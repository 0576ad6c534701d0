"""Divergence restart on the paper's hardest condition: classic ASAMI, A0(c) = 1, 300 s Aibo trials.

The Table 1 protocol's A0 = 1 condition (``asami_prob.experiments.table1``: cubic sensor, quartic
action, gamma 0.999, lambda 1/30, t_start 20 s, 300 s; trial i of master seed m on the log of
``SeedSequence(m).spawn(trials)[i]``), with ``divergence=None``, ``"detect"`` and ``"restart"``.
Prints, per master seed, the successes of each and how many trials the detector fired in.

Seeds: the detector's settings (``estimators.divergence.CLASSIC_SETTINGS``) were chosen on master
seeds 100, 101 and 102 (20 trials each: no alarm in the 50 successful trials, alarms in 6 of the
10 failed ones, with the plain estimator). They are shown with ``--tuning``; the reported seeds are
200, 201, 202 (20 trials each) and 0 (the Table 1 seed of docs/guide/table1.md, 15 trials).
Usage: ``python benchmarks/divergence_restart.py [--jobs 2] [--tuning]``.
"""

from __future__ import annotations

import argparse
import warnings
from concurrent.futures import ProcessPoolExecutor

from asami_prob.estimators import ClassicASAMI
from asami_prob.estimators.divergence import DivergenceWarning
from asami_prob.evaluation import evaluate
from asami_prob.experiments.table1 import GAMMA, LAM, T_START
from asami_prob.experiments.trials import trial_seeds
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo

TUNING = ((100, 20), (101, 20), (102, 20))
REPORTED = ((200, 20), (201, 20), (202, 20), (0, 15))
MODES = (None, "detect", "restart")


def run(job):
    master, i, mode = job
    seed = trial_seeds(master, dict(TUNING + REPORTED)[master])[i]
    domain = Aibo()
    log = domain.simulate(300.0, seed)
    est = ClassicASAMI(Polynomial(3), Polynomial(4), a0="constant", gamma=GAMMA, lam=LAM, t_start=T_START,
                       divergence=mode)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DivergenceWarning)
        est.fit(log)
    e = evaluate(est.sensor_model, est.action_model, domain.ground_truth())
    return master, i, mode, e.success, len(est.restarts_)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--tuning", action="store_true", help="the tuning seeds instead of the reported ones")
    args = parser.parse_args()
    seeds = TUNING if args.tuning else REPORTED
    jobs = [(m, i, mode) for m, n in seeds for i in range(n) for mode in MODES]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(run, jobs, chunksize=4))
    print("| master seed | trials | plain: successes | detect: fired in | restart: successes | restart: trials restarted |")
    print("|---|---|---|---|---|---|")
    total = {mode: 0 for mode in MODES}
    fired_total = restarted_total = n_total = 0
    for m, n in seeds:
        rows = {mode: [r for r in results if r[0] == m and r[2] == mode] for mode in MODES}
        ok = {mode: sum(r[3] for r in rows[mode]) for mode in MODES}
        fired = sum(r[4] > 0 for r in rows["detect"])
        restarted = sum(r[4] > 0 for r in rows["restart"])
        for mode in MODES:
            total[mode] += ok[mode]
        fired_total, restarted_total, n_total = fired_total + fired, restarted_total + restarted, n_total + n
        print(f"| {m} | {n} | {ok[None]} | {fired} | {ok['restart']} | {restarted} |")
    print(f"| all | {n_total} | {total[None]} | {fired_total} | {total['restart']} | {restarted_total} |")
    # how the detector's alarms split between the plain run's successes and failures
    plain = {(r[0], r[1]): r[3] for r in results if r[2] is None}
    alarms = {(r[0], r[1]): r[4] > 0 for r in results if r[2] == "detect"}
    fa = sum(alarms[k] and plain[k] for k in plain)
    hit = sum(alarms[k] and not plain[k] for k in plain)
    print(f"\ndetector: fired in {hit} of the {sum(not v for v in plain.values())} failed plain trials"
          f" and in {fa} of the {sum(plain.values())} successful ones")


if __name__ == "__main__":
    main()
