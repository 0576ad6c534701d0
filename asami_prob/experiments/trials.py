"""Running trials: simulate a log, fit an estimator on its events, evaluate against the truth."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from ..evaluation import Evaluation, SuccessCriteria, evaluate, oracle_fit
from ..models.bases import Basis
from ..sims.base import Domain

__all__ = ["TrialSpec", "TrialResult", "run_trial", "run_batch", "batches", "trial_seeds", "summarise", "Summary",
           "trial_oracle", "median", "quantile"]


def trial_seeds(seed: int, n: int) -> list[np.random.SeedSequence]:
    """n independent seeds for trials, derived from one (``SeedSequence(seed).spawn(n)``)."""
    return np.random.SeedSequence(seed).spawn(n)


@dataclass(frozen=True)
class TrialSpec:
    """One trial: a domain, how to build the estimator, how long, which seed.

    ``make_estimator`` is called with no arguments and must return a fresh
    estimator; use a class or a ``functools.partial`` so the spec pickles
    (for process executors).

    Examples
    --------
    >>> from functools import partial
    >>> from asami_prob.estimators import ClassicASAMI
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Aibo
    >>> spec = TrialSpec(Aibo(), partial(ClassicASAMI, Polynomial(3), Polynomial(4)), 60.0, seed=4)
    >>> result = run_trial(spec)
    >>> result.n_observations > 1000, bool(result.curve_t[-1] > 59.9)
    (True, True)
    """

    domain: Domain
    make_estimator: Callable
    duration: float
    seed: object
    label: str = ""
    criteria: SuccessCriteria = SuccessCriteria()
    #: Optional: figures of the fitted estimator beyond the evaluation, ``measure(estimator) -> dict``
    #: (it must not read the truth; it must pickle for process executors).
    measure: Callable | None = None


@dataclass(frozen=True)
class TrialResult:
    """What one trial produced.

    Attributes
    ----------
    evaluation : Evaluation
        The final models' figures.
    curve_t : ndarray
        Snapshot times, seconds, and last the end of the log (the final models).
    curve_sensor, curve_action : ndarray
        Sensor and action errors of the snapshot models (NaN before a model exists).
    fit_seconds : float
        Wall time spent in the estimator (not the simulator).
    n_observations : int
    oracle_reason : str
        Why the final evaluation has no oracle figures ('' when it has them: see
        :func:`trial_oracle`).
    """

    label: str
    evaluation: Evaluation
    curve_t: np.ndarray = field(repr=False)
    curve_sensor: np.ndarray = field(repr=False)
    curve_action: np.ndarray = field(repr=False)
    fit_seconds: float = math.nan
    n_observations: int = 0
    extra: dict = field(default_factory=dict)
    oracle_reason: str = ""


def trial_oracle(log, estimator):
    """The oracle of a fitted estimator on its log: (Oracle or None, why not).

    The learned models' bases (``estimator.sensor_model.basis``, ``estimator.action_model.basis``,
    their domains set from this log's observations and commands) fitted by least squares to the
    same log with its true state known (:func:`~asami_prob.evaluation.oracle_fit`); with a drift
    option, the drift basis as configured (``get_params()["drift"]``, without a domain, so the
    oracle sets it on the true states: the learned drift basis's domain is in the estimator's
    units). One least-squares fit per model: a few milliseconds on a trial's log, against a
    second or so of fitting (``benchmarks/random_machines_sweep.py --oracle-cost``).

    Returns
    -------
    oracle : Oracle or None
        None when the log has no true state, a model has no basis, or the log gives too few rows.
    reason : str
        Why there is no oracle ('' when there is).
    """
    if not getattr(log, "has_state", False):
        return None, "the log has no true state"
    sensor_basis = getattr(estimator.sensor_model, "basis", None)
    action_basis = getattr(estimator.action_model, "basis", None)
    if not (isinstance(sensor_basis, Basis) and isinstance(action_basis, Basis)):
        return None, "the learned models have no basis to fit an oracle with"
    drift = estimator.get_params().get("drift") if hasattr(estimator, "get_params") else None
    drift = drift if isinstance(drift, Basis) else None
    try:
        return oracle_fit(log, sensor_basis, action_basis, drift), ""
    except (ValueError, np.linalg.LinAlgError) as exc:
        return None, f"no oracle: {exc}"


def run_trial(spec: TrialSpec) -> TrialResult:
    """Simulate, fit and evaluate one trial."""
    return run_batch([spec])[0]


def run_batch(specs) -> list[TrialResult]:
    """Trials that share a domain, an estimator factory and a duration, fitted together.

    The logs are simulated, then fitted by one estimator's ``fit_many`` (one compiled replay
    per log where the estimator has a kernel), then evaluated one by one. The results are those
    of :func:`run_trial` on each spec, to the bit (``fit_many`` is ``fit`` per log); each trial's
    ``fit_seconds`` is its share of the batch's fit time.

    Raises
    ------
    ValueError
        For an empty batch, or specs that differ in domain, factory, duration or criteria.
    """
    specs = list(specs)
    if not specs:
        raise ValueError("a batch needs at least one trial")
    first = specs[0]
    for spec in specs[1:]:
        if (spec.domain, spec.make_estimator, spec.duration, spec.criteria, spec.measure) != (
            first.domain, first.make_estimator, first.duration, first.criteria, first.measure
        ):
            raise ValueError("the trials of a batch must share domain, estimator factory, duration and criteria")
    logs = [spec.domain.simulate(spec.duration, spec.seed) for spec in specs]
    prototype = first.make_estimator()
    start = time.perf_counter()
    fit_many = getattr(prototype, "fit_many", None)
    if fit_many is not None:
        estimators = fit_many(logs)
    else:  # an estimator of the protocol's minimum (fit only): a fresh one per log
        estimators = [prototype.fit(logs[0])] + [first.make_estimator().fit(log) for log in logs[1:]]
    fit_seconds = (time.perf_counter() - start) / len(specs)
    truth = first.domain.ground_truth()
    return [_result(spec, log, estimator, truth, fit_seconds) for spec, log, estimator in zip(specs, logs, estimators)]


def batches(items, size: int) -> list[list]:
    """``items`` cut into consecutive batches of at most ``size`` (at least 1)."""
    if not (isinstance(size, (int, np.integer)) and size >= 1):
        raise ValueError(f"a batch size must be a positive integer, got {size!r}")
    items = list(items)
    return [items[i : i + size] for i in range(0, len(items), size)]


def _result(spec: TrialSpec, log, estimator, truth, fit_seconds: float) -> TrialResult:
    """Evaluate one fitted estimator: the final models (with the oracle of the log) and each snapshot's."""
    oracle, oracle_reason = trial_oracle(log, estimator)
    evaluation = evaluate(estimator.sensor_model, estimator.action_model, truth, spec.criteria, oracle=oracle)
    times, sensor, action = [], [], []
    history = getattr(estimator, "history", None)
    snapshots = [(s.t, s.sensor_model, s.action_model) for s in (history.snapshots if history is not None else [])]
    snapshots.append((log.duration, None, None))  # the final models, evaluated above
    for t, sensor_model, action_model in snapshots:
        times.append(t)
        if t == log.duration:
            e = evaluation
        elif sensor_model is None or action_model is None:
            sensor.append(math.nan)
            action.append(math.nan)
            continue
        else:
            e = evaluate(sensor_model, action_model, truth, spec.criteria)
        # a model that carries no information yet (zero or not finite) has no error to average
        sensor.append(e.sensor_error if math.isfinite(e.sensor_error) else math.nan)
        action.append(e.action_error if math.isfinite(e.action_error) else math.nan)
    return TrialResult(
        label=spec.label,
        evaluation=evaluation,
        curve_t=np.array(times),
        curve_sensor=np.array(sensor),
        curve_action=np.array(action),
        fit_seconds=fit_seconds,
        n_observations=log.n_observations,
        extra=spec.measure(estimator) if spec.measure is not None else {},
        oracle_reason=oracle_reason,
    )


