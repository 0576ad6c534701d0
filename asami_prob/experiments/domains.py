"""Every estimator on every domain (``asami-prob domains``): the cross-domain table.

Domains: the simulated Aibo, the temperature block and the throttle cart, the
last two with the rate depending on the command only (``state_dependent=False``,
as ASAMI assumes) and with the physics real plants have (Newton cooling, drag:
dW/dt = A(c) + D(W)), and the water tank (its outflow a drift by nature). Estimators, each with its defaults: classic ASAMI (the
paper's settings, chosen at 20 Hz), the Kalman estimator, and both with the
``drift`` option (a linear D). Trial i of every estimator on one domain sees
the same log (seed ``SeedSequence(seed).spawn(trials)[i]``), of the domain's
``trial_duration``; snapshots every fifteenth of it.

Figures per (domain, estimator): successes, final sensor and action errors
as ratios to the floors of the cubic sensor and quartic action bases (means
over the successful trials), the sensor error at 40 % of the trial as a
ratio to the floor (learning speed; NaN for the batch estimator, which has no early model), and with a drift model the learned time
constant -1/D' beside the truth's.

JSON form (``write_domains_json``)::

    {"protocol": {"trials", "seed", "sensor", "action"},
     "rows": [{"domain", "state_dependent", "duration", "estimator", "repr", "trials", "successes",
               "floors": {"sensor", "action"}, "units": {"sensor", "action"},
               "sensor_error", "action_error", "sensor_ratio_to_floor", "action_ratio_to_floor",
               "early_sensor_ratio_to_floor", "sensor_percent_of_range", "nis", "time_constant": {"mean", "std", "n"},
               "time_constant_median", "true_time_constant": float,
               "sensor_oracle_ratio_median", "sensor_oracle_ratio_p90", "action_oracle_ratio_median",
               "action_oracle_ratio_p90", "oracle_trials",
               "per_trial": [...]}, ...]}

The oracle ratios (:func:`~asami_prob.experiments.protocol.oracle_figures`) are over all trials,
diverged ones included: each trial's error over that of the same bases fitted to the same log with
the true state known, 1 when the data, not the estimator, limit the fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..estimators import BatchASAMI, ClassicASAMI, KalmanASAMI
from ..evaluation import drift_time_constant, floors
from ..models.bases import Polynomial
from ..sims import Aibo, Tank, Temperature, Throttle
from .protocol import Fresh, build_estimator, oracle_figures, write_json
from .trials import MISSING, TrialSpec, batches, format_number, run_batch, summarise, trial_seeds

__all__ = ["DOMAIN_SETTINGS", "LAG_SETTINGS", "default_domain_estimators", "run_domains", "format_domains", "write_domains_json"]

#: (label, domain) in table order.
DOMAIN_SETTINGS = (
    ("aibo", Aibo()),
    ("temperature", Temperature()),
    ("temperature, state-dependent", Temperature(state_dependent=True)),
    ("throttle", Throttle()),
    ("throttle, state-dependent", Throttle(state_dependent=True)),
    ("tank", Tank()),
)

#: The lag settings of the real-machines issue, not in the default table (``run_domains(settings=LAG_SETTINGS)``):
#: each domain without its actuation lag, and with a sensing lag (the heater emulator's 140 s; a quarter of a
#: second of the encoder's averaging; 20 s of a damped pressure sensor).
LAG_SETTINGS = (
    ("temperature, no lag", Temperature(lag=0.0)),
    ("temperature, state-dependent, sensing lag 140 s", Temperature(state_dependent=True, sensor_lag=140.0)),
    ("throttle, no lag", Throttle(lag=0.0)),
    ("throttle, sensing lag 0.25 s", Throttle(sensor_lag=0.25)),
    ("tank, sensing lag 20 s", Tank(sensor_lag=20.0)),
)

#: Fraction of the trial at which learning speed is read.
EARLY = 0.4


def default_domain_estimators() -> list[tuple[str, object]]:
    """(name, factory) of the table's estimators, each with its defaults (cubic sensor, quartic action)."""
    s, a = Polynomial(3), Polynomial(4)
    return [
        ("classic", lambda: ClassicASAMI(s, a)),
        ("classic+drift", lambda: ClassicASAMI(s, a, drift=Polynomial(1))),
        ("kalman", lambda: KalmanASAMI(s, a)),
        ("kalman+drift", lambda: KalmanASAMI(s, a, drift=Polynomial(1))),
        ("batch", lambda: BatchASAMI(s, a)),  # the offline optimum (no drift model, no learning curve)
    ]


