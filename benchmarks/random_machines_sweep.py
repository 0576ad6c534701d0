"""The random-machines sweep's figures, read from its store (issue 23; docs/random_machines_report.md).

Run the sweep first (500 report-set machines, RandomMachine(6000) ... RandomMachine(6499), the two
estimators with their defaults)::

    asami-prob sweep benchmarks/random_machines_sweep.toml --store random_machines.sqlite \\
        --executor dask --jobs 2

then::

    python benchmarks/random_machines_sweep.py random_machines.sqlite            # the tables
    python benchmarks/random_machines_sweep.py random_machines.sqlite --json f.json
    python benchmarks/random_machines_sweep.py random_machines.sqlite --causes 4  # and the worst, diagnosed
    python benchmarks/random_machines_sweep.py random_machines.sqlite --drift random_machines_drift.sqlite
    python benchmarks/random_machines_sweep.py --oracle-cost                      # what the oracle adds

Success is the store's ``success`` (``asami_prob.evaluation``'s criteria, the same fractions on every
machine: sensor error at most 10 % of the measured state range, action error at most 10 % of the
measured velocity range, the two scales of one sign and within 50 % of each other). A crash is a
trial that raised (its reason starts "the trial raised"). Oracle ratios are over every trial
(diverged ones included; inf for a model that is not finite). ``oracle ok`` says whether the oracle
itself (the same bases, fitted with the true state known) meets the success criteria' error bounds:
where it does not, the bases cannot represent the machine and no estimator with them can succeed.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import time
from collections import defaultdict

import numpy as np

from asami_prob.experiments.sweep import load_sweep
from asami_prob.experiments.trials import quantile
from asami_prob.sims import RandomMachine

_SEED = re.compile(r"^RandomMachine\((\d+)\)$")

#: Frame-rate bins (Hz) and lag bins (fraction of the traverse time) of the breakdowns.
RATE_BINS = (1.0, 3.0, 10.0, 50.0)
LAG_BINS = (0.0, 0.03, 0.1, 0.3)


def _bin(x: float, edges) -> str:
    if x == 0.0 and edges[0] == 0.0:
        return "none"
    for lo, hi in zip(edges[:-1], edges[1:]):
        if lo <= x < hi or (hi == edges[-1] and x <= hi):
            return f"{lo:g}-{hi:g}"
    return f">{edges[-1]:g}"


def machine_rows(path) -> list[dict]:
    """One dict per finished random-machine trial of the store, with the machine's draws beside it."""
    frame = load_sweep(path)
    finals = frame[frame["final"] & (frame["domain"] == RandomMachine.name)]
    rows = []
    for r in finals.itertuples(index=False):
        match = _SEED.match(r.domain_repr)
        if match is None:
            continue
        seed = int(match.group(1))
        machine = RandomMachine(seed)
        spec, truth = machine.spec, machine.ground_truth()
        crashed = r.reason.startswith("the trial raised")
        rows.append(dict(
            seed=seed, estimator=r.configuration, family=r.family, action=spec.action, drift=spec.drift,
            policy=spec.policy, time_unit=spec.time_unit,
            rate=_bin(spec.frame_rate, RATE_BINS),
            actuation_lag=_bin(spec.actuation_lag / spec.traverse, LAG_BINS),
            sensing_lag=_bin(spec.sensing_lag / spec.traverse, LAG_BINS),
            messy="yes" if (spec.repeat_command or spec.sensor_period > 0) else "no",
            minutes=spec.duration / 60, crashed=crashed, success=bool(r.trial_success), reason=r.reason,
            sensor_ratio=float(r.sensor_oracle_ratio), action_ratio=float(r.action_oracle_ratio),
            sensor_percent=100 * r.sensor_error / truth.state_range,
            oracle_sensor_percent=100 * r.sensor_oracle_error / truth.state_range,
            oracle_action_percent=100 * r.action_oracle_error / truth.velocity_range,
            oracle_ok=bool(r.sensor_oracle_error <= 0.1 * truth.state_range
                           and r.action_oracle_error <= 0.1 * truth.velocity_range),
            trial_seconds=float(r.trial_seconds), n_observations=int(r.n_observations),
        ))
    return rows


