"""The estimator interface: events in, models out.

Every estimator is fed the same way, whether from a whole log (``fit``) or
live on a robot (the streaming methods). ``fit`` is written once, here: it
takes the log's :class:`~asami_prob.Events` (times, commands, observations:
no state) and replays them through the streaming methods, so the two ways in
give bit-identical models and no estimator ever holds the ground truth.
"""

from __future__ import annotations

import inspect
import math
import warnings
from dataclasses import dataclass
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from ..log import Events, Log
from ..log.runs import run_slices, run_starts_of
from ..screening import FitWarning, screen_for_fit
from ..models.bases import Basis, check_domain
from ..models.spec import as_basis
from .kernels import raise_status, snapshot_rows
from .kernels.linear import CLOCK_T, CLOCK_T0, DUE, OK
from .units import action_in_units, check_units, drift_in_units, sensor_in_units, unit_map

__all__ = ["Estimator", "StreamingEstimator", "History", "Snapshot", "data_domains", "clone", "replay", "as_events"]


@runtime_checkable
class Estimator(Protocol):
    """What every estimator offers.

    Methods
    -------
    fit(log)
        Consume a whole :class:`~asami_prob.Log`; returns the estimator.
    reset(observation_domain=None, command_domain=None)
        Start a new run; domains for bases built without one.
    on_command(t, command)
        A command issued at time ``t`` (seconds), held until the next.
    on_observation(t, observation)
        A sensor reading taken at time ``t``.

    Attributes
    ----------
    sensor_model : callable
        Observations (array) to states (array), in the estimator's units.
    action_model : callable
        Commands (array) to state velocities per second, same units.
    history : History
    """

    def fit(self, log: Log) -> "Estimator": ...

    def reset(self, observation_domain=None, command_domain=None) -> None: ...

    def on_command(self, t: float, command: float) -> None: ...

    def on_observation(self, t: float, observation: float) -> None: ...

    @property
    def sensor_model(self) -> Callable: ...

    @property
    def action_model(self) -> Callable: ...


@dataclass(frozen=True)
class Snapshot:
    """The models at one time (for learning curves). A model is None before it has data."""

    t: float
    sensor_model: Callable | None
    action_model: Callable | None


#: The columns every estimator records at each observation.
CORE_COLUMNS = ("t", "state_from_action", "state_from_sensor", "state")


