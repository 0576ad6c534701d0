"""The robust option's clock check: readings stamped by a clock that runs fast or slow against the commands'.

A logger that stamps the readings from one clock and the commands from another (a camera's frame
counter against the controller's timer) sees the two drift apart: with the readings' clock running a
fraction rho fast, a reading taken t seconds into the run is logged at t0 + (1 + rho) t, and the
later the reading the later it seems to answer the commands. No model of the plant fits such a log
well. With ``robust=True``, ``fit`` (of :class:`~asami_prob.estimators.ClassicASAMI` and
:class:`~asami_prob.estimators.KalmanASAMI`) then:

1. fits the log as logged;
2. estimates rho from that fit (:func:`clock_rate`): the rate that makes the residual
   S(o_k) - int A(C) ds, the state the sensor model reads less the state the action model integrates
   from the commands, smoothest over the run (a delay tau >= 0 of the plant's response searched with
   it, a lag being no clock's fault);
3. when the rate is significant (:func:`significant`: at least :data:`CLOCK_RATE` (0.5 %), the
   misfit at most :data:`CLOCK_GAIN` (0.9) times the best on one clock, not at the search's edge
   :data:`CLOCK_SEARCH` (5 %)), fits again on the readings' times mapped onto the commands' clock
   (:func:`on_commands_clock`), and checks that fit's clock in turn, up to :data:`MAX_REFITS` (2)
   refits, the rates compounding: the first fit's models are the faulty log's and find 1-1.75 % for
   2 %. On the fault suite's tuning seeds 5000-5009 (Aibo, temperature block, throttle; robust
   classic and Kalman, the 2 % fast clock) 35/60 fits succeed without the check, 56/60 with one
   refit, 57/60 with two; the clean logs' 59/60 with or without it
   (``python benchmarks/clock_check.py --jobs 2 --trials 10``). The check costs 0.01-0.03 s a fit
   on a clean log (the robust Kalman estimator's mean fit there 0.024 -> 0.034 s on the temperature
   block, 0.053 -> 0.083 s on the throttle; classic ASAMI's, 0.4-1 s, within the machine's noise),
   and one more fit per refit.

The estimator's ``clock_rate_`` is the rate its final fit used (0.0: none found; None: not checked,
without ``robust`` or with a drift model, whose int D(W) ds this residual leaves out), and a
:class:`~asami_prob.screening.FitWarning` says when it is not 0. The thresholds are those of
``diagnose``'s ``clock-drift`` warning (:mod:`asami_prob.warnings_rules`, chosen there on the
warning corpus's tuning seeds 5000-5002), where the same residual is judged; the compiled kernels are
untouched (this runs at the fit level, around the replay). What it costs and gains:
docs/fault_suite_new_faults.md.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..log import Events, held_commands
from ..log.clock import CLOCK_GAIN, CLOCK_RATE, CLOCK_SEARCH, clocks_apart, commanded_rate, commands_clock, cumulative  # noqa: F401
from ..log.clock import window_numbers
from ..screening import FitWarning
from .base import as_events

__all__ = ["CLOCK_SEARCH", "CLOCK_RATE", "CLOCK_GAIN", "MAX_REFITS", "clock_rate", "significant",
           "on_commands_clock", "fit_on_commands_clock"]

#: The most refits on a corrected clock after the first fit.
MAX_REFITS = 2


def on_commands_clock(events: Events, rho: float) -> Events:
    """The events with each reading's time mapped onto the commands' clock: t0 + (t - t0) / (1 + rho).

    Commands keep their times; rows are merged back in time order (a row that held both a command
    and a reading becomes two; at equal times the command comes first). ``rho`` = 0 returns the
    events as given.

    Examples
    --------
    >>> e = Events(np.array([0.0, 1.0, 2.04]), np.array([1.0, 2.0, np.nan]), np.array([5.0, 6.0, 7.0]))
    >>> c = on_commands_clock(e, 0.02)
    >>> c.t.round(6).tolist(), c.command.tolist()[:3]
    ([0.0, 0.0, 0.980392, 1.0, 2.0], [1.0, nan, nan])
    """
    if rho == 0:
        return events
    t, command, observation = (np.asarray(v, dtype=float) for v in (events.t, events.command, events.observation))
    has_command, has_reading = ~np.isnan(command), ~np.isnan(observation)
    t0 = float(t[0])
    t_reading = commands_clock(t[has_reading], t0, rho)
    n_c, n_o = int(has_command.sum()), int(has_reading.sum())
    times = np.concatenate([t[has_command], t_reading])
    order = np.lexsort((np.r_[np.zeros(n_c), np.ones(n_o)], times))  # commands first at equal times
    return Events(times[order], np.r_[command[has_command], np.full(n_o, np.nan)][order],
                  np.r_[np.full(n_c, np.nan), observation[has_reading]][order])


def _misfits(t, integral, t_obs, states, bounds, taus, rhos) -> np.ndarray:
    """The misfit at each (tau, rho) pair: the mean squared residual S(o) - int A(C) about a line in each window.

    ``bounds``: the first reading of each window (the windows are runs of consecutive readings), each
    of 4 readings or more.
    """
    when = commands_clock(t_obs[None, :], t[0], rhos[:, None]) - taus[:, None]
    r = states[None, :] - np.interp(when.ravel(), t, integral).reshape(when.shape)
    count = np.diff(np.r_[bounds, t_obs.size]).astype(float)
    x = t_obs - np.repeat(np.add.reduceat(t_obs, bounds) / count, count.astype(int))  # centred in its window
    sxx = np.add.reduceat(x * x, bounds)
    sy, sxy = np.add.reduceat(r, bounds, axis=1), np.add.reduceat(r * x, bounds, axis=1)
    syy = np.add.reduceat(r * r, bounds, axis=1)
    rss = syy - sy * sy / count - np.where(sxx > 0, sxy * sxy / np.where(sxx > 0, sxx, 1.0), 0.0)
    return rss.sum(axis=1) / float(count.sum())


def clock_rate(sensor, action, events: Events):
    """The readings' clock rate against the commands' that the models explain best: (rho, gain) or None.

    The residual S(o_k) - int A(C) ds at each reading (``sensor``, ``action``: the fitted models)
    is made smoothest, in windows of two median command holds (at least 20 reading intervals; a
    new window after a gap of 10 intervals) with a line removed from each, over a shift tau of the
    commands' effect in [0, max(10 reading intervals, a quarter hold)] (21 values; a plant's lag) and
    rho over +/- :data:`CLOCK_SEARCH` (41 values): tau at rho = 0, then rho, then tau again. ``gain``
    is the misfit at (tau, rho) over the best at rho = 0. None with fewer than two command levels,
    fewer than 50 readings, or models whose residual is not finite.
    """
    t, command, observation = (np.asarray(v, dtype=float) for v in (events.t, events.command, events.observation))
    held = held_commands(command)
    if np.unique(held[~np.isnan(held)]).size < 2:
        return None
    mask = ~np.isnan(observation)
    t_obs = t[mask]
    if t_obs.size < 50:
        return None
    with np.errstate(all="ignore"):
        rate = commanded_rate(action, held)
        if not np.isfinite(rate).all():  # (cumulative reads a NaN rate as 0: a model not finite has no clock)
            return None
        integral = cumulative(t, rate)  # int A(C) ds, C held between events
        states = np.asarray(sensor(observation[mask]), dtype=float)
        if not (np.isfinite(integral).all() and np.isfinite(states).all()):
            return None
        dt = float(np.median(np.diff(t_obs)))
        change = t[~np.isnan(command)]
        hold = float(np.median(np.diff(change))) if change.size > 1 else float(t[-1] - t[0])
        window, reach = max(2.0 * hold, 20.0 * dt), max(10.0 * dt, 0.25 * hold)
        raw = window_numbers(t_obs, window, np.diff(t_obs) > 10.0 * dt)
        bounds = np.flatnonzero(np.r_[True, raw[1:] != raw[:-1]])  # the windows: runs of one window number
        count = np.diff(np.r_[bounds, raw.size])
        keep = np.repeat(count >= 4, count)  # windows of fewer than 4 readings left out
        t_obs, states = t_obs[keep], states[keep]
        bounds = np.flatnonzero(np.r_[True, raw[keep][1:] != raw[keep][:-1]])
        if t_obs.size < 4:
            return None
        taus, rhos = np.linspace(0.0, reach, 21), np.linspace(-CLOCK_SEARCH, CLOCK_SEARCH, 41)

        def best(grid_tau, grid_rho):
            scores = _misfits(t, integral, t_obs, states, bounds, grid_tau, grid_rho)
            if not np.isfinite(scores).any():
                return None
            i = int(np.nanargmin(scores))
            return float(grid_tau[i]), float(grid_rho[i]), float(scores[i])

        found = best(taus, np.zeros(taus.size))  # tau on one clock, then rho at that tau, then tau again
        on_one_clock = None if found is None else found[2]
        found = None if found is None else best(np.full(rhos.size, found[0]), rhos)
        found = None if found is None else best(taus, np.full(taus.size, found[1]))
        if found is None:
            return None
    if not on_one_clock > 0:
        return None
    return found[1], found[2] / on_one_clock


def significant(found) -> bool:
    """Whether a :func:`clock_rate` result is a clock running apart: |rho| >= :data:`CLOCK_RATE`, gain <=
    :data:`CLOCK_GAIN`, and rho not at the search's edge."""
    return found is not None and clocks_apart(*found)


