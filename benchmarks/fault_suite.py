"""The fault suite: every fault of ``asami_prob.sims.faults.FAULTS`` on every domain, plain and robust estimators.

For each domain of ``asami_prob.sims.DOMAINS`` (its own ``trial_duration`` and ground truth), each
reported seed s (integers 6000, 6001, ...; ``--trials`` of them) simulates one clean log; each
fault is injected into it with the seed ``SeedSequence([s, k])`` (k the fault's place in the
registry). Estimators, defaults otherwise (cubic sensor, quartic action): classic ASAMI plain and
``robust=True``, the Kalman estimator plain and ``robust=True``. Every fit runs the default
screening (``asami_prob.screening``) before its replay. A fit that raises counts as a failure.

Printed: one markdown table per domain; each cell "successes · median sensor error ratio ·
median action error ratio", the ratios being the faulty run's error over the clean run's on the
same seed and estimator (medians over the seeds where both are finite). A "!" marks a cell whose
successes fall more than one in ten (trials / 10) below the same estimator's clean successes.
Then, per fault, how many of the failed fits (that returned models) ``asami_prob.diagnose``
warned on (any warning), and the warnings it gave most; and per fault and estimator the mean fit
time (seconds; on a loaded machine, a rough guide) and how many fits the robust option's clock check
refitted on a corrected clock (``clock_rate_`` not 0).

Tuning seeds, not reported here: 5000-5019 (the robust classic gate, 150 s Aibo and throttle,
clean and 5 % outliers) and the Table 1 master seeds 100-102 (the divergence detector).
Usage: ``python benchmarks/fault_suite.py [--jobs 2] [--trials 20] [--domains aibo,throttle]
[--faults "30 s replayed,10 % bias jump"] [--estimators "classic robust,kalman robust"]`` (the clean
run is always included).
"""

from __future__ import annotations

import argparse
import collections
import math
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from asami_prob.diagnostics import diagnose
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import evaluate
from asami_prob.models import Polynomial
from asami_prob.sims import DOMAINS
from asami_prob.sims.faults import FAULTS

FIRST_SEED = 6000
FAULT_NAMES = ("clean",) + tuple(FAULTS)
ESTIMATORS = {
    "classic": lambda: ClassicASAMI(Polynomial(3), Polynomial(4)),
    "classic robust": lambda: ClassicASAMI(Polynomial(3), Polynomial(4), robust=True),
    "kalman": lambda: KalmanASAMI(Polynomial(3), Polynomial(4)),
    "kalman robust": lambda: KalmanASAMI(Polynomial(3), Polynomial(4), robust=True),
}


def run(job):
    """One domain and seed: the clean log and the chosen faults, every estimator.

    A row: (domain, seed, fault, estimator, success, sensor error, action error, diagnose's warnings
    of a failed fit (a tuple of kinds; None for a success or a fit that raised), the fit's seconds,
    whether the robust clock check refitted it on a corrected clock).
    """
    domain_name, seed, faults, estimators = job
    domain = DOMAINS[domain_name]()
    truth = domain.ground_truth()
    clean = domain.simulate(domain.trial_duration, seed)
    rows = []
    for fault in faults:
        k = FAULT_NAMES.index(fault)  # the seed of a fault is its place in the full list, whatever is chosen
        log = clean if fault == "clean" else FAULTS[fault](clean, np.random.SeedSequence([seed, k]))
        for name in estimators:
            make = ESTIMATORS[name]
            started = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # the screening's and estimators' warnings: counted elsewhere
                    est = make().fit(log)
                seconds = time.perf_counter() - started
                e = evaluate(est.sensor_model, est.action_model, truth)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError):
                rows.append((domain_name, seed, fault, name, False, math.inf, math.inf, None,
                             time.perf_counter() - started, False))
                continue
            said = None
            if not e.success:
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        said = tuple(kind for kind, _ in diagnose(est, log).warnings)
                except (ValueError, ArithmeticError, np.linalg.LinAlgError):
                    said = ("diagnose raised",)
            refitted = bool(getattr(est, "clock_rate_", None))  # the robust clock check refitted it
            rows.append((domain_name, seed, fault, name, e.success, e.sensor_error, e.action_error, said, seconds,
                         refitted))
    return rows


def ratio(faulty, clean):
    r = [f / c for f, c in zip(faulty, clean) if math.isfinite(f) and math.isfinite(c) and c > 0]
    return float(np.median(r)) if r else math.nan


