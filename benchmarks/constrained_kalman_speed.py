"""A constrained Kalman fit on either engine: seconds per fit and projections.

    python benchmarks/constrained_kalman_speed.py [--repeats 3]

``KalmanASAMI(Polynomial(3), Polynomial(4), sensor_constraints=Monotone(),
action_constraints=[Monotone("decreasing"), FixedValue(0.0, 0.0)])`` on a 150 s Aibo log (seed
7100, one of the shape-constraint benchmark's reported seeds): median wall seconds per fit over the
repeats on the readable engine and on the kernel, and how many times the posterior mean was
projected (once per snapshot that broke a constraint, and for the final models).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.models import FixedValue, Monotone, Polynomial
from asami_prob.sims import Aibo


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    log = Aibo().simulate(150.0, 7100)
    for engine in ("python", "compiled"):
        seconds = []
        for _ in range(args.repeats + 1):  # the first, compiling or warming caches, is not counted
            start = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                est = KalmanASAMI(Polynomial(3), Polynomial(4), sensor_constraints=Monotone(),
                                  action_constraints=[Monotone("decreasing"), FixedValue(0.0, 0.0)],
                                  engine=engine).fit(log)
            seconds.append(time.perf_counter() - start)
        print(f"{engine:<9} {np.median(seconds[1:]):.3f} s per fit, {est.n_projections_} projections")


if __name__ == "__main__":
    main()
