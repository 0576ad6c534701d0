"""The :class:`Sweep`: every configuration on every domain for every seed, keyed, streamed and stored."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Callable, Iterator, Sequence

import numpy as np

from ..evaluation import SuccessCriteria, floors
from ..sims import DOMAINS, RandomMachine, get_domain
from .protocol import Fresh, build_estimator
from .store import KEY_COLUMNS, ResultStore
from .sweep_keys import describe, params_key, seed_key, settings_key
from .sweep_running import _Task, execute, progress_reporter, task_batches
from .sweep_summary import _frame, _group_rows

__all__ = ["Sweep", "TrialSeeds", "RunCount", "random_machines", "RANDOM"]


#: The domain table of random machines: ``{name = "random", first = 6000, count = 500}``.
RANDOM = "random"

#: The most random machines one domain table may name (each is a plan, built before any trial).
MAX_MACHINES = 100_000


def random_machines(first: int, count: int) -> list:
    """(machine, key) of ``RandomMachine(first)`` ... ``RandomMachine(first + count - 1)``.

    The key, ``"RandomMachine(SEED)"``, is the trial key's ``domain_repr``: a machine is its seed.

    Examples
    --------
    >>> [key for _, key in random_machines(6000, 2)]
    ['RandomMachine(6000)', 'RandomMachine(6001)']
    """
    for name, value in (("first", first), ("count", count)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"domain {RANDOM!r}: {name} needs an integer, got {value!r}")
    if first < 0:
        raise ValueError(f"domain {RANDOM!r}: first is a non-negative machine seed, got {first}")
    if not 1 <= count <= MAX_MACHINES:
        raise ValueError(f"domain {RANDOM!r}: count must lie in 1..{MAX_MACHINES}, got {count}")
    return [(RandomMachine(int(seed)), f"RandomMachine({int(seed)})") for seed in range(first, first + count)]


def _resolve_domains(domain) -> list:
    """[(domain object, its key or None)] of one ``domains`` entry: an object, a name, a table
    ``{"name": ..., setting: value}``, or the random machines' table (see :func:`random_machines`)."""
    if isinstance(domain, dict) and domain.get("name") == RANDOM:
        settings = dict(domain)
        settings.pop("name")
        unknown = sorted(set(settings) - {"first", "count"})
        if unknown or "first" not in settings or "count" not in settings:
            raise ValueError(f"domain {RANDOM!r}: needs first = SEED and count = N (machines RandomMachine(first) "
                             f"... RandomMachine(first + count - 1)), and nothing else; got {sorted(settings)}")
        return random_machines(settings["first"], settings["count"])
    return [(_resolve_domain(domain), None)]


def _domain_key(domain, key) -> str:
    """The trial key's ``domain_repr``: ``key`` when given; a random machine by its drawn spec (its repr
    abbreviates); else :func:`describe`."""
    if key is not None:
        return key
    name = getattr(domain, "name", type(domain).__name__.lower())
    if isinstance(domain, RandomMachine):
        return f"RandomMachine(spec={describe(domain.spec, f'domain {name!r}')})"
    return describe(domain, f"domain {name!r}")


def _resolve_domain(domain):
    """A domain object from an object, a name, or a table ``{"name": ..., setting: value}``."""
    if isinstance(domain, str):
        if domain == RANDOM:
            raise ValueError(f"domain {RANDOM!r} is a table: {{name = \"random\", first = 6000, count = 500}}")
        return get_domain(domain)
    if isinstance(domain, dict):
        settings = dict(domain)
        name = settings.pop("name", None)
        if not isinstance(name, str) or name not in DOMAINS:
            raise ValueError(f"unknown domain {name!r}; known: {sorted(DOMAINS) + [RANDOM]}")
        try:
            return DOMAINS[name](**settings)
        except TypeError as exc:
            raise ValueError(f"bad settings for domain {name!r}: {exc}") from None
    if not (hasattr(domain, "simulate") and hasattr(domain, "ground_truth")):
        raise TypeError(f"a domain must be a name or a simulator with simulate() and ground_truth(), got {domain!r}")
    return domain


