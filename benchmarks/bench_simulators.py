"""The simulators' speed: one trial's log, compiled against the readable Python loop, and the compile time.

    python benchmarks/bench_simulators.py [--repeats 7] [--skip-compile]

* **per log**: ``simulate(trial_duration, seed)`` of each domain and setting (the Aibo's 150 s
  in both action-curve shapes, the heater block's 1800 s and the cart's 150 s, each with and
  without its state-dependent part), median milliseconds per log over ``--repeats`` seeds
  (0, 1, ...), for ``engine="python"`` (:func:`asami_prob.sims.base.explore`, today's code
  before the kernel) and ``engine="compiled"`` (the default), and their ratio; every compiled
  log is checked against the Python one bit for bit on the way;
* **compile**: the first simulation in a fresh process with an empty numba cache
  (``NUMBA_CACHE_DIR`` pointed at a new directory), which compiles the one kernel all domains
  share, and the first in a second process, which loads it from that cache: what the first
  run after an install costs, once, and what every later process pays.

The Temperature and the Throttle run their kernel twice per log (the ledger of numpy's exp and
tanh, see :mod:`asami_prob.sims.compiled`); the figures include both runs.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

from asami_prob.sims import Aibo, Temperature, Throttle

DOMAINS = {
    "aibo": Aibo(),
    "aibo creep": Aibo(slow_commands="creep"),
    "temperature": Temperature(),
    "temperature drift": Temperature(state_dependent=True),
    "throttle": Throttle(),
    "throttle drag": Throttle(state_dependent=True),
}
COLUMNS = ("t", "command", "observation", "state")

COMPILE_SCRIPT = """
import time
t0 = time.perf_counter()
from asami_prob.sims import Aibo
Aibo().simulate(1.0, 0, engine="compiled")
print(time.perf_counter() - t0)
"""


def per_log_ms(domain, engine: str, seeds) -> tuple[float, list]:
    """Median milliseconds of one ``simulate(trial_duration, seed)``, and the logs."""
    times, logs = [], []
    for seed in seeds:
        t0 = time.perf_counter()
        logs.append(domain.simulate(domain.trial_duration, seed, engine=engine))
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times)), logs


def same_bits(a, b) -> bool:
    """Whether two logs' columns are the same float64 bits."""
    return all(np.array_equal(getattr(a, c).view(np.uint64), getattr(b, c).view(np.uint64)) for c in COLUMNS)


def compile_seconds() -> tuple[float, float]:
    """Seconds of the first simulation in a process with an empty numba cache, then with that cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        runs = [subprocess.run([sys.executable, "-c", COMPILE_SCRIPT], env=env, check=True, capture_output=True,
                               text=True) for _ in range(2)]
    return float(runs[0].stdout.split()[-1]), float(runs[1].stdout.split()[-1])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--skip-compile", action="store_true")
    args = parser.parse_args(argv)
    seeds = range(args.repeats)
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}; "
          f"medians over seeds 0..{args.repeats - 1}\n")
    for domain in DOMAINS.values():  # compile (or load) before timing
        domain.simulate(1.0, 0, engine="compiled")
    print("| domain | duration (s) | events | python (ms/log) | compiled (ms/log) | speed-up | bit-identical |")
    print("|---|---|---|---|---|---|---|")
    for name, domain in DOMAINS.items():
        python_ms, python_logs = per_log_ms(domain, "python", seeds)
        compiled_ms, compiled_logs = per_log_ms(domain, "compiled", seeds)
        same = all(same_bits(a, b) for a, b in zip(compiled_logs, python_logs))
        events = int(np.median([len(log) for log in compiled_logs]))
        print(f"| {name} | {domain.trial_duration:g} | {events} | {python_ms:.1f} | {compiled_ms:.2f} | "
              f"{python_ms / compiled_ms:.0f}x | {'yes' if same else 'NO'} |")
    if not args.skip_compile:
        first, cached = compile_seconds()
        print(f"\ncompile: first simulation with an empty cache {first:.1f} s, from the cache in a new process "
              f"{cached:.2f} s (import included)")


if __name__ == "__main__":
    main()
