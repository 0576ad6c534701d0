"""The estimators' speed: streaming, fit, a thousand trials, memory, compile time.

    python benchmarks/bench_estimators.py [--repeats 7] [--trials 1000] [--skip-compile]

All in one run, so that ratios compare like with like on this noisy 2-core machine:

* **streaming**: the robot's main loop, ``on_command`` / ``on_observation`` called per event of
  150 s Aibo logs (cubic sensor, quartic action; Kalman in its default reading mode), median
  microseconds per observation over the repeats, for the readable code (``engine="python"``,
  today's code before the kernels) and the compiled kernels (the default), and their ratio;
* **fit**: ``fit(log)`` on the same logs, microseconds per observation;
* **the yardsticks** (issue 29): the minimal numba kernels of :mod:`minimal_kernels` (the same
  algorithms and dimensions, one loop, no history, no status codes, no state vector) on the same
  logs, and each estimator's fit and its compiled replay alone (the steps' ``replay`` on a
  fresh state, no screening, no snapshots objects) as ratios of them; the floor of a call from
  Python into compiled code passing two floats, and the streaming cost against the target
  ``2 x (the replay's cost per observation) + that floor``;
* **a thousand trials**: ``--trials`` Aibo trials of 150 s, simulation, ``fit_many`` and the
  evaluation against the truth included, wall seconds, per estimator (compiled only; the
  readable code's figure is the streaming cost times the observations);
* **scaling**: compiled ``fit`` per observation on logs of 150, 600 and 2400 s (seed 0), and
  ``fit_many`` seconds per trial over 100, 200 and 400 trials: linear growth is a constant there;
* **memory**: bytes the history holds per observation, and what ``record_history=False``
  keeps (nothing that grows);
* **compile**: the first fit of each estimator in a fresh process with an empty numba cache
  (``NUMBA_CACHE_DIR`` pointed at a new directory): what the first run after an install costs,
  once, as CPU seconds (user + system, the fit alone: the simulation of its log is done and
  compiled before), and the wall seconds; the second process loads the cache. Then the first
  streaming call after that fit (compiles nothing more when the steps are not inlined into the
  replay).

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

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import minimal_kernels  # noqa: E402  (the yardsticks, next to this file)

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
import resource, time
def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime
from asami_prob.estimators import {name}
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo
log = Aibo().simulate(20.0, 1)
c0, t0 = cpu(), time.perf_counter()
est = {name}(Polynomial(3), Polynomial(4)).fit(log)
c1, t1 = cpu(), time.perf_counter()
est.on_command(1e3, 10.0)
est.on_observation(1e3 + 0.05, 30.0)
c2 = cpu()
print(c1 - c0, t1 - t0, c2 - c1)
"""