class TrialSeeds(Sequence):
    """The n trial seeds ``SeedSequence(seed).spawn(n)``, made one at a time when asked for.

    The same seeds as :func:`~asami_prob.experiments.trials.trial_seeds` (child i is
    ``SeedSequence(seed, spawn_key=(i,))``), without holding n of them: a million seeds cost
    nothing until they are run.

    Examples
    --------
    >>> seeds = TrialSeeds(0, 10**6)
    >>> len(seeds), seed_key(seeds[999_999])
    (1000000, '0/999999')
    """

    def __init__(self, seed: int, n: int):
        self._root = np.random.SeedSequence(seed)
        self._n = int(n)

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(self._n))]
        if not -self._n <= i < self._n:
            raise IndexError(i)
        root = self._root
        return np.random.SeedSequence(root.entropy, spawn_key=root.spawn_key + (int(i) % self._n,),
                                      pool_size=root.pool_size)

    def __iter__(self):
        return (self[i] for i in range(self._n))

    def keys(self) -> Iterator[str]:
        """``seed_key`` of each seed, in order, without making the seeds (a million in a second)."""
        root = self._root
        prefix = "".join(f"{k}." for k in root.spawn_key)
        return (f"{root.entropy}/{prefix}{i}" for i in range(self._n))


@dataclass
class RunCount:
    """How far a :meth:`Sweep.run` got: trials found stored, to run, and written by this run.

    Examples
    --------
    >>> RunCount(done=3, to_run=5, written=2).saved
    5
    """

    done: int = 0
    to_run: int = 0
    written: int = 0

    @property
    def saved(self) -> int:
        """This sweep's trials in the store: found there plus written now."""
        return self.done + self.written


@dataclass(frozen=True)
class _Plan:
    """A configuration on a domain: its estimator built, keyed and floored once, before any trial."""

    label: str
    domain: object
    make: Fresh
    duration: float
    prefix: tuple  # (configuration, settings, domain, state_dependent, domain_repr)
    columns: dict  # params and floors


def _check_seed(s, where: str):
    if isinstance(s, np.random.SeedSequence):
        return s
    if not isinstance(s, (int, np.integer)) or isinstance(s, bool):
        raise TypeError(f"{where}: a seed must be an integer or a numpy SeedSequence, got {s!r}")
    if s < 0:
        raise ValueError(f"{where}: a seed is a non-negative integer, got {s}")
    return s


