"""Sweeps: many configurations x domains x seeds, stored as they finish, summarised as rates.

A :class:`Sweep` runs every (configuration, domain, seed) trial, with the
configuration's learning curve sampled at snapshots, and returns one tidy
:class:`pandas.DataFrame` row per trial and snapshot (the final models are
the last snapshot, ``final`` True). With a store (:class:`ResultStore`, one
SQLite file) every trial is written as it finishes and a second run skips
the finished ones, so a sweep can be stopped, resumed, spread over worker
processes or a dask cluster, and two sweeps may share a file.

Frame columns (``FRAME_COLUMNS``): ``configuration`` (label), ``settings``
(``repr`` of the configuration's estimator, snapshot interval included),
``params`` (JSON of ``{name: repr(value)}``), ``domain`` (name),
``state_dependent``, ``domain_repr``, ``seed`` (a string: the integer given,
or ``"ENTROPY/SPAWN.KEY"`` of a ``SeedSequence``), ``duration`` (s),
``snapshot`` (index), ``final``, ``t`` (s), ``sensor_error``,
``action_error`` (NaN where the models are not finite or do not exist yet),
``sensor_floor``, ``action_floor`` (floors of the configuration's bases),
``sensor_ratio``, ``action_ratio`` (error / floor), ``scale_consistency``,
``success`` (of the models at that snapshot), ``trial_success`` (of the
final models), ``reason`` (why the final models diverged), ``fit_seconds``
(wall time in the estimator), ``trial_seconds`` (wall time of the whole
trial, simulation and evaluation included), ``n_observations``.

Trial i of every configuration on one domain sees the same log, so
configurations are compared on identical data.
"""

from __future__ import annotations

import json
import math
import sys
import time
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..evaluation import SuccessCriteria, evaluate, floors
from ..sims import DOMAINS, get_domain
from .protocol import Fresh, build_estimator
from .store import KEY_COLUMNS, ResultStore
from .trials import TrialSpec, batches, run_batch, run_trial, trial_seeds

__all__ = [
    "Sweep", "summarise_sweep", "learning_curves", "load_sweep", "wilson_interval", "seed_key", "FRAME_COLUMNS",
    "load_config", "sweep_from_config", "configuration_factory", "format_summary", "convergence_time",
]

FRAME_COLUMNS = (
    "configuration",
    "settings",
    "params",
    "domain",
    "state_dependent",
    "domain_repr",
    "seed",
    "duration",
    "snapshot",
    "final",
    "t",
    "sensor_error",
    "action_error",
    "sensor_floor",
    "action_floor",
    "sensor_ratio",
    "action_ratio",
    "scale_consistency",
    "success",
    "trial_success",
    "reason",
    "fit_seconds",
    "trial_seconds",
    "n_observations",
)

#: The columns a summary groups by.
GROUP = ["configuration", "domain", "state_dependent", "duration"]

Z95 = 1.959963984540054


def seed_key(seed) -> str:
    """A stable string for a trial seed: the integer, or ``"ENTROPY/SPAWN.KEY"`` of a SeedSequence.

    Examples
    --------
    >>> seed_key(7), seed_key(np.random.SeedSequence(0).spawn(3)[2])
    ('7', '0/2')
    """
    if isinstance(seed, np.random.SeedSequence):
        return f"{seed.entropy}/{'.'.join(str(k) for k in seed.spawn_key)}"
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return str(int(seed))
    raise TypeError(f"a seed must be an integer or a numpy SeedSequence, got {seed!r}")


def _resolve_domain(domain):
    """A domain object from an object, a name, or a table ``{"name": ..., setting: value}``."""
    if isinstance(domain, str):
        return get_domain(domain)
    if isinstance(domain, dict):
        settings = dict(domain)
        name = settings.pop("name", None)
        if name not in DOMAINS:
            raise ValueError(f"unknown domain {name!r}; known: {sorted(DOMAINS)}")
        try:
            return DOMAINS[name](**settings)
        except TypeError as exc:
            raise ValueError(f"bad settings for domain {name!r}: {exc}") from None
    if not (hasattr(domain, "simulate") and hasattr(domain, "ground_truth")):
        raise TypeError(f"a domain must be a name or a simulator with simulate() and ground_truth(), got {domain!r}")
    return domain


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
                     success=False, reason=f"the trial raised {type(exc).__name__}: {exc}")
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
                 n_observations=int(result.n_observations), success=bool(e.success), reason=e.reason)
    return trial, snapshots


