"""How far each sensor of a several-sensor fit disagrees with the others (issue 27), without ground truth.

A fitted filter of several sensors (:class:`~asami_prob.estimators.several.SeveralSensorKalman`)
holds one learned model per sensor, S_k, all in the one state's units. Where two sensors read at
nearby times, S_k(o_k) and S_j(o_j) are two estimates of one state: their difference is the
models' misfit and the readings' noise while both sensors are sound, and it changes when one of
them is biased, frozen or noisy from some time on.

:func:`sensor_disagreement` compares, at each reading of sensor k, S_k(o_k) with each other
sensor's S_j interpolated linearly between two readings of j that bracket it within ``max_gap``
seconds (so only where both sensors read: where their ranges overlap). For each other sensor j it
finds the time that splits the differences d_kj into the two most different parts,

    shift_kj = max over splits tau of |med(d before) - med(d after)| + |sigma(d before) - sigma(d after)|,

sigma the robust spread (1.4826 MAD) of the part's consecutive increments over sqrt 2 (so that a
part that mixes two levels is not counted as spread), each part at least ``min_side`` comparisons
and a tenth of them; sensor k's ``shift`` is the smallest over the others (a faulty sensor
disagrees with every other one, a sound one only with the faulty one). A bias moves the median, a
noisy sensor the spread. (A frozen sensor's repeated readings are mostly skipped by the fit's
screening, :mod:`asami_prob.screening`, before any model sees them.)

Which sensor changed: with three or more, the one whose shift is at least :data:`CLEAR` times
every other's. With two the shift is symmetric (d_camera = -d_ir), and the only other witness is
the action model: each sensor's readings against dead reckoning, z_k(t) = S_k(o_k(t)) - int_0^t
A(C) ds. A change of spread is told apart by the spread of each sensor's own increments of z_k
after the split over that before (the noisy sensor's grows); a change of level is not: z_k jumps
at every change of command by as much as a bias (the action model's own lag and misfit), so
between two sensors a bias is reported for the pair (``worst`` None). Pure: reads the log's times,
commands and readings and the estimator's models, never ``log.state``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .log import held_commands
from .warnings_rules import _cumulative

__all__ = ["SensorDisagreement", "Disagreement", "sensor_disagreement", "robust_spread", "largest_split", "sharp_jump"]

#: Seconds within which two readings of another sensor must bracket a reading to be compared with it.
MAX_GAP = 0.25
#: The fewest comparisons on each side of a split.
MIN_SIDE = 20
#: Seconds on each side of the split within which each sensor's residuals against dead reckoning are compared.
SIDE = 1.0
#: Each side of a split holds at least this fraction of the comparisons (and ``min_side``).
MIN_FRACTION = 0.1
#: A sensor is named when its evidence is at least this many times the next sensor's.
CLEAR = 1.5
#: Candidate splits tried (evenly spaced in the comparisons).
SPLITS = 60


class SensorDisagreement(NamedTuple):
    """One sensor's disagreement with the others (state units: the estimator's; times: s from the log's start).

    Attributes
    ----------
    name : str
    n_compared : int
        Readings of this sensor compared with another's (0: it never read where another did).
    median : float
        Median of d = S_k(o_k) - S_others: the sensor's offset against the others.
    spread : float
        Robust spread (1.4826 MAD) of d.
    shift : float
        The largest change of d across one split (median change + spread change), for each other
        sensor apart; the smallest of those (the sensor disagrees with every other one).
    relative : float
        ``shift`` over the width of the learned state range.
    at : float
        The split's time (NaN when there are too few comparisons).
    own_change : float
        What this sensor's own readings against dead reckoning did at the change (the split of the
        sensor whose ``shift`` is largest). A change of level: the sharpest jump of its own
        (:func:`sharp_jump`, medians of ``side`` s either side, between the last comparison before
        ``at`` and ``at``) as a fraction of the level change (about 1: it jumped; NaN: it did not
        read across the change). A change of spread: the robust spread of its increments after
        ``at`` over that before.
    """

    name: str
    n_compared: int
    median: float
    spread: float
    shift: float
    relative: float
    at: float
    own_change: float


class Disagreement(NamedTuple):
    """:func:`sensor_disagreement`'s result: one :class:`SensorDisagreement` per sensor, and who changed.

    Attributes
    ----------
    sensors : dict of str to SensorDisagreement
    state_width : float
        Width of the learned state range (all sensors' models over their readings).
    worst : str or None
        The sensor named as the one that changed; None when it is not told apart. Three or more
        sensors: the one whose ``shift`` is at least :data:`CLEAR` times every other's (the others
        agree among themselves). Two sensors: a change of spread (a sensor got noisy) is the one
        whose ``own_change`` is at least :data:`CLEAR` times the other's; a change of level (a bias)
        between two sensors is symmetric, and the action model is no witness at that scale: None.
    relative : float
        The largest ``relative`` shift (NaN: nothing compared).
    at : float
        Its split's time.
    first : str or None
        The sensor with the largest ``shift`` (with two sensors either, the shift being symmetric).
    """

    sensors: dict
    state_width: float
    worst: str | None
    relative: float
    at: float
    first: str | None = None


def robust_spread(values: np.ndarray) -> float:
    """1.4826 times the median absolute deviation (the standard deviation of normal values); NaN if empty."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return math.nan
    return 1.4826 * float(np.median(np.abs(values - np.median(values))))


