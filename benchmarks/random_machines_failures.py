"""Why the default Kalman sensor model misses the oracle on random machines: the ratio by machine parameter.

Runs the default ``KalmanASAMI(Polynomial(3), Polynomial(4))`` (and ``ClassicASAMI`` with
``--classic``) on tuning-set machines (seeds 5000-5999 only: nothing here may be read on the
report set) and prints the median and 90th percentile of the sensor and action oracle ratios,
and the successes, by each machine parameter in turn (family, drift, policy, lags, frame rate,
log length, time unit, the ADC's resolution, a slow coarse sensor, the command repeated), then
the worst machines with their parameters and the filter's own figures (the reference readings,
the switch to the reading measurement, the reading-noise estimate against the true one).

Run::

    python benchmarks/random_machines_failures.py --n 60            # tuning seeds 5000-5059
    python benchmarks/random_machines_failures.py --n 60 --jobs 2 --json failures.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import evaluate, oracle_fit
from asami_prob.models import Polynomial
from asami_prob.sims import RandomMachine

TUNING = range(5000, 6000)

DEFAULTS = {
    "kalman": lambda: KalmanASAMI(Polynomial(3), Polynomial(4)),
    "classic": lambda: ClassicASAMI(Polynomial(3), Polynomial(4)),
}


def machine_row(seed: int) -> dict:
    """The machine's parameters the tables group by (times in seconds)."""
    machine = RandomMachine(seed)
    s = machine.spec
    return {
        "seed": seed, "family": machine.family, "action": s.action, "drift": s.drift, "policy": s.policy,
        "actuation_lag": s.actuation_lag / s.traverse, "sensing_lag": s.sensing_lag / s.traverse,
        "frame_rate": s.frame_rate, "minutes": s.duration / 60, "time_unit": s.time_unit, "adc_bits": s.adc_bits,
        "slow_sensor": s.sensor_period > 0, "repeat_command": s.repeat_command, "lsb": s.lsb,
        "noise_const": s.noise_const, "noise_prop": s.noise_prop, "traverse": s.traverse,
        "rising": s.raw1 > 0,
    }


def fit_one(seed: int, name: str, make=None) -> dict:
    """One machine with one estimator (``make``: a factory; default the named default): its figures."""
    if seed not in TUNING:
        raise ValueError(f"seed {seed} is not a tuning seed (5000-5999)")
    machine = RandomMachine(seed)
    row = machine_row(seed)
    row["estimator"] = name
    log = machine.simulate(machine.trial_duration, seed=[seed, 1])
    truth = machine.ground_truth()
    started = time.perf_counter()
    try:
        estimator = (make or DEFAULTS[name])().fit(log)
        oracle = oracle_fit(log, estimator.sensor_model.basis, estimator.action_model.basis)
        e = evaluate(estimator.sensor_model, estimator.action_model, truth, oracle=oracle)
    except Exception as error:  # a crash: counted, never hidden
        row.update(crashed=True, error=f"{type(error).__name__}: {error}")
        return row
    row.update(
        crashed=False, success=bool(e.success), reason=e.reason, seconds=time.perf_counter() - started,
        n_observations=int(log.n_observations),
        sensor_ratio=float(e.sensor_oracle_ratio), action_ratio=float(e.action_oracle_ratio),
        sensor_percent=100 * float(e.sensor_error) / truth.state_range,
        oracle_percent=100 * float(e.sensor_oracle_error) / truth.state_range,
    )
    if isinstance(estimator, KalmanASAMI):
        readings = log.observation[np.isfinite(log.observation)]
        o1, o2 = estimator.references_
        row.update(
            switch=None if estimator.switch_time_ is None else float(estimator.switch_time_) / log.duration,
            reading_noise=float(estimator.noise_.reading_std()) if hasattr(estimator, "noise_") else math.nan,
            true_noise=float(machine.spec.noise_const), references_span=abs(o2 - o1) / float(np.ptp(readings)),
        )
    return row


def _band(key, value):
    if key in ("actuation_lag", "sensing_lag"):
        return "none" if value == 0 else ("< 5 %" if value < 0.05 else ">= 5 %")
    if key == "frame_rate":
        return "< 3 Hz" if value < 3 else ("3-10 Hz" if value < 10 else ">= 10 Hz")
    if key == "minutes":
        return "< 10 min" if value < 10 else ("10-30 min" if value < 30 else ">= 30 min")
    return str(value)