def _task_batches(tasks, size: int) -> list[list]:
    """Consecutive tasks of one configuration, domain and duration, in batches of at most ``size``."""
    out = []
    group: list = []
    for task in tasks:
        if group and (task.make is not group[0].make or task.domain is not group[0].domain
                      or task.duration != group[0].duration):
            out.extend(batches(group, size))
            group = []
        group.append(task)
    if group:
        out.extend(batches(group, size))
    return out


def _is_dask_client(executor) -> bool:
    return type(executor).__module__.split(".")[0] == "distributed" and hasattr(executor, "submit")


class Sweep:
    """Every configuration on every domain for every seed.

    Parameters
    ----------
    configurations : sequence of (label, factory)
        ``factory()`` returns a fresh estimator: any callable (a lambda, a
        ``functools.partial``, a class). It is called once here, per domain
        (checked by :func:`~asami_prob.experiments.protocol.build_estimator`,
        its ``repr`` and ``get_params()`` recorded); the trials get clones
        (:class:`~asami_prob.experiments.protocol.Fresh`), which pickle
        whatever built the prototype.
    domains : sequence
        Simulators, names (``"aibo"``) or tables ``{"name": "temperature", "state_dependent": True}``.
    seeds : int or sequence
        n: the seeds ``trial_seeds(seed, n)``; or explicit integer seeds
        (or SeedSequences).
    duration : float, optional
        Seconds per trial; default each domain's ``trial_duration``.
    snapshots : int or float or None
        An int: that many snapshot intervals per trial (interval = duration / n);
        a float: the interval in seconds; None: the estimator's own
        ``snapshot_interval``. Set with ``set_params(snapshot_interval=...)``.
    seed : int
        The master seed when ``seeds`` is a count.
    criteria : SuccessCriteria
    batch_size : int
        Trials of one configuration on one domain run as one task (on one worker), fitted by
        ``fit_many``: the same numbers as one task per trial. Results reach the store as each
        batch finishes.

    Examples
    --------
    >>> from asami_prob.estimators import ClassicASAMI
    >>> from asami_prob.models import Polynomial
    >>> sweep = Sweep([("classic", lambda: ClassicASAMI(Polynomial(3), Polynomial(4)))], ["aibo"],
    ...               seeds=2, duration=30.0, snapshots=3)
    >>> frame = sweep.run()
    >>> len(frame), int(frame["final"].sum()), sorted(set(frame["seed"]))
    (8, 2, ['0/0', '0/1'])
    """

    def __init__(
        self,
        configurations: Sequence[tuple[str, Callable]],
        domains: Sequence,
        seeds=10,
        duration: float | None = None,
        snapshots: int | float | None = 15,
        seed: int = 0,
        criteria: SuccessCriteria = SuccessCriteria(),
        batch_size: int = 8,
    ):
        if not (isinstance(batch_size, (int, np.integer)) and not isinstance(batch_size, bool) and batch_size >= 1):
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        self.batch_size = int(batch_size)
        if hasattr(configurations, "items"):
            configurations = list(configurations.items())
        configurations = list(configurations)
        if not configurations:
            raise ValueError("a sweep needs at least one configuration")
        labels = [label for label, _ in configurations]
        if len(set(labels)) != len(labels):
            raise ValueError(f"configuration labels must be unique, got {labels}")
        self.configurations = configurations
        self.domains = [_resolve_domain(d) for d in domains]
        if not self.domains:
            raise ValueError("a sweep needs at least one domain")
        if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
            if seeds < 1:
                raise ValueError(f"seeds must be at least 1, got {seeds}")
            self.seeds = trial_seeds(seed, int(seeds))
        else:
            self.seeds = list(seeds)
            if not self.seeds:
                raise ValueError("a sweep needs at least one seed")
            keys = [seed_key(s) for s in self.seeds]
            if len(set(keys)) != len(keys):
                raise ValueError(f"seeds must be distinct, got {keys}")
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        self.duration = duration
        if isinstance(snapshots, bool) or (snapshots is not None and not snapshots > 0):
            raise ValueError(f"snapshots must be a positive count (int) or interval (float), got {snapshots!r}")
        self.snapshots = snapshots
        self.criteria = criteria
        self._tasks = self._build_tasks()  # every factory called (and checked) here, before any trial

    def _interval(self, duration: float):
        if self.snapshots is None:
            return None
        if isinstance(self.snapshots, (int, np.integer)):
            return duration / int(self.snapshots)
        return float(self.snapshots)

    def _build_tasks(self) -> list[_Task]:
        tasks = []
        for label, factory in self.configurations:
            for domain in self.domains:
                duration = float(self.duration if self.duration is not None else domain.trial_duration)
                prototype = build_estimator(label, factory)
                interval = self._interval(duration)
                if interval is not None:
                    try:
                        prototype.set_params(snapshot_interval=interval)
                    except ValueError as exc:
                        raise ValueError(f"configuration {label!r}: cannot set the snapshot interval: {exc}") from None
                settings = repr(prototype)
                params = json.dumps({k: repr(v) for k, v in prototype.get_params().items()}, sort_keys=True)
                truth = domain.ground_truth()
                try:
                    floor = floors(prototype.sensor, prototype.action, truth)
                    sensor_floor, action_floor = floor.sensor, floor.action
                except (AttributeError, TypeError, ValueError):
                    sensor_floor = action_floor = math.nan
                name = getattr(domain, "name", type(domain).__name__.lower())
                state_dependent = bool(getattr(domain, "state_dependent", False))
                make = Fresh(prototype)
                for s in self.seeds:
                    key = (label, settings, name, state_dependent, repr(domain), seed_key(s), duration)
                    trial = dict(zip(KEY_COLUMNS, key), params=params, sensor_floor=sensor_floor,
                                 action_floor=action_floor)
                    tasks.append(_Task(key, domain, make, s, duration, self.criteria, trial))
        return tasks

    @property
    def n_trials(self) -> int:
        return len(self._tasks)

    def settings(self) -> dict:
        """label -> {domain name: repr of the configuration's estimator on that domain}."""
        out: dict = {}
        for task in self._tasks:
            out.setdefault(task.key[0], {})[task.key[2] + (", state-dependent" if task.key[3] else "")] = task.key[1]
        return out

    # ---- running ---------------------------------------------------------
    def run(self, store=None, executor=None, progress=None):
        """Run the trials not yet in ``store``; the frame of every trial of this sweep.

        Parameters
        ----------
        store : str or Path or ResultStore, optional
            Write each trial as it finishes; skip those already there.
        executor : None, concurrent.futures.Executor, dask.distributed.Client or str
            None runs serially; an Executor (``submit``, ``as_completed``); a
            dask Client or a scheduler address (``"tcp://host:8786"``,
            connected with ``Client(address)`` and closed after).
        progress : None, bool or callable
            True: a tqdm bar on stderr (silent when stderr is not a terminal);
            a callable: ``progress(done, total)`` after each trial.

        Returns
        -------
        pandas.DataFrame
            One row per trial and snapshot (``FRAME_COLUMNS``).
        """
        own_store = store is not None and not isinstance(store, ResultStore)
        if own_store:
            store = ResultStore(store)
        try:
            done = store.finished_keys() if store is not None else set()
            todo = [t for t in self._tasks if t.key not in done]
            records: dict = {}
            report, close_bar = _progress(progress, len(todo))
            try:
                for trial, snapshots in _execute(_task_batches(todo, self.batch_size), executor):
                    if store is not None:
                        store.write_trial(trial, snapshots)
                    else:
                        records[tuple(trial[c] for c in KEY_COLUMNS)] = (trial, snapshots)
                    report()
            finally:
                close_bar()
            if store is not None:
                return self.frame(store)
            return _frame([records[t.key] for t in self._tasks if t.key in records])
        finally:
            if own_store:
                store.close()

    def frame(self, store):
        """This sweep's finished trials in ``store`` (a path or a ResultStore), in sweep order."""
        own = not isinstance(store, ResultStore)
        if own:
            store = ResultStore(store)
        try:
            grouped = _group_rows(store.rows())
        finally:
            if own:
                store.close()
        return _frame([grouped[t.key] for t in self._tasks if t.key in grouped])