def _change(before: np.ndarray, after: np.ndarray) -> float:
    """|median change| + |change of the increments' robust spread / sqrt 2| (a level mixed in moves no spread)."""
    spread = [robust_spread(np.diff(part)) / math.sqrt(2.0) if part.size > 1 else 0.0 for part in (before, after)]
    return abs(float(np.median(after) - np.median(before))) + abs(spread[1] - spread[0])


def largest_split(t: np.ndarray, d: np.ndarray, min_side: int = MIN_SIDE, splits: int = SPLITS) -> tuple[float, float]:
    """The split of the series ``d`` (times ``t``, increasing) into the two most different parts.

    Parameters
    ----------
    t, d : ndarray, shape (n,)
    min_side : int
        The fewest values on each side.
    splits : int
        Candidate splits, evenly spaced over the admissible ones.

    Returns
    -------
    change : float
        |median change| + |robust spread change| (of the increments) at the best split (NaN: n < 2 min_side).
    at : float
        The time of the first value after the split (NaN likewise).

    Examples
    --------
    >>> t = np.arange(100.0)
    >>> d = np.where(t < 60, 0.0, 1.0) + 0.01 * np.sin(t)
    >>> change, at = largest_split(t, d)
    >>> round(change, 1), 55 <= at <= 65
    (1.0, True)
    """
    n = d.size
    min_side = max(min_side, int(MIN_FRACTION * n))
    if n < 2 * min_side:
        return math.nan, math.nan
    candidates = np.unique(np.linspace(min_side, n - min_side, max(2, splits)).astype(int))
    changes = [_change(d[:i], d[i:]) for i in candidates.tolist()]
    best = int(np.argmax(changes))
    return float(changes[best]), float(t[candidates[best]])


def sharp_jump(t: np.ndarray, z: np.ndarray, low: float, high: float, window: float, least: int = 3) -> float:
    """The largest |median of z over (s - window, s) - median over [s, s + window)| at the times s in [low, high].

    Each side needs ``least`` values; NaN where no time has them (the series did not run across).

    Examples
    --------
    >>> t = np.arange(0.0, 10.0, 0.1)
    >>> round(sharp_jump(t, np.where(t >= 5, 2.0, 0.0) + 0.1 * t, 4.0, 6.0, 0.5), 1)   # the step, not the drift
    2.0
    """
    best = math.nan
    for s in t[(t >= low) & (t <= high)].tolist():
        before = z[(t > s - window) & (t < s)]
        after = z[(t >= s) & (t < s + window)]
        if before.size >= least and after.size >= least:
            jump = abs(float(np.median(after) - np.median(before)))
            best = jump if not jump <= best else best
    return best


