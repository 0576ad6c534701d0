"""What the first fit compiles: CPU seconds per compiled step, in a fresh process on an empty numba cache.

For each estimator (and the Kalman filter with both lags learned), a fresh process with an empty
``NUMBA_CACHE_DIR`` fits a 150 s Aibo log (seed 0; simulated, and its simulator compiled, before
timing) with a cubic sensor and a quartic action basis, listening to numba's compile events
(``numba.core.event``): each compiled function's CPU seconds, with (``incl``) and without
(``excl``) the functions compiled inside its compile, and the step whose compile asked for it.
numba's own helpers (``impl``, ``ol_*``) are listed only under one of the library's steps.

Usage: ``python benchmarks/compile_profile.py [kalman] [classic] [lagged]`` (all three by default;
about 20 s of CPU each on 2 cores).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

STEP = r"""
import sys, time
from numba.core import event
from asami_prob import Aibo, ClassicASAMI, KalmanASAMI, Polynomial
from asami_prob.estimators.options import Lag

log = Aibo().simulate(150.0, seed=0)
make = {"kalman": lambda: KalmanASAMI(Polynomial(3), Polynomial(4)),
        "classic": lambda: ClassicASAMI(Polynomial(3), Polynomial(4)),
        "lagged": lambda: KalmanASAMI(Polynomial(3), Polynomial(4), lag=Lag(actuation="learn", sensing="learn"))}
stack, rows = [], []


class Listener(event.Listener):
    def on_start(self, ev):
        f = ev.data["dispatcher"].py_func
        stack.append([f"{f.__module__.split('.')[-1]}.{f.__qualname__}", time.process_time(), 0.0])

    def on_end(self, ev):
        name, start, inner = stack.pop()
        spent = time.process_time() - start
        if stack:
            stack[-1][2] += spent
        rows.append((name, stack[-1][0] if stack else "-", spent, spent - inner))


estimator = make[sys.argv[1]]()
start = time.process_time()
with event.install_listener("numba:compile", Listener()):
    estimator.fit(log)
print(f"{sys.argv[1]}: first fit {time.process_time() - start:.2f} s of CPU")
ours = ("kalman.", "classic.", "linear.", "lag.")
for name, parent, incl, excl in sorted(rows, key=lambda row: -row[2]):
    if parent == "-" or parent.startswith(ours):
        print(f"  {name:46} <- {parent:26} incl {incl:6.2f} excl {excl:6.2f}")
"""


def main(argv=None) -> None:
    names = (argv if argv is not None else sys.argv[1:]) or ["kalman", "classic", "lagged"]
    for name in names:
        with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            out = subprocess.run([sys.executable, "-c", STEP, name], env=env, capture_output=True, text=True, check=True)
            print(out.stdout.rstrip())


if __name__ == "__main__":
    main()
