"""The particle filter (issue 28) beside the Kalman estimator and classic ASAMI on the simulated Aibo.

    python benchmarks/particle_filter.py [--seeds 1000 1019] [--particles 100] [--cost | --counts]

For each report seed s (``Aibo().simulate(duration, seed=s)``, a range of seeds, both ends included):

* divergence and errors from the paper's three A0 (Table 1's durations: 150 s for A0(c) = c and
  sgn(c), 300 s for A0 = 1), for ``ParticleASAMI(a0=...)``, ``KalmanASAMI(a0=...)`` and classic ASAMI
  with the paper's settings (gamma 0.999, lambda 1/30, t_start 20 s); ``kalman-state`` is the Kalman
  estimator with ``measurement="state"``, the particle filter's own model. A trial *diverges* when
  :func:`asami_prob.evaluation.evaluate` says it did not succeed (the project's definition: sensor
  error above 10 % of the state range, action error above 10 % of the velocity range, opposite
  scale signs or a scale inconsistency above 0.5); errors are means over the successful trials.
* faults (``asami_prob.sims.faults``), 300 s, no A0: 5 % gross outliers with the Gaussian,
  :class:`GrossOutliers` (0.05) and :class:`StudentT` (4) likelihoods; readings quantised to 4 x their
  step with the Gaussian likelihood and with :class:`Quantisation` (the new step), each against the
  particle filter's own clean errors on the same seeds.
* ``--counts``: from A0 = 1 (300 s) and with 5 % outliers (``GrossOutliers``), against the particle
  count (10, 30, 100, 300).
* ``--cost``: CPU seconds of ``fit`` (record_history=False, best of 3) per observation, for 100 and
  1000 particles and for the Kalman estimator on the same log (the yardstick: the machine's speed
  changes the absolute figures).

Seeds 1-4 were used to develop the filter; the report seeds were not.
"""

from __future__ import annotations

import argparse
import math
import time
from functools import partial

import numpy as np

from asami_prob.estimators import ClassicASAMI, GrossOutliers, KalmanASAMI, ParticleASAMI, Quantisation, StudentT
from asami_prob.evaluation import evaluate
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo
from asami_prob.sims.faults import gross_outliers, quantised_readings, reading_step

CONDITIONS = (("identity", "A0(c) = c", 150.0), ("sign", "A0(c) = sgn(c)", 150.0), ("constant", "A0 = 1", 300.0))


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def estimators(particles: int, seed: int):
    s, a = Polynomial(3), Polynomial(4)
    return {
        "particle": lambda a0: ParticleASAMI(s, a, n_particles=particles, seed=seed, a0=a0),
        "kalman": lambda a0: KalmanASAMI(s, a, a0=a0),
        "kalman-state": lambda a0: KalmanASAMI(s, a, a0=a0, measurement="state"),  # the particle filter's model
        "classic": lambda a0: ClassicASAMI(s, a, a0=a0, gamma=0.999, lam=1 / 30, t_start=20.0),
    }


def trial(estimator, log, truth):
    est = estimator.fit(log)
    e = evaluate(est.sensor_model, est.action_model, truth)
    return e.success, e.sensor_error, e.action_error


def summary(rows):
    ok = [r for r in rows if r[0]]
    n, k = len(rows), len(rows) - len(ok)
    low, high = wilson(k, n)
    s = np.array([r[1] for r in ok]) if ok else np.array([math.nan])
    a = np.array([r[2] for r in ok]) if ok else np.array([math.nan])
    se = lambda x: x.std(ddof=1) / math.sqrt(x.size) if x.size > 1 else math.nan
    return (f"diverged {k:>3}/{n} = {k / n:4.0%} (95 % CI {low:.0%}-{high:.0%}); sensor {s.mean():6.1f} ± {se(s):4.1f} mm, "
            f"action {a.mean():5.1f} ± {se(a):4.1f} mm/s (mean ± its standard error, successes)"), s.mean(), a.mean()