def _execute(task_batches, executor):
    """Results of ``run_tasks`` over batches of tasks, each trial's as soon as its batch is finished."""
    if not task_batches:
        return
    if executor is None:
        for batch in task_batches:
            yield from run_tasks(batch)
        return
    if isinstance(executor, str) or _is_dask_client(executor):
        from distributed import Client
        from distributed import as_completed as dask_completed

        client = Client(executor) if isinstance(executor, str) else executor
        try:
            futures = [client.submit(run_tasks, batch, pure=False) for batch in task_batches]
            try:
                for future in dask_completed(futures):
                    yield from future.result()
            finally:
                for future in futures:
                    future.cancel()
        finally:
            if isinstance(executor, str):
                client.close()
        return
    if isinstance(executor, Executor):
        futures = [executor.submit(run_tasks, batch) for batch in task_batches]
        try:
            for future in as_completed(futures):
                yield from future.result()
        finally:
            for future in futures:
                future.cancel()
        return
    raise TypeError(
        f"executor must be None, a concurrent.futures.Executor, a dask.distributed.Client or a scheduler "
        f"address, got {type(executor).__name__}"
    )


def _progress(progress, total: int):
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


def _group_rows(rows: list[dict]) -> dict:
    """Store rows (one per snapshot, joined with the trial) to key -> (trial, snapshots)."""
    from .store import SNAPSHOT_COLUMNS, TRIAL_COLUMNS, _key

    grouped: dict = {}
    for row in rows:
        key = _key(tuple(row[c] for c in KEY_COLUMNS))
        if key not in grouped:
            trial = {c: row[c] for c in TRIAL_COLUMNS}
            trial.update(zip(KEY_COLUMNS, key))
            grouped[key] = (trial, [])
        grouped[key][1].append({c: row[f"snap_{c}"] for c in SNAPSHOT_COLUMNS})
    return grouped


