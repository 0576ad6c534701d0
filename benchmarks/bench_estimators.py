"""The estimators' speed: streaming, fit, a thousand trials, memory, compile time.

    python benchmarks/bench_estimators.py [--repeats 7] [--trials 1000] [--skip-compile]

All in one run, so that ratios compare like with like on this noisy 2-core machine:

* **streaming**: the robot's main loop, ``on_command`` / ``on_observation`` called per event of
  150 s Aibo logs (cubic sensor, quartic action; Kalman in its default reading mode), median
  microseconds per observation over the repeats, for the readable code (``engine="python"``,
  today's code before the kernels) and the compiled kernels (the default), and their ratio;
* **fit**: ``fit(log)`` on the same logs, microseconds per observation;
* **a thousand trials**: ``--trials`` Aibo trials of 150 s, simulation, ``fit_many`` and the
  evaluation against the truth included, wall seconds, per estimator (compiled only; the
  readable code's figure is the streaming cost times the observations);
* **scaling**: compiled ``fit`` per observation on logs of 150, 600 and 2400 s (seed 0), and
  ``fit_many`` seconds per trial over 100, 200 and 400 trials: linear growth is a constant there;
* **memory**: bytes the history holds per observation, and what ``record_history=False``
  keeps (nothing that grows);
* **compile**: the first fit of each estimator in a fresh process with an empty numba cache
  (``NUMBA_CACHE_DIR`` pointed at a new directory): what the first run after an install costs,
  once; the second process loads the cache.

Logs: integer seeds 0..repeats-1 (streaming and fit), and the trial seeds
``SeedSequence(0).spawn(trials)`` (a thousand trials); nothing is tuned here.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import evaluate
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo

ESTIMATORS = {"classic": ClassicASAMI, "kalman": KalmanASAMI}


def stream(estimator, log) -> float:
    """Seconds to feed a log event by event, as a robot's loop would."""
    events = log.events()
    rows = list(zip(events.t.tolist(), events.command.tolist(), events.observation.tolist()))
    estimator.reset(*_domains(log))
    on_command, on_observation = estimator.on_command, estimator.on_observation
    isnan = math.isnan
    start = time.perf_counter()
    for t, c, o in rows:
        if not isnan(c):
            on_command(t, c)
        if not isnan(o):
            on_observation(t, o)
    return time.perf_counter() - start


def _domains(log):
    events = log.events()
    o, c = events.observation, events.command
    return (float(np.nanmin(o)), float(np.nanmax(o))), (float(np.nanmin(c)), float(np.nanmax(c)))


def per_observation(logs, estimator_class, engine: str, mode: str) -> np.ndarray:
    out = []
    for log in logs:
        est = estimator_class(Polynomial(3), Polynomial(4), engine=engine)
        if mode == "stream":
            seconds = stream(est, log)
        else:
            start = time.perf_counter()
            est.fit(log)
            seconds = time.perf_counter() - start
        out.append(seconds / log.n_observations * 1e6)
    return np.array(out)


def thousand(estimator_class, trials: int) -> tuple[float, float, float, int]:
    """(simulation s, fit_many s, evaluation s, successes) for ``trials`` Aibo trials of 150 s."""
    domain = Aibo()
    truth = domain.ground_truth()
    seeds = np.random.SeedSequence(0).spawn(trials)
    start = time.perf_counter()
    logs = [domain.simulate(150.0, seed) for seed in seeds]
    simulated = time.perf_counter()
    fitted = estimator_class(Polynomial(3), Polynomial(4)).fit_many(logs)
    fit = time.perf_counter()
    successes = sum(evaluate(e.sensor_model, e.action_model, truth).success for e in fitted)
    done = time.perf_counter()
    return simulated - start, fit - simulated, done - fit, successes