def _increment_spread(t: np.ndarray, z: np.ndarray, gap: float = 0.5) -> float:
    """Robust spread of the increments of z between readings at most ``gap`` s apart (NaN: none)."""
    close = np.diff(t) <= gap
    return robust_spread(np.diff(z)[close]) if close.any() else math.nan


def _compare(t_k, s_k, t_j, s_j, max_gap):
    """S_j interpolated at the times of k that two readings of j bracket within ``max_gap``: (mask over k, values)."""
    if t_j.size < 2 or t_k.size == 0:
        return np.zeros(t_k.size, dtype=bool), np.empty(0)
    right = np.searchsorted(t_j, t_k, side="left")
    inside = (right > 0) & (right < t_j.size)
    r = np.clip(right, 1, t_j.size - 1)
    left = r - 1
    exact = (right < t_j.size) & (t_j[np.minimum(right, t_j.size - 1)] == t_k)
    ok = (inside & (t_k - t_j[left] <= max_gap) & (t_j[r] - t_k <= max_gap)) | exact
    values = np.interp(t_k[ok], t_j, s_j)
    return ok, values


def _readings(estimator, log):
    """Each sensor's reading times (s from the log's start) and S_k(o) there, and the dead reckoning at them."""
    events = log.sensor_events() if hasattr(log, "sensor_events") else log
    t = np.asarray(events.t, dtype=float)
    t0 = float(t[0])
    command = np.asarray(events.command, dtype=float)
    held = held_commands(command)
    known = ~np.isnan(held)
    rate = np.zeros(t.size)
    rate[known] = np.asarray(estimator.action_model(held[known]), dtype=float)
    cumulative = _cumulative(t, rate)
    models = estimator.sensor_models
    out = {}
    for name, model in models.items():
        k = events.names.index(name)
        read = (np.asarray(events.sensor) == k) & ~np.isnan(events.observation)
        report = getattr(estimator, "fit_report_", None)
        observation = np.asarray(events.observation, dtype=float)[read]
        tk = t[read]
        if isinstance(report, dict) and name in report and report[name] is not None:
            own = events.of(name)
            kept = report[name].apply(own) if np.array_equal(np.asarray(own.t, dtype=float), report[name].t) else own
            good = ~np.isnan(kept.observation)
            tk = np.asarray(kept.t, dtype=float)[good]
            observation = np.asarray(kept.observation, dtype=float)[good]
        s = np.asarray(model(observation), dtype=float)
        out[name] = (tk - t0, s, s - np.interp(tk, t, cumulative))
    return out


