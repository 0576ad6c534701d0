"""Time classic ASAMI's estimation (not the simulation) per observation.

    python benchmarks/bench_classic.py [--repeats 7] [--duration 150]

Simulates one log per repeat (seed = repeat index), then times ``fit`` alone
with ``time.perf_counter`` and prints the median, min and max microseconds
per observation over the repeats. The paper ran its two regressions per image
at 20 Hz on a 576 MHz processor; the issue's aim is under 20 us here.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from asami_prob.estimators import ClassicASAMI
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--duration", type=float, default=150.0)
    args = parser.parse_args(argv)
    per_obs = []
    for seed in range(args.repeats):
        log = Aibo().simulate(args.duration, seed)
        estimator = ClassicASAMI(Polynomial(3), Polynomial(4))
        start = time.perf_counter()
        estimator.fit(log)
        per_obs.append((time.perf_counter() - start) / log.n_observations * 1e6)
    per_obs = np.array(per_obs)
    print(f"classic ASAMI, cubic sensor + quartic action, {args.duration:g} s trials, "
          f"{log.n_observations} observations each, {args.repeats} repeats "
          f"(python {platform.python_version()}, numpy {np.__version__})")
    print(f"per observation: median {np.median(per_obs):.1f} us, min {per_obs.min():.1f} us, "
          f"max {per_obs.max():.1f} us")


if __name__ == "__main__":
    main()
