"""Is my model any good? Free-run and k-step prediction errors beside simple baselines.

:func:`validate` runs the learned plant on a log (:func:`asami_prob.predict`)
and scores its predicted readings as system identification does, beside the
baselines of :mod:`asami_prob.baselines` (persistence, first order plus dead
time, ARX) fitted on training readings:

* RMSE, in reading units;
* normalised RMSE: RMSE / std of the measured readings scored;
* fit % = 100 (1 - ||y - yhat|| / ||y - mean y||), as MATLAB's ``compare``
  reports it: 100 is perfect, 0 is no better than the readings' mean, and
  it is negative for a prediction worse than that.

Two predictions are scored: the **free run** (simulation: from the log's
first readings, driven by its commands alone; the measure of a model that
will be used to plan or to simulate) and **k ahead** (from the filter's
estimate k time units before; the measure of a model in a filter or a
controller). Each is scored over the same readings for every model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .baselines import BASELINES, fit_baselines
from .diagnostics import default_horizon
from .warnings_rules import warning_lines
from .prediction import _events
from .prediction import Prediction, predict, split_runs
from .log.runs import labels_from_starts, run_starts_of

__all__ = ["Score", "Validation", "validate", "score", "NO_SKILL_MARGIN", "split_log", "predict"]

#: no-skill: a baseline beats the models when its error is below this fraction of theirs in both predictions.
NO_SKILL_MARGIN = 0.8


def score(y, yhat) -> tuple[float, float, float]:
    """(RMSE, normalised RMSE, fit %) of predictions ``yhat`` of readings ``y`` (same shape).

    Non-finite predictions give an infinite RMSE and NRMSE and a fit of -inf.

    Examples
    --------
    >>> score(np.array([0.0, 1.0, 2.0, 3.0]), np.array([0.0, 1.0, 2.0, 4.0]))
    (0.5, 0.4472135954999579, 55.27864045000421)
    """
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    if y.size == 0:
        return math.nan, math.nan, math.nan
    if not np.all(np.isfinite(yhat)):
        return math.inf, math.inf, -math.inf
    with np.errstate(all="ignore"):
        err = float(np.linalg.norm(y - yhat))
    if not math.isfinite(err):
        return math.inf, math.inf, -math.inf
    spread = float(np.linalg.norm(y - y.mean()))
    rmse = err / math.sqrt(y.size)
    if spread == 0:
        return rmse, (0.0 if err == 0 else math.inf), (100.0 if err == 0 else -math.inf)
    return rmse, err / spread, 100.0 * (1.0 - err / spread)


@dataclass(frozen=True)
class Score:
    """One predictor's errors (reading units); NaN where that prediction was not made.

    Attributes
    ----------
    name : str
    free_rmse, free_nrmse, free_fit : float
        Free run: RMSE, normalised RMSE, fit %.
    k_rmse, k_nrmse, k_fit : float
        k ahead: likewise.
    """

    name: str
    free_rmse: float
    free_nrmse: float
    free_fit: float
    k_rmse: float
    k_nrmse: float
    k_fit: float


@dataclass(frozen=True)
class Validation:
    """What :func:`validate` found.

    Attributes
    ----------
    n_readings : int
        Readings of the log.
    n_free, n_k : int
        Readings scored for the free run and for the k-step prediction.
    k : float
        The k-step horizon (time units).
    time_unit : str
    baselines_fitted_on : str
        "the training log (N readings)" or "this log (in sample: they are favoured)".
    scores : tuple of Score
        The models' first, then each baseline's.
    prediction : Prediction
        The models' predictions (for plots).
    baseline_predictions : dict
        Name -> (free run, k ahead), arrays aligned with ``prediction.readings``.
    warnings : tuple of (str, str)
        ``no-skill`` and ``non-finite-prediction`` (code, sentence) pairs.

    Examples
    --------
    >>> from asami_prob.estimators import KalmanASAMI
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Aibo
    >>> log = Aibo().simulate(duration=90.0, seed=6002)
    >>> train, test = split_log(log, 0.3)
    >>> v = validate(KalmanASAMI(Polynomial(3), Polynomial(4)).fit(train), test, train=train)
    >>> [s.name for s in v.scores]
    ['models', 'persistence', 'FOPDT', 'ARX']
    >>> v.scores[0].k_fit > v.scores[1].k_fit      # better than repeating the reading
    True
    """

    n_readings: int
    n_free: int
    n_k: int
    k: float
    time_unit: str
    baselines_fitted_on: str
    scores: tuple
    prediction: Prediction = field(repr=False)
    baseline_predictions: dict = field(repr=False)
    warnings: tuple = ()

    @property
    def codes(self) -> tuple[str, ...]:
        return tuple(code for code, _ in self.warnings)

    def score_of(self, name: str) -> Score:
        for s in self.scores:
            if s.name == name:
                return s
        raise KeyError(name)

    def to_dict(self) -> dict:
        """Plain, JSON-ready (non-finite numbers as None)."""

        def clean(x):
            return float(x) if isinstance(x, float) and math.isfinite(x) else (None if isinstance(x, float) else x)

        return {
            "n_readings": self.n_readings, "n_free": self.n_free, "n_k": self.n_k, "k": self.k,
            "time_unit": self.time_unit, "baselines_fitted_on": self.baselines_fitted_on,
            "scores": [{k: clean(v) for k, v in s.__dict__.items()} for s in self.scores],
            "warnings": [list(w) for w in self.warnings],
        }

    def __str__(self) -> str:
        def g(x, spec=".3g"):
            return "n/a" if x is None or not math.isfinite(x) else format(x, spec)

        u = self.time_unit
        run = getattr(self.prediction, "run", None)
        runs = "" if run is None else f" in {int(run.max()) + 1} runs, each run's free run from its own start"
        lines = [
            f"Validation on {self.n_readings} readings (free run{runs}: {self.n_free} readings; "
            f"{g(self.k)} {u} ahead: {self.n_k}); baselines fitted on {self.baselines_fitted_on}",
            f"  {'':<13}{'free run':^30}{f'{g(self.k)} {u} ahead':^30}",
            f"  {'predictor':<13}{'RMSE':>10}{'NRMSE':>10}{'fit %':>10}{'RMSE':>10}{'NRMSE':>10}{'fit %':>10}",
        ]
        for s in self.scores:
            lines.append(
                f"  {s.name:<13}{g(s.free_rmse):>10}{g(s.free_nrmse):>10}{g(s.free_fit, '.1f'):>10}"
                f"{g(s.k_rmse):>10}{g(s.k_nrmse):>10}{g(s.k_fit, '.1f'):>10}"
            )
        m = self.scores[0]
        beaten = [s.name for s in self.scores[1:] if s.free_rmse < m.free_rmse or s.k_rmse < m.k_rmse]
        lines.append(
            "  (RMSE in reading units; NRMSE = RMSE / std of the readings; fit % = 100 (1 - |y - yhat| / |y - mean y|))"
        )
        if beaten:
            lines.append(f"  beaten in at least one prediction by: {', '.join(beaten)}")
        else:
            lines.append("  the models beat every baseline in both predictions")
        lines.extend(warning_lines(self.warnings))
        return "\n".join(lines)


def split_log(log, holdout: float):
    """The first ``1 - holdout`` of a log's events (in time) and the rest, as two :class:`~asami_prob.Log`.

    The second part starts with the command held at the cut (so that it stands
    on its own), and neither has a state column.

    Raises
    ------
    ValueError
        For a holdout outside (0, 1), or one that leaves either part without
        a command or with fewer than 10 readings.
    """
    from .log import Log

    holdout = float(holdout)
    if not 0.0 < holdout < 1.0:
        raise ValueError(f"holdout must be a fraction between 0 and 1, got {holdout!r}")
    events = _events(log)
    t = np.asarray(events.t, dtype=float)
    command = np.asarray(events.command, dtype=float)
    obs = np.asarray(events.observation, dtype=float)
    cut_time = t[0] + (1.0 - holdout) * (t[-1] - t[0])
    cut = int(np.searchsorted(t, cut_time, side="left"))
    parts = []
    for sl in (slice(0, cut), slice(cut, t.size)):
        c, o = command[sl].copy(), obs[sl].copy()
        if sl.start == cut and c.size:
            known = command[:cut][~np.isnan(command[:cut])]
            if np.isnan(c[0]) and known.size:
                c[0] = known[-1]
        if not np.any(~np.isnan(c)) or np.count_nonzero(~np.isnan(o)) < 10:
            raise ValueError(
                f"holdout {holdout:g} leaves a part of the log with {np.count_nonzero(~np.isnan(o))} readings "
                f"and {np.count_nonzero(~np.isnan(c))} commands: at least 10 readings and a command each"
            )
        segment = getattr(log, "segment", None)  # a log of several runs keeps its runs
        parts.append(Log(t=t[sl], command=c, observation=o, segment=None if segment is None else segment[sl]))
    return parts[0], parts[1]


def validate(models, log, k: float | None = None, *, train=None, time_unit: str | None = "s",
             baselines=BASELINES, runs=None, **predict_options) -> Validation:
    """Score the learned models' free-run and k-step predictions of a log's readings beside baselines.

    Parameters
    ----------
    models : fitted estimator or LearnedModels
        As for :func:`asami_prob.predict`.
    log : Log or Events
        The log to validate on: best one the models were not fitted on.
    k : float, optional
        The k-step horizon in the log's unit of time; default
        :func:`asami_prob.diagnostics.default_horizon` of the log (max(20 median
        reading intervals, 1 % of its duration)).
    train : Log or Events, optional
        The readings the models were fitted on: the baselines are fitted on
        them. Default: on ``log`` itself (in sample, which favours them; the
        report says so).
    time_unit : str or None
        The log's unit of time, for the messages; None: "time units".
    baselines : sequence of str
        From :data:`asami_prob.baselines.BASELINES`.
    runs : array_like, optional
        A run label per event (default: the log's ``segment`` column, if it has one). A log of
        several runs is predicted run by run, the models' and the baselines' (each run's free run
        from its own first readings, scored after its first reading); the baselines are fitted on
        the whole training log.
    **predict_options
        Passed to :func:`asami_prob.predict` (``reading_noise``, ``process_noise``, ``init_readings``).

    Returns
    -------
    Validation
    """
    events = _events(log)
    starts = run_starts_of(log, runs, len(events.t))
    labels = labels_from_starts(starts, len(events.t))
    unit = "time units" if time_unit is None else str(time_unit)
    k = default_horizon(events) if k is None else float(k)
    prediction = predict(models, events, k=k, runs=labels, **predict_options)
    y = prediction.readings
    fitted = fit_baselines(events if train is None else _events(train), names=tuple(baselines))
    if train is None:
        fitted_on = "this log (in sample: they are favoured)"
    else:
        n_train = int(np.count_nonzero(np.isfinite(np.asarray(_events(train).observation, dtype=float))))
        fitted_on = f"the training log ({n_train} readings)"
    baseline_predictions = {}
    for name, model, _ in fitted:
        if model is None:
            continue
        with np.errstate(all="ignore"):
            if labels is None:
                baseline_predictions[name] = model.predict(events, k=k)
            else:  # run by run; a run of fewer than 2 readings is not predicted
                parts = [model.predict(r, k=k) if np.count_nonzero(np.isfinite(r.observation)) >= 2 else
                         (np.full(np.count_nonzero(np.isfinite(r.observation)), np.nan),) * 2
                         for r in split_runs(events, starts)]
                baseline_predictions[name] = tuple(np.concatenate([part[j] for part in parts]) for j in range(2))
    start_index = int(np.searchsorted(prediction.t, prediction.start, side="left"))
    free_mask = np.zeros(y.size, dtype=bool)
    free_mask[start_index:] = True
    if prediction.run is not None:  # several runs: each run's free run, from its own start
        free_mask = ~np.isnan(prediction.state)
    k_mask = ~np.isnan(prediction.k_state)
    for free, ahead in baseline_predictions.values():
        free_mask &= ~np.isnan(free)
        k_mask &= ~np.isnan(ahead)
    # the free run's first readings gave its initial state: score after them
    free_mask[: start_index + 1] = False
    if prediction.run is not None:
        for j in np.unique(prediction.run):
            own = np.flatnonzero((prediction.run == j) & ~np.isnan(prediction.state))
            free_mask[own[:1]] = False

    def row(name, free, ahead):
        return Score(name, *score(y[free_mask], free[free_mask]), *score(y[k_mask], ahead[k_mask]))

    scores = [row("models", prediction.reading, prediction.k_reading)]
    scores += [row(name, *pred) for name, pred in baseline_predictions.items()]
    warnings = _warnings(scores, prediction, unit, k)
    return Validation(
        n_readings=int(y.size), n_free=int(free_mask.sum()), n_k=int(k_mask.sum()), k=k, time_unit=unit,
        baselines_fitted_on=fitted_on, scores=tuple(scores), prediction=prediction,
        baseline_predictions=baseline_predictions, warnings=tuple(warnings),
    )


def _warnings(scores, prediction, unit, k):
    out = []
    m = scores[0]
    if not prediction.finite:
        out.append((
            "non-finite-prediction",
            f"{prediction.n_nonfinite} predicted readings are not finite numbers: the learned plant runs away "
            "(a drift model that grows the state, or an action model extrapolated far outside its commands); "
            "refit without --drift, or with a lower-degree action basis (--action poly:2), or on a log that "
            "covers the commands used here",
        ))
    persistence = next((s for s in scores[1:] if s.name == "persistence"), None)
    reasons = []
    if persistence is not None:
        if not m.k_rmse < persistence.k_rmse:
            reasons.append(f"{g3(k)} {unit} ahead its RMSE {g3(m.k_rmse)} is not below persistence's {g3(persistence.k_rmse)}")
        if not m.free_rmse < persistence.free_rmse:
            reasons.append(f"run free its RMSE {g3(m.free_rmse)} is not below holding the first reading ({g3(persistence.free_rmse)})")
    for s in scores[1:]:
        if s.name == "persistence":
            continue
        if s.free_rmse < NO_SKILL_MARGIN * m.free_rmse and s.k_rmse < NO_SKILL_MARGIN * m.k_rmse:
            reasons.append(f"the {s.name} baseline's errors are below {NO_SKILL_MARGIN:g} of the models' in both predictions")
    if reasons:
        out.append((
            "no-skill",
            "the models do not predict better than a simple model: " + "; ".join(reasons) + ". Next: read the "
            "diagnosis's other warnings; try the drift option (--drift poly:1), another sensor or action basis "
            "(--sensor poly:2, --action auto), or a longer log with several command levels",
        ))
    return out


def g3(x) -> str:
    return "n/a" if x is None or not math.isfinite(x) else format(x, ".3g")
