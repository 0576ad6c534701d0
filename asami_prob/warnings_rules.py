"""The warnings of :func:`asami_prob.diagnose`: their codes, thresholds and rules, one function each.

Each rule takes the figures :func:`asami_prob.diagnose` computed (a dict) and the
:class:`Thresholds`, and returns a list of (code, sentence) pairs (empty: no warning).
Everything here is re-exported by :mod:`asami_prob.diagnostics`.

The warnings and their thresholds (each a module constant, and a field of
the frozen :class:`Thresholds` that ``diagnose(..., thresholds=)`` takes);
each warning is one small function (``_single_command_level``, ...), and
each message names the next step to try:

``single-command-level``
    Fewer than two command levels held (:func:`command_levels`: a level
    counts if held for a positive time with :data:`LEVEL_MIN_READINGS` (2)
    readings under it, so a 0 % command replaced at the same instant is not
    one), or every command within :data:`COMMAND_SPREAD` (0.1 %) of the
    command scale (the larger of the largest |command| and the width of the
    action basis's domain): the action model is not identified, only its
    value at that command. Such a log is still fitted (the sensor model
    along the trajectory).
``outside-learned-range``
    A command or reading the user means to use (``commands=``,
    ``readings=``) lies outside the range the models were learned on; or a
    basis's domain differs from the range of the data by more than
    :data:`DOMAIN_TOLERANCE` (1 %) of that range's width at either end (the
    model is defined where there were no data, or data fell outside it).
``noise-mismatch``
    The mean NIS (normalised innovation squared, y**2 / S, over the second
    half of the run; over its readings with the reading measurement in use
    when there are :data:`MIN_READING_UPDATES` (30) or more, since the
    pseudo-measurement's NIS is below 1 by design) lies outside its 95 % band for a consistent filter,
    1 ± 1.96 sqrt(2 / n) (chi-square with one degree of freedom), *and*
    beyond a factor :data:`NIS_FACTOR` (3) of 1: the innovations are several
    times smaller or larger than the filter believes. Only for estimators
    whose history records ``innovation`` and ``innovation_variance``. The
    band alone is too strict: with n ~ 1500 it is ± 0.07, and a filter whose
    models are slightly wrong (a cubic sensor model, an actuator lag) sits
    at 1.0-2.3 on clean logs.
``not-monotone``
    The learned sensor model turns back where the readings are by
    more than :data:`REVERSAL_TOLERANCE` (10 %; 2 % before issue 20, see below) of the learned state range
    (the smaller of its total rise and its total fall over a grid of 1001
    readings from the 11th smallest reading to the 11th largest: the
    :data:`REVERSAL_END_READINGS` (10) readings at each end are left out, a
    handful of outliers or a coarse sensor's last step does not decide the
    model's shape there): its derivative changes sign, so it cannot be
    inverted there and different states give the same reading. (On the
    warning corpus's tuning seeds the fits the truth accepts turned back by
    up to 7.5 % over the whole range and 5.1 % without the ends; the tank
    fitted without a drift option, a failed fit, 18 % and 13 %.)
``state-dependent-rate``
    |t| > :data:`RATE_SLOPE_T` (5) for the slope of the residual rate on the
    state (:func:`rate_slope_test`, its actuator-lag term at 1/16 of the
    median command hold: :data:`RATE_LAGS`), on an estimator without a drift model
    (with one, the slope is still reported). The remedy is the ``drift``
    option (dW/dt = A(c) + D(W)).

``no-skill``
    The prediction ``horizon`` ahead is no better than persistence: skill
    ratio at or above :data:`SKILL_LIMIT` (1), judged on at least
    :data:`MIN_SKILL_PREDICTIONS` (30) predictions, and the models run in a
    fresh frozen-model filter (:func:`asami_prob.predict`) no better either
    (on the tuning seeds, classic ASAMI fits whose models the ground truth
    accepts predicted worse than persistence from its own state estimate), and the typical
    prediction no better either (the median |error| against persistence's: on the warning corpus's
    tuning seeds a restart between runs, or a replayed stretch, made the RMSE ratio of fits the truth
    accepts 1.2-2.5 while their median ratio stayed below 1); not raised beside ``replay``,
    which names the cause, nor beside ``clock-drift`` where the skill ratio with the readings'
    clock corrected by the rate found is below the limit (the clock is then the cause, and
    clock-drift's sentence says so: on tuning seed 5001 an Aibo fit the truth accepts, its
    readings' clock 2 % fast, predicted at 1.17 x persistence; a backwards action model makes
    timing_fit find a rate too, and predicts no better on the corrected clock). (:func:`asami_prob.validate` also compares the models with
    FOPDT and ARX baselines on held-out data, and raises its own ``no-skill`` when one predicts
    better: a different claim, see docs/validation.md.)
``non-finite-prediction``
    A predicted state or reading is not a finite number, or lies more than
    :data:`RUNAWAY` (1000) reading ranges away: the learned plant runs away.

``replay``
    A stretch of at least :data:`REPLAY_MIN_READINGS` (25) consecutive readings,
    taking at least :data:`REPLAY_MIN_DISTINCT` (4) distinct values, occurs again
    value for value later in the log (:func:`replayed_stretch`): a logger's
    buffer written twice. (Times that go back are refused by the reader; this
    is the fault whose times still increase.)
``clock-drift``
    The readings' clock runs at a rate against the commands' (:func:`timing_fit`:
    the rate, searched over +/- :data:`CLOCK_SEARCH`, that makes S(o) - int A(C)
    (- int D(W) with a drift model) smoothest) of at least :data:`CLOCK_RATE` (0.5 %), with a misfit at most
    :data:`CLOCK_GAIN` (0.9) times that on one clock, and not at the search's edge. Or the robust
    fit found such a rate itself and refitted on the corrected clock (``clock_rate_`` not 0:
    :mod:`asami_prob.estimators.robust_timing`); diagnose then reads the log on that clock, and says so.
``sensor-change``
    The largest lasting jump of S(o) - int A(C) (- int D(W) with a drift
    model; :func:`reading_step_change`, trimmed means of :data:`STEP_READINGS`
    (10) readings on each side, with the delay and clock :func:`timing_fit`
    found; a jump whose spans hold a command change is judged against the
    spread of those jumps, the others against theirs) exceeds
    :data:`STEP_SIGMA` (13; 11 before issue 20's second pass) robust sigmas:
    the readings moved to a new level the commands do not explain (a sensor
    knocked, recalibrated or swapped). Not raised with a replay, whose two
    ends are such jumps, nor beside ``clock-drift``, ``not-monotone`` or
    ``no-skill`` (the residual is built on models those say are wrong).

``sensor-disagreement``
    Estimators of several sensors only (:func:`asami_prob.diagnostics.diagnose_sensors`): where two
    sensors read at nearby times their learned models give two estimates of one state; the largest
    change over the run of one sensor's difference with the others
    (:func:`asami_prob.disagreement.sensor_disagreement`) exceeds :data:`SENSOR_DISAGREEMENT` (2.5 %)
    of the learned state range. The sensor named is the one whose own readings moved against the
    action model's dead reckoning at that time. Chosen on tuning seeds 101-110 of the two-sensor
    Aibo (``benchmarks/sensor_disagreement.py``; docs/several_sensors.md has the numbers).

No ``command-delay`` warning: a command logged k frames late moves the delay
:func:`timing_fit` finds by k frames (on tuning seed 5000: the Aibo from 2.0 to
1.0 reading intervals, the heater from 5.7 to 4.7, the cart from 4.7 to 4.3), but
the plant's own lag (an actuator's, a heater's) is unknown, so a late log and a
quicker plant give the same readings. Only a delay below zero (the readings
answer before the command) is impossible for a plant, and failed tank fits
reach that too (-45 intervals): no rule separates them on the tuning seeds.

The thresholds of the three (issue 25) were chosen on the warning corpus's
tuning seeds 5000-5002 (``benchmarks/warning_corpus.py --half tuning`` and a
prototype over the Aibo, heater, cart and tank, clean and with eleven faults):
the largest step of a clean log 8.7 robust sigmas (5 % outliers: 10.1), the
cart's and heater's 10 % bias jumps 16-26 (the Aibo's and the tank's 4-10: not
seen); the 2 % fast clock found at 1.5-4.3 % with a misfit ratio of 0.38-0.86,
clean logs at 0-0.25 % and 0.96-1.0.

Issue 20's second pass (``benchmarks/warning_corpus.py --half tuning --details``,
the same seeds, after the drift prior): the tank's drift fits now mostly
succeed in prediction, and S(o) - int A(C) without the drift's integral was
mostly the tank's outflow (its 10 % bias jumps 2.4-8 robust sigmas, its 2 %
fast clock found at 0.25-0.75 %); with int D(W) taken off, the jumps are
15-18 and the clock is found at 0.5-0.75 %. Jumps at command changes (a plant's
response the models miss) made the clean tank's largest step 10.4 and a
restarted tank's 12.5; judged against the spread of the jumps at command
changes, 7.0 and 7.5. The largest step of a log without a sensor change is
then 11.8 robust sigmas (an Aibo log restarted twice; 5 % outliers 11.5), the
smallest bias jump found 15.0: hence 13. The Aibo's bias jumps (4.8-8.7) and
one cart's (6.2) stay below a clean log's steps.

Messages give times and rates in the log's unit of time (``time_unit``,
"s" by default as the log format defines it; "time units" for None).
A mean NIS outside its 95 % band but within the factor is printed as
tolerated, so that "no warnings" never contradicts the NIS line.

How the thresholds were chosen
------------------------------
On clean simulated logs (each domain's ``trial_duration``: Aibo and Throttle
150 s at 20 Hz, Temperature 1800 s at 1 Hz), seeds 1000-1009, with
``ClassicASAMI(Polynomial(3), Polynomial(4))`` and
``KalmanASAMI(Polynomial(3), Polynomial(4))``; checked on seeds 2000-2004.
On the tuning seeds (ranges over seeds, fits that the ground truth says
failed included; for the Kalman estimator over both its default noise,
tuned from the log, and the fixed measurement_noise=0.2, process_noise=0.01):

=============  =========  ==========  ==========  =====================  ==========
domain         estimator  skill       NIS mean    sensor reversal        rate t
=============  =========  ==========  ==========  =====================  ==========
Aibo           classic    0.28-1.51   -           0-0.005                -1.6..1.7
Aibo           Kalman     0.24-0.50   0.98-1.30   0                      -1.2..3.4
Temperature    classic    0.36-719    -           0-0.95 (4 failed fits) -2.5..3.2
Temperature    Kalman     0.28-0.44   1.04-2.29   0                      -2.4..4.3
Throttle       classic    0.22-0.41   -           0                      -2.1..1.8
Throttle       Kalman     0.26-0.46   1.01-1.64   0                      -2.0..0.4
=============  =========  ==========  ==========  =====================  ==========

(Temperature, Kalman with the fixed noise: NIS 0.02-0.04, below.) The W_a -
W_s disagreement was 0.6-4.2 % of the learned state range on every clean
configuration except the failed classic fits on the heater (up to 27 %).
Issue 20 (``benchmarks/warning_corpus.py``, tuning seeds 5000-5004): on
Aibo logs with each fault of :data:`asami_prob.sims.faults.FAULTS`, fits
the ground truth calls successful had reversals up to 5.3 % (5 % outliers),
so the tolerance was raised from 2 % to 10 %, still far below the failed
fits' 28-95 %.

Hence a factor 3 for the NIS (clean maximum 2.29: the heater with the tuned
noise; 2.48 on the check seeds), 2 % (now 10 %) for the reversal (clean maximum on a
successful fit 0.5 %; the failed heater fits 28-95 %) and |t| 5 for the rate
slope (clean maximum 4.3).

With Newton cooling or drag (``state_dependent=True``) and no drift option
the rate slope's t was -2.5 to -16 (Kalman, heater; -11 to -28 with the fixed
noise), -3.4 to -7.9 (Kalman, cart), -0.9 to -13.5 (classic, heater) and
-5.1 to 3.5 (classic, cart): the warning fires on 18 of the 20 Kalman heater
fits (both noise settings), but on only 9 of 20 Kalman and 1 of 10 classic
cart fits (the drag changes the cart's rate by only 6 % of the action
model's range over a 150 s trial) and on 4 of 10 classic heater fits.

The Kalman estimator's default noise, tuned from the log, gave a mean NIS of
0.98-1.04 (Aibo), 1.01-1.08 (cart) and 1.04-2.29 (heater). With the fixed
measurement_noise=0.2, process_noise=0.01 (chosen on the Aibo at 20 Hz) it
was 1.05-1.30 and 1.16-1.64 on the Aibo and the cart, but 0.02-0.04 on the
heater: there the pseudo-measurement noise is far above the readings'
scatter and at 1 Hz the reading update never takes over, and
``noise-mismatch`` fires, a true finding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .log import held_commands
from .log.clock import CLOCK_GAIN, CLOCK_RATE, CLOCK_SEARCH, clocks_apart  # noqa: F401 (CLOCK_SEARCH: timing's)
from .log.clock import commanded_rate as _commanded_rate, commands_clock as _commands_clock, cumulative as _cumulative
from .prediction import _events
from .screening import replayed_stretches

__all__ = ["WARNING_CODES", "Thresholds", "command_levels", "rate_slope_test", "history_states", "warning_lines"]


def warning_lines(warnings) -> list[str]:
    """A report's warnings block, as its lines: ``  warnings:`` then ``    [code] message`` each, or ``  no warnings``.

    >>> warning_lines([("no-skill", "Next: refit")])
    ['  warnings:', '    [no-skill] Next: refit']
    >>> warning_lines(())
    ['  no warnings']
    """
    if not warnings:
        return ["  no warnings"]
    return ["  warnings:"] + [f"    [{code}] {message}" for code, message in warnings]

#: The warning codes, in the order they are checked.
WARNING_CODES = (
    "single-command-level",
    "outside-learned-range",
    "noise-mismatch",
    "not-monotone",
    "state-dependent-rate",
    "no-skill",
    "non-finite-prediction",
    "replay",
    "clock-drift",
    "sensor-change",
    "sensor-disagreement",
)

#: Commands whose spread is at most this fraction of the command scale count as one level.
COMMAND_SPREAD = 1e-3
#: A basis domain may differ from the data range by this fraction of the range's width at each end.
DOMAIN_TOLERANCE = 0.01
#: noise-mismatch: the mean NIS must also lie beyond this factor of 1 (and outside its 95 % band).
NIS_FACTOR = 3.0
#: not-monotone: the sensor model's reversal, as a fraction of the learned state range.
REVERSAL_TOLERANCE = 0.1
#: not-monotone: the readings left out at each end of the range the reversal is measured over.
REVERSAL_END_READINGS = 10
#: state-dependent-rate: the |t| of the residual rate's slope on the state.
RATE_SLOPE_T = 5.0
#: The rate-slope test: number of windows the readings are cut into, and the fewest readings in one.
RATE_WINDOWS, RATE_MIN_READINGS = 40, 5
#: The rate-slope test: the time constants of its actuator-lag nuisance terms, as fractions of the median
#: command hold (one: a lag as slow as the hold is a relaxation within each hold, the very thing tested).
RATE_LAGS = (0.0625,)
#: Newey-West lags (windows) for the slope's standard error.
RATE_HAC_LAGS = 2

#: non-finite-prediction: a predicted reading this many learned reading ranges away counts as non-finite.
RUNAWAY = 1e3
#: single-command-level: a command level counts if it was held for a positive time with this many readings.
LEVEL_MIN_READINGS = 2
#: no-skill: the skill ratio (prediction RMSE / persistence RMSE) at or above which the models do not predict.
SKILL_LIMIT = 1.0
#: noise-mismatch: the NIS is the reading measurement's when it was in use for this many readings of the second half.
MIN_READING_UPDATES = 30
#: no-skill: the fewest predictions the skill ratio is judged on (a sensor that died leaves a handful).
MIN_SKILL_PREDICTIONS = 30

#: replay: the fewest consecutive readings that, repeated value for value, count as a replayed stretch.
REPLAY_MIN_READINGS = 25
#: replay: the fewest distinct values in that stretch (a sensor at rest repeats its reading: no replay).
REPLAY_MIN_DISTINCT = 4
#: sensor-change: the readings on each side of a candidate jump (medians of this many).
STEP_READINGS = 10
#: sensor-change: the jump, in robust sigmas, above which the readings' level shifted.
STEP_SIGMA = 13.0
#: sensor-disagreement: the largest shift of one sensor's disagreement with the others, as a fraction
#: of the learned state range (:func:`asami_prob.disagreement.sensor_disagreement`), above which it warns.
SENSOR_DISAGREEMENT = 0.025


@dataclass(frozen=True)
class Thresholds:
    """Every threshold of :func:`diagnose`'s warnings, in one place (defaults: the module constants).

    Attributes
    ----------
    command_spread : float
        single-command-level: commands within this fraction of the command scale are one level.
    level_min_readings : int
        single-command-level: a level counts if held for a positive time with at least this many readings.
    domain_tolerance : float
        outside-learned-range: a basis's domain may differ from the data's range by this fraction.
    nis_factor : float
        noise-mismatch: the mean NIS must lie beyond this factor of 1 (and outside its 95 % band).
    reversal_tolerance : float
        not-monotone: the sensor model's reversal, as a fraction of the learned state range.
    rate_slope_t : float
        state-dependent-rate: the |t| of the residual rate's slope on the state.
    skill_limit : float
        no-skill: the skill ratio at or above which the prediction is no better than persistence.
    min_skill_predictions : int
        no-skill: the fewest predictions the skill ratio is judged on.
    replay_min_readings, replay_min_distinct : int
        replay: a stretch this long, with this many distinct values, repeated value for value.
    step_readings : int
        sensor-change: the readings whose medians are compared on each side of a jump.
    step_sigma : float
        sensor-change: the jump, in robust sigmas, above which the readings' level shifted.
    clock_rate, clock_gain : float
        clock-drift: the least |rate| that counts, and the largest misfit ratio (best rate over none).
    sensor_disagreement : float
        sensor-disagreement (estimators of several sensors): the largest shift of a sensor's
        disagreement with the others, as a fraction of the learned state range.

    Examples
    --------
    >>> Thresholds().nis_factor, Thresholds(nis_factor=2.0).nis_factor
    (3.0, 2.0)
    """

    command_spread: float = COMMAND_SPREAD
    level_min_readings: int = LEVEL_MIN_READINGS
    domain_tolerance: float = DOMAIN_TOLERANCE
    nis_factor: float = NIS_FACTOR
    reversal_tolerance: float = REVERSAL_TOLERANCE
    rate_slope_t: float = RATE_SLOPE_T
    skill_limit: float = SKILL_LIMIT
    min_skill_predictions: int = MIN_SKILL_PREDICTIONS
    replay_min_readings: int = REPLAY_MIN_READINGS
    replay_min_distinct: int = REPLAY_MIN_DISTINCT
    step_readings: int = STEP_READINGS
    step_sigma: float = STEP_SIGMA
    clock_rate: float = CLOCK_RATE
    clock_gain: float = CLOCK_GAIN
    sensor_disagreement: float = SENSOR_DISAGREEMENT


# ---- figures the rules read -------------------------------------------------------------------


def history_states(estimator, name: str = "state") -> np.ndarray:
    """A state column of the estimator's history, in the units its models are in.

    The history is recorded in the estimator's own units; an estimator
    built with ``units`` reports its models in those, and maps states with
    ``to_units``. Without that method (or without ``units``) the column is
    returned as recorded.

    Parameters
    ----------
    estimator : fitted estimator
    name : str
        ``"state"``, ``"state_from_action"`` or ``"state_from_sensor"``.

    Returns
    -------
    ndarray, shape (n,)
    """
    values = getattr(estimator.history, name)
    to_units = getattr(estimator, "to_units", None)
    return np.asarray(to_units(values) if to_units is not None else values, dtype=float)


def _drift_of(estimator):
    """The drift model if the estimator was built with ``drift``, else None."""
    params = estimator.get_params() if hasattr(estimator, "get_params") else {}
    if params.get("drift") is None:
        return None
    return estimator.drift_model


def _first_order_lag(t: np.ndarray, rate: np.ndarray, tau: float) -> np.ndarray:
    """int (y - r) ds at each event, y the first-order lag (time constant ``tau``) of the held rate r."""
    out = np.zeros(t.size)
    y, acc = rate[0], 0.0
    dts = np.diff(t).tolist()
    rates = rate.tolist()
    for k, dt in enumerate(dts):
        a = rates[k]
        decay = math.exp(-dt / tau)
        acc += (y - a) * tau * (1.0 - decay)
        y = a + (y - a) * decay
        out[k + 1] = acc
    return out


def _hac_t(design: np.ndarray, target: np.ndarray, column: int, lags: int) -> tuple[float, float]:
    """Least-squares coefficient of one column and its t-statistic, Newey-West (Bartlett) standard error."""
    beta, *_ = np.linalg.lstsq(design, target, rcond=None)
    resid = target - design @ beta
    bread = np.linalg.pinv(design.T @ design)
    score = design * resid[:, None]
    meat = score.T @ score
    for lag in range(1, lags + 1):
        cross = score[lag:].T @ score[:-lag]
        meat += (1.0 - lag / (lags + 1.0)) * (cross + cross.T)
    var = float((bread @ meat @ bread)[column, column])
    se = math.sqrt(var) if var > 0 else 0.0
    b = float(beta[column])
    return b, (b / se if se > 0 else math.nan)


def rate_slope_test(estimator, events, windows: int = RATE_WINDOWS, lags=RATE_LAGS) -> tuple[float, float] | None:
    """Does the residual rate depend on the state? The slope (1/s) and its t-statistic.

    The readings after the first command are cut into ``windows``
    consecutive windows of equal count. In each, the residual rate is the
    least-squares slope in time of y_k = S(o_k) - int A(C) ds (minus
    int D(W) ds along the estimator's states, with a drift model): what the
    sensor model says the state did, beyond what the action model says the
    commands did. The window rates are regressed on the window's mean S(o)
    together with nuisance terms, so that only a dependence on the state
    that nothing else explains counts:

    * the slopes of the integrated action features int phi_j(C) ds (a better
      action model in the same basis would remove those residuals);
    * the slopes of int (y_tau - A(C)) ds, y_tau a first-order lag of A(C)
      with tau = each of ``lags`` times the median command hold
      (:data:`RATE_LAGS`: 1/16 of it). An actuator that lags its command
      leaves residuals after each command change, and the back-and-forth
      policies change direction at the state's extremes: without such a term
      a lag reads as a state dependence (on the warning corpus's tuning seeds
      5000-5002, |t| up to 5.8 on logs without one). Until issue 20's second
      pass the terms were at the hold, 1/4 and 1/16 of it; but a lag as slow
      as the hold is, within each hold, the approach to an equilibrium that a
      relaxation makes: it took the tank's outflow (time constant about the
      180 s hold) and left |t| 2.9-6.4 on the tank fitted without a drift
      option. With 1/16 alone: the tank without drift -5.8 to -9.9, the
      temperature block with cooling -11 to -16, every other log of the
      corpus's tuning seeds within |t| 3.2.

    The t-statistic uses a Newey-West standard error over
    :data:`RATE_HAC_LAGS` windows (the rate noise is correlated in time).
    The slope is invariant under the gauge (an affine change of the state's
    units); a negative slope is a relaxation, dW/dt ~ -(W - W_eq) / tau,
    tau = -1 / slope.

    Parameters
    ----------
    estimator : fitted estimator
    events : Log or Events
        The log it was fitted on.
    windows : int
    lags : sequence of float
        The lag terms' time constants, as fractions of the median command hold.

    Returns
    -------
    (float, float) or None
        (slope, t); None when there are too few readings for the windows
        and nuisance terms, or fewer than two command levels.

    Notes
    -----
    Why not the per-reading one-step residuals (the innovations) regressed
    on the state: on clean logs (seeds 1000-1009) their OLS t-statistic was
    +1.6 to +16 (cart, both estimators) and up to +17.5 (heater, Kalman with
    fixed noise), because the lag's
    residuals fall at the state's extremes, where the policy turns; and the
    classic estimator's residuals W_s - W_a are correlated over 1 / lambda
    readings. The windowed rates with the lag and action terms gave |t| at
    most 4.4 on the same clean logs, and the slope's -1/slope recovers the
    heater's Newton cooling constant (226-409 s against the true 252.5 s,
    Kalman without drift, seeds 1000-1004 and 2000-2004): measured with the
    three lag terms of before (see above); tests/test_diagnostics.py holds
    the clean check seeds below the threshold and the cooling constant
    within 150-450 s with the one term.
    """
    events = _events(events)
    t = np.asarray(events.t, dtype=float)
    held = held_commands(events.command)
    known = ~np.isnan(held)
    if np.unique(held[known]).size < 2:
        return None
    action = estimator.action_model
    rate = _commanded_rate(action, held)
    features = np.zeros((t.size, action.basis.n_features))
    features[known] = action.basis.features(held[known])
    obs_mask = ~np.isnan(events.observation)
    io = np.flatnonzero(obs_mask)
    t_obs = t[io]
    states = np.asarray(estimator.sensor_model(np.asarray(events.observation)[obs_mask]), dtype=float)
    y = states - _cumulative(t, rate)[io]
    drift = _drift_of(estimator)
    if drift is not None:
        w = history_states(estimator)
        d = np.asarray(drift(w), dtype=float)
        y = y - np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(t_obs))])
    command_times = t[~np.isnan(events.command)]
    hold = float(np.median(np.diff(command_times))) if command_times.size > 1 else float(t[-1] - t[0])
    hold = hold if hold > 0 else float(t[-1] - t[0])
    integrated = [_cumulative(t, features)[io, j] for j in range(features.shape[1])]
    lagged = [_first_order_lag(t, rate, hold * f)[io] for f in lags]
    first = int(np.searchsorted(t_obs, command_times[0], side="right"))
    n = io.size - first
    size = max(RATE_MIN_READINGS, n // windows)
    starts = np.arange(first, io.size - size + 1, size)
    n_nuisance = 1 + len(integrated) + len(lagged)
    if starts.size < n_nuisance + 10:
        return None
    index = starts[:, None] + np.arange(size)[None, :]
    tw = t_obs[index]
    x = tw - tw.mean(axis=1, keepdims=True)
    sxx = np.sum(x * x, axis=1)
    if np.any(sxx <= 0):
        return None

    def slope(v):
        return np.sum(x * v[index], axis=1) / sxx

    mean_state = states[index].mean(axis=1)
    columns = [np.ones(starts.size), mean_state - mean_state.mean()]
    columns += [slope(v) for v in integrated] + [slope(v) for v in lagged]
    design = np.column_stack(columns)
    scale = np.max(np.abs(design), axis=0)
    scale[scale == 0] = 1.0
    b, t_stat = _hac_t(design / scale, slope(y), 1, RATE_HAC_LAGS)
    return b / scale[1], t_stat


def _outside(values, low: float, high: float) -> tuple[int, float, float]:
    values = np.asarray(values, dtype=float).reshape(-1)
    values = values[np.isfinite(values)]
    bad = (values < low) | (values > high)
    if not bad.any():
        return 0, math.nan, math.nan
    return int(bad.sum()), float(values.min()), float(values.max())


# ---- figures of the faults real logs have (issue 25) ----------------------------------------------


def replayed_stretch(events, min_readings: int = REPLAY_MIN_READINGS, min_distinct: int = REPLAY_MIN_DISTINCT):
    """The longest stretch of readings logged twice: (readings repeated, first start, repeat start) or None.

    A window of ``min_readings`` consecutive readings that occurs again,
    value for value, later in the log (a logger's buffer flushed twice),
    taking at least ``min_distinct`` distinct values (a sensor at rest repeats
    its reading: that is no replay). The match is extended as far as the
    readings keep agreeing. The detection is the screening's
    (:func:`asami_prob.screening.replayed_stretches`, which skips the repeat
    before a fit); this names the longest in time.

    Parameters
    ----------
    events : Log or Events
    min_readings, min_distinct : int

    Returns
    -------
    (int, float, float) or None
        The number of readings repeated, the time the original stretch starts
        and the time its repeat starts.

    Examples
    --------
    >>> from asami_prob import Events
    >>> w = np.arange(200.0) + np.tile([0.0, 2.0, -1.0, 3.0, -2.0, 1.0, -3.0], 29)[:200]
    >>> o = np.r_[w[:100], w[40:70], w[130:]]
    >>> t = np.arange(o.size, dtype=float)
    >>> replayed_stretch(Events(t, np.r_[1.0, np.full(o.size - 1, np.nan)], o))
    (30, 40.0, 100.0)
    """
    events = _events(events)
    mask = ~np.isnan(np.asarray(events.observation, dtype=float))
    t_obs = np.asarray(events.t, dtype=float)[mask]
    found = replayed_stretches(np.asarray(events.observation, dtype=float)[mask], min_readings, min_distinct)
    if not found:
        return None
    j, k, length = max(found, key=lambda stretch: stretch[2])  # the first of the longest
    return (int(length), float(t_obs[j]), float(t_obs[k]))


# ---- the warnings: one function each ------------------------------------------------------------


def command_levels(events, thresholds: Thresholds | None = None) -> int:
    """Command levels of a log counted by the time each was held.

    A level (a distinct command value) counts if, over the stretches it was
    held (from its command event to the next command event, or the log's
    end), it was held for a positive time with at least ``level_min_readings``
    readings taken under it: a 0 % command issued and replaced at the same
    instant is not a level.

    Examples
    --------
    >>> from asami_prob import Events
    >>> t = np.array([0.0, 0.0, 1.0, 800.0])
    >>> command_levels(Events(t, np.array([0.0, 50.0, np.nan, np.nan]), np.array([np.nan, np.nan, 3.0, 4.0])))
    1
    """
    th = thresholds if thresholds is not None else Thresholds()
    events = _events(events)
    t = np.asarray(events.t, dtype=float)
    command = np.asarray(events.command, dtype=float)
    has_reading = ~np.isnan(np.asarray(events.observation, dtype=float))
    known = np.flatnonzero(~np.isnan(command))
    if known.size == 0:
        return 0
    bounds = np.append(known, t.size)  # each command's stretch: its event up to the next command event
    readings = np.concatenate([[0], np.cumsum(has_reading)])  # readings before each event index
    held, counted = {}, {}
    for k, i in enumerate(known.tolist()):
        j = int(bounds[k + 1])
        end = t[j] if j < t.size else t[-1]
        v = float(command[i])
        held[v] = held.get(v, 0.0) + float(end - t[i])
        counted[v] = counted.get(v, 0) + int(readings[j] - readings[i])
    return sum(1 for v in held if held[v] > 0 and counted[v] >= th.level_min_readings)


def _single_command_level(f, th: Thresholds):
    if not f["single_level"]:
        return []
    return [(
        "single-command-level",
        f"the log holds {f['levels']} command level(s) for a while (with {th.level_min_readings} readings or more) "
        f"({f['distinct']} distinct value(s), spread {f['spread']:.3g}): the action model is not identified (only "
        "its value at the command held is; the sensor model is learned along the trajectory, and the rate "
        "slope cannot be tested); next: log several command levels, each held for a while",
    )]


def _outside_learned_range(f, th: Thresholds, sensor, action, commands, readings):
    outside = []
    command_range, reading_range = f["command_range"], f["reading_range"]
    for name, values, (low, high) in (("command", commands, command_range), ("reading", readings, reading_range)):
        if values is None:
            continue
        count, vmin, vmax = _outside(values, low, high)
        if count:
            outside.append(
                f"{count} of the {name}s given ({vmin:.4g}..{vmax:.4g}) lie outside the {name}s the models "
                f"were learned on ({low:.4g}..{high:.4g}): the model extrapolates there; next: log those "
                f"{name}s and fit again, or keep to the learned range"
            )
    for name, model, (low, high) in (("sensor", sensor, reading_range), ("action", action, command_range)):
        dom = getattr(getattr(model, "basis", None), "domain", None)
        width = high - low
        if dom is None:
            continue
        if name == "action" and low == high:  # one command value: fit pads the domain to c -/+ max(|c|, 1) / 2
            pad = 0.5 * max(abs(low), 1.0)
            if np.allclose(dom, (low - pad, high + pad), rtol=1e-12, atol=0.0):
                continue
        tolerance = th.domain_tolerance * (width if width > 0 else max(abs(low), 1.0))
        if abs(dom[0] - low) > tolerance or abs(dom[1] - high) > tolerance:
            outside.append(
                f"the {name} basis's domain ({dom[0]:.4g}..{dom[1]:.4g}) differs from the "
                f"{'readings' if name == 'sensor' else 'commands'} of the log ({low:.4g}..{high:.4g}): "
                "the model is defined where it had no data, or data fell outside it; next: leave the basis's "
                "domain unset (fit takes the log's range)"
            )
    return [("outside-learned-range", message) for message in outside]


def _noise_mismatch(f, th: Thresholds):
    nis_mean = f["nis_mean"]
    if nis_mean is None:
        return []
    lo, hi = f["nis_band"]
    if not ((nis_mean < lo and nis_mean < 1.0 / th.nis_factor) or (nis_mean > hi and nis_mean > th.nis_factor)):
        return []
    if nis_mean < 1 and f.get("reading_phase") is False:
        cause = ("the filter never switched to the reading measurement over the second half (this is the "
                 "pseudo-measurement's NIS): its noise is set too wide, or the log is too short for the filter "
                 "to settle. Next: if the log repeats its command in every row, keep the screening's "
                 "merge_repeated_commands on (the default); give the reading noise (--noise reading_noise=...) "
                 "or a smaller measurement_noise; or log longer")
    elif nis_mean < 1:
        cause = ("the innovations are smaller than the filter expects: its noise is set too wide. Next: if the "
                 "log repeats its command in every row, keep the screening's merge_repeated_commands on (the "
                 "default); else give the reading noise (reading_noise=, or --noise reading_noise=...) or a "
                 "smaller measurement_noise")
    else:
        cause = ("the innovations are larger than the filter expects: the models or the noise do not fit this "
                 "log. Next: try the drift option (--drift poly:1), a larger process_noise (--noise "
                 "process_noise=...), or robust=True for outliers")
    return [(
        "noise-mismatch",
        f"the mean NIS over the second half is {nis_mean:.3g}, outside {lo:.3f}-{hi:.3f} and beyond a "
        f"factor {th.nis_factor:g} of 1: {cause}",
    )]


def _not_monotone(f, th: Thresholds):
    if not f["reversal"] > th.reversal_tolerance:
        return []
    return [(
        "not-monotone",
        f"the learned sensor model turns back over the learned readings (reversal {100 * f['reversal']:.2g} % "
        "of its state range): it cannot be inverted there, different states give the same reading; next: a "
        "lower-degree sensor basis (--sensor poly:2), or a log that covers the readings more evenly",
    )]


def _state_dependent_rate(f, th: Thresholds):
    rate_slope, rate_slope_t, unit = f["rate_slope"], f["rate_slope_t"], f["unit"]
    if f["drift"] is not None or rate_slope_t is None or not abs(rate_slope_t) > th.rate_slope_t:
        return []
    kind = f"a relaxation with time constant {-1.0 / rate_slope:.3g} {unit}" if rate_slope < 0 else "a runaway"
    return [(
        "state-dependent-rate",
        f"the residual rate depends on the state (slope {rate_slope:.3g} 1/{unit}, t = {rate_slope_t:.1f}, "
        f"threshold {th.rate_slope_t:g}; {kind}): next: try the drift option, e.g. drift=Polynomial(1) "
        "(--drift poly:1)",
    )]


def _no_skill(f, th: Thresholds):
    skill = f["skill"]
    if math.isfinite(skill) and skill < th.skill_limit:
        return []
    if not math.isfinite(f["prediction_rmse"]) or f["n_nonfinite"]:
        return []  # non-finite-prediction says it
    if f["n_predictions"] < th.min_skill_predictions:
        return []  # too few to judge (the report's skill line says so)
    if f.get("filter_skill") is not None and f["filter_skill"] < th.skill_limit:
        return []  # the models predict in a fresh filter: the estimator's state estimate is what fails
    if f.get("median_skill") is not None and f["median_skill"] < th.skill_limit:
        return []  # the typical prediction beats persistence: a few episodes (a restart, a replay) make the RMSE
    if f.get("replay") is not None:
        return []  # the replay's warning names the cause and the next step
    if _clock_explains(f, th) and _clock_drift(f, th):
        return []  # the clock's warning names the cause: with the readings' clock corrected the models predict
        # (a clock-drift alone does not silence it: broken models make timing_fit find a rate too, e.g. a
        # backwards action model, and they do not predict on the corrected clock either)
    return [(
        "no-skill",
        f"{f['horizon']:.3g} {f['unit']} ahead the models predict the readings no better than repeating the "
        f"current reading (RMSE {f['prediction_rmse']:.3g} against persistence's {f['persistence_rmse']:.3g}, "
        f"skill ratio {skill:.3g}): the models do not predict. Next: read the other warnings; try the Kalman "
        "estimator, the drift option (--drift poly:1) or other bases, and check the fit on held-out data "
        "(asami-prob fit --holdout 0.3)",
    )]


def _non_finite_prediction(f, th: Thresholds):
    if f["n_nonfinite"] == 0:
        return []
    return [(
        "non-finite-prediction",
        f"{f['n_nonfinite']} of the {f['n_predictions']} readings predicted {f['horizon']:.3g} {f['unit']} ahead "
        "are not finite numbers: the learned plant runs away (a drift model that grows the state, or an "
        "action model far outside its data). Next: refit without --drift or with a lower-degree basis "
        "(--action poly:2)",
    )]


def _replay(f, th: Thresholds):
    found = f.get("replay")
    if found is None:
        return []
    n, first, again = found
    return [(
        "replay",
        f"{n} readings from t = {first:.4g} {f['unit']} are logged again, value for value, from t = {again:.4g} "
        f"{f['unit']} (a logger's buffer written twice): "
        + (f"the fit's screening skipped {f['replay_skipped']} repeated readings (fit_report_). Next: check the "
           "logger; if the screening missed part of the repeat, cut it out of the log and fit again"
           if f.get("replay_skipped") else
           "the models were fitted to readings the machine did not take then. Next: cut the repeated stretch out "
           "of the log (or split the log there) and fit again"),
    )]


def _clock_explains(f, th: Thresholds) -> bool:
    """Whether the skill ratio is at or above the limit on the logged clocks and below it with the readings'
    clock corrected by the rate :func:`timing_fit` found (``clock_skill``)."""
    skill, corrected = f.get("skill"), f.get("clock_skill")
    return (skill is not None and corrected is not None and not (math.isfinite(skill) and skill < th.skill_limit)
            and corrected < th.skill_limit)


def _clock_drift(f, th: Thresholds):
    corrected = f.get("clock_corrected")
    if corrected:  # the robust fit found the clock and refitted on it (estimators.robust_timing): say so
        return [(
            "clock-drift",
            f"the fit found the readings' clock running {100 * corrected:+.2g} % against the commands' and "
            "fitted on the readings' times corrected (robust=True; clock_rate_): the readings' and the "
            "commands' timestamps come from clocks that drift apart, and the models rest on that estimate. "
            "Next: stamp both from one clock and log again",
        )]
    timing = f.get("timing")
    if timing is None or f.get("replay") is not None:
        return []
    rho, gain = timing["rho"], timing["rho_gain"]
    if not clocks_apart(rho, gain, th.clock_rate, th.clock_gain):
        return []
    return [(
        "clock-drift",
        f"the readings fit the commands best with their clock running {100 * rho:+.2g} % against the commands' "
        f"(misfit {gain:.2f} times that on one clock): the readings' and the commands' timestamps come from "
        "clocks that drift apart"
        + (f"; the models predict the readings no better than persistence on the logged clocks (skill ratio "
           f"{f['skill']:.3g}) but do with the readings' clock corrected ({f['clock_skill']:.3g})"
           if _clock_explains(f, th) else "")
        + ". Next: stamp both from one clock, or rescale the readings' times by "
        f"1 / (1 {'+' if rho >= 0 else '-'} {abs(rho):.3g}) about the log's start and fit again",
    )]


def _sensor_change(f, th: Thresholds):
    step = f.get("step")
    if step is None or f.get("replay") is not None or not step[0] > th.step_sigma or _clock_drift(f, th):
        return []  # a replay's two ends are jumps; a drifting clock leaves steps at command changes
    if _not_monotone(f, th) or _no_skill(f, th):
        return []  # S(o) - int A(C) is built on models those warnings say are wrong: its jumps say nothing of the sensor
    return [(
        "sensor-change",
        f"at t = {step[1]:.4g} {f['unit']} the readings jump to a new level ({step[0]:.3g} robust sigmas, "
        f"threshold {th.step_sigma:g}) that the commands do not explain and that lasts: the sensor was "
        "knocked, recalibrated or swapped mid-run. Next: fit the parts before and after the jump apart, "
        "or recalibrate and log again",
    )]



def _sensor_disagreement(f, th: Thresholds):
    found = f.get("disagreement")
    if found is None or not found.relative > th.sensor_disagreement:
        return []
    names = list(found.sensors)
    size = (f"where they read together, their learned states' difference changed by {100 * found.relative:.3g} % "
            f"of the learned state range (threshold {100 * th.sensor_disagreement:.3g} %)")
    if found.worst is not None:
        others = ", ".join(repr(n) for n in names if n != found.worst)
        return [(
            "sensor-disagreement",
            f"sensor {found.worst!r} disagrees with {others} from about t = {found.at:.4g} {f['unit']}: {size}, "
            f"and {found.worst!r}'s own readings changed there against the action model: it was biased, frozen or "
            f"got noisy. Next: check {found.worst!r} (mounting, calibration, cable), and fit without it (a log and "
            f"KalmanASAMI(sensors={{...}}) naming only {others}) or the parts before and after that time apart",
        )]
    listed = " and ".join(repr(n) for n in names)
    return [(
        "sensor-disagreement",
        f"sensors {listed} disagree from about t = {found.at:.4g} {f['unit']}: {size}. Which of them changed is "
        "not told apart (a jump of level between two sensors is symmetric, and the action model's dead reckoning "
        "is not precise enough to be the witness). Next: fit each sensor alone (a log of that sensor only) and "
        "diagnose each (a jump shows as sensor-change there), check the sensors (mounting, calibration, cable), "
        "or fit the parts before and after that time apart",
    )]