#: How every table prints a missing figure (no successful trial, no model yet, a single trial's spread).
MISSING = "n/a"


def format_number(x, spec: str = ".1f") -> str:
    """``format(x, spec)``, or ``MISSING`` for None or a non-finite number.

    Examples
    --------
    >>> format_number(2.345, ".2f"), format_number(float("nan"))
    ('2.35', 'n/a')
    """
    if x is None or not math.isfinite(x):
        return MISSING
    return format(x, spec)


@dataclass(frozen=True)
class Summary:
    """Mean and sample standard deviation (ddof=1) of a figure over the successful trials.

    Printed ``mean ± std``; ``n/a`` with no trial, ``mean ± n/a`` with one (a spread needs two).
    """

    mean: float
    std: float
    n: int

    def to_dict(self) -> dict:
        return {"mean": _finite_or_none(self.mean), "std": _finite_or_none(self.std), "n": self.n}

    def __format__(self, spec: str) -> str:
        spec = spec or ".1f"
        if self.n == 0 or not math.isfinite(self.mean):
            return MISSING
        std = format_number(self.std, spec) if self.n > 1 else MISSING
        return f"{self.mean:{spec}} ± {std}"


def _finite_or_none(x):
    return float(x) if x is not None and math.isfinite(x) else None


def median(values: Iterable[float]) -> float:
    """The median of the non-NaN values (inf counts: a learned model that is not finite); NaN when none.

    Examples
    --------
    >>> median([1.0, float("nan"), 3.0, float("inf")])
    3.0
    """
    return quantile(values, 0.5)


def quantile(values: Iterable[float], q: float) -> float:
    """The q-quantile of the non-NaN values, inf included (ranked last); NaN when none.

    numpy's default ("linear") quantile, with a position between a finite value and inf read as
    inf (numpy's gives NaN there).

    Examples
    --------
    >>> quantile([1.0, 2.0, 3.0, 4.0, float("inf")], 0.5), quantile([1.0, 2.0, float("inf")], 0.9)
    (3.0, inf)
    >>> quantile([], 0.9)
    nan
    """
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"q must lie in [0, 1], got {q!r}")
    values = np.sort(np.asarray([v for v in values if not math.isnan(v)], dtype=float))
    if values.size == 0:
        return math.nan
    h = (values.size - 1) * q
    lo, hi = int(math.floor(h)), int(math.ceil(h))
    if lo == hi:
        return float(values[lo])
    if math.isinf(values[hi]):
        return math.inf
    return float(values[lo] + (h - lo) * (values[hi] - values[lo]))


def summarise(values: Iterable[float]) -> Summary:
    values = np.asarray(list(values), dtype=float)
    if values.size == 0:
        return Summary(math.nan, math.nan, 0)
    std = float(values.std(ddof=1)) if values.size > 1 else 0.0
    return Summary(float(values.mean()), std, int(values.size))