def fit_on_commands_clock(estimator, fit_once, log, progress=None, screening=None, runs=None):
    """``fit_once(log, progress, screening, runs)``, then with ``robust=True`` the clock check and refits above.

    Without ``robust`` (or with a drift model, or on a log of several runs, whose clocks may
    each have restarted) the fit is ``fit_once``'s, unchanged, and ``clock_rate_`` is None.
    ``progress`` runs from 0 to 1 again for each refit.
    """
    fit_once(log, progress, screening, runs)
    estimator.clock_rate_ = None
    if not getattr(estimator, "robust", False) or getattr(estimator, "drift", None) is not None:
        return estimator
    if len(getattr(estimator, "runs_", ())) > 1:
        return estimator
    events = as_events(log)
    rho, fitted = 0.0, events
    for _ in range(MAX_REFITS):
        found = clock_rate(estimator.sensor_model, estimator.action_model, fitted)
        if not significant(found):
            break
        rho = (1.0 + rho) * (1.0 + found[0]) - 1.0
        fitted = on_commands_clock(events, rho)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FitWarning)  # the first fit's warnings were given; the last is below
            fit_once(fitted, progress, screening)
    estimator.clock_rate_ = rho
    if rho != 0:
        warnings.warn(FitWarning(
            f"fit: the readings' clock runs {100 * rho:+.3g} % against the commands' (robust): fitted on the "
            f"readings' times t0 + (t - t0) / {1 + rho:.6g} (clock_rate_)"), stacklevel=3)
    return estimator
