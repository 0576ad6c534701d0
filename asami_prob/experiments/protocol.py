"""Running a protocol: several estimators, several starting conditions, many trials, identical logs.

A protocol is a list of conditions (a starting action model A0 and a
duration) run for each estimator on the same trial seeds: trial i of every
condition and every estimator sees the log of seed
``SeedSequence(seed).spawn(trials)[i]`` (a longer log begins with the shorter
one), so estimators are compared on identical data.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..estimators.base import clone
from ..evaluation import Floors
from .trials import TrialResult, TrialSpec, batches, median, quantile, run_batch, summarise, trial_seeds

__all__ = ["Condition", "Fresh", "build_estimator", "run_protocol", "condition_summary", "mean_curve", "write_json",
           "jsonable", "oracle_figures", "oracle_pair"]


@dataclass(frozen=True)
class Condition:
    """A starting action model and a trial duration.

    ``a0`` is passed to each estimator factory as its ``a0`` argument.
    """

    a0: str
    label: str
    duration: float


def mean_curve(results: Sequence[TrialResult]) -> dict:
    """Learning curves averaged over the successful trials (empty when there are none)."""
    ok = [r for r in results if r.evaluation.success]
    if not ok or any(r.curve_t.shape != ok[0].curve_t.shape for r in ok):
        return {}
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns before the models exist
        sensor = np.nanmean([r.curve_sensor for r in ok], axis=0)
        action = np.nanmean([r.curve_action for r in ok], axis=0)
    t = np.mean([r.curve_t for r in ok], axis=0)
    return {"t": t.tolist(), "sensor_error": sensor.tolist(), "action_error": action.tolist()}


def oracle_figures(results: Sequence[TrialResult]) -> dict:
    """Median and 90th percentile of the oracle ratios over every trial (diverged ones included).

    Keys ``sensor_oracle_ratio_median``, ``sensor_oracle_ratio_p90``, ``action_oracle_ratio_median``,
    ``action_oracle_ratio_p90`` and ``oracle_trials`` (the trials with an oracle). Unlike the floor
    ratios (over the successful trials), these are over all trials: the oracle ratio means the
    same on every domain, and a diverged trial's ratio (inf for a model that is not finite) is
    part of what an estimator does. NaN where no trial has an oracle (see
    :attr:`~asami_prob.experiments.trials.TrialResult.oracle_reason`).
    """
    s = [r.evaluation.sensor_oracle_ratio for r in results]
    a = [r.evaluation.action_oracle_ratio for r in results]
    return {
        "sensor_oracle_ratio_median": median(s),
        "sensor_oracle_ratio_p90": quantile(s, 0.9),
        "action_oracle_ratio_median": median(a),
        "action_oracle_ratio_p90": quantile(a, 0.9),
        "oracle_trials": sum(1 for r in results if not r.oracle_reason),
    }


def oracle_pair(figures: dict) -> str:
    """``"S, A"``: the median oracle ratios of :func:`oracle_figures` as a table prints them
    (``n/a`` for figures without them, as a summary read from an older JSON)."""
    from .trials import format_number

    s = figures.get("sensor_oracle_ratio_median", math.nan)
    a = figures.get("action_oracle_ratio_median", math.nan)
    if all(math.isnan(x) for x in (s, a)):
        return format_number(math.nan)
    return f"{_ratio_text(s)}, {_ratio_text(a)}"


def _ratio_text(x: float) -> str:
    from .trials import format_number

    return "inf" if x == math.inf else format_number(x, ".2f")


def condition_summary(condition: Condition, results: Sequence[TrialResult], floor: Floors, paper=None) -> dict:
    """Figures of one condition: means ± sample std over the successful trials, oracle ratios
    (:func:`oracle_figures`, over all trials), per-trial rows, curves."""
    ok = [r for r in results if r.evaluation.success]
    return {
        "a0": condition.a0,
        "label": condition.label,
        "duration": condition.duration,
        "trials": len(results),
        "successes": len(ok),
        "sensor_error": summarise(r.evaluation.sensor_error for r in ok),
        "action_error": summarise(r.evaluation.action_error for r in ok),
        "scale_consistency": summarise(r.evaluation.scale_consistency for r in ok),
        "sensor_ratio_to_floor": summarise(r.evaluation.sensor_error / floor.sensor for r in ok),
        "action_ratio_to_floor": summarise(r.evaluation.action_error / floor.action for r in ok),
        **oracle_figures(results),
        "paper": paper,
        "per_trial": [
            {**r.evaluation.to_dict(), "fit_seconds": r.fit_seconds, "n_observations": r.n_observations,
             "oracle_reason": r.oracle_reason}
            for r in results
        ],
        "curve": mean_curve(results),
    }


def run_protocol(
    domain,
    estimators: Sequence[tuple[str, Callable]],
    conditions: Sequence[Condition],
    trials: int,
    seed: int,
    map_fn=map,
    batch_size: int = 16,
) -> dict[str, list[tuple[Condition, list[TrialResult]]]]:
    """Run every (estimator, condition, trial).

    Parameters
    ----------
    domain : Domain
    estimators : sequence of (name, factory)
        ``factory(a0=...)`` returns a fresh estimator: any callable (a class,
        a ``functools.partial``, a lambda). It is called once per condition,
        here, before any trial; the trials get clones of what it returned
        (:class:`Fresh`), which pickle for process executors whenever the
        estimator's parameters do.
    conditions : sequence of Condition
    trials : int
    seed : int
    map_fn : callable
        ``map``-like; it is mapped over batches of trials (:func:`~asami_prob.experiments.trials.run_batch`).
    batch_size : int
        Trials of one estimator and condition run as one task, fitted by ``fit_many``
        (results identical to one task per trial).

    Returns
    -------
    dict
        name -> [(condition, [TrialResult, ...]), ...] in the order given.
    """
    if trials < 1:
        raise ValueError(f"trials must be at least 1, got {trials}")
    seeds = trial_seeds(seed, trials)
    tasks, keys = [], []
    for name, factory in estimators:
        for ci, condition in enumerate(conditions):
            make = Fresh(build_estimator(name, factory, a0=condition.a0))  # fails here, before any trial
            specs = [TrialSpec(domain, make, condition.duration, s, label=name) for s in seeds]
            for batch in batches(specs, batch_size):
                tasks.append(batch)
                keys.append((name, ci))
    out: dict[str, list] = {name: [(c, []) for c in conditions] for name, _ in estimators}
    for (name, ci), results in zip(keys, map_fn(run_batch, tasks)):
        out[name][ci][1].extend(results)
    return out


def build_estimator(name: str, factory: Callable, **arguments):
    """``factory(**arguments)``, checked: an estimator with parameters, or a clear error naming ``name``.

    Any callable will do (a class, a ``functools.partial``, a lambda); it is
    called here, in the calling process, once per condition, so that a bad
    factory fails before any trial runs.

    Raises
    ------
    TypeError
        If the factory does not accept the arguments or does not return an estimator.
    """
    try:
        estimator = factory(**arguments)
    except TypeError as exc:
        given = ", ".join(f"{k}={v!r}" for k, v in arguments.items())
        raise TypeError(f"the factory of {name!r} must accept {given}: {exc}") from None
    # checked on the type: an unfitted estimator's model properties raise, by design
    needed = ("fit", "reset", "on_command", "on_observation", "sensor_model", "action_model", "get_params")
    if not all(hasattr(type(estimator), name) for name in needed):
        raise TypeError(
            f"the factory of {name!r} returned {type(estimator).__name__}, not an estimator with get_params()"
        )
    return estimator


@dataclass(frozen=True)
class Fresh:
    """A zero-argument factory of unfitted copies of a prototype estimator (``clone``); picklable
    whenever the prototype's parameters are, whatever built the prototype."""

    prototype: object

    def __call__(self):
        return clone(self.prototype)


def jsonable(x):
    """Nested figures to plain JSON types; non-finite numbers become None."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if hasattr(x, "to_dict"):
        return x.to_dict()
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_json(data: dict, path) -> None:
    with open(path, "w") as handle:
        json.dump(jsonable(data), handle, indent=1, allow_nan=False)
        handle.write("\n")
