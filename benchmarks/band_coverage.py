"""Coverage of the learned models' bands against the truth, at 25 %, 50 % and 100 % of the run (issue 24).

For every domain (the simulated Aibo, the temperature block, the throttle cart, the tank, and
random machines) and N trials, :func:`asami_prob.experiments.coverage_trials.coverage_trial`:
each trial's log is ``domain.simulate(domain.trial_duration, seed=[seed, 1])`` (a random machine
is ``RandomMachine(seed)`` itself); the estimator is fitted afresh on the first 25 %, 50 % and
100 % of the log's duration (the usual bases, ``Polynomial(3)`` sensor and ``Polynomial(4)``
action, and ``drift=Polynomial(1)`` where the truth's rate depends on the state: the tank, random
machines with a drift), and at each fraction every evaluation point's error against the truth in
the reported model's gauge (:mod:`asami_prob.coverage`: the pinned gauge for the Kalman
estimator, the least-squares affine map for classic ASAMI) is recorded with the parts of its band.
From those records, in one run: the covered fraction at 50 % and 95 % and at the reliability
diagram's levels (10 %, 20 %, ..., 90 %, 95 %, 99 %), for the sensor and the action model, of the
full band and of the coefficients' part alone (``coefficient_std``: what ``bands="coefficients"``
reports; the means are bit-identical), pooled over the trials' points, with the standard error
of the mean of the per-trial fractions (the trial is the unit: one trial's points are correlated);
and the median over trials of each fit's mean NIS.

Seeds (``--half``): tuning seeds 5000-5999 (anything chosen on measurements, such as the
discrepancy's options, is chosen on these), report seeds 6000-6999 (only reported). Trial i of a
half has seed ``first + --start + i``. The two are never mixed.

Run::

    python benchmarks/band_coverage.py --quick                               # 3 trials a domain, report seeds
    python benchmarks/band_coverage.py --n 100 --jobs 2 --cache .band_cache  # the record
    python benchmarks/band_coverage.py --n 30 --half tuning --cache .band_cache --domains aibo
    python benchmarks/band_coverage.py --n 20 --estimator classic

Cells inside issue 24's targets (50 % bands covering 40-60 %, 95 % bands 90-98 %, the coverage rounded
to the percent) are printed in bold. ``--cache DIR`` keeps one JSON file per trial (keyed by the estimator, the bands' settings, the
domain and the seed): a rerun computes only the trials it has not seen, so a larger ``--n`` or
another summary is cheap. ``--json FILE`` writes the summary and the records.

Classic ASAMI with ``bands=None`` has no band (plain ``LinearModel``, no ``std``): nothing to cover.
A fit that raises is counted as a crash and left out of the coverage (never hidden: the count is
printed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from asami_prob.experiments.coverage_trials import DIAGRAM_LEVELS, DOMAINS, FRACTIONS, cache_path, pooled_coverage, run_cached

#: The first seed of each half.
HALVES = {"tuning": 5000, "report": 6000}


def _ranges(seeds) -> str:
    """1, 2, 3, 7, 8 -> '1-3, 7-8'."""
    out, start = [], None
    for i, seed in enumerate(seeds):
        if start is None:
            start = seed
        if i + 1 == len(seeds) or seeds[i + 1] != seed + 1:
            out.append(f"{start}-{seed}" if seed != start else f"{seed}")
            start = None
    return ", ".join(out)


def summarise(records: list[dict], levels=DIAGRAM_LEVELS, **options) -> list[dict]:
    """Per (domain, fraction): the trials, crashes, NIS and, per model and level, (coverage, se)."""
    out = []
    for domain in dict.fromkeys(r["domain"] for r in records):
        mine = [r for r in records if r["domain"] == domain]
        for fraction in FRACTIONS:
            cells = [r["fractions"][str(fraction)] for r in mine]
            ok = [c for c in cells if "crashed" not in c]
            nis = np.array([c["nis"] for c in ok if c.get("nis") is not None])
            entry = {"domain": domain, "fraction": fraction, "trials": len(ok), "crashed": len(cells) - len(ok),
                     "nis_median": float(np.median(nis)) if nis.size else math.nan,
                     "seconds": float(np.mean([r["seconds"] for r in mine]))}
            for which in ("sensor", "action"):
                for parts in ("all", "coefficients"):
                    for level in levels:
                        p, se, _ = pooled_coverage(mine, which, fraction, level, parts=parts, **options)
                        entry[f"{which}_{parts}_{level:g}"] = (p, se)
            out.append(entry)
    return out


#: Issue 24's targets per level (a cell inside is printed in bold).
TARGETS = {0.5: (0.40, 0.60), 0.95: (0.90, 0.98)}


def _pct(pair, level=None) -> str:
    p, se = pair
    text = f"{100 * p:.0f} ± {100 * se:.0f} %" if math.isfinite(se) else f"{100 * p:.0f} %"
    if level is not None and TARGETS[level][0] <= round(p, 2) <= TARGETS[level][1]:
        text = f"**{text}**"
    return text


def format_table(summary: list[dict], parts: str = "all") -> str:
    lines = ["| domain | run | trials | S 50 % | S 95 % | A 50 % | A 95 % | NIS median |", "|---|---|---|---|---|---|---|---|"]
    for e in summary:
        crashed = f" (+{e['crashed']} crashed)" if e["crashed"] else ""
        cells = " | ".join(_pct(e[f"{w}_{parts}_{lv:g}"], lv) for w in ("sensor", "action") for lv in (0.5, 0.95))
        nis = f"{e['nis_median']:.2f}" if math.isfinite(e["nis_median"]) else ""
        lines.append(f"| {e['domain']} | {100 * e['fraction']:.0f} % | {e['trials']}{crashed} | {cells} | {nis} |")
    return "\n".join(lines)


def format_diagram(summary: list[dict], levels=DIAGRAM_LEVELS) -> str:
    """The reliability diagram as a table: nominal level against covered fraction (the full bands)."""
    lines = ["| domain | run | model | " + " | ".join(f"{100 * lv:g}" for lv in levels) + " |",
             "|---|---|---|" + "---|" * len(levels)]
    for e in summary:
        for which in ("sensor", "action"):
            cells = " | ".join(f"{100 * e[f'{which}_all_{lv:g}'][0]:.0f}" for lv in levels)
            lines.append(f"| {e['domain']} | {100 * e['fraction']:.0f} % | {which[0].upper()} | {cells} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=100, help="trials per domain (the record: 100)")
    parser.add_argument("--start", type=int, default=0, help="skip the half's first START seeds")
    parser.add_argument("--quick", action="store_true", help="3 trials per domain")
    parser.add_argument("--half", choices=sorted(HALVES), default="report",
                        help="tuning: seeds 5000-5999; report: seeds 6000-6999")
    parser.add_argument("--domains", default=",".join(DOMAINS), help="comma-separated, of " + ", ".join(DOMAINS))
    parser.add_argument("--estimator", choices=("kalman", "classic"), default="kalman")
    parser.add_argument("--bands", default="default",
                        help="kalman: 'default' (discrepancy) or a key of discrepancy.BANDS; classic: 'sandwich' or 'hc0'")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes")
    parser.add_argument("--cache", help="a folder of per-trial records: reruns compute only the new trials")
    parser.add_argument("--json", help="write the summary and every trial's record here")
    parser.add_argument("--cached-only", action="store_true",
                        help="only the trials already in --cache (the seeds used are printed): a partial record")
    args = parser.parse_args(argv)
    n = 3 if args.quick else args.n
    first = HALVES[args.half] + args.start
    if args.start + n > 1000:
        parser.error("a half has 1000 seeds")
    domains = args.domains.split(",")
    tasks = [(d, seed, args.estimator, args.bands, args.cache) for d in domains for seed in range(first, first + n)]
    if args.cached_only:
        tasks = [t for t in tasks if cache_path(args.cache, *t[2:4], *t[:2]).exists()]
        for d in domains:
            seeds = [t[1] for t in tasks if t[0] == d]
            print(f"{d}: {len(seeds)} cached trials, seeds {_ranges(seeds)}")
    start = time.perf_counter()
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            records = list(pool.map(run_cached, *zip(*tasks), chunksize=1))
    else:
        records = [run_cached(*task) for task in tasks]
    summary = summarise(records)
    cpu = {d: np.mean([r["seconds"] for r in records if r["domain"] == d]) for d in domains}
    print(f"{args.estimator} (bands={args.bands}), {n} trials a domain{' (cached only)' if args.cached_only else ''}, "
          f"{args.half} seeds {first}-{first + n - 1}, "
          f"{time.perf_counter() - start:.0f} s wall; CPU s per trial (3 fits, cached or not): "
          + ", ".join(f"{d} {s:.1f}" for d, s in cpu.items()))
    print("\ncoverage of the bands (pooled over the trials' points; ± the standard error over trials)")
    print(format_table(summary))
    if args.estimator == "kalman":
        print("\nthe same fits, coefficient bands alone (bands='coefficients'; the means are bit-identical)")
        print(format_table(summary, "coefficients"))
    print("\nreliability diagram: covered % of the full bands at each nominal level (%)")
    print(format_diagram(summary))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "summary": summary, "records": records}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
