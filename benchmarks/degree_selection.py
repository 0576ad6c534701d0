"""Automatic degree selection on the simulated Aibo: the paper's experiment and its extension.

    python benchmarks/degree_selection.py [--seed 0] [--trials 15]

Part 1, the paper's experiment (Section 5.4): the sensor model alone, trained
from a fixed action model (the best quartic to the true action model), 15
trials of 300 s, for each criterion (noise test, AIC, BIC); AutoPolynomial up
to degree 7. Part 2, beyond the paper: both models selected, inside classic
ASAMI and the Kalman estimator (A0(c) = c, 150 s). The noise test's
threshold (1.5) was chosen on tuning seed 1 as the smallest for which every
tuning trial's degree settled within 150 s; the reported run is seed 0.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import evaluate
from asami_prob.experiments import trial_seeds
from asami_prob.experiments.degree import PAPER_DEGREE, run_degree_experiment
from asami_prob.models import AutoPolynomial
from asami_prob.sims import Aibo

CRITERIA = ("noise", "aic", "bic")


def both_models(job):
    estimator, criterion, seed = job
    aibo = Aibo()
    basis = AutoPolynomial(max_degree=7, criterion=criterion)
    cls = {"classic": ClassicASAMI, "kalman": KalmanASAMI}[estimator]
    est = cls(basis, basis).fit(aibo.simulate(150.0, seed))
    e = evaluate(est.sensor_model, est.action_model, aibo.ground_truth())
    return est.sensor_model.basis.degree, est.action_model.basis.degree, e.sensor_error, e.action_error, e.success


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trials", type=int, default=15)
    args = parser.parse_args(argv)
    pd, ps = PAPER_DEGREE["final_degree"], PAPER_DEGREE["sensor_error"]
    print(f"1. sensor model alone from the best quartic action model, {args.trials} trials of 300 s, seed {args.seed}")
    print(f"   {'criterion':<10}{'final degree':<16}{'settled (max, median)':<24}{'within 150 s':<14}{'sensor error (mm)'}")
    print(f"   {'paper':<10}{f'{pd[0]} ± {pd[1]}':<16}{'<= 150 s':<24}{'15/15':<14}{ps[0]:.0f} ± {ps[1]:.0f}")
    with ProcessPoolExecutor(2) as pool:
        for criterion in CRITERIA:
            trials = run_degree_experiment(
                args.trials, args.seed, basis=AutoPolynomial(max_degree=7, criterion=criterion), map_fn=pool.map
            )
            d = np.array([t.final_degree for t in trials])
            settled = np.array([t.settled_at for t in trials])
            err = np.array([t.sensor_error for t in trials])
            print(
                f"   {criterion:<10}{f'{d.mean():.2f} ± {d.std(ddof=1):.2f}':<16}"
                f"{f'{settled.max():.0f} s, {np.median(settled):.0f} s':<24}"
                f"{f'{np.sum(settled <= 150.0)}/{d.size}':<14}{err.mean():.1f} ± {err.std(ddof=1):.1f}"
            )
        print(f"2. both models selected (AutoPolynomial up to 7), A0(c) = c, 150 s, {args.trials} trials, seed {args.seed}")
        print(f"   {'estimator':<10}{'criterion':<10}{'sensor degree':<15}{'action degree':<15}{'sensor (mm)':<15}"
              f"{'action (mm/s)':<15}{'success'}")
        seeds = trial_seeds(args.seed, args.trials)
        for estimator in ("classic", "kalman"):
            for criterion in CRITERIA:
                r = np.array(list(pool.map(both_models, [(estimator, criterion, s) for s in seeds])))
                print(
                    f"   {estimator:<10}{criterion:<10}{f'{r[:, 0].mean():.2f} ± {r[:, 0].std(ddof=1):.2f}':<15}"
                    f"{f'{r[:, 1].mean():.2f} ± {r[:, 1].std(ddof=1):.2f}':<15}"
                    f"{f'{r[:, 2].mean():.1f} ± {r[:, 2].std(ddof=1):.1f}':<15}"
                    f"{f'{r[:, 3].mean():.1f} ± {r[:, 3].std(ddof=1):.1f}':<15}{int(r[:, 4].sum())}/{args.trials}"
                )


if __name__ == "__main__":
    main()
