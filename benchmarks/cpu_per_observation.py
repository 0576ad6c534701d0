"""CPU microseconds per observation, compiled: fit and streaming; and the first fit's CPU on an empty cache.

    PYTHONPATH=<tree> python benchmarks/cpu_per_observation.py [--cold]

CPU time (``time.process_time``), the least of three runs per log, the median over five Aibo
logs of 150 s (seeds 0-4; cubic sensor, quartic action): a figure that the other jobs of a
shared machine disturb less than wall time. Run it alternately on two trees (e.g. a checkout of
the previous commit) for a side-by-side comparison. ``--cold``: the first fit of each estimator
in a fresh process with an empty numba cache (``NUMBA_CACHE_DIR`` a new directory; the
simulation of its log is compiled before the CPU is counted).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

COLD = """
import resource
def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime
from asami_prob.estimators import {name}
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo
log = Aibo().simulate(20.0, 1)
c0 = cpu()
{name}(Polynomial(3), Polynomial(4)).fit(log)
print(cpu() - c0)
"""


def warm() -> str:
    from asami_prob.estimators import ClassicASAMI, KalmanASAMI
    from asami_prob.models import Polynomial
    from asami_prob.sims import Aibo

    logs = [Aibo().simulate(150.0, seed) for seed in range(5)]
    out = []
    for cls in (ClassicASAMI, KalmanASAMI):
        cls(Polynomial(3), Polynomial(4)).fit(logs[0])  # compiled (or loaded) first
        for mode in ("fit", "stream"):
            per = []
            for log in logs:
                events = log.events()
                rows = list(zip(events.t.tolist(), events.command.tolist(), events.observation.tolist()))
                o, c = events.observation, events.command
                domains = (float(np.nanmin(o)), float(np.nanmax(o))), (float(np.nanmin(c)), float(np.nanmax(c)))
                best = math.inf
                for _ in range(3):
                    est = cls(Polynomial(3), Polynomial(4))
                    if mode == "stream":
                        est.reset(*domains)
                        on_command, on_observation = est.on_command, est.on_observation
                        start = time.process_time()
                        for t, cmd, obs in rows:
                            if not math.isnan(cmd):
                                on_command(t, cmd)
                            if not math.isnan(obs):
                                on_observation(t, obs)
                    else:
                        start = time.process_time()
                        est.fit(log)
                    best = min(best, time.process_time() - start)
                per.append(best / log.n_observations * 1e6)
            out.append(f"{cls.__name__} {mode} {np.median(per):.2f}")
    return "; ".join(out)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cold", action="store_true")
    args = parser.parse_args(argv)
    print("CPU us per observation:", warm())
    if args.cold:
        for name in ("ClassicASAMI", "KalmanASAMI"):
            with tempfile.TemporaryDirectory() as cache:
                out = subprocess.run([sys.executable, "-c", COLD.format(name=name)], check=True, capture_output=True,
                                     text=True, env=dict(os.environ, NUMBA_CACHE_DIR=cache))
            print(f"first fit, empty numba cache: {name} {float(out.stdout.split()[-1]):.1f} s CPU")


if __name__ == "__main__":
    main()