def _figures(members) -> dict:
    s = [m["sensor_ratio"] for m in members]
    a = [m["action_ratio"] for m in members]
    return dict(n=len(members), crashes=sum(m["crashed"] for m in members),
                successes=sum(m["success"] for m in members),
                oracle_ok=sum(m["oracle_ok"] for m in members),
                success_where_oracle_ok=sum(m["success"] for m in members if m["oracle_ok"]),
                sensor_median=quantile(s, 0.5), sensor_p90=quantile(s, 0.9),
                action_median=quantile(a, 0.5), action_p90=quantile(a, 0.9))


def _text(x: float) -> str:
    return "inf" if x == math.inf else ("n/a" if math.isnan(x) else f"{x:.3g}")


def table(rows, key: str) -> list[str]:
    """One line per (estimator, value of ``key``), and one over all."""
    lines = [f"{'estimator':<10}{key:<15}{'n':>5}{'crash':>6}{'success':>10}{'oracle ok':>10}{'succ|ok':>9}"
             f"{'S/oracle med':>13}{'p90':>8}{'A/oracle med':>13}{'p90':>8}"]
    groups = defaultdict(list)
    for row in rows:
        groups[(row["estimator"], str(row[key]))].append(row)
        groups[(row["estimator"], "all")].append(row)
    for (name, value), members in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1] == "all", kv[0][1])):
        f = _figures(members)
        ok = f"{f['success_where_oracle_ok']}/{f['oracle_ok']}"
        lines.append(f"{name:<10}{value:<15}{f['n']:>5}{f['crashes']:>6}{f['successes'] / f['n']:>10.0%}"
                     f"{f['oracle_ok'] / f['n']:>10.0%}{ok:>9}{_text(f['sensor_median']):>13}"
                     f"{_text(f['sensor_p90']):>8}{_text(f['action_median']):>13}{_text(f['action_p90']):>8}")
    return lines


def reasons(rows) -> list[str]:
    """Why the failed trials failed, counted by kind (the evaluation's reasons, numbers cut)."""
    counts = defaultdict(lambda: defaultdict(int))
    for row in rows:
        if row["success"]:
            continue
        for part in row["reason"].split("; "):
            kind = re.sub(r"[-+]?\d[\d.e+-]*", "#", part).strip()
            counts[row["estimator"]][kind] += 1
    lines = []
    for name, kinds in sorted(counts.items()):
        for kind, n in sorted(kinds.items(), key=lambda kv: -kv[1]):
            lines.append(f"{name:<10}{n:>5}  {kind}")
    return lines


def worst(rows, k: int = 8) -> list[str]:
    """The k largest sensor oracle ratios of each estimator, with the machine's draws."""
    lines = []
    for name in sorted({r["estimator"] for r in rows}):
        mine = sorted((r for r in rows if r["estimator"] == name), key=lambda r: -np.nan_to_num(r["sensor_ratio"],
                                                                                                   nan=-1.0))
        for r in mine[:k]:
            lines.append(f"{name:<10}{r['seed']:>6}  S/oracle {_text(r['sensor_ratio']):>7}  A/oracle "
                         f"{_text(r['action_ratio']):>7}  S {r['sensor_percent']:.3g} % of range (oracle "
                         f"{r['oracle_sensor_percent']:.3g} %)  {r['family']}, {r['action']}, drift {r['drift']}, "
                         f"{r['policy']}, {r['rate']} Hz, lags {r['actuation_lag']}/{r['sensing_lag']}, "
                         f"messy {r['messy']}")
    return lines


#: The variants of a machine a failure is rerun on, to measure its cause (:func:`causes`).
VARIANTS = ("as stored", "no lags", "clean log", "drift modelled")


