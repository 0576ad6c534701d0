"""The self-tuned Kalman filter's NIS over a run, quarter by quarter and whole, and when it switches.

Defaults, cubic sensor, quartic action (``drift=Polynomial(1)`` where the truth's rate depends on
the state: the tank, random machines with a drift, as ``benchmarks/band_coverage.py``); each
domain's ``trial_duration``. Per trial: the switch to the reading measurement (s), the mean NIS of
the reading updates in each quarter of the run and over the whole run; with ``--summary``, per
domain the median over trials of each and the share of trials whose whole-run NIS is within
issue 24's 0.8-1.25.

Seeds: ``--first`` (default 1000, the tuning seeds this script always used) to ``--first + --n - 1``;
the log is ``domain.simulate(domain.trial_duration, seed)`` (a random machine is
``RandomMachine(seed)``, its log seed ``seed`` too).

Usage::

    python benchmarks/nis_over_time.py                                   # aibo, temperature, throttle, seeds 1000-1003
    python benchmarks/nis_over_time.py --domains aibo,temperature,throttle,tank,random --n 10 --first 6000 --summary
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from asami_prob.experiments.coverage_trials import DOMAINS, Factory

LOW, HIGH = 0.8, 1.25


def trial(name: str, seed: int):
    domain = DOMAINS[name](seed)
    drift = domain.ground_truth().drift_states is not None
    est = Factory("kalman", "none")(drift).fit(domain.simulate(domain.trial_duration, seed))
    h = est.history
    nis, used = h.normalised_innovation_squared(), h.reading_update
    quarters = [nis[q][used[q]].mean() if used[q].any() else np.nan for q in np.array_split(np.arange(nis.size), 4)]
    whole = float(nis[used].mean()) if used.any() else np.nan
    return est.switch_time_, quarters, whole


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*", help="domains (the old positional form)")
    parser.add_argument("--domains", default=None, help="comma-separated, of " + ", ".join(DOMAINS))
    parser.add_argument("--n", type=int, default=4)
    parser.add_argument("--first", type=int, default=1000)
    parser.add_argument("--summary", action="store_true")
    args = parser.parse_args(argv)
    names = args.names or (args.domains.split(",") if args.domains else ["aibo", "temperature", "throttle"])
    rows = []
    for name in names:
        for seed in range(args.first, args.first + args.n):
            switch, quarters, whole = trial(name, seed)
            rows.append((name, quarters, whole))
            cells = "  ".join("-" if np.isnan(q) else f"{q:.2f}" for q in quarters)
            when = "never" if switch is None else f"{switch:.0f} s"
            print(f"{name:<12} seed {seed}  switch {when:>8}  NIS by quarter: {cells}  whole run: {whole:.2f}")
    if args.summary:
        print(f"\n| domain | trials | NIS median, quarters 1-4 | whole run: median | within {LOW}-{HIGH} |")
        print("|---|---|---|---|---|")
        for name in names:
            mine = [r for r in rows if r[0] == name]
            q = np.nanmedian(np.array([r[1] for r in mine]), axis=0)
            whole = np.array([r[2] for r in mine])
            inside = np.mean((whole >= LOW) & (whole <= HIGH))
            print(f"| {name} | {len(mine)} | {' / '.join(f'{v:.2f}' for v in q)} | {np.nanmedian(whole):.2f} | "
                  f"{100 * inside:.0f} % |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
