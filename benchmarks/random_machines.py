"""The default estimators on random machines: oracle ratios and successes per family (issue 23).

Each machine is ``RandomMachine(seed)``; its log is ``machine.simulate(machine.trial_duration,
seed=[seed, 1])`` (a stream of its own). Both estimators run with their defaults and the
project's usual bases (``KalmanASAMI(Polynomial(3), Polynomial(4))``, ``ClassicASAMI(...)``),
nothing tuned here. Each fit is evaluated against the machine's ground truth with the oracle of
the same bases on the same log (:func:`asami_prob.evaluation.oracle_fit`): the oracle ratio is
the learned model's error over the oracle's, 1 when the data limit the fit.

Report seeds are 6000 and up (the default); tuning seeds 5000-5999 are for choosing anything,
and nothing here was chosen on either. A fit that raises is a crash, counted apart.

Run::

    python benchmarks/random_machines.py --n 50                 # report seeds 6000-6049
    python benchmarks/random_machines.py --n 50 --json out.json # and every trial's figures
    python benchmarks/random_machines.py --summarise out.json   # the tables again, from a saved run

Percentiles are over every non-crashed fit of a family (a diverged fit's ratio included, inf
where its model is not finite); success is the evaluation's (``asami_prob.evaluation``).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import defaultdict

import numpy as np

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import evaluate, oracle_fit
from asami_prob.models import Polynomial
from asami_prob.sims import RandomMachine

ESTIMATORS = {
    "kalman": lambda: KalmanASAMI(Polynomial(3), Polynomial(4)),
    "classic": lambda: ClassicASAMI(Polynomial(3), Polynomial(4)),
}


def run_one(seed: int, name: str) -> dict:
    """One machine, one estimator: the figures of the fit (or the crash)."""
    machine = RandomMachine(seed)
    spec = machine.spec
    row = {
        "seed": seed, "estimator": name, "family": machine.family, "action": spec.action, "drift": spec.drift,
        "policy": spec.policy, "actuation_lag": spec.actuation_lag > 0, "sensing_lag": spec.sensing_lag > 0,
        "frame_rate": spec.frame_rate, "minutes": spec.duration / 60, "time_unit": spec.time_unit,
        "messy": bool(spec.repeat_command or spec.sensor_period > 0),
    }
    return _fit(row, machine, machine.simulate(machine.trial_duration, seed=[seed, 1]), name)


def run_named(label: str, domain, seed: int, name: str) -> dict:
    """One trial of a named domain setting (``experiments.domains.DOMAIN_SETTINGS``), the same figures."""
    row = {"seed": seed, "estimator": name, "family": label}
    return _fit(row, domain, domain.simulate(domain.trial_duration, seed=[seed, 1]), name)


def _fit(row: dict, domain, log, name: str) -> dict:
    truth = domain.ground_truth()
    start = time.perf_counter()
    try:
        estimator = ESTIMATORS[name]().fit(log)
        oracle = oracle_fit(log, estimator.sensor_model.basis, estimator.action_model.basis)
        e = evaluate(estimator.sensor_model, estimator.action_model, truth, oracle=oracle)
    except Exception as error:  # a crash: counted, never hidden
        row.update(crashed=True, error=f"{type(error).__name__}: {error}")
        return row
    row.update(
        crashed=False, success=e.success, reason=e.reason, seconds=time.perf_counter() - start,
        n_observations=log.n_observations,
        sensor_ratio=e.sensor_oracle_ratio, action_ratio=e.action_oracle_ratio,
        sensor_error=e.sensor_error, action_error=e.action_error,
        sensor_oracle=e.sensor_oracle_error, action_oracle=e.action_oracle_error,
        sensor_percent=100 * e.sensor_error / truth.state_range,
    )
    return row


def _percentiles(values) -> tuple[float, float]:
    values = np.array([v for v in values if not math.isnan(v)], dtype=float)
    if values.size == 0:
        return math.nan, math.nan
    return float(np.median(values)), float(np.percentile(values, 90))


def summarise(rows, key: str) -> list[str]:
    """One line per (estimator, group of ``key``) and one over all."""
    groups = defaultdict(list)
    for row in rows:
        groups[(row["estimator"], str(row[key]))].append(row)
        groups[(row["estimator"], "all")].append(row)
    width = max(14, 2 + max(len(group) for _, group in groups))
    lines = [f"{'estimator':<10}{key:<{width}}{'n':>4}{'crash':>6}{'success':>9}"
             f"{'S ratio: med':>14}{'p90':>9}{'A ratio: med':>14}{'p90':>9}"]
    for (name, group), members in sorted(groups.items()):
        fitted = [r for r in members if not r["crashed"]]
        s_med, s_90 = _percentiles(r["sensor_ratio"] for r in fitted)
        a_med, a_90 = _percentiles(r["action_ratio"] for r in fitted)
        success = sum(r["success"] for r in fitted)
        lines.append(f"{name:<10}{group:<{width}}{len(members):>4}{len(members) - len(fitted):>6}"
                     f"{f'{success}/{len(members)}':>9}{s_med:>14.3g}{s_90:>9.3g}{a_med:>14.3g}{a_90:>9.3g}")
    return lines


def _reason(part: str) -> str:
    """The kind of one of an evaluation's reasons, without its numbers."""
    for kind in ("sensor error", "action error", "scale consistency"):
        if part.startswith(kind):
            return kind
    return "opposite scales" if part.startswith("the action and sensor scales") else part