def _variant(seed: int, estimator: str, variant: str):
    """(machine, estimator factory) of one variant of a stored trial's machine."""
    from dataclasses import replace
    from functools import partial

    from asami_prob.estimators import ClassicASAMI, KalmanASAMI
    from asami_prob.models import Polynomial

    cls = {"kalman": KalmanASAMI, "classic": ClassicASAMI}[estimator]
    spec = RandomMachine(seed).spec
    make = partial(cls, Polynomial(3), Polynomial(4))
    if variant == "no lags":
        spec = replace(spec, actuation_lag=0.0, sensing_lag=0.0)
    elif variant == "clean log":
        spec = replace(spec, repeat_command=False, sensor_period=0.0, lsb=1.0)
    elif variant == "drift modelled":
        if spec.drift == "none":
            return None, None
        make = partial(cls, Polynomial(3), Polynomial(4), drift=Polynomial(1))
    return RandomMachine(spec=spec), make


def causes(rows, k: int = 4) -> list[str]:
    """The k largest sensor oracle ratios of each estimator rerun with one cause removed at a time.

    The trial is rerun on the sweep's log seed (``TrialSeeds(0, 1)[0]``, the sweep file's ``seeds =
    1``): "as stored" reproduces the stored figures; "no lags" sets both lags to 0; "clean log"
    removes the command repetition and the slow, coarse sensor; "drift modelled" gives the
    estimator a linear drift model (a diagnosis, not a default: the sweep runs the defaults).
    """
    from asami_prob.experiments.sweep_core import TrialSeeds
    from asami_prob.experiments.trials import TrialSpec, run_trial

    seed = TrialSeeds(0, 1)[0]
    lines = [f"{'estimator':<10}{'machine':>8}  " + "".join(f"{v + ': S, A / oracle':>30}" for v in VARIANTS)]
    for name in sorted({r["estimator"] for r in rows}):
        mine = sorted((r for r in rows if r["estimator"] == name and not r["crashed"]),
                      key=lambda r: -np.nan_to_num(r["sensor_ratio"], nan=-1.0))
        for r in mine[:k]:
            cells = []
            for variant in VARIANTS:
                machine, make = _variant(r["seed"], name, variant)
                if machine is None:
                    cells.append(f"{'(no drift)':>30}")
                    continue
                try:
                    e = run_trial(TrialSpec(machine, make, machine.trial_duration, seed)).evaluation
                    cell = f"{_text(e.sensor_oracle_ratio)}, {_text(e.action_oracle_ratio)} {'ok' if e.success else 'x'}"
                except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                    cell = f"raised {type(exc).__name__}"
                cells.append(f"{cell:>30}")
            lines.append(f"{name:<10}{r['seed']:>8}  " + "".join(cells))
    lines.append("cells: sensor and action oracle ratios, ok = a success, x = not")
    return lines


def oracle_cost(seeds=range(5000, 5010)) -> list[str]:
    """The oracle's cost on tuning-set machines: against the Kalman fit, and against the whole trial.

    A trial here is what the sweep does with one machine: simulate the log, fit, evaluate the
    final models (snapshots left out: the sweep's 15 add evaluations, so the share there is lower).
    """
    from functools import partial

    from asami_prob.estimators import KalmanASAMI
    from asami_prob.evaluation import evaluate, oracle_fit
    from asami_prob.models import Polynomial

    lines = [f"{'seed':>6}{'rows':>8}{'simulate (s)':>14}{'fit (s)':>10}{'oracle (ms)':>13}{'of fit':>8}{'of trial':>10}"]
    of_fit, of_trial = [], []
    make = partial(KalmanASAMI, Polynomial(3), Polynomial(4))
    warm = RandomMachine(seeds[0])
    make().fit(warm.simulate(warm.trial_duration / 20, 0))  # compile the kernels first
    for seed in seeds:
        machine = RandomMachine(seed)
        start = time.perf_counter()
        log = machine.simulate(machine.trial_duration, 0)
        truth = machine.ground_truth()
        simulate = time.perf_counter() - start
        start = time.perf_counter()
        estimator = make().fit(log)
        fit = time.perf_counter() - start
        start = time.perf_counter()
        evaluate(estimator.sensor_model, estimator.action_model, truth)
        plain = time.perf_counter() - start
        start = time.perf_counter()
        oracle = oracle_fit(log, estimator.sensor_model.basis, estimator.action_model.basis)
        evaluate(estimator.sensor_model, estimator.action_model, truth, oracle=oracle)
        cost = time.perf_counter() - start - plain
        of_fit.append(cost / fit)
        of_trial.append(cost / (simulate + fit + plain + cost))
        lines.append(f"{seed:>6}{log.t.size:>8}{simulate:>14.2f}{fit:>10.2f}{1000 * cost:>13.1f}{cost / fit:>8.0%}"
                     f"{of_trial[-1]:>10.0%}")
    lines.append(f"median: the oracle adds {np.median(of_fit):.0%} of the fit time, {np.median(of_trial):.0%} of the "
                 f"trial (tuning-set machines {seeds[0]}-{seeds[-1]})")
    return lines