def fit_figures(estimator) -> dict:
    """Figures of a fitted estimator that need no truth: the learned time constant -1/D' (with a drift
    model) and the mean NIS over the run's second half (with innovations)."""
    out = {}
    if estimator.get_params().get("drift") is not None:
        model = estimator.drift_model
        out["time_constant"] = drift_time_constant(model, model.basis.domain)
    history = estimator.history
    if "innovation" in history.columns:
        nis = history.normalised_innovation_squared()
        out["nis"] = float(nis[nis.size // 2 :].mean())
    return out


def true_time_constant(truth) -> float:
    """-1 / (mean slope of the true D over its measurement states); NaN without a drift."""
    if truth.drift_states is None:
        return math.nan
    slope = np.polyfit(truth.drift_states, truth.drift_rates, 1)[0]
    return -1.0 / slope


@dataclass
class DomainsTable:
    protocol: dict
    rows: list


def _curve_ratio(result, t: float, floor: float) -> float:
    i = int(np.argmin(np.abs(result.curve_t - t)))
    if abs(result.curve_t[i] - t) > 0.1 * t:  # no model near t (the batch estimator has its final one only)
        return math.nan
    return float(result.curve_sensor[i]) / floor


def run_domains(
    trials: int = 15, seed: int = 0, estimators=None, settings=DOMAIN_SETTINGS, map_fn=map, batch_size: int = 16
) -> DomainsTable:
    """Run every estimator on every domain setting; see the module docstring.

    ``map_fn`` is mapped over batches of at most ``batch_size`` trials of one estimator on one
    domain setting (:func:`~asami_prob.experiments.trials.run_batch`: the same results as one
    task per trial).
    """
    if trials < 1:
        raise ValueError(f"trials must be at least 1, got {trials}")
    estimators = estimators if estimators is not None else default_domain_estimators()
    seeds = trial_seeds(seed, trials)
    tasks, keys = [], []
    prototypes = {}
    for label, domain in settings:
        duration = domain.trial_duration
        for name, factory in estimators:
            prototype = build_estimator(name, factory)
            prototype.set_params(snapshot_interval=duration / 15.0)
            prototypes[name] = prototype
            make = Fresh(prototype)
            specs = [TrialSpec(domain, make, duration, s, label=name, measure=fit_figures) for s in seeds]
            for batch in batches(specs, batch_size):  # one task a batch, fitted by fit_many
                tasks.append(batch)
                keys.append((label, name))
    grouped: dict = {}
    for key, results in zip(keys, map_fn(run_batch, tasks)):
        grouped.setdefault(key, []).extend(results)
    sensor, action = Polynomial(3), Polynomial(4)
    rows = []
    for label, domain in settings:
        truth = domain.ground_truth()
        floor = floors(sensor, action, truth)
        tau = true_time_constant(truth)
        for name, _ in estimators:
            res = grouped[(label, name)]
            ok = [r for r in res if r.evaluation.success]
            rows.append(
                {
                    "domain": label,
                    "state_dependent": bool(getattr(domain, "state_dependent", False)),
                    "duration": domain.trial_duration,
                    "estimator": name,
                    "repr": repr(prototypes[name]),
                    "trials": len(res),
                    "successes": len(ok),
                    "floors": {"sensor": floor.sensor, "action": floor.action},
                    "units": {"sensor": domain.state_unit, "action": domain.velocity_unit},
                    "sensor_error": summarise(r.evaluation.sensor_error for r in ok),
                    "action_error": summarise(r.evaluation.action_error for r in ok),
                    "sensor_ratio_to_floor": summarise(r.evaluation.sensor_error / floor.sensor for r in ok),
                    "action_ratio_to_floor": summarise(r.evaluation.action_error / floor.action for r in ok),
                    "early_sensor_ratio_to_floor": summarise(
                        _curve_ratio(r, EARLY * domain.trial_duration, floor.sensor) for r in ok
                    ),
                    "time_constant": summarise(r.extra["time_constant"] for r in res if "time_constant" in r.extra),
                    "time_constant_median": _median(r.extra["time_constant"] for r in res if "time_constant" in r.extra),
                    "nis": summarise(r.extra["nis"] for r in res if "nis" in r.extra),
                    "sensor_percent_of_range": summarise(100 * r.evaluation.sensor_error / truth.state_range for r in ok),
                    "true_time_constant": tau,
                    **oracle_figures(res),
                    "per_trial": [
                        {**r.evaluation.to_dict(), **r.extra, "n_observations": r.n_observations,
                         "oracle_reason": r.oracle_reason}
                        for r in res
                    ],
                }
            )
    return DomainsTable(protocol={"trials": trials, "seed": seed, "sensor": repr(sensor), "action": repr(action)}, rows=rows)


def _ratio_text(x: float) -> str:
    return "inf" if x == math.inf else format_number(x, ".2f")


def _median(values) -> float:
    values = list(values)
    return float(np.median(values)) if values else math.nan


def _fmt(summary, spec=".2f") -> str:
    return MISSING if summary.n == 0 else format_number(summary.mean, spec)


def format_domains(table: DomainsTable) -> str:
    """The table as text: one row per domain and estimator."""
    p = table.protocol
    lines = [
        f"every estimator on every domain: {p['trials']} trials each, seed {p['seed']}; sensor {p['sensor']}, "
        f"action {p['action']}; identical logs per domain; defaults only",
        "",
        f"{'domain':<30}{'estimator':<15}{'success':>8}  {'S x floor':>10}{'S % range':>10}{'A x floor':>10}"
        f"{'S x floor at 40 %':>19}{'NIS':>6}  {'tau (s): median':>16}{'true':>7}"
        f"{'S x oracle':>12}{'A x oracle':>12}",
    ]
    for row in table.rows:
        tau = row["time_constant_median"]
        true_tau = row["true_time_constant"]
        lines.append(
            f"{row['domain']:<30}{row['estimator']:<15}{str(row['successes']) + '/' + str(row['trials']):>8}  "
            f"{_fmt(row['sensor_ratio_to_floor']):>10}{_fmt(row['sensor_percent_of_range']):>10}"
            f"{_fmt(row['action_ratio_to_floor']):>10}{_fmt(row['early_sensor_ratio_to_floor']):>19}"
            f"{_fmt(row['nis']):>6}  {format_number(tau, '.0f'):>16}{format_number(true_tau, '.0f'):>7}"
            f"{_ratio_text(row['sensor_oracle_ratio_median']):>12}{_ratio_text(row['action_oracle_ratio_median']):>12}"
        )
    lines += ["", "floors (cubic sensor, quartic action):"]
    seen = set()
    for row in table.rows:
        if row["domain"] in seen:
            continue
        seen.add(row["domain"])
        f, u = row["floors"], row["units"]
        lines.append(f"  {row['domain']:<30}{f['sensor']:.4g} {u['sensor']}, {f['action']:.4g} {u['action']}")
    lines.append("")
    lines.append(
        "S, A x floor: mean ratio of the final error to the floor over the successful trials; S % range: sensor "
        "error as a percentage of the measured state range; NIS: mean normalised innovation squared over the "
        "second half of each run, averaged over the trials (1 for a consistent filter); tau: median over all "
        "trials of -1/D' of the learned linear drift (negative: a learned rate growing with the state); "
        "S, A x oracle: median over all trials of the final error over the oracle's (the same bases fitted by "
        "least squares to the same log with the true state known: 1 when the data limit the fit); "
        f"{MISSING}: no successful trial, no such figure for the estimator (NIS: a filter's), or no drift model"
    )
    return "\n".join(lines)


def write_domains_json(table: DomainsTable, path) -> None:
    """The table in the documented JSON form."""
    write_json({"protocol": table.protocol, "rows": table.rows}, path)