def _frame(records):
    """The tidy frame of (trial, snapshots) records."""
    import pandas as pd

    rows = []
    for trial, snapshots in records:
        for s in snapshots:
            rows.append(
                {
                    **{c: trial[c] for c in KEY_COLUMNS},
                    "params": trial["params"],
                    "snapshot": s["snapshot"],
                    "final": s["final"],
                    "t": s["t"],
                    "sensor_error": s["sensor_error"],
                    "action_error": s["action_error"],
                    "sensor_floor": trial["sensor_floor"],
                    "action_floor": trial["action_floor"],
                    "scale_consistency": s["scale_consistency"],
                    "success": s["success"],
                    "trial_success": trial["success"],
                    "reason": trial["reason"],
                    "fit_seconds": trial["fit_seconds"],
                    "trial_seconds": trial["trial_seconds"],
                    "n_observations": trial["n_observations"],
                }
            )
    frame = pd.DataFrame(rows, columns=[c for c in FRAME_COLUMNS if c not in ("sensor_ratio", "action_ratio")])
    floats = ["duration", "t", "sensor_error", "action_error", "sensor_floor", "action_floor", "scale_consistency",
              "fit_seconds", "trial_seconds"]
    frame[floats] = frame[floats].astype(float)  # NULL (None) -> NaN
    for c in ("state_dependent", "final", "success", "trial_success"):
        frame[c] = frame[c].astype(bool)
    for c in ("snapshot", "n_observations"):
        frame[c] = frame[c].astype(int)
    frame["seed"] = frame["seed"].astype(str)
    frame["reason"] = frame["reason"].fillna("").astype(str)
    frame["sensor_ratio"] = frame["sensor_error"] / frame["sensor_floor"]
    frame["action_ratio"] = frame["action_error"] / frame["action_floor"]
    return frame[list(FRAME_COLUMNS)]


