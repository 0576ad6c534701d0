"""Compare estimators on identical logs under the Table 1 protocol (``asami-prob compare``).

Estimators: classic ASAMI (Algorithm 1), the joint Kalman filter
(:class:`~asami_prob.estimators.KalmanASAMI`) and the scalar-fused ablation
(:class:`~asami_prob.estimators.ScalarFusedASAMI`). Conditions: A0 = c and
sgn(c) for 150 s, A0 = 1 for 150 s and for 300 s. For the Kalman filter A0
only seeds its broad action prior.

JSON form (``to_json``)::

    {"protocol": {...}, "floors": {"sensor", "action"}, "units": {...},
     "estimators": {NAME: {"repr": str, "conditions": [CONDITION, ...]}, ...}}

where each CONDITION has the form documented in
:mod:`asami_prob.experiments.table1` (errors, successes, scale consistency,
ratios to the floor, per-trial rows, mean learning curves every 10 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..estimators import ClassicASAMI, KalmanASAMI, ScalarFusedASAMI
from ..evaluation import floors
from ..models.bases import Polynomial
from ..sims.aibo import Aibo
from .protocol import Condition, condition_summary, run_protocol, write_json

__all__ = ["COMPARE_CONDITIONS", "default_estimators", "run_compare", "format_compare", "to_json", "Comparison"]

COMPARE_CONDITIONS = (
    Condition("identity", "A0(c) = c", 150.0),
    Condition("sign", "A0(c) = sgn(c)", 150.0),
    Condition("constant", "A0(c) = 1", 150.0),
    Condition("constant", "A0(c) = 1", 300.0),
)


def default_estimators(sensor=None, action=None) -> list[tuple[str, object]]:
    """(name, factory) for the three estimators, with the paper's settings for classic ASAMI."""
    sensor = sensor if sensor is not None else Polynomial(3)
    action = action if action is not None else Polynomial(4)
    return [
        ("classic", partial(ClassicASAMI, sensor, action, gamma=0.999, lam=1 / 30, t_start=20.0)),
        ("kalman", partial(KalmanASAMI, sensor, action)),
        ("scalar-fused", partial(ScalarFusedASAMI, sensor, action, gamma=0.999, t_start=20.0)),
    ]


@dataclass
class Comparison:
    protocol: dict
    floors: dict
    units: dict
    estimators: dict


def run_compare(trials: int = 15, seed: int = 0, domain=None, estimators=None, map_fn=map) -> Comparison:
    """Run every estimator through the compare conditions on identical logs."""
    domain = domain if domain is not None else Aibo()
    estimators = estimators if estimators is not None else default_estimators()
    runs = run_protocol(domain, estimators, COMPARE_CONDITIONS, trials, seed, map_fn)
    first = estimators[0][1]
    sensor, action = first.args[0], first.args[1]
    floor = floors(sensor, action, domain.ground_truth())
    return Comparison(
        protocol={"trials": trials, "seed": seed, "domain": domain.name, "sensor": repr(sensor), "action": repr(action)},
        floors={"sensor": floor.sensor, "action": floor.action},
        units={"sensor": domain.state_unit, "action": domain.velocity_unit},
        estimators={
            name: {
                "repr": repr(factory(a0="identity")),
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
        f"{'success':<9}{'scale consist.':<16}{'x floor (S, A)':<16}{'S at 60 s (x floor)'}",
    ]
    for name, entry in comparison.estimators.items():
        for c in entry["conditions"]:
            ratio = (
                f"{c['sensor_ratio_to_floor'].mean:.2f}, {c['action_ratio_to_floor'].mean:.2f}"
                if c["successes"]
                else "n/a"
            )
            s60 = _curve_at(c["curve"], "sensor_error", 60.0)
            lines.append(
                f"{name:<14}{c['label']:<16}{c['duration']:>4.0f}s  {format(c['sensor_error']):<16}"
                f"{format(c['action_error']):<16}{str(c['successes']) + '/' + str(c['trials']):<9}"
                f"{format(c['scale_consistency'], '.2f'):<16}{ratio:<16}"
                f"{s60:.1f} ({s60 / fs:.2f})"
            )
    lines += ["", "learning curves, A0(c) = c (mean over successful trials): sensor / action error"]
    grid = np.arange(10.0, 151.0, 10.0)
    lines.append(f"{'t (s)':<14}" + "".join(f"{t:>11.0f}" for t in grid))
    for name, entry in comparison.estimators.items():
        curve = entry["conditions"][0]["curve"]
        lines.append(f"{name:<14}" + "".join(f"{_curve_at(curve, 'sensor_error', t):>11.1f}" for t in grid))
        lines.append(f"{'':<14}" + "".join(f"{_curve_at(curve, 'action_error', t):>11.1f}" for t in grid))
    lines.append("")
    lines.append("errors: mean ± sample std over the successful trials; scale consistency: | |k|/|b| - 1 |")
    return "\n".join(lines)


def to_json(comparison: Comparison, path) -> None:
    write_json(
        {
            "protocol": comparison.protocol,
            "floors": comparison.floors,
            "units": comparison.units,
            "estimators": comparison.estimators,
        },
        path,
    )
