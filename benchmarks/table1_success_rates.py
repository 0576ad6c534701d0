"""Success rates of classic ASAMI under the Table 1 protocol over many trials.

    python benchmarks/table1_success_rates.py [--seeds 100 101 102 103 104] [--jobs 2]

Each master seed runs the 15-trial protocol (as ``asami-prob table1 --seed S``);
prints successes per condition pooled over the seeds, with a 95 % Wilson
interval, and the pooled mean errors of the successful trials. Seeds 100-104
were never used for tuning (the tuning seeds were 1-4 and 1000-1011).
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from asami_prob.experiments.table1 import run_table1


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102, 103, 104])
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    pooled: dict[str, list] = {}
    with ProcessPoolExecutor(args.jobs) as pool:
        for seed in args.seeds:
            table = run_table1(15, seed, map_fn=lambda f, xs: pool.map(f, xs))
            for c in table.conditions:
                pooled.setdefault(c["label"], []).extend(c["per_trial"])
    print(f"classic ASAMI, Table 1 protocol, master seeds {args.seeds} ({15 * len(args.seeds)} trials per condition)")
    for label, trials in pooled.items():
        ok = [t for t in trials if t["success"]]
        low, high = wilson(len(ok), len(trials))
        s = np.array([t["sensor_error"] for t in ok])
        a = np.array([t["action_error"] for t in ok])
        print(
            f"  {label:<16} successes {len(ok):>3}/{len(trials)} = {len(ok) / len(trials):.0%} "
            f"(95 % CI {low:.0%}-{high:.0%}); sensor {s.mean():.1f} ± {s.std(ddof=1):.1f} mm, "
            f"action {a.mean():.1f} ± {a.std(ddof=1):.1f} mm/s"
        )


if __name__ == "__main__":
    main()
