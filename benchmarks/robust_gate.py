"""How the robust options were chosen: the gates' lock-out limit, and the Kalman estimator's retuning.

    python benchmarks/robust_gate.py [--jobs 2] [--trials 20]

On the tuning seeds 5000-5019 (each domain's own trial, its clean log and the registry's 1 % and
5 % gross outliers injected with ``SeedSequence([seed, 99])``; the fault suite reports on seeds
6000-6019 and other fault seeds), successes of ``KalmanASAMI(Polynomial(3), Polynomial(4))`` and
``ClassicASAMI(Polynomial(3), Polynomial(4))``:

* ``plain``: ``robust=False``;
* ``robust, as first built``: the gate refusing any number of readings in a row (and for the
  Kalman estimator r and q_W set once from the first clipped sigma_o estimate);
* ``limit L``: at most L refusals in a row (``noise.MAX_REJECTIONS``, ``divergence.MAX_RUN``;
  the default is 1), for the Kalman estimator without and with the retuning of r and q_W from the
  current sigma_o until the matching starts; classic ASAMI with its disagreement gate alone (its
  model-free reading gate came later: ``benchmarks/reading_gate.py``).

It runs the readable engine (the limit is a module constant there; the kernel takes it at compile
time), so it is slower than the fault suite.
"""

from __future__ import annotations

import argparse
import warnings
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import asami_prob.estimators.classic as classic
import asami_prob.estimators.divergence as divergence
import asami_prob.estimators.noise as noise
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import evaluate
from asami_prob.models import Polynomial
from asami_prob.sims import DOMAINS
from asami_prob.sims.faults import FAULTS

FAULT_NAMES = ("clean", "1 % outliers", "5 % outliers")
#: (label, estimator, robust, lock-out limit, retune)
VARIANTS = (
    ("kalman plain", "kalman", False, 1, True),
    ("kalman robust, as first built", "kalman", True, None, False),
    ("kalman limit 1 (the default)", "kalman", True, 1, True),
    ("kalman limit 2, no retuning", "kalman", True, 2, False),
    ("kalman limit 2", "kalman", True, 2, True),
    ("kalman limit 4", "kalman", True, 4, True),
    ("classic plain", "classic", False, 1, True),
    ("classic robust, as first built", "classic", True, None, True),
    ("classic limit 1 (the default)", "classic", True, 1, True),
    ("classic limit 2", "classic", True, 2, True),
)


class _Variant(KalmanASAMI):
    """The estimator with the retuning switched as the variant says (readable engine)."""

    retune = True

    def reset(self, observation_domain=None, command_domain=None) -> None:
        super().reset(observation_domain, command_domain)
        self.noise_.retune = self.noise_.retune and self.retune


def run(job):
    domain_name, fault, seed, variant = job
    label, kind, robust, limit, retune = variant
    noise.MAX_REJECTIONS = 10**9 if limit is None else limit
    divergence.MAX_RUN = 10**9 if limit is None else limit  # robust classic's limit on refusals in a row
    classic._READING_GATE = False  # the disagreement gate alone, as when these were chosen (reading_gate.py)
    domain = DOMAINS[domain_name]()
    log = domain.simulate(domain.trial_duration, seed)
    if fault != "clean":
        log = FAULTS[fault](log, np.random.SeedSequence([seed, 99]))
    if kind == "kalman":
        est = _Variant(Polynomial(3), Polynomial(4), robust=robust, engine="python")
        est.retune = retune
    else:
        est = ClassicASAMI(Polynomial(3), Polynomial(4), robust=robust, engine="python")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(log)
    return domain_name, fault, label, evaluate(est.sensor_model, est.action_model, domain.ground_truth()).success


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--trials", type=int, default=20)
    args = parser.parse_args(argv)
    seeds = range(5000, 5000 + args.trials)
    jobs = [(d, f, s, v) for v in VARIANTS for d in DOMAINS for f in FAULT_NAMES for s in seeds]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(run, jobs, chunksize=4))
    wins = defaultdict(int)
    for d, f, label, ok in results:
        wins[(d, f, label)] += ok
    columns = [(d, f) for d in DOMAINS for f in FAULT_NAMES]
    print(f"successes of {args.trials} (tuning seeds 5000-{4999 + args.trials})")
    print("| variant | " + " | ".join(f"{d} {f}" for d, f in columns) + " |")
    print("|---|" + "---|" * len(columns))
    for label, *_ in VARIANTS:
        print(f"| {label} | " + " | ".join(str(wins[(d, f, label)]) for d, f in columns) + " |")


if __name__ == "__main__":
    main()