def _stats(values):
    values = np.array([v for v in values if not math.isnan(v)], dtype=float)
    if values.size == 0:
        return math.nan, math.nan
    return float(np.median(values)), float(np.percentile(values, 90))


def table(rows, key) -> list[str]:
    groups = defaultdict(list)
    for r in rows:
        groups[(r["estimator"], _band(key, r[key]))].append(r)
    lines = [f"{'estimator':<9}{key:<16}{'n':>4}{'crash':>6}{'success':>9}{'S med':>9}{'S p90':>9}"
             f"{'A med':>8}{'A p90':>8}{'S err %':>9}{'oracle %':>9}"]
    for (name, group), members in sorted(groups.items()):
        ok = [r for r in members if not r["crashed"]]
        s = _stats(r["sensor_ratio"] for r in ok)
        a = _stats(r["action_ratio"] for r in ok)
        err = _stats(r["sensor_percent"] for r in ok)[0]
        orc = _stats(r["oracle_percent"] for r in ok)[0]
        lines.append(f"{name:<9}{group:<16}{len(members):>4}{len(members) - len(ok):>6}"
                     f"{sum(r['success'] for r in ok):>5}/{len(members):<3}{s[0]:>9.3g}{s[1]:>9.3g}"
                     f"{a[0]:>8.3g}{a[1]:>8.3g}{err:>9.3g}{orc:>9.3g}")
    return lines


def run(seeds, names, jobs: int) -> list[dict]:
    tasks = [(seed, name) for seed in seeds for name in names]
    if jobs <= 1:
        return [fit_one(*task) for task in tasks]
    with ProcessPoolExecutor(jobs) as pool:
        return list(pool.map(fit_one, *zip(*tasks), chunksize=4))


KEYS = ("family", "action", "drift", "policy", "actuation_lag", "sensing_lag", "frame_rate", "minutes", "time_unit",
        "adc_bits", "slow_sensor", "repeat_command", "rising")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=60, help="machines (default 60)")
    parser.add_argument("--start", type=int, default=5000, help="first seed (tuning seeds 5000-5999 only)")
    parser.add_argument("--classic", action="store_true", help="also the default ClassicASAMI")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--worst", type=int, default=10, help="list this many worst machines (default 10)")
    parser.add_argument("--json", help="write every trial's figures here")
    args = parser.parse_args(argv)
    seeds = range(args.start, args.start + args.n)
    if seeds.start < TUNING.start or seeds.stop > TUNING.stop:
        parser.error("tuning seeds are 5000-5999: this script never reads the report set")
    began = time.perf_counter()
    rows = run(seeds, ["kalman"] + (["classic"] if args.classic else []), args.jobs)
    print(f"default estimators on tuning machines {seeds.start}-{seeds.stop - 1}: {time.perf_counter() - began:.0f} s")
    for key in KEYS:
        print()
        print("\n".join(table(rows, key)))
    kalman = sorted((r for r in rows if r["estimator"] == "kalman" and not r["crashed"]),
                    key=lambda r: -r["sensor_ratio"])
    print(f"\nthe {args.worst} worst Kalman sensor ratios:")
    for r in kalman[: args.worst]:
        print(f"  {r['seed']} S {r['sensor_ratio']:.3g} ({r['sensor_percent']:.2g} % vs {r['oracle_percent']:.2g} %) "
              f"A {r['action_ratio']:.3g} {r['family']}/{r['action']}/{r['drift']}/{r['policy']} "
              f"lags {r['actuation_lag']:.2f},{r['sensing_lag']:.2f} {r['frame_rate']:.3g} Hz {r['minutes']:.3g} min "
              f"{r['time_unit']} adc {r['adc_bits']} slow {r['slow_sensor']} switch {r['switch']} "
              f"sigma_o {r['reading_noise']:.3g} (true const {r['true_noise']:.3g})")
    for r in rows:
        if r["crashed"]:
            print(f"crash: {r['seed']} {r['estimator']} ({r['time_unit']}, {r['minutes']:.3g} min): {r['error']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
