"""The plant structure chosen from the log (asami_prob.structure.choose_structure) against the true one given by hand.

On every domain (Aibo; Temperature and Throttle with state_dependent False and True; Tank) and on
random machines (``RandomMachine(seed)``), each log is fitted three ways with the Kalman estimator
and the CLI's bases (``KalmanASAMI(Polynomial(3), Polynomial(4), drift=...)``):

* ``command``: command only (drift=None);
* ``true``: the truth's structure given by hand: command only where the truth has no drift,
  ``drift=Polynomial(1)`` where it has one (Newton cooling is linear; the throttle's drag and the
  tank's sqrt outflow are not, and drift:poly:1 is the nearest structure the estimator fits:
  drift:poly:2 overflows or runs away, see docs/structure.md);
* ``auto``: ``choose_structure(log)`` with its defaults.

Each fit is evaluated with ``asami_prob.evaluation.evaluate`` against the domain's ground truth, with
the oracle of the same bases (and the fit's drift basis) on the same log (``oracle_fit``): errors,
oracle ratios, success. Where the truth has a drift, the time constant at the median logged command
(``asami_prob.planning.operating_point(models, command).time_constant``) beside the truth's there
(-1 / D'(W*), W* solving A(c) + D(W*) = 0 on the truth's tables).

Then how often auto picks the true structure as a function of log length (fractions of each
domain's trial duration).

Seeds: tuning 5000-5999 (``--start 5000``; the threshold table ``--tune`` reads such a run);
report 6000+ (the default). The log of trial i of a domain is ``domain.simulate(duration,
seed=[start + i, 1])``; random machine i is ``RandomMachine(start + i)`` with its log's seed
``[start + i, 1]``, cut to at most ``MAX_FRAMES`` frames (the python-path drift filter takes about
a second per 3000 events).

Run::

    python benchmarks/structure_selection.py --n 10 --machines 20 --json /tmp/structure.json
    python benchmarks/structure_selection.py --start 5000 --n 5 --machines 10 --json /tmp/tune.json
    python benchmarks/structure_selection.py --tune /tmp/tune.json     # the thresholds, from a tuning run
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings
from collections import defaultdict

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.evaluation import drift_time_constant, evaluate, oracle_fit
from asami_prob.experiments.domains import true_time_constant
from asami_prob.models import Polynomial
from asami_prob.planning import PlanningError, operating_point
from asami_prob.sims import Aibo, RandomMachine, Tank, Temperature, Throttle
from asami_prob.sims.random_machine import TIME_UNITS
from asami_prob.structure import choose_structure, paired_z

DOMAINS = (
    ("aibo", Aibo(), False),
    ("temperature", Temperature(), False),
    ("temperature, state-dependent", Temperature(state_dependent=True), True),
    ("throttle", Throttle(), False),
    ("throttle, state-dependent", Throttle(state_dependent=True), True),
    ("tank", Tank(), True),
)
MAX_FRAMES = 15000
LENGTHS = (0.25, 0.5, 1.0, 2.0)


def _estimator(drift):
    return KalmanASAMI(Polynomial(3), Polynomial(4), drift=drift)


def true_tau(truth, command: float) -> float:
    """-1 / D'(W*) of the truth at a held command (NaN without a drift or a steady state in its tables)."""
    if truth.drift_states is None:
        return math.nan
    order = np.argsort(truth.drift_states)
    ws, ds = truth.drift_states[order], truth.drift_rates[order]
    a = float(np.interp(command, truth.commands, truth.velocities))
    total = a + ds
    change = np.flatnonzero(total[:-1] * total[1:] <= 0)
    if change.size == 0:
        return math.nan
    i = int(change[0])
    slope = (ds[i + 1] - ds[i]) / (ws[i + 1] - ws[i])
    return -1.0 / slope if slope < 0 else math.nan


def _figures(estimator, log, truth, command):
    drift = estimator.get_params().get("drift")
    oracle = oracle_fit(log, estimator.sensor_model.basis, estimator.action_model.basis,
                        None if drift is None else estimator.drift_model.basis)
    e = evaluate(estimator.sensor_model, estimator.action_model, truth, oracle=oracle)
    out = {"sensor_error": e.sensor_error, "action_error": e.action_error, "sensor_ratio": e.sensor_oracle_ratio,
           "action_ratio": e.action_oracle_ratio, "success": bool(e.success), "tau": math.nan, "tau_slope": math.nan}
    if drift is not None:
        model = estimator.drift_model
        out["tau_slope"] = drift_time_constant(model, model.basis.domain)
        try:
            out["tau"] = operating_point(estimator, command).time_constant
        except (PlanningError, ValueError):
            pass
    return out


