"""Logs made of several runs: where each run starts, and the readings of each.

A real log is often several runs of one machine: it was restarted, or moved by hand, between
them, so the state at a run's start has nothing to do with the state at the previous run's end,
while the sensor and the actuator are the same. A log says so in two ways:

* a ``segment`` column (:class:`~asami_prob.Log`'s ``segment``): a label per event, NaN (an empty
  cell) where the event continues the previous event's run; a run starts wherever the label
  changes;
* a gap in time, when the screening is told that a gap restarts the run
  (:class:`~asami_prob.screening.Screening`'s ``gap_restarts``, off by default).

``fit`` restarts the state at each run's first event and keeps the models learning
(:meth:`~asami_prob.estimators.base.StreamingEstimator.fit`); :func:`asami_prob.predict` starts each
run's free run from that run's own first readings.
"""

from __future__ import annotations

import numpy as np

__all__ = ["segment_starts", "run_labels", "run_starts_of", "reading_runs", "run_slices", "labels_from_starts"]


def segment_starts(segment, n: int) -> np.ndarray:
    """The index of each run's first event from per-event labels (NaN: continues the previous run).

    Parameters
    ----------
    segment : array_like of shape (n,), or None
        The run labels; None: one run.
    n : int
        The number of events.

    Returns
    -------
    ndarray of int
        Increasing, starting with 0.

    Examples
    --------
    >>> segment_starts([1, np.nan, 1, 2, np.nan, 1], 6).tolist()
    [0, 3, 5]
    >>> segment_starts(None, 4).tolist()
    [0]
    """
    if segment is None:
        return np.zeros(1, dtype=int)
    labels = np.asarray(segment, dtype=float)
    if labels.shape != (n,):
        raise ValueError(f"the run labels have shape {labels.shape}, the log has {n} events")
    given = np.flatnonzero(~np.isnan(labels))
    if given.size == 0:
        return np.zeros(1, dtype=int)
    values = labels[given]
    changes = given[1:][values[1:] != values[:-1]]
    return np.r_[0, changes].astype(int)


def run_labels(log):
    """The ``segment`` labels of a :class:`~asami_prob.Log` (None for Events or a log without them)."""
    return getattr(log, "segment", None)


def run_starts_of(log, runs=None, n: int | None = None) -> np.ndarray:
    """The runs' first events: from ``runs`` (labels per event, as a ``segment`` column), else the log's ``segment``."""
    labels = run_labels(log) if runs is None else runs
    size = n if n is not None else len(np.asarray(getattr(log, "t")))
    return segment_starts(labels, size)


def run_slices(starts, n: int) -> list[slice]:
    """The events of each run, as slices of the log's rows."""
    bounds = list(np.asarray(starts, dtype=int)) + [n]
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def reading_runs(starts, observation) -> np.ndarray:
    """The run of each reading (the events with a finite ``observation``), 0 for the first run.

    Examples
    --------
    >>> reading_runs([0, 3], np.array([1.0, np.nan, 2.0, 3.0, 4.0])).tolist()
    [0, 0, 1, 1]
    """
    observation = np.asarray(observation, dtype=float)
    run = np.searchsorted(np.asarray(starts, dtype=int), np.arange(observation.size), side="right") - 1
    return run[np.isfinite(observation)]


def labels_from_starts(starts, n: int) -> np.ndarray | None:
    """Run labels 0, 1, ... per event from each run's first event (None for one run): ``fit``'s ``runs=``."""
    starts = np.asarray(starts, dtype=int)
    if starts.size <= 1:
        return None
    first = np.zeros(n)
    first[starts[1:]] = 1.0
    return np.cumsum(first)
