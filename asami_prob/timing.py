"""When the readings respond to the commands: the timing figures of :func:`asami_prob.diagnose`.

:func:`timing_fit` finds the delay of the commands' effect and the readings' clock rate (the figures
behind the ``clock-drift`` warning), :func:`reading_step_change` the largest lasting jump of the
readings that the commands do not explain (``sensor-change``). Both work on the residual
S(o_k) - int A(C) ds at each reading (:func:`_timing_residuals`). A window or a span never holds a
gap of 10 median reading intervals, nor the start of a run of a log of several runs
(:mod:`asami_prob.log.runs`): the state restarts there. The rules that read these figures are in
:mod:`asami_prob.warnings_rules`; everything is re-exported by :mod:`asami_prob.diagnostics`.
"""

from __future__ import annotations

import math

import numpy as np

from .log import held_commands
from .log.clock import window_numbers
from .log.runs import reading_runs
from .prediction import _events
from .warnings_rules import (CLOCK_SEARCH, STEP_READINGS, _commanded_rate, _commands_clock, _cumulative, _drift_of,
                             history_states)

__all__ = ["timing_fit", "reading_step_change"]


def _reading_runs(estimator, events) -> np.ndarray | None:
    """The run of each reading of ``events`` for an estimator fitted on a log of several runs, else None."""
    starts = getattr(estimator, "runs_", None)
    if starts is None or len(starts) < 2 or int(starts[-1]) >= len(events.t):
        return None
    return reading_runs(starts, events.observation)


def _drift_integral(estimator, t_obs: np.ndarray) -> np.ndarray | None:
    """int D(W) ds at each reading (trapezoid over the estimator's states at the readings), for an estimator
    with a drift model whose history has one row per reading; else None."""
    drift = _drift_of(estimator)
    if drift is None:
        return None
    w = history_states(estimator)
    if w.size != t_obs.size:
        return None  # another log than the one fitted on: no states to run the drift along
    d = np.asarray(drift(w), dtype=float)
    return np.concatenate([[0.0], np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(t_obs))])


def _timing_parts(estimator, events):
    """What every timing's residual needs: event times, int A(C) ds at them, reading times, S(readings), and
    int D(W) ds at the readings (None without a drift model)."""
    t = np.asarray(events.t, dtype=float)
    rate = _commanded_rate(estimator.action_model, held_commands(events.command))
    mask = ~np.isnan(np.asarray(events.observation, dtype=float))
    states = np.asarray(estimator.sensor_model(np.asarray(events.observation, dtype=float)[mask]), dtype=float)
    return t, _cumulative(t, rate), t[mask], states, _drift_integral(estimator, t[mask])


def _timing_residuals(parts, tau: float, rho: float):
    """S(o_k) - int A(C) ds up to t0 + (t_k - t0) / (1 + rho) - tau at each reading: the commands' effect
    shifted by ``tau`` and the readings' clock corrected by ``rho``; with a drift model, less int D(W) ds
    too (along the estimator's states, its time scaled by 1 / (1 + rho)), which is otherwise most of the
    residual of a plant with a strong drift (a tank's outflow)."""
    t, cumulative, t_obs, states, drift = parts
    when = _commands_clock(t_obs, t[0], rho) - tau
    r = states - np.interp(when, t, cumulative)
    return t_obs, (r if drift is None else r - drift / (1.0 + rho))


def _timing_bins(t_obs, window: float, gap: float, runs=None) -> np.ndarray:
    """Window numbers of the readings: ``window`` time units each, a new one after every gap and at every run's
    start (``runs``: the run of each reading, or None)."""
    breaks = np.diff(t_obs) > gap
    if runs is not None:
        breaks |= np.diff(runs) != 0
    return np.unique(window_numbers(t_obs, window, breaks), return_inverse=True)[1]


