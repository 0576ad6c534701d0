"""Compare estimators on identical logs under the Table 1 protocol (``asami-prob compare``).

Estimators: classic ASAMI (Algorithm 1), the joint Kalman filter
(:class:`~asami_prob.estimators.KalmanASAMI`) and the scalar-fused ablation
(:class:`~asami_prob.estimators.ScalarFusedASAMI`), and as the reference the offline optimum
(:class:`~asami_prob.estimators.BatchASAMI`, one convex problem over the whole log; its learning
curve is its final error alone). Conditions: A0 = c and
sgn(c) for 150 s, A0 = 1 for 150 s and for 300 s. For the Kalman filter A0
only seeds its broad action prior.

JSON form (``to_json``)::

    {"protocol": {"trials", "seed", "domain", "backend", "sensor", "action"},
     "floors": {"sensor", "action"}, "units": {...},
     "estimators": {NAME: {"repr": str, "conditions": [CONDITION, ...]}, ...}}

and for several backends ``{"backends": {BACKEND: <the form above>, ...}}``.

where each CONDITION has the form documented in
:mod:`asami_prob.experiments.table1` (errors, successes, scale consistency,
ratios to the floor, per-trial rows, mean learning curves every 10 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..estimators import BatchASAMI, ClassicASAMI, KalmanASAMI, ScalarFusedASAMI
from ..evaluation import floors
from ..models.bases import RBF, Polynomial
from ..models.selection import AutoPolynomial
from ..sims.aibo import Aibo
from .protocol import Condition, build_estimator, condition_summary, oracle_pair, run_protocol, write_json
from .trials import MISSING, format_number

__all__ = [
    "BACKENDS",
    "COMPARE_CONDITIONS",
    "default_estimators",
    "run_compare",
    "format_compare",
    "format_backend_table",
    "to_json",
    "write_compare_json",
    "Comparison",
]

COMPARE_CONDITIONS = (
    Condition("identity", "A0(c) = c", 150.0),
    Condition("sign", "A0(c) = sgn(c)", 150.0),
    Condition("constant", "A0(c) = 1", 150.0),
    Condition("constant", "A0(c) = 1", 300.0),
)


#: Backends for ``asami-prob compare --backend``: (sensor basis, action basis). The RBF pair has
#: 4 centres each (5 coefficients with the constant, like the quartic), chosen on tuning seed 1.
BACKENDS = {
    "polynomial": (Polynomial(3), Polynomial(4)),
    "auto": (AutoPolynomial(max_degree=7), AutoPolynomial(max_degree=7)),
    "rbf": (RBF(4), RBF(4)),
}


def default_estimators(sensor=None, action=None) -> list[tuple[str, object]]:
    """(name, factory) for the three estimators and the batch reference, with the paper's settings for classic ASAMI."""
    sensor = sensor if sensor is not None else Polynomial(3)
    action = action if action is not None else Polynomial(4)
    return [
        ("classic", partial(ClassicASAMI, sensor, action, gamma=0.999, lam=1 / 30, t_start=20.0)),
        ("kalman", partial(KalmanASAMI, sensor, action)),
        ("scalar-fused", partial(ScalarFusedASAMI, sensor, action, gamma=0.999, t_start=20.0)),
        ("batch", partial(BatchASAMI, sensor, action)),  # the offline optimum: its only model is the final one
    ]


@dataclass
class Comparison:
    protocol: dict
    floors: dict
    units: dict
    estimators: dict


def run_compare(
    trials: int = 15, seed: int = 0, domain=None, estimators=None, map_fn=map, backend: str = "polynomial"
) -> Comparison:
    """Run every estimator through the compare conditions on identical logs.

    ``backend`` names a pair in :data:`BACKENDS` (used when ``estimators`` is not given).
    """
    domain = domain if domain is not None else Aibo()
    if estimators is None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; known: {sorted(BACKENDS)}")
        estimators = default_estimators(*BACKENDS[backend])
    prototypes = {name: build_estimator(name, factory, a0="identity") for name, factory in estimators}
    runs = run_protocol(domain, estimators, COMPARE_CONDITIONS, trials, seed, map_fn)
    first = prototypes[estimators[0][0]].get_params()
    sensor, action = first["sensor"], first["action"]
    floor = floors(sensor, action, domain.ground_truth())
    return Comparison(
        protocol={
            "trials": trials,
            "seed": seed,
            "domain": domain.name,
            "backend": backend,
            "sensor": repr(sensor),
            "action": repr(action),
        },
        floors={"sensor": floor.sensor, "action": floor.action},
        units={"sensor": domain.state_unit, "action": domain.velocity_unit},
        estimators={
            name: {
                "repr": repr(prototypes[name]),
                "conditions": [condition_summary(c, results, floor) for c, results in runs[name]],
            }
            for name, factory in estimators
        },
    )


def _curve_at(curve: dict, key: str, t: float) -> float:
    if not curve:
        return math.nan
    times = np.asarray(curve["t"])
    i = int(np.argmin(np.abs(times - t)))
    return curve[key][i] if abs(times[i] - t) < 1.0 else math.nan


