"""A corpus of logs with known right answers: each warning's precision and recall, and crashes.

Every log is simulated, so the right answer is known: which warnings should
fire. Log kinds (each for every seed):

* ``aibo``, ``temperature``, ``throttle``: clean logs of each domain (no warning
  due, but ``no-skill`` where the ground truth says the fit failed); ``aibo,
  classic`` and ``temperature, classic``: the same fitted by classic ASAMI, which
  fails on some (its gamma and t_start were chosen at 20 Hz);
* ``heater``: temperature-block logs made heater-board shaped: resampled to
  1 Hz, the setting repeated in every row, readings quantised to 0.32 °C steps
  (12.5 ADC counts); also measured: the Kalman fit's NIS (second half) and its
  sensor/action errors with the repeated rows merged (the default) and kept;
* ``one-step``: the heater block (with Newton cooling), heater-board shaped, at
  0 % for no time and then 50 % held for 800 s (``single-command-level`` due);
* ``single-level``: the Aibo at one command for 30 s (``single-command-level`` due);
* ``cooling``: the heater block with Newton cooling, no drift option
  (``state-dependent-rate`` due);
* ``minutes``: an Aibo log with its times in minutes (as ``aibo``);
* ``aibo <fault>``: the Aibo with each fault of :data:`asami_prob.sims.faults.FAULTS`,
  ``throttle <fault>`` with six of them, ``temperature <fault>`` and ``tank <fault>`` with the
  three that have a warning (:data:`FAULT_CODES`: ``30 s replayed`` -> ``replay``, ``reading clock
  2 % fast`` -> ``clock-drift``, ``10 % bias jump`` -> ``sensor-change``);
* ``tank``: :class:`asami_prob.sims.Tank` (Torricelli outflow) fitted with ``drift=Polynomial(1)``;
  ``tank, no drift option`` (``state-dependent-rate`` due); ``tank, setting in every row, 4-count
  steps`` (board-shaped: 1 Hz rows, the pump setting repeated, a slow sensor quantised to 4 ADC
  counts); ``tank, minutes``;
* ``<domain>, 3 runs``: three runs of a third of a trial each, the state starting afresh, with a gap
  of a tenth of a trial between them (a machine restarted), and a ``segment`` column saying so (so the fit
  restarts the state at each run: :mod:`asami_prob.log.runs`); also in minutes. The tank's has none: its fit
  (the drift option) runs on the readable filter, which refuses a log of several runs; its state is carried
  across the gaps.

Seeds are split once: thresholds are chosen on :data:`TUNING` (5000-5002, ``--half tuning``), the
table is reported on :data:`REPORT` (6000-6002, ``--half report``, the default).
A failed fit is defined once (:func:`fit_succeeded`): ``evaluate(...).success`` is False.
"The fit failed" recall: the failed fits on which any warning fired.

Also ``heater, repeats kept`` (the heater log fitted with
``merge_repeated_commands=False``: ``noise-mismatch`` due, the issue's
finding) and ``noise 20x too wide`` (the Aibo with 20 times the tuned
pseudo-measurement noise: ``noise-mismatch`` due).

Each log is fitted (Kalman, defaults unless said), diagnosed and validated
(70 / 30 % split, ``non-finite-prediction`` from validate); a crash of any is
counted (a ValueError naming the problem is counted apart, as refused).
Right answers of the fit-failure codes: ``no-skill`` is due where the ground
truth says the fit failed (``evaluate(...).success`` is False) and no other warning fired (with
one, it is not scored there: the fit is already flagged). A second definition is reported beside it
(``(bases-failed not scored)``): the same, but not scored on a failed fit whose oracle fails too. The
warning promises "the models predict the readings no better than repeating the current one"; where the
same bases fitted with the true state fail the truth's criteria as well, the failure is the bases' and the
fit is about as good as they allow, which says nothing of whether it predicts better than persistence (the
tank's fits, whose bases cannot represent Torricelli's outflow, predict 5 to 9 times better), so the
truth's verdict does not give the right answer there;
``not-monotone`` is right on a failed fit and a false alarm on a successful
one; neither is scored on logs without ground truth (one-step, single-level,
minutes). ``noise-mismatch`` is not scored on the fault logs (a sensor that
dies leaves the filter's NIS over a few readings before the reading
measurement took over), on the 30 s single-level log (shorter than the
filter's switch to the reading measurement) and on ``cooling`` (models that
miss the cooling make the innovations larger than the filter expects: true too). ``non-finite-prediction`` has no log kind here that
needs it (no simulated plant overflows): only false alarms are measured.

Also measured, not scored: on the failed fits, whether the oracle (the same bases fitted by least squares
with the true state, :func:`oracle_succeeded`) fails the same criteria, i.e. whether the bases rather than the
estimator failed (a warning that reads the readings cannot see a failure the readings do not show); and how
often :func:`asami_prob.validate`'s own ``no-skill`` (a baseline predicts the held-out readings better) fired.

Run: ``python benchmarks/warning_corpus.py --half tuning --jobs 2`` (tuning) or
``python benchmarks/warning_corpus.py --half report --jobs 2`` (report). ``--details`` prints every log's
right answers, warnings and the figures each rule reads (skill ratios, reversal, rate t, NIS, step, clock);
``--cache DIR`` pickles every fit there and reuses it on the next run, so that a change to the rules is
re-measured without refitting (the fits do not depend on the rules; empty DIR after a change to the
estimators or the corpus).
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
import time
import traceback
import warnings

import numpy as np

from asami_prob.diagnostics import WARNING_CODES, diagnose
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import SuccessCriteria, evaluate, oracle_fit
from asami_prob.log import Log
from asami_prob.models import Polynomial
from asami_prob.screening import Screening
from asami_prob.sims import Aibo, Constant, Tank, Temperature, Throttle
from asami_prob.sims.faults import FAULTS
from asami_prob.validation import split_log, validate

STEP_COUNTS = 0.32 * (2426.5 - 1643.9) / 20.0  # 0.32 C in ADC counts (the README's two-point calibration)


def heater_shaped(log: Log, step: float = STEP_COUNTS, interval: float = 1.0) -> Log:
    """1 Hz rows, the setting held repeated in every row, readings quantised to 0.32 C steps (``step``)."""
    t = np.arange(float(log.t[0]), float(log.t[-1]), interval)
    held = np.maximum.accumulate(np.where(~np.isnan(log.command), np.arange(len(log.t)), 0))
    at = np.searchsorted(log.t, t, side="right") - 1
    command = log.command[held][at]
    obs_idx = np.flatnonzero(~np.isnan(log.observation))
    nearest = obs_idx[np.clip(np.searchsorted(log.t[obs_idx], t), 0, obs_idx.size - 1)]
    obs = np.round(log.observation[nearest] / step) * step
    return Log(t=t, command=command, observation=obs)


def several_runs(domain, seed: int, runs: int = 3, segment: bool = True) -> Log:
    """``runs`` runs of a domain, each a third of its trial, one after the other with a gap of a tenth of a
    trial between them (the machine restarted: the state starts afresh from the simulator's start); with
    ``segment``, a segment column 0, 1, 2 saying so."""
    part, gap = domain.trial_duration / runs, 0.1 * domain.trial_duration
    t, c, o, w, offset = [], [], [], [], 0.0
    for k in range(runs):
        log = domain.simulate(part, seed * 10 + k)
        t.append(log.t - log.t[0] + offset)
        c.append(log.command), o.append(log.observation), w.append(log.state)
        offset = float(t[-1][-1]) + gap
    labels = np.concatenate([np.full(x.size, float(k)) for k, x in enumerate(t)]) if segment else None
    return Log(np.concatenate(t), np.concatenate(c), np.concatenate(o), np.concatenate(w), segment=labels)


def in_minutes(log: Log) -> Log:
    return Log(t=log.t / 60.0, command=log.command, observation=log.observation, state=log.state, segment=log.segment)


#: Codes whose right answer is the ground truth's verdict on the fit (see the module docstring).
FIT_FAILURE = ("no-skill", "not-monotone")
#: The issue-25 faults and the code each must raise.
FAULT_CODES = {"30 s replayed": "replay", "reading clock 2 % fast": "clock-drift", "10 % bias jump": "sensor-change"}
#: The fixed split of the corpus's seeds: thresholds are chosen on TUNING only, the table is reported on REPORT.
TUNING, REPORT = (5000, 5001, 5002), (6000, 6001, 6002)


class Case:
    """One log of the corpus: how to fit it, its ground truth, and the right answers.

    ``due``: codes that must fire; ``dont_care``: codes not scored on this log;
    every other code must not fire, except the FIT_FAILURE codes, judged by the
    ground truth where there is one (not scored where there is none).
    """

    def __init__(self, kind, log, truth=None, due=(), dont_care=(), make=None, screening=None, unit="s"):
        self.kind, self.log, self.truth = kind, log, truth
        self.due, self.dont_care = set(due), set(dont_care)
        self.make = make or (lambda: KalmanASAMI(Polynomial(3), Polynomial(4)))
        self.screening, self.unit = screening, unit


def corpus(seed: int):
    """The corpus's cases for one seed."""
    out = []
    for name, domain in (("aibo", Aibo()), ("temperature", Temperature()), ("throttle", Throttle())):
        out.append(Case(name, domain.simulate(domain.trial_duration, seed), domain.ground_truth()))
    classic = lambda: ClassicASAMI(Polynomial(3), Polynomial(4))  # noqa: E731 - fails on some heater logs
    for name, domain in (("aibo, classic", Aibo()), ("temperature, classic", Temperature())):
        out.append(Case(name, domain.simulate(domain.trial_duration, seed), domain.ground_truth(), make=classic))
    block = Temperature()
    heater = heater_shaped(block.simulate(1800.0, seed))
    out.append(Case("heater", heater, block.ground_truth()))
    out.append(Case("heater, repeats kept", heater, block.ground_truth(), due={"noise-mismatch"},
                    screening=Screening(merge_repeated_commands=False)))
    step = Temperature(state_dependent=True, policy=Constant(50.0))
    log = heater_shaped(step.simulate(800.0, seed))
    log = Log(t=np.r_[0.0, log.t], command=np.r_[0.0, log.command], observation=np.r_[np.nan, log.observation])
    out.append(Case("one-step", log, due={"single-command-level"}))
    single = Aibo(policy=Constant(100.0))
    # 30 s: shorter than the filter takes to switch to the reading measurement (about 100 s on the Aibo), which
    # noise-mismatch then says: not scored here
    out.append(Case("single-level", single.simulate(30.0, seed), due={"single-command-level"},
                    dont_care={"noise-mismatch"}))
    cooling = Temperature(state_dependent=True)
    # without the drift option the models miss the cooling: an NIS above 3 is then a true finding too
    out.append(Case("cooling", cooling.simulate(1800.0, seed), cooling.ground_truth(), due={"state-dependent-rate"},
                    dont_care={"noise-mismatch"}))
    aibo = Aibo()
    base = aibo.simulate(aibo.trial_duration, seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tuned = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(base)
    r, q = tuned.noise_.r, tuned.noise_.q
    out.append(Case("noise 20x too wide", base, aibo.ground_truth(), due={"noise-mismatch"},
                    make=lambda: KalmanASAMI(Polynomial(3), Polynomial(4), measurement_noise=20.0 * r, process_noise=q)))
    out.append(Case("minutes", in_minutes(base), unit="min"))  # the truth is in seconds: not scored
    # faults: the filter's NIS over few readings of a sensor that died is not scored (noise-mismatch)
    for fault_name, fault in FAULTS.items():
        out.append(Case(f"aibo {fault_name}", fault(base, seed=seed), aibo.ground_truth(),
                        due=_due(fault_name), dont_care={"noise-mismatch"}))
    cart = Throttle()
    cart_log = cart.simulate(cart.trial_duration, seed)
    for fault_name in ("frozen sensor", "1 % outliers", "30 % dropouts", *FAULT_CODES):
        out.append(Case(f"throttle {fault_name}", FAULTS[fault_name](cart_log, seed=seed), cart.ground_truth(),
                        due=_due(fault_name), dont_care={"noise-mismatch"}))
    block_log = Temperature().simulate(1800.0, seed)
    for fault_name in FAULT_CODES:
        out.append(Case(f"temperature {fault_name}", FAULTS[fault_name](block_log, seed=seed), block.ground_truth(),
                        due=_due(fault_name), dont_care={"noise-mismatch"}))
    # the tank: Torricelli outflow, fitted with the drift option (without it: state-dependent-rate is due)
    tank = Tank()
    tank_fit = lambda: KalmanASAMI(Polynomial(3), Polynomial(4), drift=Polynomial(1))  # noqa: E731
    tank_log = tank.simulate(tank.trial_duration, seed)
    out.append(Case("tank", tank_log, tank.ground_truth(), make=tank_fit))
    out.append(Case("tank, no drift option", tank_log, tank.ground_truth(), due={"state-dependent-rate"},
                    dont_care={"noise-mismatch"}))
    # a board-shaped tank log: the setting in every row, readings of a slow sensor quantised to 4 counts
    out.append(Case("tank, setting in every row, 4-count steps", heater_shaped(tank_log, step=4.0), tank.ground_truth(),
                    make=tank_fit))
    out.append(Case("tank, minutes", in_minutes(tank_log), make=tank_fit, unit="min"))
    for fault_name in FAULT_CODES:
        out.append(Case(f"tank {fault_name}", FAULTS[fault_name](tank_log, seed=seed), tank.ground_truth(),
                        make=tank_fit, due=_due(fault_name), dont_care={"noise-mismatch"}))
    # several runs: the machine restarted (the state starts afresh) after a gap in time, a segment column saying
    # so: the fits restart the state, and every warning is scored. The tank's (the drift option: the readable
    # filter, which does not restart) has no segment column: its state is carried across the gaps, a restart is
    # an innovation far larger than the filter expects, which is true (noise-mismatch not scored there)
    out.append(Case("aibo, 3 runs", several_runs(Aibo(), seed), aibo.ground_truth()))
    out.append(Case("temperature, 3 runs", several_runs(Temperature(), seed), block.ground_truth()))
    out.append(Case("tank, 3 runs", several_runs(tank, seed, segment=False), tank.ground_truth(), make=tank_fit,
                    dont_care={"noise-mismatch"}))
    out.append(Case("aibo, 3 runs, minutes", in_minutes(several_runs(Aibo(), seed)), unit="min"))
    return out


def fit_succeeded(estimator, truth) -> bool:
    """The one definition of a failed fit here: ``evaluate(...).success`` is False, i.e. the sensor error above
    10 % of the true state range, the action error above 10 % of the true velocity range (where the truth has a
    drift, after the best level m in k A + m: A's level is shared with D), or the scale inconsistency above 0.5
    (:class:`asami_prob.evaluation.SuccessCriteria`, the defaults)."""
    return bool(evaluate(estimator.sensor_model, estimator.action_model, truth, SuccessCriteria()).success)


def oracle_succeeded(estimator, log, truth):
    """Whether the oracle (:func:`asami_prob.evaluation.oracle_fit`: the estimator's bases fitted by least squares
    with the true state, on the same log) passes the same criteria; None where it cannot be fitted. Not a right
    answer: measured beside the failed fits to tell a failure of the estimator from one of the bases."""
    drift = getattr(estimator, "drift_model", None) if estimator.get_params().get("drift") is not None else None
    try:
        o = oracle_fit(log, estimator.sensor_model.basis, estimator.action_model.basis,
                       None if drift is None else drift.basis)
        return bool(evaluate(o.sensor_model, o.action_model, truth, SuccessCriteria()).success)
    except (ValueError, np.linalg.LinAlgError):
        return None


class _Skipped(Exception):
    """validate not run (--no-validate)."""


def _due(fault_name):
    return {FAULT_CODES[fault_name]} if fault_name in FAULT_CODES else set()


def _fitted(case, log, cache, name):
    """``case.make().fit(log, screening=case.screening)``, or, with a ``cache`` directory, the estimator pickled
    there by an earlier run under ``name`` (the fits do not depend on the warning rules: re-diagnosing after a
    rule change needs no refit). A refused or crashed fit is not cached."""
    path = os.path.join(cache, name.replace(" ", "_").replace("/", "_") + ".pkl") if cache else None
    if path and os.path.exists(path):
        with open(path, "rb") as f:
            return pickle.load(f)
    est = case.make().fit(log, screening=case.screening)
    if path:
        with open(path + ".tmp", "wb") as f:
            pickle.dump(est, f)
        os.replace(path + ".tmp", path)
    return est


def run(seeds, jobs: int = 1, validating: bool = True, cache=None):
    """Every seed's cases, fitted, diagnosed and validated (``jobs`` processes over the seeds); ``cache``: a
    directory of pickled fits (see :func:`_fitted`)."""
    if cache:
        os.makedirs(cache, exist_ok=True)
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as pool:
            parts = list(pool.map(_run_seed, seeds, [validating] * len(seeds), [cache] * len(seeds)))
    else:
        parts = [_run_seed(seed, validating, cache) for seed in seeds]
    rows = [r for part in parts for r in part[0]]
    crashes = {k: sum(part[1][k] for part in parts) for k in ("fit", "diagnose", "validate")}
    crashes["refused with a ValueError (not crashes)"] = {
        k: sum(part[3][k] for part in parts) for k in ("fit", "diagnose", "validate")}
    return rows, crashes, [h for part in parts for h in part[2]]


def _run_seed(seed, validating=True, cache=None):
    rows, crashes, heater = [], {"fit": 0, "diagnose": 0, "validate": 0}, []
    refused = {"fit": 0, "diagnose": 0, "validate": 0}  # a clean ValueError naming the problem: not a crash
    for _ in (seed,):
        for case in corpus(seed):
            kind, log, unit = case.kind, case.log, case.unit
            codes = set()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    est = _fitted(case, log, cache, f"{seed} {kind}")
                except ValueError as exc:
                    refused["fit"] += 1
                    print(f"refused fit {kind} {seed}: {exc}", file=sys.stderr)
                    continue
                except Exception:
                    crashes["fit"] += 1
                    print(f"CRASH fit {kind} {seed}: {traceback.format_exc(limit=2)}", file=sys.stderr)
                    continue
                success = None
                figures, details = "", {}
                if case.truth is not None:
                    success = fit_succeeded(est, case.truth)
                    if not success:
                        details["oracle_succeeded"] = oracle_succeeded(est, log, case.truth)
                try:
                    d = diagnose(est, log, time_unit=unit)
                    codes |= set(d.codes)
                    figures = (f"skill {d.skill_ratio:.3g}, median {d.median_skill_ratio}, fresh-filter "
                               f"{d.filter_skill_ratio}, reversal {d.sensor_reversal:.3g}")
                    details.update(skill=d.skill_ratio, median=d.median_skill_ratio, filter=d.filter_skill_ratio,
                                   reversal=d.sensor_reversal, rate_t=d.rate_slope_t, nis=d.nis_mean,
                                   step=d.reading_step, rho=d.clock_rate, rho_gain=d.clock_gain,
                                   diagnose_codes=tuple(d.codes))
                except ValueError as exc:
                    refused["diagnose"] += 1
                    print(f"refused diagnose {kind} {seed}: {exc}", file=sys.stderr)
                except Exception:
                    crashes["diagnose"] += 1
                    print(f"CRASH diagnose {kind} {seed}: {traceback.format_exc(limit=2)}", file=sys.stderr)
                try:
                    if not validating:
                        raise _Skipped
                    train, test = split_log(log, 0.3)
                    held = _fitted(case, train, cache, f"{seed} {kind} train")
                    v = validate(held, test, train=train, time_unit=unit)
                    codes |= {c for c in v.codes if c == "non-finite-prediction"}
                    details.update(validate_codes=tuple(v.codes), scores={
                        sc.name: (sc.free_rmse, sc.k_rmse) for sc in v.scores})
                except _Skipped:
                    pass
                except ValueError as exc:
                    refused["validate"] += 1
                    print(f"refused validate {kind} {seed}: {exc}", file=sys.stderr)
                except Exception:
                    crashes["validate"] += 1
                    print(f"CRASH validate {kind} {seed}: {traceback.format_exc(limit=2)}", file=sys.stderr)
            due, dont_care = set(case.due), set(case.dont_care) | {"outside-learned-range"}
            if success is None:
                dont_care |= set(FIT_FAILURE)
            elif not success:
                if codes - {"no-skill", "outside-learned-range"}:
                    dont_care.add("no-skill")  # another warning already says the fit is not to be trusted
                else:
                    due.add("no-skill")
                if "not-monotone" in codes:
                    due.add("not-monotone")  # a true finding on a failed fit (a failed fit need not reverse)
            rows.append((kind, seed, due, codes, dont_care, success, figures, details))
            if kind == "heater":
                heater.append(_heater_measure(log, case.truth, seed))
    return rows, crashes, heater, refused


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


def _g(x, spec=".3g"):
    return "-" if x is None else format(x, spec)


def print_details(rows):
    """Per log: the right answers, what fired, and the figure each rule reads (``--details``)."""
    print("per log: success (ground truth), skill (RMSE ratio) / median ratio / fresh-filter ratio, reversal, "
          "rate t, NIS, step (robust sigmas), clock rate / gain; validate: models' free / k RMSE over "
          "persistence's, FOPDT's, ARX's; validate's codes")
    for k, s, due, got, dont, success, _, det in rows:
        sc = det.get("scores", {})
        m = sc.get("models")
        ratios = " ".join(
            f"{name[:4]} {_g(m[0] / sc[name][0] if sc[name][0] else None)}/{_g(m[1] / sc[name][1] if sc[name][1] else None)}"
            for name in ("persistence", "FOPDT", "ARX") if m and name in sc)
        wrong = (due ^ got) - dont
        print(f"  {'X' if wrong else ' '} {s} {k:<44} {'-' if success is None else 'ok' if success else 'FAIL'}"
              f" sk {_g(det.get('skill'))}/{_g(det.get('median'))}/{_g(det.get('filter'))}"
              f" rev {_g(det.get('reversal'))} t {_g(det.get('rate_t'), '.2f')} nis {_g(det.get('nis'))}"
              f" step {_g(det.get('step'))} rho {_g(det.get('rho'))}/{_g(det.get('rho_gain'))}"
              f" | {ratios} {list(det.get('validate_codes', ()))} | due {sorted(due)} fired {sorted(got)}"
              + (f" not scored {sorted(dont - {'outside-learned-range'})}" if dont - {"outside-learned-range"} else ""))


def _bases_failed(row) -> bool:
    """A failed fit whose oracle (the same bases fitted with the true state) fails the same criteria."""
    return row[5] is False and row[7].get("oracle_succeeded") is False


def _counts(scored, code):
    tp = sum(1 for due, got in scored if code in due and code in got)
    fp = sum(1 for due, got in scored if code not in due and code in got)
    fn = sum(1 for due, got in scored if code in due and code not in got)
    return tp, fp, fn


def report(rows, crashes, heater):
    print(f"{len(rows)} logs; crashes: {crashes}")
    print(f"{'code':<24}{'TP':>4}{'FP':>4}{'FN':>4}{'precision':>11}{'recall':>8}")
    for code in WARNING_CODES:
        if code == "outside-learned-range":
            continue  # needs commands=/readings= given by the user: not part of this corpus
        scored = [(row[2], row[3]) for row in rows if code not in row[4]]
        tp = sum(1 for due, got in scored if code in due and code in got)
        fp = sum(1 for due, got in scored if code not in due and code in got)
        fn = sum(1 for due, got in scored if code in due and code not in got)
        prec = tp / (tp + fp) if tp + fp else float("nan")
        rec = tp / (tp + fn) if tp + fn else float("nan")
        print(f"{code:<24}{tp:>4}{fp:>4}{fn:>4}{prec:>11.2f}{rec:>8.2f}")
        if code == "no-skill":  # the second definition (module docstring): not scored where the bases failed too
            tp, fp, fn = _counts([(row[2], row[3]) for row in rows if code not in row[4] and not _bases_failed(row)],
                                 code)
            prec = tp / (tp + fp) if tp + fp else float("nan")
            rec = tp / (tp + fn) if tp + fn else float("nan")
            print(f"{'  (bases-failed not scored)':<24}{tp:>4}{fp:>4}{fn:>4}{prec:>11.2f}{rec:>8.2f}")
    # "the fit failed": evaluate(...).success is False (the SuccessCriteria of asami_prob.evaluation: the learned
    # models' errors against the truth within the stated bounds); warned: any warning at all
    failed = [row for row in rows if row[5] is False]
    warned = [row for row in failed if row[3] - {"outside-learned-range"}]
    ok = [row for row in rows if row[5] is True]
    quiet = [row for row in ok if not (row[3] - {"outside-learned-range"})]
    print(f"failed fits (ground truth): {len(failed)}, of which diagnose or validate warned on {len(warned)}"
          + (f" ({len(warned) / len(failed):.2f})" if failed else "")
          + f"; successful fits: {len(ok)}, with no warning: {len(quiet)}")
    # not a right answer, a measure of one: on how many failed fits did the bases themselves fail (the oracle,
    # the same bases fitted with the true state, fails the same criteria), and how many of no-skill's misses
    missed = [row for row in failed if "no-skill" in row[2] and "no-skill" not in row[3]]
    vs = [row for row in rows if "validate_codes" in row[7] and row[5] is not None]
    print("validate's no-skill (not scored: it says that a baseline predicts the held-out readings better, not that "
          f"the fit failed): on {sum(1 for r in vs if r[5] and 'no-skill' in r[7]['validate_codes'])} of the "
          f"{sum(1 for r in vs if r[5])} fits the truth accepts, {sum(1 for r in vs if not r[5] and 'no-skill' in r[7]['validate_codes'])}"
          f" of the {sum(1 for r in vs if not r[5])} it does not")
    print(f"failed fits whose oracle (the same bases fitted by least squares with the true state) fails too: "
          f"{sum(1 for row in failed if row[7].get('oracle_succeeded') is False)} of {len(failed)}; of no-skill's "
          f"{len(missed)} misses: {sum(1 for row in missed if row[7].get('oracle_succeeded') is False)}")
    for k, s, due, got, dont, success, figures, _ in rows:
        wrong = (due ^ got) - dont
        if wrong or (success is False and not (got - {"outside-learned-range"})):
            print(f"  {k} seed {s} ({'no truth' if success is None else 'fit ok' if success else 'FIT FAILED'}; "
                  f"{figures}): due {sorted(due)}, fired {sorted(got)}")
    if heater:
        print("heater-shaped logs (Kalman): NIS mean (2nd half), sensor error, action error")
        for h in heater:
            m, r = h["merged"], h["repeated"]
            print(f"  seed {h['seed']}: merged NIS {m[0]:.3g} S {m[1]:.3g} A {m[2]:.3g} | "
                  f"repeated rows NIS {r[0]:.3g} S {r[1]:.3g} A {r[2]:.3g}")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--half", choices=("tuning", "report"), default="report",
                        help=f"the seeds: tuning {TUNING} (thresholds chosen here) or report {REPORT}")
    parser.add_argument("--seeds", type=int, nargs="+", help="other seeds (overrides --half)")
    parser.add_argument("--jobs", type=int, default=1, help="processes, over the seeds")
    parser.add_argument("--no-validate", action="store_true",
                        help="skip validate (its only code here, non-finite-prediction, never fires): faster tuning")
    parser.add_argument("--details", action="store_true",
                        help="print every log's right answers, warnings and the figures the rules read")
    parser.add_argument("--cache", metavar="DIR",
                        help="pickle each fit here and reuse it on the next run (re-diagnose after a rule change "
                             "without refitting; delete DIR after a change to the estimators or the corpus)")
    args = parser.parse_args(argv)
    seeds = args.seeds or list(TUNING if args.half == "tuning" else REPORT)
    start = time.time()
    results = run(seeds, args.jobs, not args.no_validate, args.cache)
    report(*results)
    if args.details:
        print_details(results[0])
    print(f"({time.time() - start:.0f} s; seeds {seeds})")


if __name__ == "__main__":
    main()