def _timing_misfit(t_obs, r, bins) -> float:
    """Mean squared residual about a straight line in each window (windows of fewer than 4 readings left out)."""
    count = np.bincount(bins).astype(float)
    use = count[bins] >= 4
    def sums(v):
        return np.bincount(bins, weights=v, minlength=count.size)
    x = t_obs - (sums(t_obs) / np.maximum(count, 1))[bins]
    y = r - (sums(r) / np.maximum(count, 1))[bins]
    sxx, sxy, syy = sums(x * x), sums(x * y), sums(y * y)
    with np.errstate(invalid="ignore", divide="ignore"):
        rss = syy - np.where(sxx > 0, sxy * sxy / sxx, 0.0)
    keep = count >= 4
    n = float(np.count_nonzero(use))
    return float(np.sum(rss[keep]) / n) if n else math.nan


def timing_fit(estimator, events):
    """When do the readings respond to the commands? The best delay and clock rate, and their gains.

    The residual S(o_k) - int A(C) ds (what the sensor model says the state
    did beyond what the action model says the commands did) is smoothest, in
    windows of two median command holds with a line removed from each (a
    window never spans a gap of 10 median reading intervals nor a run's start), when the
    commands' effect is placed in time where it happens. Searched: a shift
    ``tau`` of the commands' effect (positive: the plant responds after the
    logged command, as a lagging actuator does; negative: the readings respond
    *before* the command was logged) over +/- max(10 median reading
    intervals, a quarter of the median command hold), and a clock rate ``rho``
    of the readings against the commands (0.02: the readings' clock runs 2 %
    fast) over +/- :data:`CLOCK_SEARCH` (5 %); first tau at rho = 0, then rho,
    then tau again.

    Returns
    -------
    dict or None
        ``tau`` (time units), ``rho``, ``tau_gain`` (the misfit at tau over
        that at 0, both at rho: below 1, the shift explains the readings
        better), ``rho_gain`` (the misfit at rho over that at 0, both at
        tau), ``dt`` (the median reading interval) and ``reach`` (the largest
        |tau| searched); None with fewer than two command levels or fewer
        than 50 readings.
    """
    events = _events(events)
    t = np.asarray(events.t, dtype=float)
    held = held_commands(events.command)
    if np.unique(held[~np.isnan(held)]).size < 2:
        return None
    mask = ~np.isnan(np.asarray(events.observation, dtype=float))
    t_obs = t[mask]
    if t_obs.size < 50:
        return None
    dt = float(np.median(np.diff(t_obs)))
    change = t[~np.isnan(np.asarray(events.command, dtype=float))]
    hold = float(np.median(np.diff(change))) if change.size > 1 else float(t[-1] - t[0])
    window = max(2.0 * hold, 20.0 * dt)
    reach = max(10.0 * dt, 0.25 * hold)
    taus = np.unique(np.r_[np.linspace(-reach, reach, 61), np.arange(-10, 11) * dt])
    rhos = np.linspace(-CLOCK_SEARCH, CLOCK_SEARCH, 41)

    parts = _timing_parts(estimator, events)
    bins = _timing_bins(t_obs, window, 10.0 * dt, _reading_runs(estimator, events))

    def misfit(tau, rho):
        return _timing_misfit(*_timing_residuals(parts, tau, rho), bins)

    def argmin(grid, scores):
        scores = np.asarray(scores, dtype=float)
        return None if not np.isfinite(scores).any() else float(grid[np.nanargmin(scores)])

    with np.errstate(all="ignore"):  # models whose residuals overflow leave no finite misfit: no timing
        tau = argmin(taus, [misfit(x, 0.0) for x in taus])
        rho = None if tau is None else argmin(rhos, [misfit(tau, x) for x in rhos])
        if rho is None:
            return None
        scores = [misfit(x, rho) for x in taus]
        tau = argmin(taus, scores)
        if tau is None:
            return None
        best, at_zero_tau, at_zero_rho = float(np.nanmin(scores)), misfit(0.0, rho), misfit(tau, 0.0)
    if not (np.isfinite(best) and best >= 0):
        return None
    return dict(tau=tau, rho=rho, dt=dt, reach=reach,
                tau_gain=best / at_zero_tau if at_zero_tau > 0 else math.nan,
                rho_gain=best / at_zero_rho if at_zero_rho > 0 else math.nan)