COMPILE_SCRIPT = """
import time
t0 = time.perf_counter()
from asami_prob.estimators import {name}
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo
log = Aibo().simulate(20.0, 1)
t1 = time.perf_counter()
{name}(Polynomial(3), Polynomial(4)).fit(log)
print(time.perf_counter() - t1)
"""


def first_fit_seconds(name: str, cache: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", COMPILE_SCRIPT.format(name=name)], env=env, check=True,
                         capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--skip-compile", action="store_true")
    args = parser.parse_args(argv)
    logs = [Aibo().simulate(150.0, seed) for seed in range(args.repeats)]
    for name, cls in ESTIMATORS.items():  # compile (or load) before timing
        cls(Polynomial(3), Polynomial(4)).fit(logs[0])
        stream(cls(Polynomial(3), Polynomial(4)), logs[0])
    print(f"150 s Aibo logs ({logs[0].n_observations} observations), {args.repeats} repeats, cubic sensor + "
          f"quartic action (python {platform.python_version()}, numpy {np.__version__})")
    print(f"{'':8} {'':7} {'readable us/obs':>16} {'compiled us/obs':>16} {'ratio':>7}")
    for name, cls in ESTIMATORS.items():
        for mode in ("stream", "fit"):
            readable = np.median(per_observation(logs, cls, "python", mode))
            compiled = np.median(per_observation(logs, cls, "auto", mode))
            print(f"{name:<8} {mode:<7} {readable:16.2f} {compiled:16.2f} {readable / compiled:7.1f}")
    print(f"\n{args.trials} Aibo trials of 150 s: simulation + fit_many + evaluation (seconds)")
    for name, cls in ESTIMATORS.items():
        simulation, fit, evaluation, successes = thousand(cls, args.trials)
        total = simulation + fit + evaluation
        print(f"  {name:<8} total {total:6.2f} s (simulation {simulation:5.2f}, fit {fit:5.2f}, evaluation "
              f"{evaluation:5.2f}); {successes}/{args.trials} successes")
    print("\nscaling (compiled): fit us per observation by log length; fit_many ms per trial by trials")
    long_logs = {d: Aibo().simulate(d, 0) for d in (150.0, 600.0, 2400.0)}
    for name, cls in ESTIMATORS.items():
        by_length = []
        for d, log in long_logs.items():
            start = time.perf_counter()
            cls(Polynomial(3), Polynomial(4)).fit(log)
            by_length.append(f"{d:g} s: {(time.perf_counter() - start) / log.n_observations * 1e6:.2f}")
        by_trials = []
        for n in (100, 200, 400):
            logs_n = [Aibo().simulate(150.0, s) for s in np.random.SeedSequence(1).spawn(n)]
            start = time.perf_counter()
            cls(Polynomial(3), Polynomial(4)).fit_many(logs_n)
            by_trials.append(f"{n}: {(time.perf_counter() - start) / n * 1e3:.2f}")
        print(f"  {name:<8} {', '.join(by_length)} | {', '.join(by_trials)}")
    print("\nmemory: history bytes per observation (record_history=True) / buffer after the run (False)")
    for name, cls in ESTIMATORS.items():
        kept = cls(Polynomial(3), Polynomial(4)).fit(logs[0]).history_
        bare = cls(Polynomial(3), Polynomial(4), record_history=False).fit(logs[0]).history_
        print(f"  {name:<8} {kept._buffer.shape[1] * 8} bytes per observation; without: {bare._buffer.nbytes} bytes, "
              f"{len(bare.snapshots)} snapshots")
    if not args.skip_compile:
        print("\nfirst fit in a fresh process, empty numba cache / cache filled (seconds)")
        for name in ESTIMATORS.values():
            with tempfile.TemporaryDirectory() as cache:
                cold = first_fit_seconds(name.__name__, cache)
                warm = first_fit_seconds(name.__name__, cache)
            print(f"  {name.__name__:<13} {cold:6.1f} / {warm:5.2f}")


if __name__ == "__main__":
    main()
