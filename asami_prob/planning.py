"""Using learned models: the questions of the paper's Section 3.1, answered from the models alone.

Given a sensor model S (reading -> state), an action model A (command -> state velocity) and,
where one was learned, a drift model D (state -> rate, dW/dt = A(c) + D(W)):

* :func:`state_from_reading`: W = S(o);
* :func:`velocity_from_command`: dW/dt = A(c) (+ D(W) at a given state);
* :func:`time_to_reach`: how long a held command takes to bring the reading from one value to
  another, t = integral from W_0 to W_1 of dW / (A(c) + D(W)) (= (W_1 - W_0) / A(c) without D);
* :func:`command_to_reach`: the command that does it in a given time;
* :func:`operating_point`: where a held command settles, W* with A(c) + D(W*) = 0, and what a
  control engineer reads off the linearised plant there: the time constant tau = -1 / D'(W*),
  the static gain dW*/dc = A'(c) tau, the reading at W*; :func:`steady_state` for W* alone;
* :func:`command_for_steady_state`: the command whose steady state gives a reading.

``models`` is anything with ``sensor_model`` and ``action_model`` (and optionally
``drift_model``): a fitted estimator, or what :func:`asami_prob.load_models` returns. The
answers are in the models' units (the user's, where the estimator was given ``units``). Nothing
here reads a ground truth.

A question outside the range the models were learned on (the readings and commands of the
basis domains, which ``fit(log)`` takes from the log) is refused with a :class:`PlanningError`
that gives the range: a learned polynomial says nothing reliable beyond its data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq

__all__ = [
    "PlanningError",
    "state_from_reading",
    "velocity_from_command",
    "time_to_reach",
    "command_to_reach",
    "OperatingPoint",
    "operating_point",
    "steady_state",
    "command_for_steady_state",
]

#: Points of the grid over the command range on which a command is first bracketed.
COMMAND_GRID = 401
#: Points of the grid over the learned state range on which a steady state is first bracketed.
STATE_GRID = 401
#: Step of the central differences for D'(W) and A'(c), as a fraction of the model's input span.
DERIVATIVE_STEP = 1e-4


class PlanningError(ValueError):
    """A planning question the models cannot answer (outside their range, or no solution)."""


def _drift_model(models):
    """The drift model, or None (an estimator without the option raises on the property)."""
    try:
        return getattr(models, "drift_model", None)
    except ValueError:
        return None


def _within(value: float, domain, what: str, unit: str = "") -> float:
    value = float(value)
    if not math.isfinite(value):
        raise PlanningError(f"the {what} must be finite, got {value!r}")
    low, high = domain
    if not (low <= value <= high):
        raise PlanningError(f"{what} {value:g}{unit} is outside the range the models were learned on, {low:g} to {high:g}")
    return value


def _one(model, x: float) -> float:
    return float(np.asarray(model(np.array([x])), dtype=float)[0])


def state_from_reading(models, reading: float) -> float:
    """W = S(reading).

    Raises
    ------
    PlanningError
        For a reading outside the learned reading range.

    Examples
    --------
    >>> from asami_prob.models import LinearModel, Polynomial
    >>> class Models:
    ...     sensor_model = LinearModel(Polynomial(1, (0.0, 10.0)), 5.0, [5.0])   # S(o) = o
    ...     action_model = LinearModel(Polynomial(1, (-1.0, 1.0)), 0.0, [2.0])   # A(c) = 2 c
    >>> state_from_reading(Models, 4.0)
    4.0
    >>> round(time_to_reach(Models, 0.5, 2.0, 8.0), 12), round(command_to_reach(Models, 2.0, 8.0, 6.0), 9)
    (6.0, 0.5)
    """
    sensor = models.sensor_model
    return _one(sensor, _within(reading, sensor.basis.domain, "reading"))


def velocity_from_command(models, command: float, state: float | None = None) -> float:
    """dW/dt under ``command``: A(c), plus D(state) where a drift model was learned.

    Raises
    ------
    PlanningError
        For a command outside the learned command range, or a drift model without a ``state``.
    """
    action = models.action_model
    velocity = _one(action, _within(command, action.basis.domain, "command"))
    drift = _drift_model(models)
    if drift is not None:
        if state is None:
            raise PlanningError("the models have a drift model: the velocity depends on the state; give state=")
        velocity += _one(drift, state)
    return velocity


def time_to_reach(models, command: float, from_reading: float, to_reading: float) -> float:
    """Seconds (the log's time unit) for ``command``, held, to bring the reading from one value to another.

    t = (W_1 - W_0) / A(c) without a drift model; with one, the integral of dW / (A(c) + D(W))
    from W_0 = S(from_reading) to W_1 = S(to_reading) (adaptive quadrature).

    Raises
    ------
    PlanningError
        Outside the learned ranges, or when the command never gets there (its velocity is zero
        or points the other way somewhere between the two states).
    """
    w0, w1 = state_from_reading(models, from_reading), state_from_reading(models, to_reading)
    if w1 == w0:
        return 0.0
    action = models.action_model
    a = _one(action, _within(command, action.basis.domain, "command"))
    drift = _drift_model(models)
    if drift is None:
        if a == 0.0 or (w1 - w0) / a < 0:
            raise PlanningError(f"command {command:g} never brings the reading from {from_reading:g} to {to_reading:g}")
        return (w1 - w0) / a
    grid = np.linspace(w0, w1, 201)
    rates = a + np.asarray(drift(grid), dtype=float)
    if np.any(rates * (w1 - w0) <= 0):
        raise PlanningError(
            f"command {command:g} never brings the reading from {from_reading:g} to {to_reading:g}: "
            "the rate, with the drift, stops or turns on the way"
        )
    value, _ = quad(lambda w: 1.0 / (a + _one(drift, w)), w0, w1, limit=200)
    return float(value)


def command_to_reach(models, from_reading: float, to_reading: float, duration: float) -> float:
    """The command that, held, brings the reading from one value to another in ``duration`` seconds.

    Solves time_to_reach(c) = duration over the learned command range: the grid of
    ``COMMAND_GRID`` commands brackets a solution, Brent's method refines it. Where several
    commands do it (a model that is not monotone), the one nearest to command 0 is returned.

    Raises
    ------
    PlanningError
        Outside the learned ranges, for a nonpositive duration, or when no command in the range does it.
    """
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise PlanningError(f"duration must be a positive number of seconds, got {duration!r}")
    for reading in (from_reading, to_reading):
        state_from_reading(models, reading)  # refuses readings outside the learned range, first
    low, high = models.action_model.basis.domain

    def miss(c: float) -> float:  # the rate needed, against the rate the command gives (no drift: exact)
        try:
            return 1.0 / time_to_reach(models, c, from_reading, to_reading) - 1.0 / duration
        except PlanningError:
            return -1.0 / duration  # never gets there: infinitely slow

    # a bracket across a sign change of the velocity itself is not a solution: keep real ones
    roots = [c for c in _roots(miss, low, high, COMMAND_GRID) if abs(miss(c)) <= 1e-9 / duration]
    if not roots:
        raise PlanningError(
            f"no command in the learned range {low:g} to {high:g} brings the reading from {from_reading:g} "
            f"to {to_reading:g} in {duration:g} s"
        )
    return float(min(roots, key=abs))


@dataclass(frozen=True)
class OperatingPoint:
    """Where a held command settles, and the plant linearised there (see :func:`operating_point`).

    Attributes
    ----------
    command : float
        The command held.
    state : float
        W*, the state where A(c) + D(W*) = 0 (the models' state units).
    reading : float
        The reading at W*: the solution of S(o) = W* over the learned readings.
    time_constant : float
        tau = -1 / D'(W*), in the log's time unit: small deviations from W* decay as exp(-t / tau).
    gain : float
        The static gain dW*/dc = A'(c) tau: state units per command unit.
    """

    command: float
    state: float
    reading: float
    time_constant: float
    gain: float


def _derivative(model, x: float) -> float:
    """dModel/dx at ``x``: a central difference of step DERIVATIVE_STEP of the basis's span."""
    low, high = model.basis.domain
    h = DERIVATIVE_STEP * (high - low)
    return (_one(model, x + h) - _one(model, x - h)) / (2.0 * h)


def _roots(f, low: float, high: float, n: int) -> list[float]:
    """The roots of ``f`` on [low, high]: sign changes on an n-point grid, refined by Brent's method."""
    grid = np.linspace(low, high, n)
    values = np.array([f(x) for x in grid])
    roots = [float(x) for x, v in zip(grid, values) if v == 0.0]
    for i in np.flatnonzero(values[:-1] * values[1:] < 0):
        roots.append(float(brentq(f, grid[i], grid[i + 1], xtol=1e-12 * (high - low))))
    return sorted(roots)


def _reading_of_state(models, state: float) -> float:
    """The reading o with S(o) = state, over the learned readings (the one nearest the middle if several)."""
    sensor = models.sensor_model
    low, high = sensor.basis.domain
    roots = _roots(lambda o: _one(sensor, o) - state, low, high, STATE_GRID)
    if not roots:
        raise PlanningError(f"no learned reading ({low:g} to {high:g}) has state {state:g}")
    return min(roots, key=lambda o: abs(o - 0.5 * (low + high)))


def _state_range(models) -> tuple[float, float]:
    """The states the sensor model gives over the learned readings."""
    sensor = models.sensor_model
    states = np.asarray(sensor(np.linspace(*sensor.basis.domain, STATE_GRID)), dtype=float)
    return float(states.min()), float(states.max())


def operating_point(models, command: float) -> OperatingPoint:
    """Where ``command``, held, brings the plant dW/dt = A(c) + D(W), and the plant linearised there.

    W* solves A(c) + D(W*) = 0 over the states the sensor model gives on the learned readings
    (grid bracketing, then Brent's method); a stable W* has D'(W*) < 0, and the one returned is
    the stable root nearest the middle of that range. Around it, dW/dt ~ D'(W*) (W - W*) +
    A'(c) (c' - c), a first-order plant with time constant tau = -1 / D'(W*) and static gain
    dW*/dc = -A'(c) / D'(W*) = A'(c) tau. Derivatives are central differences
    (:data:`DERIVATIVE_STEP`).

    Parameters
    ----------
    models : fitted estimator or loaded models
        With ``sensor_model``, ``action_model`` and a ``drift_model`` (a plant without one has no
        steady state: a held command moves it at the constant rate A(c)).
    command : float
        Within the learned command range.

    Returns
    -------
    OperatingPoint

    Raises
    ------
    PlanningError
        Without a drift model, for a command outside the learned range, or when no stable steady
        state lies within the learned states.

    Examples
    --------
    Newton cooling towards 20 with a heater that adds 2 c per time unit (tau 10, gain 20):

    >>> from asami_prob.models import LinearModel, Polynomial
    >>> class Models:
    ...     sensor_model = LinearModel(Polynomial(1, (0.0, 100.0)), 50.0, [50.0])   # S(o) = o
    ...     action_model = LinearModel(Polynomial(1, (0.0, 2.0)), 2.0, [2.0])       # A(c) = 2 c
    ...     drift_model = LinearModel(Polynomial(1, (0.0, 100.0)), -3.0, [-5.0])    # D(W) = -(W - 20) / 10
    >>> p = operating_point(Models, 1.5)
    >>> round(p.state, 9), round(p.reading, 9), round(p.time_constant, 6), round(p.gain, 6)
    (50.0, 50.0, 10.0, 20.0)
    """
    drift = _drift_model(models)
    if drift is None:
        raise PlanningError(
            "the models have no drift model: a held command moves the state at the constant rate A(c) and never "
            "settles; fit with drift (e.g. drift=Polynomial(1)) to get steady states and time constants"
        )
    action = models.action_model
    command = _within(command, action.basis.domain, "command")
    a = _one(action, command)
    low, high = _state_range(models)
    roots = _roots(lambda w: a + _one(drift, w), low, high, STATE_GRID)
    stable = [w for w in roots if _derivative(drift, w) < 0]
    if not stable:
        found = f"the unstable one(s) at {', '.join(f'{w:.4g}' for w in roots)}" if roots else "none"
        raise PlanningError(
            f"command {command:g} has no stable steady state within the learned states {low:.4g} to {high:.4g} "
            f"({found}): the plant runs out of the range the models were learned on"
        )
    state = min(stable, key=lambda w: abs(w - 0.5 * (low + high)))
    tau = -1.0 / _derivative(drift, state)
    return OperatingPoint(
        command=command,
        state=state,
        reading=_reading_of_state(models, state),
        time_constant=tau,
        gain=_derivative(action, command) * tau,
    )


def steady_state(models, command: float) -> float:
    """W*, the state where ``command``, held, settles: :func:`operating_point`'s ``state``."""
    return operating_point(models, command).state


def command_for_steady_state(models, reading: float) -> float:
    """The command whose steady state has this reading: A(c) = -D(S(reading)), solved over the learned commands.

    Where several commands do it (an action model that is not monotone), the one nearest to
    command 0 is returned.

    Raises
    ------
    PlanningError
        Without a drift model, for a reading outside the learned range, or when no command in the
        learned range holds the plant there.

    Examples
    --------
    >>> from asami_prob.models import LinearModel, Polynomial
    >>> class Models:
    ...     sensor_model = LinearModel(Polynomial(1, (0.0, 100.0)), 50.0, [50.0])
    ...     action_model = LinearModel(Polynomial(1, (0.0, 2.0)), 2.0, [2.0])
    ...     drift_model = LinearModel(Polynomial(1, (0.0, 100.0)), -3.0, [-5.0])
    >>> round(command_for_steady_state(Models, 40.0), 9)
    1.0
    """
    drift = _drift_model(models)
    if drift is None:
        raise PlanningError("the models have no drift model: no command holds the plant still but one with A(c) = 0")
    needed = -_one(drift, state_from_reading(models, reading))
    action = models.action_model
    low, high = action.basis.domain
    roots = _roots(lambda c: _one(action, c) - needed, low, high, COMMAND_GRID)
    if not roots:
        raise PlanningError(
            f"no command in the learned range {low:g} to {high:g} holds the reading at {reading:g} "
            f"(it needs a rate of {needed:.4g} against the drift)"
        )
    return min(roots, key=abs)