class Sweep:
    """Every configuration on every domain for every seed.

    A trial is keyed by what its configuration means: the label, the
    estimator's class and parameter values (named callables by their
    qualified name, never a memory address: see
    :func:`~asami_prob.experiments.sweep_keys.describe`), the domain and its
    settings, the seed and the duration. Three runs of the same sweep, in
    three processes, store the same trials once.

    Parameters
    ----------
    configurations : sequence of (label, factory)
        ``factory()`` returns a fresh estimator: any callable (a lambda, a
        ``functools.partial``, a class). It is called once here, per domain
        (checked by :func:`~asami_prob.experiments.protocol.build_estimator`,
        its parameters described and recorded); the trials get clones
        (:class:`~asami_prob.experiments.protocol.Fresh`), which pickle
        whatever built the prototype. A parameter value with no stable
        description (an unnamed lambda given as ``a0``) is refused here.
    domains : sequence
        Simulators, names (``"aibo"``) or tables ``{"name": "temperature", "state_dependent": True}``;
        ``{"name": "random", "first": 6000, "count": 500}`` is the 500 random machines
        ``RandomMachine(6000)`` ... ``RandomMachine(6499)`` (:func:`random_machines`), each a domain
        keyed by its seed, run for its own drawn log length (in its own time unit) unless
        ``duration`` is given, its ``family`` recorded.
    seeds : int or sequence
        n: the seeds ``trial_seeds(seed, n)``, made as they are run
        (:class:`TrialSeeds`); or explicit non-negative integer seeds (or
        SeedSequences).
    duration : float, optional
        Seconds per trial; default each domain's ``trial_duration``.
    snapshots : int or float or None
        An int: that many snapshot intervals per trial (interval = duration / n);
        a float: the interval in seconds; None: the estimator's own
        ``snapshot_interval``. Set with ``set_params(snapshot_interval=...)``.
    seed : int
        The master seed when ``seeds`` is a count (non-negative).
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
        if not all(isinstance(label, str) and label for label in labels):
            raise ValueError(f"configuration labels must be non-empty strings, got {labels}")
        if len(set(labels)) != len(labels):
            raise ValueError(f"configuration labels must be unique, got {labels}")
        self.configurations = configurations
        resolved = [entry for d in domains for entry in _resolve_domains(d)]
        self.domains = [d for d, _ in resolved]
        self._domain_keys = [k for _, k in resolved]
        if not self.domains:
            raise ValueError("a sweep needs at least one domain")
        if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
            if seeds < 1:
                raise ValueError(f"seeds must be at least 1, got {seeds}")
            _check_seed(seed, "seed")
            self.seeds = TrialSeeds(seed, int(seeds))
        else:
            if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__iter__"):
                raise TypeError(f"seeds must be a count or a sequence of seeds, got {seeds!r}")
            self.seeds = [_check_seed(s, f"seeds[{i}]") for i, s in enumerate(seeds)]
            if not self.seeds:
                raise ValueError("a sweep needs at least one seed")
            keys = [seed_key(s) for s in self.seeds]
            if len(set(keys)) != len(keys):
                raise ValueError(f"seeds must be distinct, got {keys}")
        if duration is not None and (isinstance(duration, bool) or not isinstance(duration, (int, float, np.number))
                                     or not (math.isfinite(duration) and duration > 0)):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        self.duration = duration
        if isinstance(snapshots, bool) or (snapshots is not None and not (
                isinstance(snapshots, (int, float, np.number)) and math.isfinite(snapshots) and snapshots > 0)):
            raise ValueError(f"snapshots must be a positive count (int) or interval (float), got {snapshots!r}")
        self.snapshots = snapshots
        self.criteria = criteria
        self.last_run = RunCount()
        self._plans = self._build_plans()  # every factory called, checked and keyed here, before any trial

    def _interval(self, duration: float):
        if self.snapshots is None:
            return None
        if isinstance(self.snapshots, (int, np.integer)):
            return duration / int(self.snapshots)
        return float(self.snapshots)

    def _build_plans(self) -> list[_Plan]:
        plans = []
        for label, factory in self.configurations:
            for domain, domain_key in zip(self.domains, self._domain_keys):
                duration = float(self.duration if self.duration is not None else domain.trial_duration)
                prototype = build_estimator(label, factory)
                interval = self._interval(duration)
                if interval is not None:
                    try:
                        prototype.set_params(snapshot_interval=interval)
                    except ValueError as exc:
                        raise ValueError(f"configuration {label!r}: cannot set the snapshot interval: {exc}") from None
                # the key after the interval is set: two sweeps that differ only in it are different trials
                settings = settings_key(prototype, label)
                params = json.dumps(params_key(prototype, label), sort_keys=True)
                truth = domain.ground_truth()
                try:
                    floor = floors(prototype.sensor, prototype.action, truth)
                    sensor_floor, action_floor = floor.sensor, floor.action
                except (AttributeError, TypeError, ValueError):
                    sensor_floor = action_floor = math.nan
                name = getattr(domain, "name", type(domain).__name__.lower())
                state_dependent = bool(getattr(domain, "state_dependent", False))
                prefix = (label, settings, name, state_dependent, _domain_key(domain, domain_key))
                family = getattr(domain, "family", "")
                plans.append(_Plan(label, domain, Fresh(prototype), duration, prefix,
                                   dict(params=params, sensor_floor=sensor_floor, action_floor=action_floor,
                                        family=family if isinstance(family, str) else "")))
        return plans

    def _seed_keys(self) -> Iterator[str]:
        if isinstance(self.seeds, TrialSeeds):
            return self.seeds.keys()
        return (seed_key(s) for s in self.seeds)

    def tasks(self, skip=frozenset()) -> Iterator[_Task]:
        """Every trial of the sweep whose key is not in ``skip``, in order (configuration, domain, seed),
        made one at a time (a skipped trial's seed is never made)."""
        for plan in self._plans:
            for i, key_of_seed in enumerate(self._seed_keys()):
                key = plan.prefix + (key_of_seed, plan.duration)
                if key in skip:
                    continue
                trial = dict(zip(KEY_COLUMNS, key), **plan.columns)
                yield _Task(key, plan.domain, plan.make, self.seeds[i], plan.duration, self.criteria, trial)

    def keys(self) -> Iterator[tuple]:
        """The store key of every trial (``KEY_COLUMNS`` order), in sweep order."""
        for plan in self._plans:
            for key_of_seed in self._seed_keys():
                yield plan.prefix + (key_of_seed, plan.duration)

    @property
    def n_trials(self) -> int:
        return len(self._plans) * len(self.seeds)

    def settings(self) -> dict:
        """label -> {domain name: the description of the configuration's estimator on that domain}."""
        out: dict = {}
        for plan in self._plans:
            label, settings, name, state_dependent, _ = plan.prefix
            out.setdefault(label, {})[name + (", state-dependent" if state_dependent else "")] = settings
        return out

    # ---- running ---------------------------------------------------------
    def run(self, store=None, executor=None, progress=None, on_start=None):
        """Run the trials not yet in ``store``; the frame of every trial of this sweep.

        Parameters
        ----------
        store : str or Path or ResultStore, optional
            Write each trial as it finishes; skip those already there.
        executor : None, concurrent.futures.Executor, dask.distributed.Client or str
            None runs serially; an Executor (``submit``); a dask Client or a
            scheduler address (``"tcp://host:8786"``, connected with
            ``Client(address)`` and closed after). Trials are streamed: a
            few batches per worker are in flight at once.
        progress : None, bool or callable
            True: a tqdm bar on stderr (silent when stderr is not a terminal);
            a callable: ``progress(done, total)`` after each trial.
        on_start : callable, optional
            ``on_start(done, to_run)`` once the store has been read, before the first trial
            (``asami-prob sweep`` says "resumed: N done, M to run").

        Returns
        -------
        pandas.DataFrame
            One row per trial and snapshot (``FRAME_COLUMNS``).

        Notes
        -----
        ``last_run`` (a :class:`RunCount`) counts the trials found stored, to run and written; it
        is kept up to date while the run goes, so after an interrupt it says how many are saved.
        """
        own_store = store is not None and not isinstance(store, ResultStore)
        if own_store:
            store = ResultStore(store)
        try:
            stored = store.finished_keys() if store is not None else set()
            done = sum(1 for key in self.keys() if key in stored) if stored else 0
            self.last_run = count = RunCount(done=done, to_run=self.n_trials - done)
            if on_start is not None:
                on_start(count.done, count.to_run)
            todo = self.tasks(skip=stored)
            records: dict = {}
            report, close_bar = progress_reporter(progress, count.to_run)
            try:
                for trial, snapshots in execute(task_batches(todo, self.batch_size), executor):
                    if store is not None:
                        store.write_trial(trial, snapshots)
                    else:
                        records[tuple(trial[c] for c in KEY_COLUMNS)] = (trial, snapshots)
                    count.written += 1
                    report()
            finally:
                close_bar()
            if store is not None:
                return self.frame(store)
            return _frame([records[k] for k in self.keys() if k in records])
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
        return _frame([grouped[k] for k in self.keys() if k in grouped])