def format_compare(comparison: Comparison) -> str:
    """The comparison as text: one row per estimator and condition, then the learning curves."""
    us, ua = comparison.units["sensor"], comparison.units["action"]
    fs, fa = comparison.floors["sensor"], comparison.floors["action"]
    p = comparison.protocol
    lines = [
        f"compare on the simulated {p['domain']}: {p['trials']} trials per condition, seed {p['seed']}; "
        f"sensor {p['sensor']}, action {p['action']}; identical logs for every estimator",
        f"floors (best possible): sensor {fs:.1f} {us}, action {fa:.1f} {ua}",
        "",
        f"{'estimator':<14}{'A0':<16}{'time':>5}  {'sensor (' + us + ')':<16}{'action (' + ua + ')':<16}"
        f"{'success':<9}{'scale consist.':<16}{'x floor (S, A)':<16}{'S at 60 s (x floor)':<21}{'x oracle (S, A)'}",
    ]
    merged_any = False
    for name, entry in comparison.estimators.items():
        rows = []  # (label, duration, the rest of the row)
        for c in entry["conditions"]:
            ratio = (
                f"{c['sensor_ratio_to_floor'].mean:.2f}, {c['action_ratio_to_floor'].mean:.2f}"
                if c["successes"]
                else MISSING
            )
            s60 = _curve_at(c["curve"], "sensor_error", 60.0)
            at60 = f"{format_number(s60)} ({format_number(s60 / fs, '.2f')})" if math.isfinite(s60) else MISSING
            rest = (
                f"{format(c['sensor_error']):<16}"
                f"{format(c['action_error']):<16}{str(c['successes']) + '/' + str(c['trials']):<9}"
                f"{format(c['scale_consistency'], '.2f'):<16}{ratio:<16}{at60:<21}{oracle_pair(c)}"
            )
            rows.append((c["label"], c["duration"], rest))
        # rows that say the same thing (an estimator that does not use A0, as the batch optimum) once
        groups: list = []
        for label, duration, rest in rows:
            same = next((g for g in groups if g[1] == duration and g[2] == rest), None)
            if same is None:
                groups.append([[label], duration, rest])
            else:
                same[0].append(label)
        for labels, duration, rest in groups:
            merged_any |= len(labels) > 1
            label = labels[0] if len(labels) == 1 else "any A0 *"
            lines.append(f"{name:<14}{label:<16}{duration:>4.0f}s  {rest}")
    lines += ["", "learning curves, A0(c) = c (mean over successful trials): sensor / action error"]
    grid = np.arange(10.0, 151.0, 10.0)
    lines.append(f"{'t (s)':<14}" + "".join(f"{t:>11.0f}" for t in grid))
    for name, entry in comparison.estimators.items():
        curve = entry["conditions"][0]["curve"]
        lines.append(f"{name:<14}" + "".join(f"{format_number(_curve_at(curve, 'sensor_error', t)):>11}"
                                             for t in grid))
        lines.append(f"{'':<14}" + "".join(f"{format_number(_curve_at(curve, 'action_error', t)):>11}"
                                           for t in grid))
    lines.append("")
    lines.append("errors: mean ± sample std over the successful trials; scale consistency: | |k|/|b| - 1 |; "
                 "x oracle: median over all trials of the error's ratio to the oracle's (the same bases fitted "
                 "to the same log with the true state known; 1 when the data limit the fit); "
                 f"{MISSING}: no successful trial (or, for a spread, only one)")
    if merged_any:
        lines.append("* any A0: the rows of these starting models were identical to the printed digits (the "
                     "estimator does not use A0, or its effect is smaller than that), so they are shown once")
    return "\n".join(lines)


def format_backend_table(comparisons: list[Comparison], condition: int = 0) -> str:
    """Estimator by backend for one condition (default A0(c) = c, 150 s): errors, floors, ratios, successes.

    An AutoPolynomial backend's floor is that of its largest degree.
    """
    first = comparisons[0]
    c0 = next(iter(first.estimators.values()))["conditions"][condition]
    us, ua = first.units["sensor"], first.units["action"]
    lines = [
        f"estimator by backend, {c0['label']}, {c0['duration']:.0f} s, {first.protocol['trials']} trials, "
        f"seed {first.protocol['seed']}",
        f"{'estimator':<14}{'backend':<12}{'sensor (' + us + ')':<16}{'floor':>7}{'x':>6}  "
        f"{'action (' + ua + ')':<16}{'floor':>7}{'x':>6}  {'success':<8}",
    ]
    for comparison in comparisons:
        fs, fa = comparison.floors["sensor"], comparison.floors["action"]
        for name, entry in comparison.estimators.items():
            c = entry["conditions"][condition]
            rs = c["sensor_ratio_to_floor"].mean if c["successes"] else math.nan
            ra = c["action_ratio_to_floor"].mean if c["successes"] else math.nan
            lines.append(
                f"{name:<14}{comparison.protocol['backend']:<12}{format(c['sensor_error']):<16}{fs:>7.1f}"
                f"{format_number(rs, '.2f'):>6}  "
                f"{format(c['action_error']):<16}{fa:>7.1f}{format_number(ra, '.2f'):>6}  {c['successes']}/{c['trials']}"
            )
    return "\n".join(lines)


def _as_dict(comparison: Comparison) -> dict:
    return {
        "protocol": comparison.protocol,
        "floors": comparison.floors,
        "units": comparison.units,
        "estimators": comparison.estimators,
    }


def to_json(comparison: Comparison, path) -> None:
    """One comparison in the documented JSON form."""
    write_json(_as_dict(comparison), path)


def write_compare_json(comparisons: list[Comparison], path) -> None:
    """One comparison as :func:`to_json`; several as ``{"backends": {NAME: comparison, ...}}``."""
    if len(comparisons) == 1:
        to_json(comparisons[0], path)
    else:
        write_json({"backends": {c.protocol["backend"]: _as_dict(c) for c in comparisons}}, path)