def run(seeds, particles: int) -> None:
    domain = Aibo()
    truth = domain.ground_truth()
    results: dict = {}
    faults: dict = {}
    for seed in seeds:
        logs = {duration: domain.simulate(duration, seed=seed) for duration in (150.0, 300.0)}
        makers = estimators(particles, seed)
        for a0, label, duration in CONDITIONS:
            for name, make in makers.items():
                results.setdefault((label, name), []).append(trial(make(a0), logs[duration], truth))
        clean = logs[300.0]
        outliers = gross_outliers(clean, seed, fraction=0.05)
        step = 4.0 * reading_step(clean)
        coarse = quantised_readings(clean, seed, factor=4.0)
        pf = partial(ParticleASAMI, Polynomial(3), Polynomial(4), n_particles=particles, seed=seed)
        for label, est, log in (
            ("clean, Gaussian", pf(), clean),
            ("5 % outliers, Gaussian", pf(), outliers),
            ("5 % outliers, GrossOutliers(0.05)", pf(likelihood=GrossOutliers(0.05)), outliers),
            ("5 % outliers, StudentT(4)", pf(likelihood=StudentT(4.0)), outliers),
            ("4 x quantised, Gaussian", pf(), coarse),
            ("4 x quantised, Quantisation(step)", pf(quantisation=Quantisation(step)), coarse),
            ("kalman clean", KalmanASAMI(Polynomial(3), Polynomial(4)), clean),
            ("kalman 5 % outliers, robust=True", KalmanASAMI(Polynomial(3), Polynomial(4), robust=True), outliers),
            ("kalman 4 x quantised", KalmanASAMI(Polynomial(3), Polynomial(4)), coarse),
        ):
            faults.setdefault(label, []).append(trial(est, log, truth))
    print(f"Aibo, report seeds {seeds[0]}-{seeds[-1]} ({len(seeds)} logs), ParticleASAMI with {particles} particles")
    for _, label, duration in CONDITIONS:
        print(f"{label} ({duration:g} s)")
        for name in ("particle", "kalman", "kalman-state", "classic"):
            print(f"  {name:<9}{summary(results[label, name])[0]}")
    print("faults (300 s, no A0)")
    base = summary(faults["clean, Gaussian"])
    for label, rows in faults.items():
        text, s, a = summary(rows)
        ratio = f"  x clean particle: sensor {s / base[1]:.2f}, action {a / base[2]:.2f}" if not label.startswith("kalman") else ""
        print(f"  {label:<36}{text}{ratio}")


def cost(particles=(100, 1000), seed: int = 1000) -> None:
    log = Aibo().simulate(300.0, seed=seed)
    n_obs = int(np.count_nonzero(~np.isnan(log.observation)))
    s, a = Polynomial(3), Polynomial(4)
    makers = [(f"particle N={n}", partial(ParticleASAMI, s, a, n_particles=n, record_history=False))
              for n in particles]
    makers += [(f"particle N={n}, GrossOutliers", partial(ParticleASAMI, s, a, n_particles=n, record_history=False,
                                                          likelihood=GrossOutliers(0.05))) for n in particles]
    makers.append(("kalman", partial(KalmanASAMI, s, a, record_history=False)))
    for _, make in makers:
        make().fit(log)  # compiled (or loaded from the cache) first
    print(f"cost: CPU of fit on a 300 s Aibo log ({n_obs} readings), best of 3, record_history=False")
    for label, make in makers:
        best = math.inf
        for _ in range(3):
            start = time.process_time()
            make().fit(log)
            best = min(best, time.process_time() - start)
        per = best / n_obs * 1e6
        n = next((int(w[2:].rstrip(",")) for w in label.split() if w.startswith("N=")), None)
        extra = f", {per / (n / 100):.2f} us per 100 particles" if n else ""
        print(f"  {label:<30}{per:8.2f} us per observation{extra}")


def counts(seeds, particle_counts=(10, 30, 100, 300)) -> None:
    """Divergence and errors from A0 = 1 (300 s) against the particle count, clean and with 5 % outliers."""
    domain = Aibo()
    truth = domain.ground_truth()
    rows: dict = {}
    for seed in seeds:
        clean = domain.simulate(300.0, seed=seed)
        bad = gross_outliers(clean, seed, fraction=0.05)
        for n in particle_counts:
            make = partial(ParticleASAMI, Polynomial(3), Polynomial(4), n_particles=n, seed=seed)
            rows.setdefault(("A0 = 1, clean", n), []).append(trial(make(a0="constant"), clean, truth))
            rows.setdefault(("5 % outliers, GrossOutliers(0.05)", n), []).append(
                trial(make(likelihood=GrossOutliers(0.05)), bad, truth))
    print(f"particle count, Aibo 300 s, report seeds {seeds[0]}-{seeds[-1]} ({len(seeds)} logs)")
    for (label, n), found in rows.items():
        print(f"  {label:<36} N = {n:<5}{summary(found)[0]}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs=2, default=[1000, 1019], metavar=("FIRST", "LAST"))
    parser.add_argument("--particles", type=int, default=100)
    parser.add_argument("--cost", action="store_true", help="only the cost per observation")
    parser.add_argument("--counts", action="store_true", help="only divergence and errors against the particle count")
    args = parser.parse_args(argv)
    if args.cost:
        cost()
        return
    if args.counts:
        counts(list(range(args.seeds[0], args.seeds[1] + 1)))
        return
    run(list(range(args.seeds[0], args.seeds[1] + 1)), args.particles)


if __name__ == "__main__":
    main()
