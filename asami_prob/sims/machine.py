"""What a domain built on :mod:`.plant`'s generic machine shares: its true models and its simulation.

A domain class mixes in :class:`MachineDomain`, names its kernel (``kernel="machine"``, as
:class:`~asami_prob.sims.engine.SimulatedDomain` says), and gives ``machine_parameters()`` (the
plant's parameter array), ``sensor_lag``, the exploration settings (``policy`` with
``_default_policy()``, or ``exploration_policy``; ``initial_state``, ``sample_interval``,
``sample_jitter``, ``rate_noise``, ``rate_noise_time``) and its ``ground_truth``. The readable
loop calls :mod:`.plant`'s functions, the compiled one their compiled versions: one source.
"""

from __future__ import annotations

import numpy as np

from . import plant
from .aibo import _expected_round
from .engine import Exploration, SimulatedDomain
from .physics import elementwise

__all__ = ["MachineDomain"]


class MachineDomain(SimulatedDomain):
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
        return elementwise(plant.machine_velocity, command, self._plain_parameters())

    def drift(self, state):
        """D(W), the state-dependent part of the rate, elementwise (0 without a drift)."""
        return elementwise(plant.machine_drift, state, self._plain_parameters())

    def raw_response(self, state):
        """The noise-free, unrounded raw reading at ``state`` (the sensor settled), elementwise."""
        return elementwise(plant.machine_mean_raw, state, self._plain_parameters())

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

    def _exploration(self) -> Exploration:
        """The plant's functions on one parameter list; a subclass's readable loop calls its own ``read``."""
        p = self._plain_parameters()
        own = type(self) is self._kernel_class
        return Exploration(
            (lambda state, rng: plant.machine_read(state, rng, p)) if own else self.read, self.initial_state,
            self.sample_interval, self.sample_jitter, self.rate_noise, self.rate_noise_time, self.sensor_lag,
            velocity=lambda command: plant.machine_velocity(command, p),
            step=lambda state, lagged, target, wobble, dt: plant.machine_step(state, lagged, target, wobble, dt, p),
        )