class History:
    """What an estimator recorded at each observation, and its model snapshots: one recorder for all.

    Every estimator records the core columns; an estimator may declare more
    (the Kalman estimator: ``state_std``, ``innovation``,
    ``innovation_variance``, ``reading_update``). Each column reads as an
    array of shape (n,), one entry per observation.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Observation times, seconds since the run's first event.
    state_from_action : ndarray, shape (n,)
        The action-based estimate at each observation before the reading is
        used (classic: W_a before the pull; Kalman: the predicted W).
    state_from_sensor : ndarray, shape (n,)
        The sensor model's reading of the observation before the update
        (classic: W_s = S_t(obs), NaN where the sensor model was not used yet).
    state : ndarray, shape (n,)
        The estimate after the reading (classic: W_a after the pull; Kalman:
        the posterior W).
    snapshots : list of Snapshot
        Models at regular times (every ``snapshot_interval`` seconds).
    columns : tuple of str
        The names recorded.
    keep : bool
        False: nothing is recorded, no snapshot kept (an estimator's memory then stays the
        same however long the run; its ``record_history`` parameter).

    Examples
    --------
    >>> h = History(extra=("state_std",))
    >>> h.record(t=0.0, state_from_action=1.0, state_from_sensor=float("nan"), state=1.0, state_std=0.5)
    >>> h.state_std, len(h)
    (array([0.5]), 1)
    """

    _BOOLEAN = frozenset({"reading_update", "rejected"})

    def __init__(self, extra: tuple[str, ...] = (), keep: bool = True):
        self.columns = CORE_COLUMNS + tuple(extra)
        self.keep = bool(keep)
        # one float row per observation (booleans as 0/1), grown by doubling: 8 bytes a column
        self._buffer = np.empty((64 if self.keep else 0, len(self.columns)))
        self._n = 0
        self._snapshots: list[Snapshot] = []
        self._pending: list = []  # (build, rows): snapshot rows of a kernel, made into Snapshots when read

    @property
    def snapshots(self) -> list[Snapshot]:
        """The models at regular times (:class:`Snapshot`; built from the kernels' rows when first read)."""
        if self._pending:
            pending, self._pending = self._pending, []
            for build, rows in pending:
                self._snapshots.extend(build(row) for row in rows)
        return self._snapshots

    def add_snapshot_rows(self, build, rows) -> None:
        """Snapshot rows of a kernel, and ``build(row) -> Snapshot``, called only when the snapshots are read."""
        if len(rows):
            self._pending.append((build, np.array(rows)))

    def record(self, **values) -> None:
        """One observation's entries, one keyword per column (all of them); nothing when not kept."""
        if not self.keep:
            return
        n = self.reserve()  # first: the buffer may grow
        row = self._buffer[n]
        for j, name in enumerate(self.columns):
            row[j] = values[name]

    def reserve(self) -> int:
        """The index of a new row (the compiled kernels write it themselves); -1 when not kept."""
        if not self.keep:
            return -1
        n = self._n
        if n == self._buffer.shape[0]:
            grown = np.empty((2 * n, self._buffer.shape[1]))
            grown[:n] = self._buffer
            self._buffer = grown
        self._n = n + 1
        return n

    def rows(self, n: int) -> np.ndarray:
        """Room for ``n`` more rows: the whole buffer (a kernel's replay writes from row ``len(self)``).

        Without ``keep``, the empty buffer (no row is written).
        """
        if not self.keep:
            return self._buffer
        need = self._n + n
        if need > self._buffer.shape[0]:
            grown = np.empty((max(need, 2 * self._buffer.shape[0]), self._buffer.shape[1]))
            grown[: self._n] = self._buffer[: self._n]
            self._buffer = grown
        return self._buffer

    def extend(self, n: int) -> None:
        """Count ``n`` rows a kernel wrote after the last (nothing without ``keep``)."""
        if self.keep:
            self._n += n

    def record_step(self, step, st, t: float, value: float) -> int:
        """Run ``step(st, buffer, row, t, value)``, which writes this observation's row; its status.

        A status other than OK or DUE (the event was refused) leaves no row. (The streaming
        call's hot path: :meth:`reserve` written out.)
        """
        n = self._n
        if self.keep:
            if n == self._buffer.shape[0]:
                self.rows(n)  # doubles
            self._n = n + 1
        else:
            n = -1
        status = step(st, self._buffer, n, t, value)
        if status != OK and status != DUE and n >= 0:
            self._n = n
        return status

    def stepper(self, step, st, due, refused):
        """A function ``(t, value)`` running ``step`` on the next row, as :meth:`record_step`: the streaming hot path.

        ``due()`` is called when the step says a snapshot is due, ``refused(status, t, value)``
        when it refused the event (no row is left then).
        """
        keep = self.keep

        def run(t, value):
            n = self._n if keep else -1
            if keep:
                if n == self._buffer.shape[0]:
                    self.rows(n)  # doubles
                self._n = n + 1
            status = step(st, self._buffer, n, float(t), float(value))
            if status:
                if status == DUE:
                    due()
                else:
                    if n >= 0:
                        self._n = n
                    refused(status, t, value)

        return run

    def fill_last(self, **values) -> None:
        """Set columns of the last row recorded, by name (nothing when not kept)."""
        if self.keep and self._n:
            row = self._buffer[self._n - 1]
            for name, value in values.items():
                row[self.columns.index(name)] = value

    @property
    def buffer(self) -> np.ndarray:
        """The rows recorded (a view: one row per observation, one column per name)."""
        return self._buffer[: self._n]

    def __len__(self) -> int:
        return self._n

    def __getattr__(self, name: str) -> np.ndarray:
        columns = self.__dict__.get("columns")
        if columns is None or name not in columns:
            recorded = ", ".join(columns or ())
            raise AttributeError(f"this history records {recorded}; it has no {name!r}")
        values = self._buffer[: self._n, columns.index(name)]
        return values.astype(bool) if name in self._BOOLEAN else values.copy()

    def to_frame(self):
        """The history as a :class:`pandas.DataFrame`: one row per observation, one column per name recorded.

        Returns
        -------
        pandas.DataFrame, shape (n, len(columns))
            ``t`` first, then the other columns in :attr:`columns` order (booleans as bool).

        Examples
        --------
        >>> h = History(extra=("state_std",))
        >>> h.record(t=0.0, state_from_action=1.0, state_from_sensor=float("nan"), state=1.0, state_std=0.5)
        >>> h.to_frame()[["t", "state", "state_std"]].to_numpy().tolist()
        [[0.0, 1.0, 0.5]]
        """
        import pandas as pd

        return pd.DataFrame({name: getattr(self, name) for name in self.columns})

    def normalised_innovation_squared(self) -> np.ndarray:
        """y_k**2 / S_k at each observation: chi-square with 1 degree of freedom if the filter is consistent."""
        return self.innovation**2 / self.innovation_variance