def drift_diagnosis(rows, drift_rows) -> list[str]:
    """Kalman with and without a linear drift model on the machines both stores hold, by the machine's drift."""
    base = {r["seed"]: r for r in rows if r["estimator"] == "kalman"}
    drift = {r["seed"]: r for r in drift_rows if r["estimator"] == "kalman+drift"}
    seeds = sorted(set(base) & set(drift))
    if not seeds:
        return ["no machine in both stores"]
    lines = [f"machines {seeds[0]}-{seeds[-1]} in both stores: {len(seeds)}; kalman+drift median trial "
             f"{np.median([drift[x]['trial_seconds'] for x in seeds]):.2f} s, kalman "
             f"{np.median([base[x]['trial_seconds'] for x in seeds]):.2f} s",
             f"{'drift':<8}{'n':>4}{'success':>9}{'+drift':>8}{'oracle ok':>11}{'+drift':>8}{'S/oracle med':>14}"
             f"{'+drift':>8}{'S % range med':>15}{'+drift':>8}"]
    for kind in ("none", "linear", "sqrt"):
        s = [x for x in seeds if base[x]["drift"] == kind]
        if not s:
            continue

        def med(table, key):
            return _text(quantile([table[x][key] for x in s], 0.5))

        lines.append(f"{kind:<8}{len(s):>4}{sum(base[x]['success'] for x in s):>9}{sum(drift[x]['success'] for x in s):>8}"
                     f"{sum(base[x]['oracle_ok'] for x in s):>11}{sum(drift[x]['oracle_ok'] for x in s):>8}"
                     f"{med(base, 'sensor_ratio'):>14}{med(drift, 'sensor_ratio'):>8}"
                     f"{med(base, 'sensor_percent'):>15}{med(drift, 'sensor_percent'):>8}")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store", nargs="?", help="the sweep's store (random_machines.sqlite)")
    parser.add_argument("--json", help="write every trial's row here")
    parser.add_argument("--oracle-cost", action="store_true", help="measure what the oracle adds to a trial")
    parser.add_argument("--drift", metavar="STORE",
                        help="the store of random_machines_drift_sweep.toml: Kalman with and without a drift model")
    parser.add_argument("--causes", type=int, default=0, metavar="K",
                        help="rerun each estimator's K worst trials with one cause removed at a time")
    args = parser.parse_args(argv)
    if args.oracle_cost:
        print("\n".join(oracle_cost()))
    if args.store is None:
        return 0
    rows = machine_rows(args.store)
    seeds = sorted({r["seed"] for r in rows})
    print(f"{len(rows)} random-machine trials, machines {seeds[0]}-{seeds[-1]} ({len(seeds)}); success: the "
          f"evaluation's criteria; ratios: final error / oracle error, over all trials")
    for key in ("family", "action", "drift", "policy", "rate", "actuation_lag", "sensing_lag", "messy", "time_unit"):
        print()
        print("\n".join(table(rows, key)))
    print("\nwhy the failures failed (a trial may have several reasons):")
    print("\n".join(reasons(rows)))
    print("\nthe largest sensor oracle ratios:")
    print("\n".join(worst(rows)))
    if args.drift:
        print("\nKalman with a linear drift model (a diagnosis), against the defaults:")
        print("\n".join(drift_diagnosis(rows, machine_rows(args.drift))))
    if args.causes:
        print("\nthe worst trials rerun with one cause removed at a time:")
        print("\n".join(causes(rows, args.causes)))
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(rows, handle, indent=1, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
