"""A corpus of logs with known right answers: each warning's precision and recall, and crashes.

Every log is simulated, so the right answer is known: which warnings should
fire. Log kinds (each for every seed):

* ``aibo``, ``temperature``, ``throttle``: clean logs of each domain (no warning
  due, but ``no-skill`` where the ground truth says the fit failed);
* ``heater``: temperature-block logs made heater-board shaped: resampled to
  1 Hz, the setting repeated in every row, readings quantised to 0.32 °C steps
  (12.5 ADC counts); also measured: the Kalman fit's NIS (second half) and its
  sensor/action errors with the repeated rows merged (the default) and kept;
* ``one-step``: the heater block at 0 % for no time and then 50 % held
  (``single-command-level`` due);
* ``single-level``: the Aibo at one command (``single-command-level`` due);
* ``cooling``: the heater block with Newton cooling, no drift option
  (``state-dependent-rate`` due);
* ``minutes``: an Aibo log with its times in minutes (as ``aibo``);
* ``fault:<name>``: the Aibo with each fault of :data:`asami_prob.sims.faults.FAULTS`
  (crashes counted; ``no-skill`` due where the fit failed).

Each log is fitted (Kalman, defaults), diagnosed and validated (70 / 30 %
split); a crash of any is counted. ``no-skill``'s right answer is the ground
truth's verdict on the fit (``evaluate(...).success`` is False).
``noise-mismatch`` and ``not-monotone`` have no log kind here that is known
to need them; they are scored only for false alarms (precision).

Run: ``python benchmarks/warning_corpus.py --seeds 5000 5001`` (tuning) or
``--seeds 6000 6001 6002`` (report).
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
import warnings

import numpy as np

from asami_prob.diagnostics import WARNING_CODES, diagnose
from asami_prob.estimators import KalmanASAMI
from asami_prob.evaluation import evaluate
from asami_prob.log import Log
from asami_prob.models import Polynomial
from asami_prob.screening import Screening
from asami_prob.sims import Aibo, Constant, Temperature, Throttle
from asami_prob.sims.faults import FAULTS
from asami_prob.validation import split_log, validate

STEP_COUNTS = 0.32 * (2426.5 - 1643.9) / 20.0  # 0.32 C in ADC counts (the README's two-point calibration)


def heater_shaped(log: Log) -> Log:
    """1 Hz rows, the setting held repeated in every row, readings quantised to 0.32 C steps."""
    t = np.arange(0.0, float(log.t[-1]), 1.0)
    held = np.maximum.accumulate(np.where(~np.isnan(log.command), np.arange(len(log.t)), 0))
    at = np.searchsorted(log.t, t, side="right") - 1
    command = log.command[held][at]
    obs_idx = np.flatnonzero(~np.isnan(log.observation))
    nearest = obs_idx[np.clip(np.searchsorted(log.t[obs_idx], t), 0, obs_idx.size - 1)]
    obs = np.round(log.observation[nearest] / STEP_COUNTS) * STEP_COUNTS
    return Log(t=t, command=command, observation=obs)


def corpus(seed: int):
    """(kind, log, truth or None, expected codes) for one seed."""
    out = []
    for name, domain in (("aibo", Aibo()), ("temperature", Temperature()), ("throttle", Throttle())):
        out.append((name, domain.simulate(domain.trial_duration, seed), domain.ground_truth(), set()))
    block = Temperature()
    out.append(("heater", heater_shaped(block.simulate(1800.0, seed)), block.ground_truth(), set()))
    step = Temperature(policy=Constant(50.0))
    log = heater_shaped(step.simulate(800.0, seed))
    log = Log(t=np.r_[0.0, log.t], command=np.r_[0.0, log.command], observation=np.r_[np.nan, log.observation])
    out.append(("one-step", log, None, {"single-command-level"}))
    single = Aibo(policy=Constant(250.0))
    out.append(("single-level", single.simulate(60.0, seed), None, {"single-command-level"}))
    cooling = Temperature(state_dependent=True)
    out.append(("cooling", cooling.simulate(1800.0, seed), cooling.ground_truth(), {"state-dependent-rate"}))
    aibo = Aibo()
    base = aibo.simulate(aibo.trial_duration, seed)
    out.append(("minutes", Log(t=base.t / 60.0, command=base.command, observation=base.observation), None, set()))
    for fault_name, fault in FAULTS.items():
        out.append((f"fault:{fault_name}", fault(base, seed=seed), aibo.ground_truth(), set()))
    return out


def run(seeds):
    rows, crashes, heater = [], {"fit": 0, "diagnose": 0, "validate": 0}, []
    refused = {"fit": 0, "diagnose": 0, "validate": 0}  # a clean ValueError naming the problem: not a crash
    for seed in seeds:
        for kind, log, truth, expected in corpus(seed):
            unit = "min" if kind == "minutes" else "s"
            codes = set()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
                except ValueError as exc:
                    refused["fit"] += 1
                    print(f"refused fit {kind} {seed}: {exc}", file=sys.stderr)
                    continue
                except Exception:
                    crashes["fit"] += 1
                    print(f"CRASH fit {kind} {seed}: {traceback.format_exc(limit=2)}", file=sys.stderr)
                    continue
                success = None
                if truth is not None and kind not in ("minutes",):
                    success = bool(evaluate(est.sensor_model, est.action_model, truth).success)
                try:
                    d = diagnose(est, log, time_unit=unit)
                    codes |= set(d.codes)
                except ValueError as exc:
                    refused["diagnose"] += 1
                    print(f"refused diagnose {kind} {seed}: {exc}", file=sys.stderr)
                except Exception:
                    crashes["diagnose"] += 1
                    print(f"CRASH diagnose {kind} {seed}: {traceback.format_exc(limit=2)}", file=sys.stderr)
                try:
                    train, test = split_log(log, 0.3)
                    held = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(train)
                    v = validate(held, test, train=train, time_unit=unit)
                    codes |= {c for c in v.codes if c in ("non-finite-prediction",)}
                except ValueError as exc:
                    refused["validate"] += 1
                    print(f"refused validate {kind} {seed}: {exc}", file=sys.stderr)
                except Exception:
                    crashes["validate"] += 1
                    print(f"CRASH validate {kind} {seed}: {traceback.format_exc(limit=2)}", file=sys.stderr)
                due = set(expected)
                if success is False:
                    due.add("no-skill")
                rows.append((kind, seed, due, codes, success))
                if kind == "heater":
                    heater.append(_heater_measure(log, truth, seed))
    crashes["refused with a ValueError (not crashes)"] = refused
    return rows, crashes, heater


def _heater_measure(log, truth, seed):
    out = {"seed": seed}
    for merge in (True, False):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log, screening=Screening(merge_repeated_commands=merge))
        nis = est.history.normalised_innovation_squared()
        nis = nis[nis.size // 2 :]
        nis = nis[np.isfinite(nis)]
        e = evaluate(est.sensor_model, est.action_model, truth)
        out["merged" if merge else "repeated"] = (float(nis.mean()), e.sensor_error, e.action_error)
    return out


def report(rows, crashes, heater):
    print(f"{len(rows)} logs; crashes: {crashes}")
    print(f"{'code':<24}{'TP':>4}{'FP':>4}{'FN':>4}{'precision':>11}{'recall':>8}")
    for code in WARNING_CODES:
        if code == "outside-learned-range":
            continue  # needs commands=/readings= given by the user: not part of this corpus
        tp = sum(1 for _, _, due, got, _ in rows if code in due and code in got)
        fp = sum(1 for _, _, due, got, _ in rows if code not in due and code in got)
        fn = sum(1 for _, _, due, got, _ in rows if code in due and code not in got)
        prec = tp / (tp + fp) if tp + fp else float("nan")
        rec = tp / (tp + fn) if tp + fn else float("nan")
        print(f"{code:<24}{tp:>4}{fp:>4}{fn:>4}{prec:>11.2f}{rec:>8.2f}")
    wrong = [(k, s, sorted(due), sorted(got)) for k, s, due, got, _ in rows
             if (due ^ got) - {"outside-learned-range"}]
    for k, s, due, got in wrong:
        print(f"  {k} seed {s}: due {due}, fired {got}")
    if heater:
        print("heater-shaped logs (Kalman): NIS mean (2nd half), sensor error, action error")
        for h in heater:
            m, r = h["merged"], h["repeated"]
            print(f"  seed {h['seed']}: merged NIS {m[0]:.3g} S {m[1]:.3g} A {m[2]:.3g} | "
                  f"repeated rows NIS {r[0]:.3g} S {r[1]:.3g} A {r[2]:.3g}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[6000, 6001, 6002])
    args = parser.parse_args(argv)
    start = time.time()
    report(*run(args.seeds))
    print(f"({time.time() - start:.0f} s; seeds {args.seeds})")


if __name__ == "__main__":
    main()
