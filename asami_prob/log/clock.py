"""The readings' clock against the commands': the time-axis arithmetic written once.

Two parts of the library judge a log's clocks from the same residual, S(o_k) - int A(C) ds, the
state the sensor model reads less the state the action model integrates from the commands: the
``clock-drift`` warning (:mod:`asami_prob.warnings_rules`, :mod:`asami_prob.timing`) and the
robust fit's clock check (:mod:`asami_prob.estimators.robust_timing`). The pieces they share, and
the thresholds that say when two clocks run apart, are here, below both.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CLOCK_SEARCH", "CLOCK_RATE", "CLOCK_GAIN", "commanded_rate", "commands_clock", "cumulative",
           "window_numbers", "clocks_apart"]

#: The readings' clock rate searched, +/- this fraction.
CLOCK_SEARCH = 0.05
#: The least |clock rate| of the readings against the commands that counts.
CLOCK_RATE = 0.005
#: The misfit at the best clock rate over that on the commands' clock, at most.
CLOCK_GAIN = 0.9


def commanded_rate(action, held: np.ndarray) -> np.ndarray:
    """A(C) at each event, C the command in force there (``held``, :func:`asami_prob.log.held_commands`; 0 before the first)."""
    known = ~np.isnan(held)
    rate = np.zeros(held.size)
    rate[known] = action(held[known])
    return rate


def commands_clock(t: np.ndarray, t0: float, rho):
    """Readings' times ``t`` on the commands' clock, the readings' running ``rho`` fast from ``t0``:
    t0 + (t - t0) / (1 + rho) (``t`` and ``rho`` broadcast).

    >>> float(commands_clock(np.array([10.2]), 0.0, 0.02)[0])
    10.0
    """
    return t0 + (t - t0) / (1.0 + rho)


def cumulative(t: np.ndarray, rate_at_event: np.ndarray) -> np.ndarray:
    """int_{t_0}^{t_k} r(s) ds at each event, r held from each event to the next (0 where NaN)."""
    rate = np.nan_to_num(rate_at_event, nan=0.0)
    if rate.ndim == 1:
        return np.concatenate([[0.0], np.cumsum(np.diff(t) * rate[:-1])])
    return np.vstack([np.zeros((1, rate.shape[1])), np.cumsum(np.diff(t)[:, None] * rate[:-1], axis=0)])


def window_numbers(t_obs: np.ndarray, window: float, breaks: np.ndarray) -> np.ndarray:
    """The window of each reading: ``window`` time units each, counted again after every break.

    ``breaks``: shape (n - 1,), True where a new stretch starts after a reading (a gap, a run's start).
    Numbers increase along the readings; distinct stretches never share one.

    >>> window_numbers(np.array([0.0, 1.0, 2.0, 10.0, 11.0]), 2.0, np.array([False, False, True, False])).tolist()
    [0, 0, 1, 7, 7]
    """
    run = np.concatenate([[0], np.cumsum(breaks)])
    starts = t_obs[np.r_[0, np.flatnonzero(breaks) + 1]]
    return run * (2 + int((t_obs[-1] - t_obs[0]) / window)) + np.floor((t_obs - starts[run]) / window).astype(int)


def clocks_apart(rho: float, gain: float, rate: float = CLOCK_RATE, max_gain: float = CLOCK_GAIN) -> bool:
    """Whether a clock rate found is two clocks running apart: |rho| at least ``rate``, its misfit at most
    ``max_gain`` times that on one clock, and rho not at the search's edge (+/- :data:`CLOCK_SEARCH`).

    The 1e-12: the search grid's +0.005 is 0.0049999999999999975, its -0.005 -0.0050000000000000044.

    >>> clocks_apart(0.02, 0.5), clocks_apart(0.002, 0.5), clocks_apart(0.05, 0.5), clocks_apart(0.02, 0.95)
    (True, False, False, False)
    """
    return abs(rho) >= rate - 1e-12 and gain <= max_gain and abs(rho) < CLOCK_SEARCH - 1e-12
