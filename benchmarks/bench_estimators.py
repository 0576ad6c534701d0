"""Time each estimator's estimation (not the simulation) per observation.

    python benchmarks/bench_estimators.py [--repeats 7] [--duration 150]

For each repeat a log is simulated (seed = repeat index) outside the timer;
then ``fit`` alone is timed with ``time.perf_counter``. Prints the median,
min and max microseconds per observation over the repeats, for classic ASAMI,
the joint Kalman filter and the scalar-fused ablation (cubic sensor, quartic
action). The paper ran classic ASAMI's two regressions per image at 20 Hz on
a 576 MHz processor; the aim for classic ASAMI here is under 20 us.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from asami_prob.estimators import ClassicASAMI, KalmanASAMI, ScalarFusedASAMI
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo

ESTIMATORS = {"classic": ClassicASAMI, "kalman": KalmanASAMI, "scalar-fused": ScalarFusedASAMI}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--duration", type=float, default=150.0)
    parser.add_argument("--estimators", nargs="+", default=list(ESTIMATORS), choices=list(ESTIMATORS))
    args = parser.parse_args(argv)
    logs = [Aibo().simulate(args.duration, seed) for seed in range(args.repeats)]
    print(
        f"{args.duration:g} s Aibo logs ({logs[0].n_observations} observations), {args.repeats} repeats, "
        f"cubic sensor + quartic action (python {platform.python_version()}, numpy {np.__version__})"
    )
    for name in args.estimators:
        per_obs = []
        for log in logs:
            estimator = ESTIMATORS[name](Polynomial(3), Polynomial(4))
            start = time.perf_counter()
            estimator.fit(log)
            per_obs.append((time.perf_counter() - start) / log.n_observations * 1e6)
        per_obs = np.array(per_obs)
        print(
            f"  {name:<13} per observation: median {np.median(per_obs):6.1f} us, "
            f"min {per_obs.min():6.1f} us, max {per_obs.max():6.1f} us"
        )


if __name__ == "__main__":
    main()
