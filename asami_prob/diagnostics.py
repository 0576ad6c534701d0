"""Diagnostics of a fit that a user can judge without ground truth.

:func:`diagnose` takes a fitted estimator and the log it was fitted on and
returns a :class:`Diagnosis`: how well the learned models predict the
readings a few seconds ahead (against simply repeating the current reading),
whether the filter's innovations match its own noise model, how far the two
state estimates disagree, which ranges the models were learned on, and
warnings with a fixed code each. Nothing in it reads the true state: only the
log's :class:`~asami_prob.Events` (times, commands, readings) and what the
estimator recorded (its models and its :class:`~asami_prob.estimators.History`).

The warnings (codes, thresholds, one rule function each, and how the thresholds were chosen)
are in :mod:`asami_prob.warnings_rules`; every name there is importable from here too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .log import Events
from .log import held_commands
from .log.runs import labels_from_starts, reading_runs
from .screening import quantisation
from .prediction import GRID, _events, invert_sensor_on_grid, predict  # noqa: F401 (invert_sensor_on_grid: public here too)
from .timing import reading_step_change, timing_fit  # noqa: F401 (re-exported)
from .warnings_rules import (  # noqa: F401 (re-exported: the warnings live there)
    WARNING_CODES,
    warning_lines,
    COMMAND_SPREAD,
    DOMAIN_TOLERANCE,
    NIS_FACTOR,
    REVERSAL_TOLERANCE,
    REVERSAL_END_READINGS,
    RATE_SLOPE_T,
    RATE_WINDOWS,
    RATE_MIN_READINGS,
    RATE_HAC_LAGS,
    RUNAWAY,
    LEVEL_MIN_READINGS,
    SKILL_LIMIT,
    MIN_READING_UPDATES,
    MIN_SKILL_PREDICTIONS,
    Thresholds,
    command_levels,
    _single_command_level,
    _outside_learned_range,
    _noise_mismatch,
    _not_monotone,
    _state_dependent_rate,
    _no_skill,
    _non_finite_prediction,
    _replay,
    _clock_drift,
    _sensor_change,
    _sensor_disagreement,
    SENSOR_DISAGREEMENT,
    replayed_stretch,
    STEP_SIGMA,
    CLOCK_RATE,
    CLOCK_GAIN,
    REPLAY_MIN_READINGS,
    REPLAY_MIN_DISTINCT,
    STEP_READINGS,
    _commanded_rate,
    _commands_clock,
    _cumulative,
    _drift_of,
    _first_order_lag,
    _hac_t,
    _outside,
    history_states,
    rate_slope_test,
)

__all__ = [
    "Diagnosis",
    "SensorsDiagnosis",
    "diagnose",
    "diagnose_sensors",
    "default_horizon",
    "rate_slope_test",
    "segment_velocities",
    "history_states",
    "fitted_events",
    "invert_sensor_on_grid",
    "WARNING_CODES",
    "Thresholds",
    "command_levels",
]


# ---- the report --------------------------------------------------------------------------------


def _clean(value):
    """A JSON-ready value: floats (NaN -> None), tuples -> lists."""
    if value is None:
        return None
    if isinstance(value, (tuple, list)):
        return [_clean(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


@dataclass(frozen=True)
class Diagnosis:
    """What :func:`diagnose` found: figures that need no ground truth, and warnings.

    Units: readings in the log's reading units; states and rates in the
    units the estimator's models are in (its own: for the Kalman estimator
    the span D between its reference readings, for the classic one whatever
    its A0 set; or those of an estimator built with ``units``, the history
    being mapped by its ``to_units``). Times are seconds since the log's
    first event. A figure that does not apply to
    the estimator is None.

    Attributes
    ----------
    estimator : str
        The estimator's class name.
    n_readings : int
        Readings in the log (= rows of the estimator's history).
    horizon : float
        Seconds ahead of each prediction (see :func:`default_horizon`).
    evaluated_from : float
        Time from which predictions, NIS and disagreement are evaluated: the
        middle of the log (the second half, after the models had time to learn).
    n_predictions : int
        Readings of the second half with a reading ``horizon`` seconds later.
    prediction_rmse : float
        RMSE (reading units) of the reading predicted ``horizon`` seconds
        ahead: from the estimated state at a reading, the learned action
        model (and drift model) integrated over the logged commands, then the
        learned sensor model inverted.
    persistence_rmse : float
        RMSE of the persistence forecast: the reading at t repeated at t + horizon.
    skill_ratio : float
        ``prediction_rmse / persistence_rmse``: below 1 the models predict
        better than doing nothing; 0 is perfect.
    nis_mean : float or None
        Mean normalised innovation squared over the second half (Kalman).
    nis_band : (float, float) or None
        Its 95 % band for a consistent filter, 1 ± 1.96 sqrt(2 / n).
    disagreement_rms : float or None
        RMS over the second half of W_a - W_s where W_s is defined
        (``history.state_from_action - history.state_from_sensor``; classic:
        the action-based estimate before the pull against the sensor model's
        reading; Kalman: the predicted state against S(reading)), state units.
    disagreement_relative : float or None
        ``disagreement_rms`` over the width of ``state_range``.
    command_range, reading_range : (float, float)
        The commands and readings of the log: the ranges the models were learned on.
    state_range : (float, float)
        The learned sensor model's values over ``reading_range`` (min, max).
    velocity_range : (float, float)
        The learned action model's values over ``command_range`` (min, max).
    distinct_commands : int
        Distinct command values in the log.
    sensor_reversal : float
        How far the learned sensor model turns back over the readings: the
        smaller of its total rise and its total fall over a grid from the
        11th smallest reading to the 11th largest (:data:`REVERSAL_END_READINGS`
        left out at each end), as a fraction of the width of ``state_range``
        (0 for a monotone model).
    rate_slope : float or None
        Slope (1/s) of the residual rate on the state (:func:`rate_slope_test`;
        None where it cannot be run: too few readings, or one command level);
        negative: the state relaxes (cooling, drag), -1/slope a time constant.
        Invariant under the gauge (any affine change of the state's units).
    rate_slope_t : float or None
        Its t-statistic (Newey-West standard error).
    warnings : tuple of (str, str)
        (code, sentence) pairs; the codes are those of :data:`WARNING_CODES`.
    time_unit : str
        The log's unit of time, in which times and rates are given ("s" by the
        log format's definition; "time units" where unknown).
    command_levels : int or None
        Command levels held for a positive time with readings under them (:func:`command_levels`).
    filter_skill_ratio : float or None
        Computed only when ``skill_ratio`` is not below the no-skill limit: the same
        ratio with the models run in a fresh filter (:func:`asami_prob.predict`, k =
        ``horizon``) instead of the estimator's own state estimate. Below 1, the
        models predict and the estimator's state estimate is what fails (no ``no-skill``).
    median_skill_ratio : float or None
        The median |prediction error| over the median |persistence error|, on the same
        predictions: the typical prediction, which a few bad episodes (a restart between
        runs, a replayed stretch) do not decide. ``no-skill`` needs it at or above the limit too.
        Where persistence's median error is 0 (readings quantised more coarsely than the state
        moves in a horizon), the ratio of the fractions of predictions off the reading's level
        instead (:func:`typical_skill`).
    reading_step : float or None
        The largest lasting jump of S(o) - int A(C) in robust sigmas (:func:`reading_step_change`, the
        figure ``sensor-change`` reads); None with too few readings.
    reading_step_at : float or None
        Its time, in the log's own times (as the warning's message gives it).
    clock_rate, clock_gain : float or None
        The readings' clock rate against the commands' that :func:`timing_fit` found, and the misfit
        there over that on one clock (the figures ``clock-drift`` reads); None where it was not run.

    Examples
    --------
    >>> d = Diagnosis(estimator="X", n_readings=10, horizon=1.0, evaluated_from=0.5, n_predictions=3,
    ...               prediction_rmse=1.0, persistence_rmse=2.0, skill_ratio=0.5, nis_mean=None,
    ...               nis_band=None, disagreement_rms=None, disagreement_relative=None,
    ...               command_range=(-1.0, 1.0), reading_range=(0.0, 9.0), state_range=(0.0, 1.0),
    ...               velocity_range=(-1.0, 1.0), distinct_commands=2, sensor_reversal=0.0,
    ...               rate_slope=None, rate_slope_t=None, warnings=(("not-monotone", "..."),))
    >>> d.codes, d.to_dict()["skill_ratio"]
    (('not-monotone',), 0.5)
    """

    estimator: str
    n_readings: int
    horizon: float
    evaluated_from: float
    n_predictions: int
    prediction_rmse: float
    persistence_rmse: float
    skill_ratio: float
    nis_mean: float | None
    nis_band: tuple[float, float] | None
    disagreement_rms: float | None
    disagreement_relative: float | None
    command_range: tuple[float, float]
    reading_range: tuple[float, float]
    state_range: tuple[float, float]
    velocity_range: tuple[float, float]
    distinct_commands: int
    sensor_reversal: float
    rate_slope: float | None
    rate_slope_t: float | None
    warnings: tuple[tuple[str, str], ...] = field(default=())
    time_unit: str = "s"
    command_levels: int | None = None
    filter_skill_ratio: float | None = None
    median_skill_ratio: float | None = None
    reading_step: float | None = None
    reading_step_at: float | None = None
    clock_rate: float | None = None
    clock_gain: float | None = None

    @property
    def codes(self) -> tuple[str, ...]:
        """The warning codes, in order."""
        return tuple(code for code, _ in self.warnings)

    def to_dict(self) -> dict:
        """Every field as plain Python, JSON-ready.

        Pairs become lists (``warnings``: a list of [code, sentence]); a
        missing or non-finite figure becomes None.
        """
        out = {name: _clean(getattr(self, name)) for name in self.__dataclass_fields__}
        out["warnings"] = [[code, message] for code, message in self.warnings]
        return out

    def __str__(self) -> str:
        def g(x, spec=".3g"):
            return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)

        u = self.time_unit
        lines = [
            f"Diagnosis of {self.estimator} on {self.n_readings} readings (no ground truth used)",
            f"  {self.horizon:.3g} {u} ahead, from t = {self.evaluated_from:.4g} {u} ({self.n_predictions} predictions): "
            f"RMSE {g(self.prediction_rmse)} vs persistence {g(self.persistence_rmse)} (reading units), "
            f"skill ratio {g(self.skill_ratio)}"
            + (
                f" (only {self.n_predictions} predictions: too few to judge the skill)"
                if self.n_predictions < MIN_SKILL_PREDICTIONS
                else " (better than persistence)"
                if self.skill_ratio < 1
                else " (NOT better than persistence: the models do not predict)"
                if math.isfinite(self.skill_ratio)
                and (self.filter_skill_ratio is None or not self.filter_skill_ratio < 1)
                else f" (NOT better than persistence from this estimator's state; the models in a fresh filter: "
                f"ratio {self.filter_skill_ratio:.3g})"
                if math.isfinite(self.skill_ratio)
                else " (the prediction is not a finite number)"
            ),
        ]
        if self.nis_mean is not None:
            lo, hi = self.nis_band
            inside = lo <= self.nis_mean <= hi
            lines.append(
                f"  NIS mean {g(self.nis_mean)}  (consistent filter: {lo:.3f}-{hi:.3f}"
                + (")" if inside or "noise-mismatch" in self.codes else
                   "; outside it but within the noise-mismatch factor: tolerated)")
            )
        if self.disagreement_rms is not None:
            lines.append(
                f"  W_a vs W_s: RMS {g(self.disagreement_rms)} state units, "
                f"{g(100 * self.disagreement_relative, '.2g')} % of the learned state range"
            )
        lines.append(
            f"  learned on commands {g(self.command_range[0])}..{g(self.command_range[1])} "
            f"({self.distinct_commands} distinct"
            + (f", {self.command_levels} held levels" if self.command_levels is not None else "")
            + f"), readings {g(self.reading_range[0])}..{g(self.reading_range[1])}; "
            f"states {g(self.state_range[0])}..{g(self.state_range[1])}, "
            f"rates {g(self.velocity_range[0])}..{g(self.velocity_range[1])} per {u}"
        )
        if self.rate_slope is not None:
            lines.append(f"  residual rate vs state: slope {g(self.rate_slope)} 1/{u}, t = {g(self.rate_slope_t, '.2f')}")
        lines.extend(warning_lines(self.warnings))
        return "\n".join(lines)


# ---- pieces ------------------------------------------------------------------------------------


def fitted_events(estimator, log) -> Events:
    """The events ``estimator.fit(log)`` replayed: the log's, less the values its screening skipped.

    The screening (:mod:`asami_prob.screening`) skips bad values before a fit
    and records them in ``fit_report_``; the history then has one row per
    reading *kept*. Everything that lines the history up with a log's readings
    reads the log through this function.

    Parameters
    ----------
    estimator : fitted estimator
        With ``fit_report_`` (None, or absent, for a fit without screening).
    log : Log or Events
        The log it was fitted on.

    Returns
    -------
    Events
        The log's events (on the commands' clock when the fit corrected the
        readings' clock, ``clock_rate_``: :mod:`asami_prob.estimators.robust_timing`),
        with each value the fit's screening skipped made absent (NaN); the log's events unchanged when nothing was skipped, when
        the fit had no screening, or when ``log`` is not the log the report was
        made on (the caller's own checks then say so).
    """
    events = _events(log)
    rho = getattr(estimator, "clock_rate_", None)
    if rho:  # the robust fit corrected the readings' clock: it replayed them on the commands' clock
        from .estimators.robust_timing import on_commands_clock  # (imported when needed, as prediction does)

        events = on_commands_clock(events, rho)
    report = getattr(estimator, "fit_report_", None)
    if report is None or not np.array_equal(np.asarray(events.t, dtype=float), report.t):
        return events
    return report.apply(events)


def default_horizon(events) -> float:
    """The default prediction horizon of a log: max(20 median reading intervals, 1 % of its duration).

    Twenty readings is long enough for the state to move well beyond the
    reading noise in every simulated domain, 1 % of the duration keeps a
    log with fast readings from predicting only a few milliseconds ahead.
    Aibo (20 Hz, 150 s) and Throttle (20 Hz, 150 s): 1.5 s; Temperature
    (1 Hz, 1800 s): 20 s.

    Parameters
    ----------
    events : Log or Events

    Returns
    -------
    float
        Seconds.

    Examples
    --------
    >>> from asami_prob import Events
    >>> t = np.arange(0.0, 100.0, 0.5)
    >>> default_horizon(Events(t, np.full(t.size, 1.0), np.ones(t.size)))   # 20 x 0.5 s > 1 s
    10.0
    """
    events = _events(events)
    t = np.asarray(events.t, dtype=float)
    t_obs = t[~np.isnan(events.observation)]
    interval = float(np.median(np.diff(t_obs))) if t_obs.size > 1 else 0.0
    return max(20.0 * interval, 0.01 * float(t[-1] - t[0]))


def segment_velocities(estimator, log, min_readings: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """The state velocity under each held command, as the sensor model sees it: the data behind A.

    For each stretch of time a command is held with at least ``min_readings``
    readings, the least-squares slope in time of S(reading) (the learned
    sensor model's states; not the filtered states, which the action model
    itself drives). With a drift model the slope also holds D(W), and a
    lagging actuator pulls a stretch's slope towards the previous command's.

    Parameters
    ----------
    estimator : fitted estimator
    log : Log or Events
    min_readings : int

    Returns
    -------
    commands : ndarray, shape (k,)
    velocities : ndarray, shape (k,)
        State units per second.
    """
    events = fitted_events(estimator, log)
    t = np.asarray(events.t, dtype=float)
    command = np.asarray(events.command, dtype=float)
    obs_mask = ~np.isnan(events.observation)
    t_obs = t[obs_mask]
    states = np.asarray(estimator.sensor_model(np.asarray(events.observation)[obs_mask]), dtype=float)
    change = np.flatnonzero(~np.isnan(command))
    bounds = np.append(t[change], np.inf)
    commands, velocities = [], []
    for k, c in enumerate(command[change]):
        inside = (t_obs > bounds[k]) & (t_obs <= bounds[k + 1]) if k + 1 < change.size else (t_obs > bounds[k])
        if np.count_nonzero(inside) < min_readings:
            continue
        x = t_obs[inside] - t_obs[inside].mean()
        sxx = float(x @ x)
        if sxx > 0:
            commands.append(c)
            velocities.append(float(x @ states[inside]) / sxx)
    return np.array(commands), np.array(velocities)


# ---- diagnose ----------------------------------------------------------------------------------


def _span(values: np.ndarray) -> tuple[float, float]:
    values = values[~np.isnan(values)]
    return float(values.min()), float(values.max())


def _sensor_reversal(sensor, observation, state_width: float) -> float:
    """How far the sensor model turns back where the readings are: the smaller of its total rise and its total
    fall over a grid of :data:`GRID` readings from the (n + 1)-th smallest reading to the (n + 1)-th largest,
    n = :data:`REVERSAL_END_READINGS`, over ``state_width`` (the learned state range). The n readings at each
    end are left out: a handful of readings (outliers, the last step of a coarse sensor) does not decide the
    model's shape there, and a fit whose basis bends back beyond them is not judged on it."""
    readings = np.sort(observation[~np.isnan(observation)])
    n = REVERSAL_END_READINGS
    low, high = (readings[n], readings[-1 - n]) if readings.size > 2 * n + 1 else (readings[0], readings[-1])
    if not (high > low and state_width > 0):
        return 0.0
    ds = np.diff(np.asarray(sensor(np.linspace(low, high, GRID)), dtype=float))
    rise, fall = float(np.sum(ds[ds > 0])), float(np.sum(-ds[ds < 0]))
    return min(rise, fall) / state_width


def typical_skill(o_now, o_true, o_pred, readings) -> float:
    """The typical prediction's skill: median |o_pred - o_true| over median |o_now - o_true| (persistence's).

    Where persistence's median error is 0 (more than half the readings equal the one a horizon
    earlier: readings quantised more coarsely than the state moves, e.g. an Aibo's readings 4
    times coarser) the ratio of medians is 0 or undefined, whatever the models. The medians are
    then a tie at zero, the models' predictions rounded to the reading's levels as persistence's
    are; what breaks it is how often each misses the level: the fraction of the models'
    predictions more than half a quantisation step (:func:`asami_prob.screening.quantisation`) from
    the reading, over that of persistence's. inf where neither applies (no step, or persistence
    never misses).

    Examples
    --------
    >>> o_true = np.array([0.0, 0.0, 0.0, 4.0, 4.0])
    >>> o_now = np.array([0.0, 0.0, 0.0, 0.0, 4.0])                        # misses 1 of 5
    >>> typical_skill(o_now, o_true, np.array([0.3, 0.1, -0.2, 3.5, 4.4]), o_true)  # misses none
    0.0
    >>> typical_skill(o_now, o_true, np.array([2.5, 0.1, -0.2, 1.0, 4.4]), o_true)  # misses 2 of 5
    2.0
    """
    with np.errstate(all="ignore"):
        typical = float(np.median(np.abs(o_pred - o_true)))
        persistence = float(np.median(np.abs(o_now - o_true)))
        if persistence > 0:
            return typical / persistence
        readings = np.asarray(readings, dtype=float)
        step = quantisation(readings[np.isfinite(readings)])[0]
        if not step > 0:
            return math.inf
        missed = float(np.mean(np.abs(o_now - o_true) > 0.5 * step))
        return float(np.mean(~(np.abs(o_pred - o_true) <= 0.5 * step))) / missed if missed > 0 else math.inf


def _predict_readings(estimator, events, horizon: float, start: float, rho: float = 0.0):
    """Origins i, targets j and the readings predicted at j from the state at i (see :class:`Diagnosis`);
    ``rho``: the commands integrated up to the readings' times corrected for a readings' clock running ``rho``
    fast (t0 + (t - t0) / (1 + rho)), as :func:`timing_fit` finds it."""
    t = np.asarray(events.t, dtype=float)
    obs_mask = ~np.isnan(events.observation)
    t_obs = t[obs_mask]
    obs = np.asarray(events.observation, dtype=float)[obs_mask]
    w = history_states(estimator)
    j = np.searchsorted(t_obs, t_obs + horizon, side="left")
    i = np.flatnonzero((t_obs >= start) & (j < t_obs.size))
    j = j[i]
    starts = getattr(estimator, "runs_", None)
    if starts is not None and len(starts) > 1:  # several runs: no prediction from one run into the next
        run = reading_runs(starts, events.observation)
        i, j = i[run[i] == run[j]], j[run[i] == run[j]]
    cumulative = _cumulative(t, _commanded_rate(estimator.action_model, held_commands(events.command)))  # int A(C) ds

    def integral(a, b):
        return np.interp(b, t, cumulative) - np.interp(a, t, cumulative)

    drift = _drift_of(estimator)
    ti, tj = (t_obs[i], t_obs[j]) if rho == 0 else (_commands_clock(t_obs[i], t[0], rho), _commands_clock(t_obs[j], t[0], rho))
    if drift is None:
        w_pred = w[i] + integral(ti, tj)  # exact: the command is held between events
    else:  # dW/dt = A(C) + D(W): Heun's rule on 20 substeps, A's part exact on each
        w_pred = w[i].copy()
        steps = 20
        for k in range(steps):
            a = ti + (tj - ti) * (k / steps)
            b = ti + (tj - ti) * ((k + 1) / steps)
            da, h = integral(a, b), b - a
            k1 = np.asarray(drift(w_pred), dtype=float)
            k2 = np.asarray(drift(w_pred + da + h * k1), dtype=float)
            w_pred = w_pred + da + 0.5 * h * (k1 + k2)
    low, high = float(obs.min()), float(obs.max())
    if high > low:
        o_pred = invert_sensor_on_grid(estimator.sensor_model, low, high, w_pred, obs[i])
    else:
        o_pred = np.full(i.size, low)
    return obs[i], obs[j], o_pred, w_pred


def _ran_away(o_pred, w_pred, reading_range) -> np.ndarray:
    """Predictions whose state or reading is not finite, or whose reading lies more than
    :data:`RUNAWAY` reading ranges away (an overflow in all but name)."""
    low, high = reading_range
    width = max(high - low, 1e-300)
    return ~np.isfinite(w_pred) | ~np.isfinite(o_pred) | (np.abs(o_pred - 0.5 * (low + high)) > RUNAWAY * width)


def diagnose(estimator, log, horizon: float | None = None, commands=None, readings=None, *,
             time_unit: str | None = "s", thresholds: Thresholds | None = None) -> Diagnosis:
    if _several(estimator):
        return diagnose_sensors(estimator, log, time_unit=time_unit, thresholds=thresholds)
    with np.errstate(all="ignore"):  # models that overflow give non-finite figures, and a warning says so
        return _diagnose(estimator, log, horizon, commands, readings, time_unit, thresholds)


def _diagnose(estimator, log, horizon, commands, readings, time_unit, thresholds) -> Diagnosis:
    """Judge a fit without ground truth: prediction skill, filter consistency, ranges, warnings.

    Call it after ``estimator.fit(log)`` with the same log. It reads only the
    log's events (times, commands, readings; never ``log.state``) and what
    the estimator holds: its final models and its history.

    Time-ahead prediction: from the estimated state at each reading of the
    second half (``history.state``: the Kalman posterior; classic: W_a
    after the pull), the learned action model (plus the drift model, for an
    estimator built with ``drift``) is integrated over the logged commands
    to the first reading at least ``horizon`` seconds later, and the learned
    sensor model is inverted on a grid over the learned reading range to give
    the predicted reading. Its RMSE is compared with that of repeating the
    reading at t (persistence). The models used are the final ones, fitted
    on the whole log: the comparison is in-sample in the models but
    out-of-sample in time-ahead prediction (the reading predicted is not used
    by the prediction).

    Parameters
    ----------
    estimator : fitted estimator
        A :class:`~asami_prob.estimators.ClassicASAMI`,
        :class:`~asami_prob.estimators.KalmanASAMI` or any estimator with
        ``sensor_model``, ``action_model``, ``history`` (one row per reading),
        ``get_params()`` and, with a ``drift`` parameter, ``drift_model``.
    log : Log or Events
        The log the estimator was fitted on. The values its screening skipped
        (``fit_report_``) are left out here too (:func:`fitted_events`).
    horizon : float, optional
        Seconds ahead; default :func:`default_horizon` (max(20 median
        reading intervals, 1 % of the duration)).
    commands : array_like, optional
        Commands you intend to use the action model at: warned about if
        outside the commands it was learned on.
    readings : array_like, optional
        Readings you intend to use the sensor model at: likewise.
    time_unit : str or None
        The log's unit of time, for the figures and messages (default "s", as the
        log format defines it); None: "time units".
    thresholds : Thresholds, optional
        The warnings' thresholds (default ``Thresholds()``).

    Returns
    -------
    Diagnosis
        For an estimator of several sensors (``sensor_models`` with more than one), the
        :class:`SensorsDiagnosis` of :func:`diagnose_sensors` instead (its basic fields and the
        ``sensor-disagreement`` warning; the one-sensor figures are not computed for it).

    Raises
    ------
    ValueError
        If the history does not have one row per reading of the log (the
        estimator was fitted on another log), or for a horizon that is not
        positive, or one that leaves no prediction in the second half.

    Examples
    --------
    >>> from asami_prob.estimators import KalmanASAMI
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Aibo
    >>> log = Aibo().simulate(duration=60.0, seed=4)
    >>> kalman = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    >>> d = diagnose(kalman, log.events(), commands=[-300.0, 400.0])
    >>> d.skill_ratio < 1, round(d.horizon, 2)   # better than repeating the reading; 20 readings > 1 % of 60 s
    (True, 1.0)
    >>> d.codes
    ('outside-learned-range',)
    >>> print(d)  # doctest: +ELLIPSIS
    Diagnosis of KalmanASAMI on ... readings (no ground truth used)
    ...
    """
    events = fitted_events(estimator, log)
    t = np.asarray(events.t, dtype=float)
    observation = np.asarray(events.observation, dtype=float)
    command = np.asarray(events.command, dtype=float)
    history = estimator.history
    n_readings = int(np.count_nonzero(~np.isnan(observation)))
    if len(history) != n_readings:
        raise ValueError(
            f"the estimator's history has {len(history)} rows but the log has {n_readings} readings: "
            "diagnose an estimator on the log it was fitted on"
        )
    unit = "time units" if time_unit is None else str(time_unit)
    horizon = default_horizon(events) if horizon is None else float(horizon)
    if not (math.isfinite(horizon) and horizon > 0):
        raise ValueError(f"horizon must be a positive number of seconds, got {horizon!r}")
    t0 = float(t[0])
    start = t0 + 0.5 * float(t[-1] - t0)
    sensor, action = estimator.sensor_model, estimator.action_model

    # ranges
    command_range, reading_range = _span(command), _span(observation)
    o_grid = np.linspace(*reading_range, GRID)
    s_grid = np.asarray(sensor(o_grid), dtype=float)
    state_range = (float(s_grid.min()), float(s_grid.max()))
    state_width = state_range[1] - state_range[0]
    v_grid = np.asarray(action(np.linspace(*command_range, GRID)), dtype=float)
    velocity_range = (float(v_grid.min()), float(v_grid.max()))
    distinct = int(np.unique(command[~np.isnan(command)]).size)
    reversal = _sensor_reversal(sensor, observation, state_width)

    # prediction
    with np.errstate(all="ignore"):  # a plant that runs away gives non-finite predictions: a warning below
        o_now, o_true, o_pred, w_pred = _predict_readings(estimator, events, horizon, start)
    if o_now.size == 0:
        raise ValueError(f"no reading of the second half has a reading {horizon} s later: shorten the horizon")
    with np.errstate(all="ignore"):
        prediction_rmse = float(np.sqrt(np.mean((o_pred - o_true) ** 2)))
    persistence_rmse = float(np.sqrt(np.mean((o_now - o_true) ** 2)))
    skill = prediction_rmse / persistence_rmse if persistence_rmse > 0 else math.inf
    median_skill = typical_skill(o_now, o_true, o_pred, observation)
    if not math.isfinite(prediction_rmse):
        skill = math.nan
    th = thresholds if thresholds is not None else Thresholds()
    filter_skill = None
    if math.isfinite(prediction_rmse) and not skill < th.skill_limit:
        filter_skill = _filter_skill(estimator, events, horizon, start)

    # second half of the history
    h_t = history.t + t0
    second = h_t >= start
    nis_mean = nis_band = None
    reading_phase = None  # whether the NIS is that of the reading measurement (None: no such column)
    if "innovation" in history.columns and "innovation_variance" in history.columns:
        nis = history.normalised_innovation_squared()[second]
        if "reading_update" in history.columns:
            # the reading measurement's NIS where it was in use: the pseudo-measurement's is below 1 by design
            used = np.asarray(history.reading_update, dtype=bool)[second]
            reading_phase = bool(np.count_nonzero(used) >= MIN_READING_UPDATES)
            if reading_phase:
                nis = nis[used]
        nis = nis[np.isfinite(nis)]
        if nis.size:
            nis_mean = float(nis.mean())
            half_width = 1.96 * math.sqrt(2.0 / nis.size)
            nis_band = (1.0 - half_width, 1.0 + half_width)
    disagreement_rms = disagreement_relative = None
    w_a, w_s = history_states(estimator, "state_from_action"), history_states(estimator, "state_from_sensor")
    both = second & np.isfinite(w_a) & np.isfinite(w_s)
    if both.any():
        disagreement_rms = float(np.sqrt(np.mean((w_a[both] - w_s[both]) ** 2)))
        disagreement_relative = disagreement_rms / state_width if state_width > 0 else math.inf

    # warnings: one function each, in the order of WARNING_CODES
    levels = command_levels(events, th)
    c_values = command[~np.isnan(command)]
    scale = float(np.max(np.abs(c_values)))
    domain = getattr(getattr(action, "basis", None), "domain", None)
    if domain is not None:
        scale = max(scale, float(domain[1] - domain[0]))
    spread = command_range[1] - command_range[0]
    single_level = levels < 2 or spread <= th.command_spread * scale
    slope = None if single_level else rate_slope_test(estimator, events)
    rate_slope, rate_slope_t = (None, None) if slope is None else slope
    # on the log as logged: the fit's screening skips the repeat it finds ("replayed reading"), the user is told
    replay = replayed_stretch(_events(log), th.replay_min_readings, th.replay_min_distinct)
    report = getattr(estimator, "fit_report_", None)
    replay_skipped = 0 if report is None else report.counts().get("replayed reading", 0)
    timing = None if single_level else timing_fit(estimator, events)
    step = reading_step_change(estimator, events, th.step_readings, *(
        (0.0, 0.0) if timing is None else (timing["tau"], timing["rho"])))
    clock_skill = None  # the skill ratio with the readings' clock corrected: does the clock explain no skill?
    if timing is not None and timing["rho"] != 0 and math.isfinite(prediction_rmse) and not skill < th.skill_limit:
        with np.errstate(all="ignore"):
            _, o_true_c, o_pred_c, _ = _predict_readings(estimator, events, horizon, start, timing["rho"])
            rmse_c = float(np.sqrt(np.mean((o_pred_c - o_true_c) ** 2)))
        clock_skill = rmse_c / persistence_rmse if persistence_rmse > 0 and math.isfinite(rmse_c) else None
    figures = dict(
        unit=unit, levels=levels, reading_phase=reading_phase, distinct=distinct, spread=spread, single_level=single_level,
        command_range=command_range, reading_range=reading_range, nis_mean=nis_mean, nis_band=nis_band,
        reversal=reversal, rate_slope=rate_slope, rate_slope_t=rate_slope_t, drift=_drift_of(estimator),
        skill=skill, prediction_rmse=prediction_rmse, persistence_rmse=persistence_rmse, horizon=horizon,
        filter_skill=filter_skill, median_skill=median_skill, n_nonfinite=int(np.count_nonzero(_ran_away(o_pred, w_pred, reading_range))), n_predictions=int(o_pred.size),
        replay=replay, replay_skipped=replay_skipped, clock_corrected=getattr(estimator, "clock_rate_", None),
        timing=timing, step=step, clock_skill=clock_skill,
    )
    warnings: list[tuple[str, str]] = []
    warnings += _single_command_level(figures, th)
    warnings += _outside_learned_range(figures, th, sensor, action, commands, readings)
    warnings += _noise_mismatch(figures, th)
    warnings += _not_monotone(figures, th)
    warnings += _state_dependent_rate(figures, th)
    warnings += _no_skill(figures, th)
    warnings += _non_finite_prediction(figures, th)
    warnings += _replay(figures, th)
    warnings += _clock_drift(figures, th)
    warnings += _sensor_change(figures, th)

    return Diagnosis(
        estimator=type(estimator).__name__,
        n_readings=n_readings,
        horizon=horizon,
        evaluated_from=start - t0,
        n_predictions=int(o_now.size),
        prediction_rmse=prediction_rmse,
        persistence_rmse=persistence_rmse,
        skill_ratio=float(skill),
        nis_mean=nis_mean,
        nis_band=nis_band,
        disagreement_rms=disagreement_rms,
        disagreement_relative=disagreement_relative,
        command_range=command_range,
        reading_range=reading_range,
        state_range=state_range,
        velocity_range=velocity_range,
        distinct_commands=distinct,
        sensor_reversal=float(reversal),
        rate_slope=rate_slope,
        rate_slope_t=rate_slope_t,
        warnings=tuple(warnings),
        time_unit=unit,
        command_levels=levels,
        filter_skill_ratio=filter_skill,
        median_skill_ratio=median_skill if math.isfinite(median_skill) else None,
        reading_step=None if step is None else step[0],
        reading_step_at=None if step is None else step[1],
        clock_rate=None if timing is None else timing["rho"],
        clock_gain=None if timing is None else timing["rho_gain"],
    )


def _several(estimator) -> bool:
    """Whether ``estimator`` has several sensor models (``sensor_models`` with more than one)."""
    try:
        models = getattr(estimator, "sensor_models", None)
    except (ValueError, AttributeError):
        return False
    return isinstance(models, dict) and len(models) > 1


@dataclass(frozen=True)
class SensorsDiagnosis:
    """What :func:`diagnose_sensors` found for an estimator of several sensors (no ground truth used).

    Attributes
    ----------
    estimator : str
        The estimator's class name.
    n_readings : int
        Readings of every sensor (= rows of the estimator's history).
    readings : dict of str to int
        Each sensor's readings.
    disagreement : dict of str to SensorDisagreement
        Each sensor's disagreement with the others (:func:`asami_prob.disagreement.sensor_disagreement`).
    disagreement_relative : float or None
        The largest shift of a sensor's disagreement, over the learned state range (None: no
        sensor read where another did).
    disagreeing_sensor : str or None
        The sensor :func:`~asami_prob.disagreement.sensor_disagreement` names.
    warnings : tuple of (str, str)
    time_unit : str
    """

    estimator: str
    n_readings: int
    readings: dict
    disagreement: dict
    disagreement_relative: float | None
    disagreeing_sensor: str | None
    warnings: tuple = field(default=())
    time_unit: str = "s"

    @property
    def codes(self) -> tuple[str, ...]:
        """The warning codes, in order."""
        return tuple(code for code, _ in self.warnings)

    def to_dict(self) -> dict:
        """Every field as plain Python, JSON-ready (each sensor's disagreement a dict)."""
        out = {name: _clean(getattr(self, name)) for name in ("estimator", "n_readings", "disagreement_relative",
                                                               "disagreeing_sensor", "time_unit")}
        out["readings"] = dict(self.readings)
        out["disagreement"] = {name: {key: _clean(value) for key, value in d._asdict().items()}
                               for name, d in self.disagreement.items()}
        out["warnings"] = [[code, message] for code, message in self.warnings]
        return out

    def __str__(self) -> str:
        u = self.time_unit
        lines = [f"Diagnosis of {self.estimator} ({len(self.readings)} sensors) on {self.n_readings} readings "
                 "(no ground truth used)"]
        for name, d in self.disagreement.items():
            lines.append(f"  {name}: {self.readings[name]} readings, {d.n_compared} compared with the others: "
                         f"offset {d.median:.3g}, spread {d.spread:.3g}, largest shift {d.shift:.3g} "
                         f"({100 * d.relative:.2g} % of the state range) at t = {d.at:.4g} {u}")
        lines.extend(warning_lines(self.warnings))
        return "\n".join(lines)


def diagnose_sensors(estimator, log, *, time_unit: str | None = "s",
                     thresholds: Thresholds | None = None) -> SensorsDiagnosis:
    """Judge a fit of several sensors without ground truth: each sensor against the others.

    :func:`diagnose` calls it for an estimator of several sensors (``KalmanASAMI(sensors={...})``).
    The one-sensor figures of :class:`Diagnosis` (prediction skill, NIS, the rules that read one
    sensor's readings) are not computed here; fit each sensor alone (a log of that sensor only)
    and :func:`diagnose` that fit for them. Warnings: ``sensor-disagreement``.

    Parameters
    ----------
    estimator : fitted estimator of several sensors
        With ``sensor_models``, ``action_model`` and ``history`` (one row per reading).
    log : Log or SensorEvents
        The log it was fitted on (``log.state`` is never read).
    time_unit : str or None
    thresholds : Thresholds, optional

    Returns
    -------
    SensorsDiagnosis

    Examples
    --------
    >>> from asami_prob.estimators import KalmanASAMI
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import TwoSensorAibo
    >>> log = TwoSensorAibo().simulate(duration=60.0, seed=1)
    >>> kf = KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(3)}, action=Polynomial(4)).fit(log)
    >>> d = diagnose(kf, log)
    >>> type(d).__name__, sorted(d.readings), d.codes
    ('SensorsDiagnosis', ['camera', 'ir'], ())
    """
    from .disagreement import sensor_disagreement

    events = log.sensor_events() if hasattr(log, "sensor_events") else log
    th = thresholds if thresholds is not None else Thresholds()
    unit = "time units" if time_unit is None else str(time_unit)
    names = list(estimator.sensor_models)
    sensor = np.asarray(estimator.history.sensor)
    readings = {name: int(np.count_nonzero(sensor == k)) for k, name in enumerate(names)}
    with np.errstate(all="ignore"):
        found = sensor_disagreement(estimator, events)
    warnings = _sensor_disagreement(dict(unit=unit, disagreement=found), th)
    relative = found.relative if math.isfinite(found.relative) else None
    return SensorsDiagnosis(type(estimator).__name__, int(sensor.size), readings, found.sensors, relative,
                            found.worst, tuple(warnings), unit)


def _filter_skill(estimator, events, horizon: float, start: float) -> float | None:
    """The skill ratio of the models in a fresh frozen-model filter (:func:`asami_prob.predict`), second half."""
    try:
        p = predict(estimator, events, k=horizon, runs=labels_from_starts(getattr(estimator, "runs_", [0]), len(events.t)))
    except (ValueError, TypeError):
        return None
    origin = np.searchsorted(p.t, p.t - horizon, side="right") - 1
    made = (p.t >= start) & (origin >= 0) & np.isfinite(p.k_reading)
    if not made.any():
        return None
    model = float(np.sqrt(np.mean((p.k_reading[made] - p.readings[made]) ** 2)))
    persistence = float(np.sqrt(np.mean((p.readings[origin[made]] - p.readings[made]) ** 2)))
    return model / persistence if persistence > 0 else None


diagnose.__doc__, _diagnose.__doc__ = _diagnose.__doc__, None
