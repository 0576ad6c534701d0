"""What a domain built on :mod:`.plant`'s generic machine shares: its true models and its simulation.

A domain class mixes in :class:`MachineDomain` and gives ``machine_parameters()`` (the plant's
parameter array), ``sensor_lag``, the exploration settings (``exploration_policy``,
``initial_state``, ``sample_interval``, ``sample_jitter``, ``rate_noise``, ``rate_noise_time``)
and its ``ground_truth``. The readable loop calls :mod:`.plant`'s functions, the compiled one
their compiled versions: one source.
"""

from __future__ import annotations

import numpy as np

from ..log import Log
from . import plant
from .aibo import _expected_round
from .engine import simulate_domain

__all__ = ["MachineDomain"]


class MachineDomain:
    """The true models and ``simulate`` of a domain made of :mod:`.plant`'s machine (a mixin).

    Examples
    --------
    >>> from asami_prob.sims import Tank
    >>> tank = Tank()
    >>> isinstance(tank, MachineDomain), tank.state_dependent, float(tank.state_velocity(0.0))
    (True, True, 0.0)
    """

    #: The drift is part of the plant (``measured_truth`` gives D at the measured states).
    @property
    def state_dependent(self) -> bool:
        return int(self.machine_parameters()[plant.M_DRIFT]) != plant.DRIFT_NONE

    def _plain_parameters(self) -> list:
        # Python floats for the readable loop: the same numbers as the array, faster than numpy scalars
        return self.machine_parameters().tolist()

    # ---- the true models -------------------------------------------------
    def state_velocity(self, command):
        """A(c): the rate the actuator drives the state towards at a held command, elementwise."""
        p = self._plain_parameters()
        c = np.asarray(command, dtype=float)
        return np.array([plant.machine_velocity(float(x), p) for x in c.ravel()]).reshape(c.shape)

    def drift(self, state):
        """D(W), the state-dependent part of the rate, elementwise (0 without a drift)."""
        p = self._plain_parameters()
        w = np.asarray(state, dtype=float)
        return np.array([plant.machine_drift(float(x), p) for x in w.ravel()]).reshape(w.shape)

    def raw_response(self, state):
        """The noise-free, unrounded raw reading at ``state`` (the sensor settled), elementwise."""
        p = self._plain_parameters()
        w = np.asarray(state, dtype=float)
        return np.array([plant.machine_mean_raw(float(x), p) for x in w.ravel()]).reshape(w.shape)

    def mean_reading(self, state):
        """Expected reading at ``state``: E[lsb round((raw + sigma e) / lsb)], exactly (the ADC's clip left out)."""
        p = self._plain_parameters()
        raw = np.atleast_1d(self.raw_response(state))
        lsb = p[plant.M_LSB]
        sigma = p[plant.M_NOISE_CONST] + p[plant.M_NOISE_PROP] * np.abs(raw - p[plant.M_RAW0])
        means = np.array([lsb * float(_expected_round(r / lsb, s / lsb)) for r, s in zip(raw, sigma)])
        return means.reshape(np.shape(state))

    # ---- simulation ------------------------------------------------------
    def read(self, state: float, rng: np.random.Generator) -> float:
        """One raw reading at the (sensed) state: :func:`.plant.machine_read`."""
        return plant.machine_read(state, rng, self._plain_parameters())

    def _step(self, state: float, lagged: float, target: float, wobble: float, dt: float) -> tuple[float, float]:
        """The motion over ``dt``: :func:`.plant.machine_step`."""
        return plant.machine_step(state, lagged, target, wobble, dt, self._plain_parameters())

    def _simulate(self, cls, duration: float, seed, engine: str) -> Log:
        """The log in the machine's own time unit (seconds unless the domain says otherwise)."""
        p = self._plain_parameters()
        own = type(self) is cls  # a subclass's readable loop calls its own methods (it may override them)

        def velocity(command):
            return plant.machine_velocity(command, p)

        def step(state, lagged, target, wobble, dt):
            return plant.machine_step(state, lagged, target, wobble, dt, p)

        def read(state, rng):
            return plant.machine_read(state, rng, p)

        return simulate_domain(
            self, cls, "machine", duration, seed, engine, read if own else self.read,
            self.exploration_policy, self.initial_state, self.sample_interval, self.sample_jitter,
            self.rate_noise, self.rate_noise_time, self.sensor_lag, velocity if own else None, step if own else None,
        )

