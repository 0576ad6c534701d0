"""The domain-simulator interface, the ground truth it holds for evaluation, and the readable event loop."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..log import Log
from .plant import noise_step, sense_step
from .policy import next_command
from .seeding import as_generator

__all__ = ["Domain", "GroundTruth", "as_generator", "explore", "measured_truth"]


@dataclass(frozen=True)
class GroundTruth:
    """What the paper measured by hand, for one domain: the only input evaluation needs.

    Parameters
    ----------
    commands : ndarray, shape (m,)
        Commands at which the action model is measured.
    velocities : ndarray, shape (m,)
        True state velocity (state units per second) at each command.
    states : ndarray, shape (q,)
        States at which the sensor model is measured.
    observations : ndarray, shape (q,)
        Mean sensor reading at each of those states.
    state_unit, velocity_unit : str
        Units for reports (for example ``"mm"`` and ``"mm/s"``).
    drift_states : ndarray, shape (r,), optional
        States at which the state-dependent part of the dynamics is known.
    drift_rates : ndarray, shape (r,), optional
        The true D(W) there, state units per second, for a domain whose state
        velocity is dW/dt = A(c) + D(W) (``velocities`` is always the
        command-only part A(c)). Both are None (the default) for a domain
        whose rate depends on the command only; give both or neither.

    Examples
    --------
    >>> truth = GroundTruth(commands=[-1.0, 0.0, 1.0], velocities=[-2.0, 0.0, 2.0],
    ...                     states=[10.0, 20.0], observations=[5.0, 3.0])
    >>> truth.state_range, truth.velocity_range
    (10.0, 4.0)
    """

    commands: np.ndarray
    velocities: np.ndarray
    states: np.ndarray
    observations: np.ndarray
    state_unit: str = ""
    velocity_unit: str = ""
    drift_states: np.ndarray | None = None
    drift_rates: np.ndarray | None = None

    def __post_init__(self):
        if (self.drift_states is None) != (self.drift_rates is None):
            raise ValueError("give both drift_states and drift_rates, or neither")
        for name in ("commands", "velocities", "states", "observations", "drift_states", "drift_rates"):
            if getattr(self, name) is None:
                continue
            array = np.array(getattr(self, name), dtype=float)
            array.flags.writeable = False
            object.__setattr__(self, name, array)
        if self.commands.shape != self.velocities.shape or self.commands.ndim != 1:
            raise ValueError("commands and velocities must be 1-D arrays of one length")
        if self.states.shape != self.observations.shape or self.states.ndim != 1:
            raise ValueError("states and observations must be 1-D arrays of one length")
        if self.drift_states is not None and (
            self.drift_states.shape != self.drift_rates.shape or self.drift_states.ndim != 1
        ):
            raise ValueError("drift_states and drift_rates must be 1-D arrays of one length")

    @property
    def state_range(self) -> float:
        return float(np.ptp(self.states))

    @property
    def velocity_range(self) -> float:
        return float(np.ptp(self.velocities))


@runtime_checkable
class Domain(Protocol):
    """A 1-D domain simulator.

    It emits the events a robot would log, with the true state attached for
    evaluation, and it holds the ground truth of its sensor and action models.

    Methods
    -------
    simulate(duration, seed)
        A :class:`~asami_prob.Log` of ``duration`` seconds, with ``state``.
        The same seed gives a bit-identical log.
    ground_truth()
        The :class:`GroundTruth` at the domain's measurement points.

    Attributes
    ----------
    name : str
        The name in :data:`~asami_prob.sims.DOMAINS`.
    trial_duration : float
        Seconds: a sensible length for one learning trial (the Aibo's is the
        paper's 150 s). Every domain has it, but it is left out of the
        protocol's members so that ``isinstance`` checks only ``name`` and
        the methods.
    state_unit, velocity_unit : str
        Units for reports.
    """

    name: str

    def simulate(self, duration: float, seed) -> Log: ...

    def ground_truth(self) -> GroundTruth: ...


def explore(
    duration: float,
    seed,
    policy,
    initial: tuple[float, float],
    velocity,
    step,
    read,
    sample_interval: float,
    sample_jitter: float,
    noise_std: float,
    noise_time: float,
    sensor_lag: float = 0.0,
) -> Log:
    """The event loop every domain shares: a policy exploring from raw readings, sampled with jitter.

    Events happen at readings (every ``sample_interval`` s, jittered uniformly by
    ``sample_jitter`` of it) and at command changes (every ``policy.hold`` s, or when the
    policy turns round at a reading). Between events the domain's ``step`` advances the
    state exactly; an Ornstein-Uhlenbeck noise on the rate (``noise_std``, correlation time
    ``noise_time``, :func:`~asami_prob.sims.plant.noise_step`) is held over each interval.

    Parameters
    ----------
    duration : float
        Seconds, positive and finite.
    seed : int, SeedSequence or Generator
        Draws, in this order: the initial state (uniform in ``initial``), the direction, then
        per event as the loop needs them. The same seed gives a bit-identical log, and a longer
        log begins with the shorter one.
    policy : Policy
    initial : (float, float)
        The interval the initial state is drawn from.
    velocity : callable
        Command -> the rate the actuator is driven towards (the true action model).
    step : callable
        ``step(state, lagged, target, wobble, dt) -> (state, lagged)``: the exact motion over
        ``dt`` with the lagged rate ``lagged`` approaching ``target`` and the noise ``wobble``.
    read : callable
        ``read(state, rng) -> reading``.
    sample_interval, sample_jitter, noise_std, noise_time : float
    sensor_lag : float
        Seconds: the sensor reads a lagged state W_s, dW_s/dt = (W - W_s) / sensor_lag, starting
        at the initial state (:func:`~asami_prob.sims.plant.sense_step`); 0 (the default) reads
        the state itself.

    The policy's commands are :func:`~asami_prob.sims.policy.next_command` (its ``draw``, or
    ``next_command`` for a policy that follows its last command).

    Returns
    -------
    Log
        One event per reading, plus one per command change between readings (command only);
        ``state`` the true state at each event.
    """
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be positive, got {duration!r}")
    if not (math.isfinite(sensor_lag) and sensor_lag >= 0):
        raise ValueError(f"sensor_lag must be finite and at least 0, got {sensor_lag!r}")
    rng = as_generator(seed)
    state = rng.uniform(*initial)
    sensed = state  # the lagged state the sensor reads (sensor_lag > 0)
    direction = 1 if rng.uniform() < 0.5 else -1
    lagged = 0.0  # the lagged rate
    wobble = 0.0  # OU rate noise
    command = next_command(policy, math.nan, direction, rng)
    target = float(velocity(command))

    t = 0.0
    next_sample = 0.0
    next_draw = policy.hold
    times, commands, readings, states = [], [], [], []
    pending_command = command  # issued at t = 0, logged with the first event
    while True:
        t_next = min(next_sample, next_draw)
        if t_next > duration:
            break
        dt = t_next - t
        if dt > 0:
            before = state
            state, lagged = step(state, lagged, target, wobble, dt)
            if sensor_lag > 0:
                sensed = sense_step(sensed, before, state, dt, sensor_lag)
            wobble = noise_step(wobble, dt, noise_std, noise_time, rng.standard_normal())
        t = t_next
        reading = math.nan
        if t == next_draw:
            pending_command = command = next_command(policy, command, direction, rng)
            next_draw = t + policy.hold
        if t == next_sample:
            reading = read(sensed if sensor_lag > 0 else state, rng)
            if not math.isfinite(reading):
                raise ValueError(f"a reading that is not finite ({reading!r}) at t = {t!r}, state {state!r}")
            turned = policy.turn(direction, reading)
            if turned != direction:
                direction = turned
                pending_command = command = next_command(policy, command, direction, rng)
                next_draw = t + policy.hold
            jitter = sample_jitter * (2.0 * rng.uniform() - 1.0)
            next_sample = t + sample_interval * (1.0 + jitter)
        target = float(velocity(command))
        times.append(t)
        commands.append(pending_command)
        readings.append(reading)
        states.append(state)
        pending_command = math.nan
    return Log(t=times, command=commands, observation=readings, state=states)


def measured_truth(domain, commands, states) -> GroundTruth:
    """A domain's :class:`GroundTruth` at the commands and states a person would measure.

    The velocities are ``domain.state_velocity``, the readings ``domain.mean_reading``; a domain
    whose ``state_dependent`` is true also gives ``domain.drift`` at the same states.
    """
    commands, states = np.asarray(commands, dtype=float), np.asarray(states, dtype=float)
    drift_states = drift_rates = None
    if getattr(domain, "state_dependent", False):
        drift_states, drift_rates = states, domain.drift(states)
    return GroundTruth(
        commands=commands,
        velocities=domain.state_velocity(commands),
        states=states,
        observations=domain.mean_reading(states),
        state_unit=domain.state_unit,
        velocity_unit=domain.velocity_unit,
        drift_states=drift_states,
        drift_rates=drift_rates,
    )