def reading_step_change(estimator, events, span: int = STEP_READINGS, tau: float = 0.0, rho: float = 0.0,
                        apart: bool = True):
    """The largest lasting jump of the readings that the commands do not explain, in robust sigmas.

    y_k = S(o_k) - int A(C) ds (- int D(W) ds with a drift model; see
    :func:`timing_fit`; with the commands' effect shifted by ``tau`` and the
    readings' clock corrected by ``rho``, so that a lagging actuator leaves no
    step at each command change); at each reading the mean of the next
    ``span`` values of y minus that of the previous ``span`` (each trimmed of
    its ``span // 5`` largest and smallest), leaving out spans that hold a gap
    (an interval of 10 median reading intervals: a restart, a blackout) or the
    start of a run (``runs_`` of an estimator fitted on a log of several runs). The
    largest |difference| over 1.4826 times the median absolute deviation of the
    differences (a robust sigma) is a level shift of the readings: a sensor
    knocked, recalibrated or swapped mid-run. With ``apart`` (the default) the
    differences whose two spans hold a command change (where the readings see
    it: shifted by ``tau``, on the readings' clock) get the robust sigma of
    those, the others of theirs (each where there are at least ``2 span`` of
    them, else the sigma of all): a plant's response to a command that the
    models miss makes steps at command changes, which are not the sensor's.

    Returns
    -------
    (float, float) or None
        The jump in robust sigmas and its time; None with too few readings.
    """
    events = _events(events)
    t_obs, y = _timing_residuals(_timing_parts(estimator, events), tau, rho)
    n, m = y.size, int(span)
    if n < 4 * m:
        return None
    dt = float(np.median(np.diff(t_obs)))
    from numpy.lib.stride_tricks import sliding_window_view

    trim = max(1, m // 5)  # a trimmed mean: robust to a few outliers, and not quantised as a median of quantised readings
    level = np.sort(sliding_window_view(y, m), axis=1)[:, trim : m - trim].mean(axis=1)  # level[i]: of y[i:i + m]
    k = np.arange(m, n - m + 1)
    jump = level[k] - level[k - m]
    longest = np.max(sliding_window_view(np.diff(t_obs), 2 * m - 1), axis=1)  # over y[k - m : k + m]
    ok = (longest[k - m] <= 10.0 * dt) & np.isfinite(jump)
    runs = _reading_runs(estimator, events)
    if runs is not None:  # nor the start of a run (the state restarts there)
        ok &= runs[k - m] == runs[k + m - 1]
    if np.count_nonzero(ok) < 2 * m:
        return None
    jump, k = jump[ok], k[ok]

    def robust_sigma(values):
        return 1.4826 * float(np.median(np.abs(values - np.median(values))))

    sigma = np.full(jump.size, robust_sigma(jump))
    if apart:
        held = held_commands(events.command)
        t = np.asarray(events.t, dtype=float)
        known = np.flatnonzero(~np.isnan(held))
        change = t[known[1:][np.diff(held[known]) != 0]]
        change = np.sort(t[0] + (change + tau - t[0]) * (1.0 + rho))  # where the readings see it
        lo, hi = t_obs[k - m], t_obs[k + m - 1]
        near = np.searchsorted(change, hi, side="right") > np.searchsorted(change, lo, side="left")
        for group in (near, ~near):
            if np.count_nonzero(group) >= 2 * m:
                sigma[group] = robust_sigma(jump[group])
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(sigma > 0, np.abs(jump) / sigma, np.where(jump != 0, math.inf, 0.0))
    i = int(np.argmax(z))
    return float(z[i]), float(t_obs[k[i]])