def report(rows, named) -> None:
    """Every table of a run: per family and per part, the drift-free machines apart, the failures' reasons."""
    for row in rows:
        row.setdefault("rate_band", "< 5 Hz" if row["frame_rate"] < 5 else ">= 5 Hz")
    for key in ("family", "action", "drift", "policy", "actuation_lag", "sensing_lag", "messy", "rate_band"):
        print()
        print("\n".join(summarise(rows, key)))
    free = [r for r in rows if r["drift"] == "none"]
    for key in ("sensing_lag", "actuation_lag", "policy", "messy", "rate_band") if free else ():
        print()
        print("drift-free machines only:")
        print("\n".join(summarise(free, key)))
    for name in ESTIMATORS:
        reasons = defaultdict(int)
        failed = [r for r in rows if r["estimator"] == name and not r["crashed"] and not r["success"]]
        for r in failed:
            for part in r["reason"].split("; "):
                reasons[_reason(part)] += 1
        if failed:
            tally = ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))
            print(f"\n{name}: {len(failed)} failures; their reasons (a failure may have several): {tally}")
    if named:
        print()
        print("named domains (log seeds [seed, 1]):")
        print("\n".join(summarise(named, "family")))
    for r in rows + named:
        if r["crashed"]:
            print(f"crash: seed {r['seed']} {r['estimator']} ({r.get('time_unit', '')}, "
                  f"{r.get('minutes', math.nan):.3g} min): {r['error']}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=50, help="machines (default 50)")
    parser.add_argument("--start", type=int, default=6000, help="first seed (default 6000: the report set)")
    parser.add_argument("--named", type=int, default=0,
                        help="also this many trials of each named domain setting (the domains table's)")
    parser.add_argument("--json", help="write every trial's figures here")
    parser.add_argument("--summarise", metavar="PATH", help="print the tables of a saved run (its --json) and stop")
    args = parser.parse_args(argv)
    if args.summarise:
        with open(args.summarise) as f:
            saved = json.load(f)
        print(f"saved run: seeds {saved['seeds'][0]}-{saved['seeds'][1]}, {saved['wall_seconds']:.0f} s")
        report(saved["rows"], saved.get("named", []))
        return 0
    if args.start < 6000:
        print(f"note: seeds from {args.start} include tuning seeds (5000-5999), not the report set")
    began = time.perf_counter()
    rows = []
    for seed in range(args.start, args.start + args.n):
        for name in ESTIMATORS:
            rows.append(run_one(seed, name))
    wall = time.perf_counter() - began
    print(f"random machines, seeds {args.start}-{args.start + args.n - 1}: default KalmanASAMI and ClassicASAMI "
          f"(Polynomial(3) sensor, Polynomial(4) action); ratios = learned error / oracle error; {wall:.0f} s"
          if rows else "no random machines (--n 0)")
    named = []
    if args.named:
        from asami_prob.experiments.domains import DOMAIN_SETTINGS

        for label, domain in DOMAIN_SETTINGS:
            for seed in range(args.start, args.start + args.named):
                for name in ESTIMATORS:
                    named.append(run_named(label, domain, seed, name))
    report(rows, named)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"seeds": [args.start, args.start + args.n - 1], "wall_seconds": wall, "rows": rows,
                       "named": named}, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
