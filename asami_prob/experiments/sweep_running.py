"""Running a sweep's trials: the picklable task, its rows, batches, and the executors.

Trials are streamed: the tasks are made as the executor takes them and at
most a window of batches is in flight at once, so a sweep of a million seeds
starts at once and holds only what it runs.
"""

from __future__ import annotations

import math
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Executor, wait
from dataclasses import dataclass
from itertools import islice
from typing import Iterable, Iterator

import numpy as np

from ..evaluation import SuccessCriteria, evaluate
from .protocol import Fresh
from .trials import TrialSpec, run_batch, run_trial

__all__ = ["run_task", "run_tasks"]

#: Batches in flight per worker (enough to keep every worker busy, few enough to stream).
IN_FLIGHT_PER_WORKER = 4


@dataclass(frozen=True)
class _Task:
    """One trial to run; picklable (for process executors and dask)."""

    key: tuple  # KEY_COLUMNS order
    domain: object
    make: Fresh
    seed: object
    duration: float
    criteria: SuccessCriteria
    trial: dict  # the trial columns known before running: key, params, floors


def _snapshot_models(estimator) -> dict:
    """The snapshot models of a fitted estimator (no truth read here)."""
    history = getattr(estimator, "history", None)
    snapshots = history.snapshots if history is not None else []
    return {"snapshot_models": [(s.t, s.sensor_model, s.action_model) for s in snapshots]}


def _finite(x) -> float:
    x = float(x)
    return x if math.isfinite(x) else math.nan


def _spec(task: _Task) -> TrialSpec:
    return TrialSpec(task.domain, task.make, task.duration, task.seed, label=task.key[0],
                     criteria=task.criteria, measure=_snapshot_models)


def run_task(task: _Task) -> tuple[dict, list[dict]]:
    """Run one trial: (trial columns, snapshot rows). Module level, so it pickles."""
    start = time.perf_counter()
    try:
        result = run_trial(_spec(task))
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        # a trial whose fit or models raise is a failed trial, recorded with its reason (the sweep
        # goes on): for example a run too short for classic ASAMI to have an action model
        nan = math.nan
        final = dict(snapshot=0, final=True, t=float(task.duration), sensor_error=nan, action_error=nan,
                     scale_consistency=nan, success=False)
        trial = dict(task.trial, fit_seconds=nan, trial_seconds=time.perf_counter() - start, n_observations=0,
                     success=False, reason=f"the trial raised {type(exc).__name__}: {exc}",
                     sensor_oracle_error=nan, action_oracle_error=nan, sensor_oracle_ratio=nan,
                     action_oracle_ratio=nan, oracle_reason="the trial raised")
        return trial, [final]
    return _rows(task, result, time.perf_counter() - start)


def run_tasks(tasks: list) -> list[tuple[dict, list[dict]]]:
    """Run a batch of trials of one configuration on one domain, fitted by ``fit_many``.

    The same rows as :func:`run_task` on each (``trial_seconds`` is each trial's share of the
    batch's time). Where any trial of the batch raises, the batch is run again trial by trial,
    so that only the trials that raise are recorded as failures.
    """
    start = time.perf_counter()
    try:
        results = run_batch([_spec(task) for task in tasks])
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        return [run_task(task) for task in tasks]
    share = (time.perf_counter() - start) / len(tasks)
    return [_rows(task, result, share) for task, result in zip(tasks, results)]


