"""What the first fit after an install costs: the compiled kernels' compilation, then the cache.

Each estimator in a fresh process whose numba cache is an empty folder (``NUMBA_CACHE_DIR``), as
after an install: the simulator's first 150 s Aibo log, the first fit (compiling), a second fit;
then the same in a second fresh process on the now-filled cache. Wall and CPU time per step.
Usage: ``python benchmarks/first_fit.py`` (about a minute on 2 cores).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

STEP = r"""
import sys, time
t0, c0 = time.perf_counter(), time.process_time()
from asami_prob import Aibo, ClassicASAMI, KalmanASAMI, Polynomial
log = Aibo().simulate(150.0, seed=0)
t1, c1 = time.perf_counter(), time.process_time()
cls = KalmanASAMI if sys.argv[1] == "kalman" else ClassicASAMI
cls(Polynomial(3), Polynomial(4)).fit(log)
t2, c2 = time.perf_counter(), time.process_time()
cls(Polynomial(3), Polynomial(4)).fit(log)
t3 = time.perf_counter()
print(f"import + first simulation {t1 - t0:5.1f} s wall {c1 - c0:5.1f} s CPU; "
      f"first fit {t2 - t1:5.1f} s wall {c2 - c1:5.1f} s CPU; second fit {t3 - t2:.3f} s")
"""


def main() -> None:
    for name in ("kalman", "classic"):
        with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            for state in ("empty cache", "cached"):
                out = subprocess.run([sys.executable, "-c", STEP, name], env=env, capture_output=True, text=True, check=True)
                print(f"{name:8} {state:12} {out.stdout.strip()}")


if __name__ == "__main__":
    main()