class ExtendedHistory(History):
    """A :class:`History` with the columns an option adds (``robust``, ``divergence``).

    The option sets their values for the next record in ``pending`` (a dict, name -> value)
    beforehand, so that the estimator's own ``record`` call stays as it is.
    """

    _BOOLEAN = History._BOOLEAN | {"diverged"}

    def __init__(self, extra: tuple[str, ...] = (), keep: bool = True, pending=None):
        self.pending = dict(pending or {})
        super().__init__(tuple(extra) + tuple(self.pending), keep)

    def record(self, **values) -> None:
        super().record(**values, **self.pending)


def finite(value, what: str) -> float:
    """``value`` as a float, or a ValueError naming ``what`` if it is not finite."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return value


def data_domains(events: Events) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
    """The observation and command ranges of a log: the domain rule for bases without one.

    Returns ``None`` for an observation range that is a single point. A command
    range that is a single value c (a log of one command level) becomes
    c -/+ max(|c|, 1) / 2: the action model is then fitted where it can be, at c
    (helper E, issue 20: such a log raised "pass command_domain=(low, high) to reset()").
    """

    def span(values):
        values = values[~np.isnan(values)]
        low, high = float(values.min()), float(values.max())
        return (low, high) if high > low else None

    commands = np.asarray(events.command, dtype=float)
    commands = commands[~np.isnan(commands)]
    command_domain = span(commands)
    if command_domain is None and commands.size:
        c = float(commands[0])
        pad = 0.5 * max(abs(c), 1.0)
        command_domain = (c - pad, c + pad)
    return span(events.observation), command_domain


def resolve_bases(
    sensor: Basis, action: Basis, observation_domain, command_domain
) -> tuple[Basis, Basis]:
    """Give each basis the domain passed in, where it has none of its own.

    Raises
    ------
    ValueError
        When a basis has no domain and none is given.
    """
    resolved = []
    for basis, domain, what in ((sensor, observation_domain, "observation"), (action, command_domain, "command")):
        basis = as_basis(basis, "sensor" if what == "observation" else "action")  # a basis string too
        if basis.domain is None:
            domain = check_domain(domain)
            if domain is None:
                raise ValueError(
                    f"the {what} basis {basis!r} has no domain: give it one, or pass "
                    f"{what}_domain=(low, high) to reset(), or use fit(log), which takes the "
                    f"{what} range of the log (that range must not be a single value)"
                )
            basis = basis.with_domain(domain)
        resolved.append(basis)
    return resolved[0], resolved[1]


class StreamingEstimator:
    """Base class: parameters, the event clock, the history, and ``fit`` by replay.

    Conventions, the scientific-Python way:

    * ``__init__`` only stores its arguments, under their own names;
      :meth:`get_params`, :meth:`set_params`, ``repr`` and :func:`clone` are
      derived from its signature. Validation happens in :meth:`reset`, so
      :meth:`set_params` cannot skip it.
    * What a run produces is stored under names with a trailing underscore
      (``history_``, and e.g. ``references_``, ``filter_`` in the Kalman
      estimator). The protocol's views, ``sensor_model``, ``action_model`` and
      ``history``, are properties that raise before the run starts.

    Subclasses implement :meth:`reset` (which calls :meth:`_start_run`),
    :meth:`on_command`, :meth:`on_observation`, the two model properties and
    :meth:`_snapshot_models`; they never see a :class:`~asami_prob.Log`.
    """

    _started = False
    #: History columns recorded beyond the core ones.
    history_columns: tuple[str, ...] = ()

    # ---- parameters ------------------------------------------------------
    @classmethod
    def _param_names(cls) -> list[str]:
        signature = inspect.signature(cls.__init__)
        names = []
        for name, parameter in signature.parameters.items():
            if name == "self":
                continue
            if parameter.kind in (parameter.VAR_POSITIONAL, parameter.VAR_KEYWORD):
                raise TypeError(f"{cls.__name__}.__init__ must name its parameters (no *args or **kwargs)")
            names.append(name)
        return names

    def get_params(self, deep: bool = False) -> dict:
        """The constructor arguments, by name (the estimator's whole configuration).

        ``deep=True``: also the parameters of arguments that have their own (the option objects),
        as ``name__parameter`` (scikit-learn's convention; its default is ``deep=True``, this
        project's is the plain arguments, which its model files and sweeps record).
        """
        params = {name: getattr(self, name) for name in self._param_names()}
        if deep:
            for name, value in list(params.items()):
                if hasattr(value, "get_params") and not isinstance(value, type):
                    params.update({f"{name}__{key}": sub for key, sub in value.get_params(deep=True).items()})
        return params

    def set_params(self, **params):
        """Change constructor arguments; they take effect at the next :meth:`reset` or :meth:`fit`.

        ``name__parameter`` changes a parameter of an argument that has its own (an option object).

        Raises
        ------
        ValueError
            For a name that is not a constructor argument.
        """
        valid = self._param_names()
        for key, value in params.items():
            name, _, nested = key.partition("__")
            if name not in valid:
                raise ValueError(f"{type(self).__name__} has no parameter {name!r}; its parameters: {', '.join(valid)}")
            if nested:
                inner = getattr(self, name)
                if not hasattr(inner, "set_params"):
                    raise ValueError(f"{type(self).__name__}.{name} = {inner!r} has no parameter {nested!r}")
                changed = inner.set_params(**{nested: value})
                setattr(self, name, inner if changed is None else changed)
            else:
                setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{name}={value!r}" for name, value in self.get_params(deep=False).items())
        return f"{type(self).__name__}({args})"

    # ---- pickling: the run's bound event methods and steps are rebuilt, not pickled ----
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for name in ("on_command", "on_observation"):
            state.pop(name, None)
        steps = state.pop("_steps", None)
        state["_steps_engine"] = None if steps is None else steps.engine
        return state

    def __setstate__(self, state: dict) -> None:
        engine = state.pop("_steps_engine", None)
        self.__dict__.update(state)
        if "_steps_engine" in state or engine is not None or self._started:
            self._rebind(engine)

    def _rebind(self, engine) -> None:
        """After unpickling: the steps on ``engine`` (None: the object path) and the event methods."""
        if engine is not None:
            from .kernels import steps_for

            self._steps = steps_for(self._STEP_MODULE, engine)
        elif "_steps" not in self.__dict__ and self._started:
            self._steps = None
        if self._started and hasattr(self, "_bind_events"):
            self._bind_events()

    #: The module of this estimator's steps (:mod:`asami_prob.estimators.kernels`), where it has one.
    _STEP_MODULE = None

    # ---- the events: bound at reset on the instance (the steps, or the extended object path) ----
    def on_command(self, t: float, command: float) -> None:
        """The robot issues ``command`` at time ``t``; it is held until the next one."""
        if not self._started:
            self.reset()  # which binds the run's own event methods on the instance (the shortest path)
        self.__dict__["on_command"](t, command)

    def on_observation(self, t: float, observation: float) -> None:
        """The robot reads ``observation`` at time ``t``."""
        if not self._started:
            self.reset()
        self.__dict__["on_observation"](t, observation)

    def _bind_events(self) -> None:
        """The run's event methods, bound on the instance: the steps (watched with ``divergence``) or the objects."""
        if self._steps is None:
            self.on_command, self.on_observation = self._command_objects, self._observation_objects
        else:
            self.on_command = self._command_step
            if getattr(self, "divergence", None) is not None:
                self.on_observation = self._observation_watched
            else:
                self.on_observation = self.history_.stepper(self._steps.observation, self._st, self._snapshot_step,
                                                            self._refused)

    def _observation_watched(self, t: float, observation: float) -> None:
        """The observation's step, then the divergence watch (which may restart) and the snapshot."""
        status = self.history_.record_step(self._steps.observation, self._st, float(t), float(observation))
        if status != OK and status != DUE:
            self._refused(status, t, observation)
        self._watch_step(float(t))
        self.history_.fill_last(**self.history_.pending)
        if status == DUE:
            self._snapshot_step()

    def _command_step(self, t: float, command: float) -> None:
        """A command through the steps (``command(st, t, c)``; classic ASAMI's also takes A_0(c))."""
        status = self._steps.command(self._st, float(t), float(command))
        if status:
            raise_status(status, t, command, "command", self._st[CLOCK_T])

    def _refused(self, status: int, t: float, observation: float) -> None:
        raise_status(status, t, observation, "observation", self._st[CLOCK_T])

    def _snapshot_width(self) -> int:
        """A snapshot row of the steps: [rel, mean (dim), P (dim x dim)] (classic ASAMI's differs)."""
        return 1 + self._layout.dim * (self._layout.dim + 1)

    def _snapshot_step(self) -> None:
        """A snapshot row from the steps (and the next one scheduled), kept as a snapshot."""
        row = np.empty(self._snapshot_width())
        self._steps.snapshot(self._st, row)
        self._collect_snapshots(row[None])

    # ---- the run ---------------------------------------------------------
    def _start_run(self) -> None:
        """Reset the event clock and the history; called at the end of :meth:`reset`."""
        self._t0 = self._t = None
        self._next_snapshot = 0.0
        self.history_ = History(self.history_columns, keep=getattr(self, "record_history", True))
        self._started = True

    def _require_started(self) -> None:
        if not self._started:
            raise ValueError("the estimator has not been started: call fit(log) or reset()")

    @property
    def history(self) -> History:
        """What the run recorded at each observation (:class:`History`)."""
        self._require_started()
        return self.history_

    def _clock(self, t: float) -> tuple[float, float]:
        """Move the event clock to ``t``: returns (previous event time, seconds elapsed).

        Starts the run (``reset()``) on the first event if it was not started;
        the first event returns (t, 0) and fixes the time origin ``_t0``.

        Raises
        ------
        ValueError
            For a non-finite time or one before the previous event.
        """
        if not self._started:
            self.reset()
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"time must be finite, got {t!r}")
        if self._t is None:
            self._t0 = self._t = t
            return t, 0.0
        previous = self._t
        if t < previous:
            raise ValueError(f"time goes backwards: {t} s after {previous} s")
        self._t = t
        return previous, t - previous

    def _snapshot(self, rel: float) -> None:
        """Keep the models when a snapshot is due at ``rel`` seconds (one per interval reached)."""
        if rel >= self._next_snapshot:
            if not self.history_.keep:
                self._next_snapshot = math.inf
                return
            self.history_.snapshots.append(Snapshot(rel, *self._snapshot_models()))
            interval = self.snapshot_interval
            self._next_snapshot = interval * (math.floor(rel / interval) + 1.0)
            if self._next_snapshot <= rel:  # rounding at an exact multiple
                self._next_snapshot += interval

    def _snapshot_models(self) -> tuple:
        """(sensor model or None, action model or None) for a snapshot, in the estimator's own units."""
        raise NotImplementedError

    # ---- the models, in the user's units where given ---------------------
    @staticmethod
    def _finite(model, what: str):
        """The model, or a ValueError: a model with a non-finite coefficient is never returned."""
        values = np.r_[model.intercept, model.coefficients]
        if not np.all(np.isfinite(values)):
            raise ValueError(f"the {what} model is not finite: the fit has diverged numerically")
        return model

    def _unit_map(self, raw_sensor=None) -> tuple[float, float]:
        """(a, b): true state = a + b W, from the ``units`` parameter; (0, 1) without it.

        ``raw_sensor`` is the own-units sensor model where the caller has built it already.
        """
        units = check_units(getattr(self, "units", None))
        if units is None:
            return 0.0, 1.0
        return unit_map(self._sensor_model_raw() if raw_sensor is None else raw_sensor, units)

    def _user_model(self, what: str, raw_model, in_units):
        """The ``what`` model: started, finite, ``in_units(raw)`` when ``units`` are given, else its own."""
        self._require_started()
        raw = self._finite(raw_model(), what)
        if getattr(self, "units", None) is None:
            return raw
        return in_units(raw)

    @property
    def sensor_model(self):
        """S: readings (array) to states (array of the same shape), in the ``units`` given, else the
        estimator's own. Raises before the model exists."""
        return self._user_model("sensor", self._sensor_model_raw, lambda raw: sensor_in_units(raw, *self._unit_map(raw)))

    @property
    def action_model(self):
        """A: commands to state velocities (state units per second of the log's time)."""
        return self._user_model("action", self._action_model_raw, lambda raw: action_in_units(raw, self._unit_map()[1]))

    @property
    def drift_model(self):
        """D: states to rates, with the ``drift`` option (see the estimator's ``_drift_model_raw``)."""
        return self._user_model("drift", self._drift_model_raw, lambda raw: drift_in_units(raw, *self._unit_map()))

    def _drift_model_raw(self):
        raise ValueError(f"{type(self).__name__} has no drift model")

    def to_units(self, states):
        """States from the estimator's own units (``history``) into the ``units`` given (a + b W).

        Without ``units`` they are returned unchanged. The Kalman estimator's own unit is fixed for the
        whole run (the pinned gauge), so its whole history maps exactly; classic ASAMI's drifts while
        it learns, so its early history maps only approximately.
        """
        a, b = self._unit_map()
        return a + b * np.asarray(states, dtype=float)

    def fit(self, log, progress=None, screening=None, runs=None):
        """Consume a whole log (a :class:`~asami_prob.Log` or its :class:`~asami_prob.Events`).

        Bases without a domain take the log's observation range (sensor) and
        command range (action). The state column, if any, is never read.
        ``progress``, if given, is called with the fraction of events replayed
        (about a hundred times, and with 1.0 at the end).
        ``screening``: the bad-event screening before the replay
        (:mod:`asami_prob.screening`): None for its defaults, a
        :class:`~asami_prob.screening.Screening`, or False for none. Its
        report is ``fit_report_``; a :class:`~asami_prob.screening.FitWarning`
        says when it skipped or flagged anything, and when the data do not determine a
        model's coefficients (``undetermined_``: what was found; empty when all is well).
        ``runs``: a run label per event, as a log's ``segment`` column (default: the log's own, if
        it has one). A log of several runs (:mod:`asami_prob.log.runs`; with the screening's
        ``gap_restarts``, also the gaps) is replayed run after run, the state restarted at each
        run's first event and the models learning on (``runs_``: each run's first event); an
        estimator that cannot restart its state raises a ValueError saying so.
        """
        events = as_events(log)
        starts = run_starts_of(log, runs, len(events.t))
        events, self.fit_report_ = screen_for_fit(events, screening, runs=starts)  # bad events: raise, or skip and count
        self.runs_ = starts if self.fit_report_ is None else self.fit_report_.runs
        observation_domain, command_domain = data_domains(events)
        self.reset(observation_domain=observation_domain, command_domain=command_domain)
        self._replay_runs(events, self.runs_, progress)
        self.undetermined_ = self._undetermined(events)
        if self.undetermined_:
            warnings.warn(FitWarning("fit: " + "; ".join(self.undetermined_)), stacklevel=2)
        return self

    def _undetermined(self, events: Events) -> list[str]:
        """Messages for the models whose coefficients the data do not determine (none here)."""
        return []

    _in_runs = False  # True while a log of several runs is replayed run by run

    def _replay_runs(self, events: Events, starts, progress=None) -> None:
        """``fit``'s replay of a log of one run (:meth:`_replay`) or of several, run by run (:meth:`_new_run` between)."""
        if len(starts) <= 1:
            return self._replay(events, progress)
        unsupported = self._runs_unsupported()
        if unsupported is not None:
            raise ValueError(f"the log has {len(starts)} runs (its segment column, or gaps with the screening's "
                             f"gap_restarts), and {unsupported}: fit one run, or use KalmanASAMI or ClassicASAMI")
        n = len(events.t)
        self._in_runs = True
        try:
            self._prepare_runs(events)
            for k, part in enumerate(run_slices(starts, n)):
                run = Events(events.t[part], events.command[part], events.observation[part])
                if k:
                    self._new_run(run)
                inner = None if progress is None else (lambda f, a=part.start, b=part.stop: progress((a + f * (b - a)) / n))
                self._replay(run, inner)
        finally:
            self._in_runs = False

    def _runs_unsupported(self) -> str | None:
        """Why this estimator cannot restart its state between runs (None: it can)."""
        return f"{type(self).__name__} does not restart its state between runs"

    def _prepare_runs(self, events: Events) -> None:
        """Before a replay run by run: what ``fit`` takes from the whole log (nothing here)."""

    def _new_run(self, events: Events) -> None:
        """Restart the state for a new run whose events are ``events`` (the models kept)."""
        raise NotImplementedError

    def _replay(self, events: Events, progress=None) -> None:
        """Feed the events of ``fit`` (estimators with a compiled kernel replace this)."""
        replay(self, events, progress)

    def _clock_from(self, st) -> None:
        """The event clock from a kernel's state vector (its first two slots, ``kernels.linear.clock``)."""
        started = not math.isnan(st[CLOCK_T])
        self._t0, self._t = (float(st[CLOCK_T0]), float(st[CLOCK_T])) if started else (None, None)

    def _replay_steps(self, events: Events, progress, chunk, snapshot_width: int) -> None:
        """The driver of a whole-log replay on an estimator's steps (either engine).

        ``chunk(part, rows, snapshots) -> (status, event, n_snapshots)`` replays the events
        ``part`` (a slice) into the history rows and snapshot rows given. The log goes in about
        a hundred chunks when ``progress`` is given, in one otherwise. A status other than OK
        raises the error the streaming call would, naming the event (as :func:`replay`).
        """
        history = self.history_
        observed = ~np.isnan(events.observation)
        n_obs = int(np.count_nonzero(observed))
        buffer = history.rows(n_obs)
        snapshots = np.empty((snapshot_rows(events.t, self.snapshot_interval, n_obs) if history.keep else 0,
                              snapshot_width))
        n = events.t.size
        step = max(1, n // 100) if progress is not None else max(1, n)
        for start in range(0, n, step):
            part = slice(start, min(n, start + step))
            status, event, n_snap = chunk(part, buffer[len(history):], snapshots)
            done = part.stop if status == OK else start + int(event)
            history.extend(int(np.count_nonzero(observed[start:done])))
            self._collect_snapshots(snapshots[:n_snap])
            snapshots = snapshots[n_snap:]
            if status != OK:
                self._raise_at(events, start + int(event), status)
            if progress is not None:
                progress(part.stop / n)

    def _raise_at(self, events: Events, i: int, status: int) -> None:
        """The error of a replay that stopped at event ``i`` with ``status`` (the message of :func:`replay`)."""
        t, command, observation = float(events.t[i]), float(events.command[i]), float(events.observation[i])
        bad_command = not (math.isnan(command) or math.isfinite(command))
        what, value = ("command", command) if bad_command else ("observation", observation)
        previous = float(self._st[CLOCK_T])  # the kernels' clock does not move on a refused event
        try:
            raise_status(status, t, value, what, previous)
        except (ValueError, ArithmeticError) as exc:
            named = ", ".join(f"{name} {v!r}" for name, v in (("command", command), ("observation", observation))
                              if not math.isnan(v))
            raise ValueError(f"event {i} at t = {t!r} s ({named}): {exc}") from exc

    def fit_many(self, logs, progress=None) -> list:
        """One fitted clone of this estimator per log, each the same as ``clone(self).fit(log)``.

        Estimators with a compiled kernel run each log's whole replay in compiled code;
        the others fit the clones one after the other.

        Parameters
        ----------
        logs : sequence of Log or Events
        progress : callable, optional
            Called with the fraction of logs done after each log.

        Returns
        -------
        list of estimators, one per log, in order.
        """
        logs = list(logs)
        fitted = []
        for i, log in enumerate(logs, 1):
            fitted.append(clone(self).fit(log))
            if progress is not None:
                progress(i / len(logs))
        return fitted


def as_events(log) -> Events:
    """The events of a :class:`~asami_prob.Log` (or of anything with ``events()``), or ``Events`` as given.

    A :class:`pandas.DataFrame` with the columns ``t``, ``command``, ``observation`` (and
    optionally ``state``) is read as :meth:`Log.from_dataframe` reads it.

    Raises
    ------
    TypeError
        For anything else.
    """
    if isinstance(log, Events):
        return log
    if type(log).__module__.startswith("pandas") and type(log).__name__ == "DataFrame":
        log = Log.from_dataframe(log)  # columns t, command, observation (and state, never read)
    events = getattr(log, "events", None)
    if events is None:
        raise TypeError(f"expected a Log, its Events or a pandas DataFrame of one, got {type(log).__name__}")
    events = events()
    if not isinstance(events, Events):
        raise TypeError(f"{type(log).__name__}.events() returned {type(events).__name__}, not Events")
    return events


def clone(estimator):
    """A new, unfitted estimator with the same parameters (``type(e)(**e.get_params())``).

    Examples
    --------
    >>> from asami_prob.estimators import ClassicASAMI
    >>> from asami_prob.models import Polynomial
    >>> clone(ClassicASAMI(Polynomial(3), Polynomial(4), lam=0.05)).lam
    0.05
    """
    return type(estimator)(**estimator.get_params(deep=False))


def replay(estimator, events: Events, progress=None) -> None:
    """Feed events to a started estimator: at each event the command first, then the reading.

    ``progress(fraction)`` is called about a hundred times along the way and with 1.0 at the end.
    """
    on_command, on_observation = estimator.on_command, estimator.on_observation
    rows = zip(events.t.tolist(), events.command.tolist(), events.observation.tolist())
    n = len(events.t)
    step = max(1, n // 100) if progress is not None else n + 1
    i, t, command, observation = 0, math.nan, math.nan, math.nan
    try:
        # an overflow or an invalid operation is an error here, named with its event below,
        # never a silent inf or NaN in the models
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            for i, (t, command, observation) in enumerate(rows, 1):
                if not math.isnan(command):
                    on_command(t, command)
                if not math.isnan(observation):
                    on_observation(t, observation)
                if i % step == 0:
                    progress(i / n)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        what = ", ".join(
            f"{name} {value!r}" for name, value in (("command", command), ("observation", observation))
            if not math.isnan(value)
        )
        raise ValueError(f"event {i - 1} at t = {t!r} s ({what}): {exc}") from exc
    if progress is not None:
        progress(1.0)