def _rows(task: _Task, result, trial_seconds: float) -> tuple[dict, list[dict]]:
    """A finished trial's columns and its snapshot rows."""
    truth = task.domain.ground_truth()
    snapshots = []
    models = result.extra.get("snapshot_models", [])
    for i, (t, sensor_model, action_model) in enumerate(models):
        if sensor_model is None or action_model is None:
            row = dict(t=t, sensor_error=math.nan, action_error=math.nan, scale_consistency=math.nan, success=False)
        else:
            e = evaluate(sensor_model, action_model, truth, task.criteria)
            row = dict(t=t, sensor_error=_finite(e.sensor_error), action_error=_finite(e.action_error),
                       scale_consistency=_finite(e.scale_consistency), success=bool(e.success))
        snapshots.append(dict(row, snapshot=i, final=False))
    e = result.evaluation
    snapshots.append(
        dict(snapshot=len(models), final=True, t=float(result.curve_t[-1]), sensor_error=_finite(e.sensor_error),
             action_error=_finite(e.action_error), scale_consistency=_finite(e.scale_consistency),
             success=bool(e.success))
    )
    trial = dict(task.trial, fit_seconds=result.fit_seconds, trial_seconds=trial_seconds,
                 n_observations=int(result.n_observations), success=bool(e.success), reason=e.reason,
                 sensor_oracle_error=_finite(e.sensor_oracle_error), action_oracle_error=_finite(e.action_oracle_error),
                 sensor_oracle_ratio=float(e.sensor_oracle_ratio), action_oracle_ratio=float(e.action_oracle_ratio),
                 oracle_reason=result.oracle_reason)
    return trial, snapshots


def task_batches(tasks: Iterable[_Task], size: int) -> Iterator[list]:
    """Consecutive tasks of one configuration, domain and duration, in batches of at most ``size`` (lazily)."""
    group: list = []
    for task in tasks:
        if group and (len(group) == size or task.make is not group[0].make or task.domain is not group[0].domain
                      or task.duration != group[0].duration):
            yield group
            group = []
        group.append(task)
    if group:
        yield group


def _is_dask_client(executor) -> bool:
    return type(executor).__module__.split(".")[0] == "distributed" and hasattr(executor, "submit")


def _window(executor) -> int:
    workers = getattr(executor, "_max_workers", None)
    if workers is None and hasattr(executor, "nthreads"):
        try:
            workers = sum(executor.nthreads().values())
        except Exception:  # a client not connected yet: the default below
            workers = None
    return IN_FLIGHT_PER_WORKER * max(int(workers or 4), 1)


def execute(batches: Iterable[list], executor) -> Iterator[tuple[dict, list[dict]]]:
    """Results of ``run_tasks`` over batches of tasks, each trial's as soon as its batch is finished.

    At most a window of batches (``IN_FLIGHT_PER_WORKER`` per worker) is submitted at once; the
    rest are taken from ``batches`` as those finish.
    """
    batches = iter(batches)
    if executor is None:
        for batch in batches:
            yield from run_tasks(batch)
        return
    if isinstance(executor, str) or _is_dask_client(executor):
        from distributed import Client
        from distributed import as_completed as dask_completed

        client = Client(executor) if isinstance(executor, str) else executor
        try:
            window = _window(client)
            futures = set()
            completed = dask_completed()

            def submit(batch):
                future = client.submit(run_tasks, batch, pure=False)
                futures.add(future)
                completed.add(future)

            try:
                for batch in islice(batches, window):
                    submit(batch)
                for future in completed:
                    futures.discard(future)
                    yield from future.result()
                    for batch in islice(batches, 1):
                        submit(batch)
            finally:
                for future in futures:
                    future.cancel()
        finally:
            if isinstance(executor, str):
                client.close()
        return
    if isinstance(executor, Executor):
        window = _window(executor)
        pending = {executor.submit(run_tasks, batch) for batch in islice(batches, window)}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    yield from future.result()
                pending |= {executor.submit(run_tasks, batch) for batch in islice(batches, window - len(pending))}
        finally:
            for future in pending:
                future.cancel()
        return
    raise TypeError(
        f"executor must be None, a concurrent.futures.Executor, a dask.distributed.Client or a scheduler "
        f"address, got {type(executor).__name__}"
    )


def progress_reporter(progress, total: int):
    """(report after each trial, close) for the ``progress`` argument of :meth:`Sweep.run`."""
    if progress is None or progress is False:
        return (lambda: None), (lambda: None)
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="trial", desc="sweep", file=sys.stderr, disable=not sys.stderr.isatty())
        return (lambda: bar.update(1)), bar.close
    count = [0]

    def report():
        count[0] += 1
        progress(count[0], total)

    return report, (lambda: None)