def run_log(label: str, domain, log, true_has_drift: bool, seed: int) -> dict:
    truth = domain.ground_truth()
    command = float(np.nanmedian(log.command))
    row = {"domain": label, "seed": seed, "true": "drift:poly:1" if true_has_drift else "command",
           "n_readings": int(log.n_observations), "true_tau": true_tau(truth, command),
           "true_tau_fit": true_time_constant(truth)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        try:
            auto = choose_structure(log)
        except ValueError as exc:
            row.update(crashed=True, error=str(exc))
            return row
        row["auto_seconds"] = time.perf_counter() - t0
        choice = auto.structure_choice_
        row["chosen"] = choice.chosen.name
        row["scores"] = [s.to_dict() for s in choice.scores]
        fits = {"command": _estimator(None).fit(log), "drift:poly:1": _estimator(Polynomial(1)).fit(log)}
    row["crashed"] = False
    for name, est in fits.items():
        row[name] = _figures(est, log, truth, command)
    row["auto"] = _figures(auto, log, truth, command)
    row["true_fit"] = row[row["true"]]
    return row


def run_domains(start: int, n: int) -> list[dict]:
    rows = []
    for label, domain, has_drift in DOMAINS:
        for i in range(n):
            seed = start + i
            log = domain.simulate(domain.trial_duration, seed=[seed, 1])
            rows.append(run_log(label, domain, log, has_drift, seed))
            print(f"  {label} seed {seed}: chose {rows[-1].get('chosen')}", flush=True)
    return rows


def run_machines(start: int, n: int) -> list[dict]:
    rows = []
    for i in range(n):
        seed = start + i
        machine = RandomMachine(seed)
        spec = machine.spec
        frames = machine.trial_duration * TIME_UNITS[spec.time_unit] * spec.frame_rate
        duration = machine.trial_duration * min(1.0, MAX_FRAMES / frames)
        log = machine.simulate(duration, seed=[seed, 1])
        try:
            row = run_log(f"machine ({spec.drift})", machine, log, spec.drift != "none", seed)
        except Exception as exc:  # a crash of the evaluation (not of auto): counted, never hidden
            row = {"domain": f"machine ({spec.drift})", "seed": seed, "crashed": True, "error": f"{type(exc).__name__}: {exc}"}
        row["lags"] = bool(spec.actuation_lag > 0 or spec.sensing_lag > 0)
        rows.append(row)
        print(f"  machine {seed} ({spec.drift}, {log.n_observations} readings): chose {row.get('chosen')}", flush=True)
    return rows


def run_lengths(start: int, n: int, lengths=LENGTHS) -> list[dict]:
    rows = []
    for label, domain, has_drift in DOMAINS:
        for fraction in lengths:
            for i in range(n):
                seed = start + i
                log = domain.simulate(fraction * domain.trial_duration, seed=[seed, 2])
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    try:
                        chosen = choose_structure(log).plant_.name
                    except ValueError:
                        chosen = "failed"
                rows.append({"domain": label, "fraction": fraction, "duration": fraction * domain.trial_duration,
                             "seed": seed, "chosen": chosen, "true": "drift:poly:1" if has_drift else "command"})
        print(f"  lengths: {label} done", flush=True)
    return rows


def _med(values):
    v = np.array([x for x in values if x is not None and not (isinstance(x, float) and math.isnan(x))], dtype=float)
    return float(np.median(v)) if v.size else math.nan


def report(rows: list[dict], lengths: list[dict]) -> None:
    groups = defaultdict(list)
    for r in rows:
        groups[r["domain"]].append(r)
    print("\nmedian oracle ratios (sensor / action), successes, and auto's picks; auto / true and auto / command are "
          "medians of the per-log ratios of the sensor errors")
    print(f"{'domain':<30}{'n':>3}{'true':>13}{'picked true':>12}"
          f"{'command S/A':>14}{'true S/A':>14}{'auto S/A':>14}{'succ c/t/a':>12}{'auto/true':>10}{'auto/cmd':>9}")
    for label, members in groups.items():
        ok = [r for r in members if not r["crashed"]]
        if not ok:
            print(f"{label:<30}{len(members):>3}  all crashed: {members[0].get('error')}")
            continue
        picked = sum(r["chosen"] == r["true"] for r in ok)

        def ratio(which, key):
            return _med(r[which][key] for r in ok)

        def rel(a, b):
            return _med(r[a]["sensor_error"] / r[b]["sensor_error"] for r in ok)

        succ = "/".join(str(sum(r[w]["success"] for r in ok)) for w in ("command", "true_fit", "auto"))
        print(f"{label:<30}{len(members):>3}{ok[0]['true']:>13}{f'{picked}/{len(ok)}':>12}"
              f"{ratio('command', 'sensor_ratio'):>7.2f}/{ratio('command', 'action_ratio'):<6.2f}"
              f"{ratio('true_fit', 'sensor_ratio'):>7.2f}/{ratio('true_fit', 'action_ratio'):<6.2f}"
              f"{ratio('auto', 'sensor_ratio'):>7.2f}/{ratio('auto', 'action_ratio'):<6.2f}"
              f"{succ:>12}{rel('auto', 'true_fit'):>10.3f}{rel('auto', 'command'):>9.3f}")
    print("\nauto against the true structure and command only, per log (sensor error ratios; mean +- std/sqrt(n)):")
    for label, members in groups.items():
        ok = [r for r in members if not r["crashed"]]
        for b in ("true_fit", "command"):
            for key in ("sensor_error", "action_error"):
                v = np.array([r["auto"][key] / r[b][key] for r in ok], dtype=float)
                v = v[np.isfinite(v)]
                if v.size:
                    print(f"  {label:<30} auto/{b:<9} {key:<13} mean {v.mean():.3f} +- {v.std(ddof=1) / math.sqrt(v.size) if v.size > 1 else 0:.3f}"
                          f"  max {v.max():.3f}  (n {v.size})")
    print("\ntime constants, medians: 'op' at the median command (learned: operating_point, refused where no stable "
          "steady state is learned; truth: -1/D'(W*)); 'fit' -1 / mean slope of D (learned over its basis domain; "
          "truth: its best first-order fit)")
    for label, members in groups.items():
        ok = [r for r in members if not r["crashed"] and math.isfinite(r.get("true_tau_fit", math.nan))]
        if not ok:
            continue
        for which in ("true_fit", "auto"):
            for key, truth_key in (("tau", "true_tau"), ("tau_slope", "true_tau_fit")):
                rels = [r[which][key] / r[truth_key] - 1 for r in ok
                        if math.isfinite(r[which][key]) and math.isfinite(r[truth_key])]
                within = sum(abs(x) <= 0.1 for x in rels)
                print(f"  {label:<30} {which:<9} {'op' if key == 'tau' else 'fit':<4} truth {_med(r[truth_key] for r in ok):9.4g}"
                      f"  learned {_med(r[which][key] for r in ok):9.4g}  median rel. error {_med(rels) * 100:+7.1f} %"
                      f"  within 10 %: {within}/{len(ok)} (learned on {len(rels)})")
    if lengths:
        print("\nauto picks the true structure, by log length (fraction of the domain's trial duration):")
        by = defaultdict(list)
        for r in lengths:
            by[(r["domain"], r["fraction"], r["duration"])].append(r["chosen"] == r["true"])
        for (label, fraction, duration), hits in by.items():
            print(f"  {label:<30} {fraction:>5g} x ({duration:g} time units): {sum(hits)}/{len(hits)}")


def tune(rows: list[dict]) -> None:
    """Re-apply the rule with other tests, thresholds and margins to a run's stored block losses.

    ``test``: ``raw`` (paired differences of the block losses) or ``log`` (of their logarithms, the
    rule's test for the free run since 22 Dec 2026, chosen with this table on tuning seeds 5000-5004).
    """
    print(f"{'test':>5}{'threshold':>10}{'margin':>8}{'true picked':>13}{'auto/true S (mean)':>20}{'worst':>8}")
    for test in ("raw", "log"):
        for threshold in (1.0, 1.5, 2.0, 3.0):
            for margin in (0.0, 0.05, 0.1, 0.2):
                picks, rel = [], []
                for r in rows:
                    if r.get("crashed"):
                        continue
                    finite = [d for d in r["scores"] if d["loss"] is not None and d.get("blocks")]
                    best = min(finite, key=lambda d: d["loss"])
                    chosen = next(d for d in finite if d is best
                                  or paired_z(np.array(d["blocks"]), np.array(best["blocks"]), test == "log") <= threshold
                                  or best["rmse"] >= (1 - margin) * d["rmse"])["structure"]
                    picks.append(chosen == r["true"])
                    rel.append(r[chosen]["sensor_error"] / r["true_fit"]["sensor_error"])
                rel = np.array(rel)
                print(f"{test:>5}{threshold:>10g}{margin:>8g}{f'{sum(picks)}/{len(picks)}':>13}"
                      f"{rel.mean():>20.3f}{rel.max():>8.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--start", type=int, default=6000, help="first seed (6000+: report; 5000-5999: tuning)")
    parser.add_argument("--n", type=int, default=10, help="logs per domain")
    parser.add_argument("--machines", type=int, default=20, help="random machines")
    parser.add_argument("--lengths", type=int, default=5, help="logs per domain and length in the length study (0: none)")
    parser.add_argument("--json", help="write every row here")
    parser.add_argument("--tune", metavar="RUN.json", help="print the threshold table of a saved (tuning) run and stop")
    parser.add_argument("--summarise", metavar="RUN.json", help="print the tables of a saved run and stop")
    args = parser.parse_args()
    if args.tune or args.summarise:
        with open(args.tune or args.summarise) as f:
            saved = json.load(f)
        (tune if args.tune else lambda rows: report(rows, saved["lengths"]))(saved["rows"])
        return
    started = time.perf_counter()
    rows = run_domains(args.start, args.n) + run_machines(args.start, args.machines)
    lengths = run_lengths(args.start, args.lengths) if args.lengths else []
    report(rows, lengths)
    print(f"\nseeds {args.start}..; {time.perf_counter() - started:.0f} s in all")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "lengths": lengths}, f, default=float)


if __name__ == "__main__":
    main()
