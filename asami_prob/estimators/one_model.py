"""One model from the other (Sections 3.2, 3.3 and 5.2 of the paper).

* :func:`sensor_from_constant_action`: while one command is held, the state
  moves at a constant unknown rate, so time itself is a shifted and scaled
  state: regress t_k on obs_k (Figure 7a).
* :func:`sensor_from_action`: with an action model, integrate it over the
  commands to get W_a(t_k) and regress it on obs_k (Figure 7b).
* :func:`action_from_sensor`: with a sensor model, W_s(t_k) = S(obs_k) and the
  integrated regression of Eq. 3 gives the action model (Figure 8).

Each takes a log's events (never its state) and returns a
:class:`~asami_prob.models.LinearModel`. The regressions are the same
weighted incremental learner as ASAMI's, with ``gamma=1`` by default (every
point weighted alike).
"""

from __future__ import annotations

import math

import numpy as np

from ..log import held_commands
from ..models.bases import Basis, resolve_domain
from ..models.regressions import DirectRegression, IntegratedRegression, LinearModel
from .base import as_events

__all__ = ["sensor_from_constant_action", "sensor_from_action", "sensor_regression_from_action", "action_from_sensor", "state_from_action"]


def _observed(events):
    keep = ~np.isnan(events.observation)
    return events.t[keep], events.observation[keep]


def state_from_action(log, action_model) -> tuple[np.ndarray, np.ndarray]:
    """W_a(t_k) = int_{t_0}^{t_k} A(C(s)) ds at each observation, exact for piecewise-constant C.

    Before the first command the state is taken to be at rest.

    Parameters
    ----------
    log : Log or Events
    action_model : callable
        Commands (array) to state velocities (array).

    Returns
    -------
    t : ndarray, shape (n,)
        Observation times.
    state : ndarray, shape (n,)
        W_a at those times, with W_a(t_0) = 0.
    """
    events = as_events(log)
    held = held_commands(events.command)
    velocity = np.zeros_like(held)
    moving = ~np.isnan(held)
    velocity[moving] = action_model(held[moving])
    position = np.concatenate([[0.0], np.cumsum(np.diff(events.t) * velocity[:-1])])
    keep = ~np.isnan(events.observation)
    return events.t[keep], position[keep]


def sensor_from_constant_action(log, basis: Basis, gamma: float = 1.0) -> LinearModel:
    """A relative sensor model from a run under one constant command: regress t_k on obs_k.

    Raises
    ------
    ValueError
        If the command changes within the log.
    """
    events = as_events(log)
    commands = events.command[~np.isnan(events.command)]
    if np.unique(commands).size != 1:
        raise ValueError(
            f"the command must be constant over the log: {np.unique(commands).size} distinct commands"
        )
    t, obs = _observed(events)
    regression = DirectRegression(resolve_domain(basis, obs, "observation"), gamma)
    for x, y in zip(obs.tolist(), (t - events.t[0]).tolist()):
        regression.update(x, y)
    return regression.model()


def sensor_from_action(log, basis: Basis, action_model, gamma: float = 1.0) -> LinearModel:
    """A sensor model trained on the state integrated from an action model (Section 3.2)."""
    return sensor_regression_from_action(log, basis, action_model, gamma).model()


def sensor_regression_from_action(log, basis: Basis, action_model, gamma: float = 1.0) -> DirectRegression:
    """The regression behind :func:`sensor_from_action`, for callers that need its selection (degree changes)."""
    events = as_events(log)
    t, w_a = state_from_action(events, action_model)
    _, obs = _observed(events)
    regression = DirectRegression(resolve_domain(basis, obs, "observation"), gamma)
    for ti, x, y in zip((t - events.t[0]).tolist(), obs.tolist(), w_a.tolist()):
        regression.update(x, y, t=ti)
    return regression


def action_from_sensor(log, basis: Basis, sensor_model, gamma: float = 1.0) -> LinearModel:
    """An action model from the states a sensor model gives (Section 3.3, Eq. 3)."""
    events = as_events(log)
    commands = events.command[~np.isnan(events.command)]
    regression = IntegratedRegression(resolve_domain(basis, commands, "command"), gamma)
    states = np.full(events.t.shape, math.nan)
    seen = ~np.isnan(events.observation)
    states[seen] = sensor_model(events.observation[seen])  # W_s(t_k) = S(obs_k)
    t_prev = events.t[0]
    for t, c, w_s in zip(events.t.tolist(), events.command.tolist(), states.tolist()):
        if regression.holding_command:  # before the first command the state is at rest
            regression.advance(t - t_prev)
        t_prev = t
        if not math.isnan(c):
            regression.set_command(c)
        if not math.isnan(w_s):
            regression.update(w_s)
    return regression.model()