def sensor_disagreement(estimator, log, max_gap: float = MAX_GAP, min_side: int = MIN_SIDE,
                        side: float = SIDE) -> Disagreement:
    """Each sensor's robust disagreement with the others where they read at nearby times (see the module).

    Parameters
    ----------
    estimator : fitted estimator of several sensors
        With ``sensor_models`` (a dict of sensor names to models, all in the one state's units)
        and ``action_model``; e.g. ``KalmanASAMI(sensors={...}, action=...).fit(log)``.
    log : Log or SensorEvents
        The log it was fitted on (its ``state`` is never read).
    max_gap : float
        Seconds within which two readings of another sensor must bracket a reading.
    min_side : int
        The fewest comparisons on each side of a split.
    side : float
        Seconds on each side of the split within which each sensor's readings are compared against
        dead reckoning.

    Returns
    -------
    Disagreement

    Examples
    --------
    >>> from asami_prob.estimators import KalmanASAMI
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import TwoSensorAibo
    >>> log = TwoSensorAibo().simulate(duration=60.0, seed=1)
    >>> kf = KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(3)}, action=Polynomial(4)).fit(log)
    >>> found = sensor_disagreement(kf, log)
    >>> sorted(found.sensors), found.sensors["ir"].n_compared > 100
    (['camera', 'ir'], True)
    """
    readings = _readings(estimator, log)
    names = list(readings)
    values = np.concatenate([s for _, s, _ in readings.values()])
    values = values[np.isfinite(values)]
    width = float(np.ptp(values)) if values.size else math.nan
    pooled, pairs = {}, {}
    for name in names:
        t_k, s_k, _ = readings[name]
        times, diffs = [], []
        for other in names:
            if other == name:
                continue
            t_j, s_j, _ = readings[other]
            ok, interpolated = _compare(t_k, s_k, t_j, s_j, max_gap)
            pairs[name, other] = (t_k[ok], s_k[ok] - interpolated)
            times.append(t_k[ok])
            diffs.append(s_k[ok] - interpolated)
        t_all = np.concatenate(times) if times else np.empty(0)
        d_all = np.concatenate(diffs) if diffs else np.empty(0)
        order = np.argsort(t_all, kind="stable")
        pooled[name] = (t_all[order], d_all[order])
    pair_splits = {pair: largest_split(*pairs[pair], min_side=min_side) for pair in pairs}
    splits, partner = {}, {}
    for name in names:  # a sensor's shift: the smallest over the others (it disagrees with every one of them)
        mine = [(pair_splits[name, other], other) for other in names if other != name
                and math.isfinite(pair_splits[name, other][0])]
        if mine:
            (splits[name], partner[name]) = min(mine, key=lambda item: item[0][0])
        else:
            splits[name], partner[name] = (math.nan, math.nan), None
    finite = [name for name in names if math.isfinite(splits[name][0])]
    if not finite:
        sensors = {name: SensorDisagreement(name, int(pooled[name][1].size), math.nan, math.nan, math.nan,
                                            math.nan, math.nan, math.nan) for name in names}
        return Disagreement(sensors, width, None, math.nan, math.nan, None)
    first = max(finite, key=lambda name: splits[name][0])
    at = splits[first][1]
    t_d, d_first = pairs[first, partner[first]]
    after_split = t_d >= at
    level = abs(float(np.median(d_first[after_split]) - np.median(d_first[~after_split])))
    spread_change = abs(
        _increment_spread(t_d[after_split], d_first[after_split], math.inf)
        - _increment_spread(t_d[~after_split], d_first[~after_split], math.inf)) / math.sqrt(2.0)
    previous = float(t_d[~after_split][-1])  # the change happened between the last comparison before and `at`
    sensors = {}
    for name in names:
        t_k, _, z_k = readings[name]
        d = pooled[name][1]
        if level >= spread_change:  # a level: the share of it that a sharp jump of this sensor's own explains
            jump = sharp_jump(t_k, z_k, previous - side, at + side, side)
            own = jump / level if level > 0 else math.nan
        else:  # a spread: how much noisier this sensor's own increments got
            own = _increment_spread(t_k[t_k >= at], z_k[t_k >= at]) / _increment_spread(t_k[t_k < at], z_k[t_k < at])
        shift, split_at = splits[name]
        sensors[name] = SensorDisagreement(
            name, int(d.size), float(np.median(d)) if d.size else math.nan, robust_spread(d), shift,
            shift / width if width > 0 else math.nan, split_at, float(own))
    worst = None
    if len(names) > 2:  # the others agree among themselves: the one whose pooled difference moved most
        ranked = sorted(finite, key=lambda name: splits[name][0], reverse=True)
        if len(ranked) < 2 or splits[ranked[0]][0] >= CLEAR * splits[ranked[1]][0]:
            worst = ranked[0]
    else:
        owned = sorted((name for name in names if math.isfinite(sensors[name].own_change)),
                       key=lambda name: sensors[name].own_change, reverse=True)
        if level < spread_change and len(owned) == 2 and (
                sensors[owned[0]].own_change >= CLEAR * sensors[owned[1]].own_change):
            worst = owned[0]  # a spread: the one whose own increments got noisier
        # a level between two sensors is not told apart: the action model's dead reckoning moves at every
        # change of command by as much as a bias jump (tuning seeds 101-104: the right sensor 8 of 20)
    return Disagreement(sensors, width, worst, sensors[first].relative, at, first)
