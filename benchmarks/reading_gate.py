"""How robust classic ASAMI's model-free reading gate was chosen: its threshold k.

    python benchmarks/reading_gate.py [--jobs 2] [--trials 60] [--k 3,4,5,6] [--max-run 1]

``ClassicASAMI(Polynomial(3), Polynomial(4), robust=True)`` with the reading gate
(:class:`asami_prob.estimators.divergence.ReadingGate`) at each k, and without it (``k none``:
the disagreement gate alone), and plain ASAMI, with at most ``--max-run`` readings refused in a row
by the two gates together (``divergence.MAX_RUN``; several values: each k at each), on the tuning seeds 5000-5000+trials (each
domain's own trial, the clean log and the registry's 1 % and 5 % gross outliers injected with
``SeedSequence([seed, 99])``; the fault suite reports on seeds 6000-6059 with other fault seeds).
Prints successes per domain and fault.
"""

from __future__ import annotations

import argparse
import warnings
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import asami_prob.estimators.classic as classic
import asami_prob.estimators.divergence as divergence
from asami_prob.estimators import ClassicASAMI
from asami_prob.evaluation import evaluate
from asami_prob.models import Polynomial
from asami_prob.sims import DOMAINS
from asami_prob.sims.faults import FAULTS

FAULT_NAMES = ("clean", "1 % outliers", "5 % outliers")


def run(job):
    domain_name, seed, k, max_run = job
    divergence.MAX_RUN = max_run
    classic._READING_GATE = k not in ("none", "plain")
    if classic._READING_GATE:
        divergence.ReadingGate.__init__.__defaults__ = (20, float(k), 0.01)  # warmup, k, smoothing
    domain = DOMAINS[domain_name]()
    truth = domain.ground_truth()
    clean = domain.simulate(domain.trial_duration, seed)
    out = []
    for fault in FAULT_NAMES:
        log = clean if fault == "clean" else FAULTS[fault](clean, np.random.SeedSequence([seed, 99]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = ClassicASAMI(Polynomial(3), Polynomial(4), robust=k != "plain").fit(log)
        out.append((fault, evaluate(est.sensor_model, est.action_model, truth).success))
    return domain_name, (k, max_run), out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--trials", type=int, default=60)
    parser.add_argument("--k", default="3,4,5,6")
    parser.add_argument("--max-run", default="1")
    args = parser.parse_args(argv)
    runs = [int(m) for m in args.max_run.split(",")]
    variants = [("plain", runs[0]), ("none", runs[0])] + [(k, m) for k in args.k.split(",") for m in runs]
    jobs = [(d, s, k, m) for k, m in variants for d in DOMAINS for s in range(5000, 5000 + args.trials)]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(run, jobs, chunksize=2))
    wins = defaultdict(int)
    for d, k, out in results:
        for fault, ok in out:
            wins[(d, k, fault)] += ok
    print(f"successes of {args.trials} (tuning seeds 5000-{4999 + args.trials}); k: the reading gate's "
          f"threshold, none: the disagreement gate alone, plain: robust=False")
    print("| domain | variant | " + " | ".join(FAULT_NAMES) + " |")
    print("|---|---|" + "---|" * len(FAULT_NAMES))
    for d in DOMAINS:
        for k, m in variants:
            label = (k if k in ("plain", "none") else f"k = {k}") + (f", at most {m} in a row" if k != "plain" else "")
            print(f"| {d} | {label} | " + " | ".join(str(wins[(d, (k, m), f)]) for f in FAULT_NAMES) + " |")


if __name__ == "__main__":
    main()