def load_sweep(path):
    """The frame of every trial in a store file, from the store alone (trial then snapshot order)."""
    with ResultStore(path) as store:
        grouped = _group_rows(store.rows())
    return _frame(list(grouped.values()))


# ---- statistics ------------------------------------------------------------
def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion k / n (95 % by default); (NaN, NaN) for n = 0.

    (p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n), p = k/n.

    Examples
    --------
    >>> [round(x, 4) for x in wilson_interval(0, 10)]
    [0.0, 0.2775]
    """
    if n == 0:
        return math.nan, math.nan
    p = k / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    # the interval always holds p: at k = 0 or k = n rounding can leave an end a hair past it
    return min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half))


def convergence_time(t, ratio, threshold: float) -> float:
    """The first time after which ``ratio`` stays at or below ``threshold`` (NaN if it never does).

    ``t`` and ``ratio`` in snapshot order; a NaN ratio (no model yet) is not within.

    Examples
    --------
    >>> convergence_time([0, 10, 20, 30], [float("nan"), 1.5, 3.0, 1.9], 2.0)
    30.0
    """
    within = np.asarray(ratio, dtype=float) <= threshold  # NaN compares False
    if within.size == 0 or not within[-1]:
        return math.nan
    stays = np.flip(np.logical_and.accumulate(np.flip(within)))
    return float(np.asarray(t, dtype=float)[int(np.argmax(stays))])


def _quantile(values, q) -> float:
    values = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    return float(np.quantile(values, q)) if values.size else math.nan


def summarise_sweep(frame, threshold: float = 2.0):
    """Rates and times by configuration and domain.

    Columns: ``trials``, ``successes``, ``divergences``, ``divergence_rate``
    (of the final models) with its Wilson 95 % interval ``divergence_low``,
    ``divergence_high``; ``converged`` (trials whose sensor error stays
    within ``threshold`` x floor from some snapshot on) and
    ``convergence_median``, ``convergence_q25``, ``convergence_q75`` (seconds,
    over the converged trials; NaN when none); the final error ratios to the
    floors over the successful trials, ``sensor_ratio_mean``,
    ``sensor_ratio_median``, ``action_ratio_mean``, ``action_ratio_median``;
    ``fit_seconds_mean``.
    """
    import pandas as pd

    out = []
    for key, group in frame.groupby(GROUP, sort=False):
        group = group.sort_values("snapshot")
        per_trial = group.groupby(["settings", "domain_repr", "seed"], sort=False)
        times, finals = [], []
        for _, trial in per_trial:
            times.append(convergence_time(trial["t"], trial["sensor_ratio"], threshold))
            finals.append(trial[trial["final"]].iloc[-1])
        finals = pd.DataFrame(finals)
        n = len(finals)
        successes = int(finals["success"].sum())
        low, high = wilson_interval(n - successes, n)
        ok = finals[finals["success"]]
        converged = [x for x in times if math.isfinite(x)]
        out.append(
            {
                **dict(zip(GROUP, key)),
                "trials": n,
                "successes": successes,
                "divergences": n - successes,
                "divergence_rate": (n - successes) / n,
                "divergence_low": low,
                "divergence_high": high,
                "converged": len(converged),
                "convergence_median": _quantile(converged, 0.5),
                "convergence_q25": _quantile(converged, 0.25),
                "convergence_q75": _quantile(converged, 0.75),
                "sensor_ratio_mean": float(ok["sensor_ratio"].mean()) if len(ok) else math.nan,
                "sensor_ratio_median": float(ok["sensor_ratio"].median()) if len(ok) else math.nan,
                "action_ratio_mean": float(ok["action_ratio"].mean()) if len(ok) else math.nan,
                "action_ratio_median": float(ok["action_ratio"].median()) if len(ok) else math.nan,
                "fit_seconds_mean": float(finals["fit_seconds"].mean()),
            }
        )
    return pd.DataFrame(out)


def learning_curves(frame):
    """Mean and 10 / 90 % quantiles of the error ratios by configuration, domain and snapshot.

    Rows are steps: the snapshots by index, then the final models (``final``
    True); ``t`` is the mean time of the step over the trials, ``n`` the
    trials with a finite sensor ratio there. NaN ratios (no model yet, or
    not finite) are left out.
    """
    frame = frame.copy()
    # the final models one step after the group's last snapshot
    last = frame[~frame["final"]].groupby(GROUP, sort=False)["snapshot"].max()
    frame["step"] = frame["snapshot"]
    finals = frame["final"].to_numpy()
    keys = list(frame.loc[finals, GROUP].itertuples(index=False, name=None))
    frame.loc[finals, "step"] = [int(last.get(k, -1)) + 1 for k in keys]
    grouped = frame.groupby(GROUP + ["step"], sort=True)
    curves = grouped.agg(
        final=("final", "all"),
        t=("t", "mean"),
        n=("sensor_ratio", "count"),
        sensor_ratio_mean=("sensor_ratio", "mean"),
        sensor_ratio_q10=("sensor_ratio", lambda x: x.quantile(0.1)),
        sensor_ratio_q90=("sensor_ratio", lambda x: x.quantile(0.9)),
        action_ratio_mean=("action_ratio", "mean"),
        action_ratio_q10=("action_ratio", lambda x: x.quantile(0.1)),
        action_ratio_q90=("action_ratio", lambda x: x.quantile(0.9)),
    )
    return curves.reset_index()


# ---- configuration files ----------------------------------------------------
#: Estimator names of a configuration file.
ESTIMATORS = ("classic", "kalman", "scalar-fused")

_TOP_LEVEL = {"configuration", "domains", "seeds", "seed", "duration", "snapshots"}


def _estimator_class(name: str):
    from ..estimators import ClassicASAMI, KalmanASAMI, ScalarFusedASAMI

    classes = {"classic": ClassicASAMI, "kalman": KalmanASAMI, "scalar-fused": ScalarFusedASAMI}
    if name not in classes:
        raise ValueError(f"unknown estimator {name!r}; use one of {', '.join(ESTIMATORS)}")
    return classes[name]


def configuration_factory(table: dict, where: str = "configuration"):
    """(label, factory) of one ``[[configuration]]`` table: ``label``, ``estimator``, ``sensor``,
    ``action`` (bases as on the command line: ``poly:3``), ``drift`` and any constructor setting.

    Raises
    ------
    ValueError
        For a missing label, an unknown estimator or setting, a bad basis or a bad value.
    """
    import functools

    from ..cli import parse_basis

    table = dict(table)
    label = table.pop("label", None)
    if not isinstance(label, str) or not label:
        raise ValueError(f"{where}: needs a label = \"...\"")
    where = f"configuration {label!r}"
    cls = _estimator_class(table.pop("estimator", "classic"))
    for name in ("sensor", "action", "drift"):
        if name in table and isinstance(table[name], str):
            try:
                table[name] = parse_basis(table[name])
            except Exception as exc:  # argparse.ArgumentTypeError is no ValueError
                raise ValueError(f"{where}: {exc}") from None
    table.setdefault("sensor", parse_basis("poly:3"))
    table.setdefault("action", parse_basis("poly:4"))
    valid = cls._param_names()
    unknown = sorted(set(table) - set(valid))
    if unknown:
        raise ValueError(f"{where}: {cls.__name__} has no setting {', '.join(map(repr, unknown))}; "
                         f"its settings: {', '.join(valid)}")
    factory = functools.partial(cls, **table)
    try:  # validate the settings now, not in a worker: reset() checks them
        factory().reset(observation_domain=(0.0, 1.0), command_domain=(-1.0, 1.0))
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: {exc}") from None
    return label, factory


def sweep_from_config(config: dict) -> Sweep:
    """A :class:`Sweep` from a parsed configuration (the TOML form of ``asami-prob sweep``)::

        domains = ["aibo", "temperature"]   # or tables {name = "temperature", state_dependent = true}
        seeds = 20                          # a count (master seed `seed`, default 0) or a list of integers
        duration = 60.0                     # optional: default each domain's trial length
        snapshots = 15                      # an integer count per trial, or an interval in seconds (float)

        [[configuration]]
        label = "classic"
        estimator = "classic"               # classic | kalman | scalar-fused
        sensor = "poly:3"
        action = "poly:4"
        a0 = "identity"                     # any constructor setting
    """
    unknown = sorted(set(config) - _TOP_LEVEL)
    if unknown:
        raise ValueError(f"unknown key {', '.join(map(repr, unknown))}; known: {', '.join(sorted(_TOP_LEVEL))}")
    tables = config.get("configuration")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise ValueError("needs at least one [[configuration]] table")
    configurations = [configuration_factory(t, f"configuration {i + 1}") for i, t in enumerate(tables)]
    domains = config.get("domains")
    if not isinstance(domains, list) or not domains:
        raise ValueError('needs domains = ["aibo", ...]')
    seeds = config.get("seeds", 10)
    if not (isinstance(seeds, int) or (isinstance(seeds, list) and all(isinstance(s, int) for s in seeds))) \
            or isinstance(seeds, bool):
        raise ValueError(f"seeds must be a count or a list of integers, got {seeds!r}")
    seed = config.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    duration = config.get("duration")
    if duration is not None and (isinstance(duration, bool) or not isinstance(duration, (int, float))):
        raise ValueError(f"duration must be a number of seconds, got {duration!r}")
    snapshots = config.get("snapshots", 15)
    try:
        return Sweep(configurations, domains, seeds=seeds, seed=seed,
                     duration=float(duration) if duration is not None else None, snapshots=snapshots)
    except TypeError as exc:
        raise ValueError(str(exc)) from None


def load_config(path) -> Sweep:
    """A :class:`Sweep` from a TOML file (see :func:`sweep_from_config`); ValueError naming the file."""
    import tomllib

    try:
        with open(path, "rb") as handle:
            config = tomllib.load(handle)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: bad TOML: {exc}") from None
    try:
        return sweep_from_config(config)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def format_summary(summary) -> str:
    """The summary table as text."""
    w = max([20] + [len(c) + 2 for c in summary["configuration"]])
    lines = [
        f"{'configuration':<{w}}{'domain':<28}{'success':>9}{'diverged (95 % CI)':>26}{'converged':>11}"
        f"{'t conv. median [IQR] (s)':>28}{'S x floor':>11}{'A x floor':>11}"
    ]
    for row in summary.itertuples(index=False):
        domain = row.domain + (", state-dependent" if row.state_dependent else "")
        rate = f"{row.divergence_rate:.0%} ({row.divergence_low:.0%}-{row.divergence_high:.0%})"
        conv = (f"{row.convergence_median:.0f} [{row.convergence_q25:.0f}-{row.convergence_q75:.0f}]"
                if math.isfinite(row.convergence_median) else "-")
        s = f"{row.sensor_ratio_mean:.2f}" if math.isfinite(row.sensor_ratio_mean) else "n/a"
        a = f"{row.action_ratio_mean:.2f}" if math.isfinite(row.action_ratio_mean) else "n/a"
        lines.append(
            f"{row.configuration:<{w}}{domain:<28}{f'{row.successes}/{row.trials}':>9}{rate:>26}"
            f"{f'{row.converged}/{row.trials}':>11}{conv:>28}{s:>11}{a:>11}"
        )
    return "\n".join(lines)