def first_fit_seconds(name: str, cache: str) -> tuple[float, float, float]:
    """(CPU s, wall s) of the first fit in a fresh process on ``cache``, and the CPU s of the first streaming calls."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", COMPILE_SCRIPT.format(name=name)], env=env, check=True,
                         capture_output=True, text=True)
    cpu, wall, streaming = (float(v) for v in out.stdout.strip().splitlines()[-1].split())
    return cpu, wall, streaming


def minimal_per_observation(logs, name: str) -> np.ndarray:
    """Microseconds per observation of the minimal kernel of ``name`` on each log."""
    from asami_prob.estimators.classic import starting_action_model
    from asami_prob.estimators.gauge import default_references, pin_sensor

    out = []
    for log in logs:
        events = log.events()
        t, c, o = (np.ascontiguousarray(a, dtype=float) for a in (events.t, events.command, events.observation))
        (o_low, o_high), (c_low, c_high) = _domains(log)
        if name == "classic":
            a0 = starting_action_model("identity")
            a0v = np.array([a0(v) if not math.isnan(v) else 0.0 for v in c.tolist()])
            run = lambda: minimal_kernels.classic(t, c, o, a0v, 3, o_low, o_high, 4, c_low, c_high, 20.0, 0.999,  # noqa
                                                  1.0 / 30.0)
        else:
            references = default_references((o_low, o_high))
            offset, null = pin_sensor(Polynomial(3, (o_low, o_high)), references, 1.0)
            offset, null = np.ascontiguousarray(offset), np.ascontiguousarray(null)
            secant = 1.0 / (references[1] - references[0])
            run = lambda: minimal_kernels.kalman(t, c, o, offset, null, 3, o_low, o_high, 4, c_low, c_high, 10.0,  # noqa
                                                 0.2, 0.01, 1.0, secant)
        run()  # compiled (or loaded) before timing
        best = math.inf
        for _ in range(3):  # the least of three: this machine is shared
            start = time.perf_counter()
            run()
            best = min(best, time.perf_counter() - start)
        out.append(best / log.n_observations * 1e6)
    return np.array(out)


def replay_per_observation(logs, estimator_class) -> np.ndarray:
    """Microseconds per observation of the estimator's compiled replay alone, on a fresh state, history kept."""
    out = []
    for log in logs:
        est = estimator_class(Polynomial(3), Polynomial(4))
        est.fit(log)  # the bases' domains, the references
        events = log.events()
        t, c, o = (np.ascontiguousarray(a, dtype=float) for a in (events.t, events.command, events.observation))
        history = np.empty((log.n_observations, est.history_.buffer.shape[1]))
        snapshots = np.empty((0, 1))
        a0 = np.where(np.isnan(c), 0.0, c)  # A_0 = identity
        best = math.inf
        for _ in range(3):  # the least of three: this machine is shared
            est.reset(*_domains(log))
            st = est._st
            start = time.perf_counter()
            if estimator_class is ClassicASAMI:
                est._steps.replay(st, t, c, o, a0, history, snapshots)
            else:
                est._steps.replay(st, t, c, o, history, snapshots)
            best = min(best, time.perf_counter() - start)
        out.append(best / log.n_observations * 1e6)
    return np.array(out)


def call_floor(n: int = 200000) -> float:
    """Microseconds of one call from Python into compiled code passing two floats (the median of 5 runs)."""
    call = minimal_kernels.two_argument_call
    call(1.0, 2.0)
    runs = []
    for _ in range(5):
        start = time.perf_counter()
        for i in range(n):
            call(0.5, 1.5)
        runs.append((time.perf_counter() - start) / n * 1e6)
    return float(np.median(runs))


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
    compiled = {}
    for name, cls in ESTIMATORS.items():
        for mode in ("stream", "fit"):
            readable = np.median(per_observation(logs, cls, "python", mode))
            compiled[name, mode] = np.median(per_observation(logs, cls, "auto", mode))
            print(f"{name:<8} {mode:<7} {readable:16.2f} {compiled[name, mode]:16.2f} {readable / compiled[name, mode]:7.1f}")
    floor = call_floor()
    print(f"\nyardsticks (us per observation; ratios to the minimal kernel); call floor (two floats) {floor:.3f} us")
    print(f"{'':8} {'minimal':>8} {'replay':>8} {'fit':>8} {'stream':>8} | {'replay/min':>10} {'fit/min':>8} "
          f"{'stream target 2 replay + floor':>31}")
    for name, cls in ESTIMATORS.items():
        minimal = np.median(minimal_per_observation(logs, name))
        alone = np.median(replay_per_observation(logs, cls))
        fit, streamed = compiled[name, "fit"], compiled[name, "stream"]
        target = 2.0 * alone + floor
        print(f"{name:<8} {minimal:8.2f} {alone:8.2f} {fit:8.2f} {streamed:8.2f} | {alone / minimal:10.2f} "
              f"{fit / minimal:8.2f} {target:14.2f} ({'met' if streamed <= target else 'missed'})")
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
        print(f"  {name:<8} {kept.buffer.shape[1] * 8} bytes per observation; without: {bare._buffer.nbytes} bytes, "
              f"{len(bare.snapshots)} snapshots")
    if not args.skip_compile:
        print("\nfirst fit in a fresh process: empty numba cache (CPU s, wall s, then CPU s of the first streaming "
              "calls) / cache filled (CPU s)")
        for name in ESTIMATORS.values():
            with tempfile.TemporaryDirectory() as cache:
                cold, wall, streaming = first_fit_seconds(name.__name__, cache)
                warm = first_fit_seconds(name.__name__, cache)[0]
            print(f"  {name.__name__:<13} {cold:6.1f} CPU, {wall:6.1f} wall, then {streaming:5.2f} / {warm:5.2f}")


if __name__ == "__main__":
    main()