def warned(results, faults) -> str:
    """Per fault: failed fits with models, how many diagnose warned on, its commonest warnings, and of the
    failed fits it did not warn on, how many failed on the clean log too (same domain, seed, estimator)."""
    clean_failed = {(r[0], r[1], r[3]) for r in results if r[2] == "clean" and not r[4]}
    lines = ["| fault | failed fits | diagnose warned | commonest warnings | not warned, failed clean too |",
             "|---|---|---|---|---|"]
    for fault in faults:
        failed = [r for r in results if r[2] == fault and r[7] is not None]
        said = [r[7] for r in failed]
        kinds = collections.Counter(kind for s in said for kind in set(s))
        common = ", ".join(f"{kind} {n}" for kind, n in kinds.most_common(3)) or "none"
        silent = [r for r in failed if not r[7]]
        also = sum((r[0], r[1], r[3]) in clean_failed for r in silent)
        lines.append(f"| {fault} | {len(said)} | {sum(bool(s) for s in said)} | {common} | {also} of {len(silent)} |")
    return "\n".join(lines)


def fit_times(results, faults, estimators) -> str:
    """Per fault and estimator, all domains: mean fit seconds (the screening and the robust checks included)
    and how many fits the robust clock check refitted on a corrected clock."""
    lines = ["| fault | " + " | ".join(estimators) + " |", "|---|" + "---|" * len(estimators)]
    for fault in faults:
        def cell(name):
            rows = [r for r in results if r[2] == fault and r[3] == name]
            return f"{np.mean([r[8] for r in rows]):.3f} s · {sum(r[9] for r in rows)} refitted"
        cells = [cell(name) for name in estimators]
        lines.append(f"| {fault} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table(results, domain_name, trials, faults=FAULT_NAMES, estimators=tuple(ESTIMATORS)) -> str:
    lines = [f"**{domain_name}** ({trials} seeds)", "", "| fault | " + " | ".join(estimators) + " |",
             "|---|" + "---|" * len(estimators)]
    for fault in faults:
        cells = []
        for name in estimators:
            def pick(f):
                return sorted((r for r in results if r[0] == domain_name and r[2] == f and r[3] == name),
                              key=lambda r: r[1])
            rows, base = pick(fault), pick("clean")
            ok, ok_clean = sum(r[4] for r in rows), sum(r[4] for r in base)
            mark = " !" if ok_clean - ok > trials / 10 else ""
            if fault == "clean":
                cells.append(f"{ok}/{len(rows)}")
            else:
                s = ratio([r[5] for r in rows], [r[5] for r in base])
                a = ratio([r[6] for r in rows], [r[6] for r in base])
                cells.append(f"{ok}/{len(rows)}{mark} · {s:.2f} · {a:.2f}")
        lines.append(f"| {fault} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--domains", default=",".join(DOMAINS))
    parser.add_argument("--faults", default=None, help="comma-separated fault names (default all)")
    parser.add_argument("--estimators", default=",".join(ESTIMATORS), help="comma-separated (default all)")
    args = parser.parse_args()
    estimators = tuple(e.strip() for e in args.estimators.split(","))
    if any(e not in ESTIMATORS for e in estimators):
        parser.error(f"unknown estimator(s) in {args.estimators!r}; known: {list(ESTIMATORS)}")
    domains = args.domains.split(",")
    chosen = tuple(FAULTS) if args.faults is None else tuple(f.strip() for f in args.faults.split(","))
    unknown = [f for f in chosen if f not in FAULTS]
    if unknown:
        parser.error(f"unknown fault(s) {unknown}; known: {list(FAULTS)}")
    faults = ("clean",) + chosen
    start = time.perf_counter()
    jobs = [(d, s, faults, estimators) for d in domains for s in range(FIRST_SEED, FIRST_SEED + args.trials)]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = [row for rows in pool.map(run, jobs) for row in rows]
    for d in domains:
        print(table(results, d, args.trials, faults, estimators))
        print()
    print("failed fits that returned models, all domains and estimators:")
    print(warned(results, faults[1:]))
    print()
    print("mean fit seconds and fits refitted on a corrected clock, all domains:")
    print(fit_times(results, faults, estimators))
    print()
    print(f"cells: successes · median sensor error / clean · median action error / clean; "
          f"! = more than one success in ten below clean; {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
