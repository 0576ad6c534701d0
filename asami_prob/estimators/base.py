"""The estimator interface: events in, models out.

Every estimator is fed the same way, whether from a whole log (``fit``) or
live on a robot (the streaming methods). ``fit`` is written once, here: it
takes the log's :class:`~asami_prob.Events` (times, commands, observations:
no state) and replays them through the streaming methods, so the two ways in
give bit-identical models and no estimator ever holds the ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from ..log import Events, Log
from ..models.bases import Basis, check_domain

__all__ = ["Estimator", "StreamingEstimator", "History", "Snapshot", "data_domains"]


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


@dataclass
class History:
    """What an estimator recorded at each observation, and its model snapshots.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Observation times, seconds since the run's first event.
    state_from_action : ndarray, shape (n,)
        The action-based estimate W_a at each observation, before the pull.
    state_from_sensor : ndarray, shape (n,)
        W_s = S_t(obs), NaN where the sensor model was not used yet.
    snapshots : list of Snapshot
        Models at regular times (every ``snapshot_interval`` seconds).
    """

    _t: list = field(default_factory=list)
    _wa: list = field(default_factory=list)
    _ws: list = field(default_factory=list)
    snapshots: list = field(default_factory=list)

    def record(self, t: float, state_from_action: float, state_from_sensor: float) -> None:
        self._t.append(t)
        self._wa.append(state_from_action)
        self._ws.append(state_from_sensor)

    @property
    def t(self) -> np.ndarray:
        return np.array(self._t)

    @property
    def state_from_action(self) -> np.ndarray:
        return np.array(self._wa)

    @property
    def state_from_sensor(self) -> np.ndarray:
        return np.array(self._ws)


def finite(value, what: str) -> float:
    """``value`` as a float, or a ValueError naming ``what`` if it is not finite."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return value


def data_domains(events: Events) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
    """The observation and command ranges of a log: the domain rule for bases without one.

    Returns ``None`` for a range that is a single point.
    """

    def span(values):
        values = values[~np.isnan(values)]
        low, high = float(values.min()), float(values.max())
        return (low, high) if high > low else None

    return span(events.observation), span(events.command)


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
    """Base class: ``fit`` replays a log's events through the streaming methods.

    Subclasses implement :meth:`reset` (which must set ``_t0 = _t = None`` and
    ``_started = True``), :meth:`on_command`, :meth:`on_observation` and the
    model properties; they never see a :class:`~asami_prob.Log`.
    """

    _started = False

    def _require_started(self) -> None:
        if not self._started:
            raise ValueError("the estimator has not been started: call fit(log) or reset()")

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

    def fit(self, log: Log):
        """Consume a whole log and return the estimator.

        Bases without a domain take the log's observation range (sensor) and
        command range (action). The state column, if any, is never read.
        """
        events = log.events()
        observation_domain, command_domain = data_domains(events)
        self.reset(observation_domain=observation_domain, command_domain=command_domain)
        replay(self, events)
        return self


def replay(estimator, events: Events) -> None:
    """Feed events to a started estimator: at each event the command first, then the reading."""
    on_command, on_observation = estimator.on_command, estimator.on_observation
    for t, command, observation in zip(
        events.t.tolist(), events.command.tolist(), events.observation.tolist()
    ):
        if not math.isnan(command):
            on_command(t, command)
        if not math.isnan(observation):
            on_observation(t, observation)
