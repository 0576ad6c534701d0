"""The domain-simulator interface and the ground truth it holds for evaluation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..log import Log

__all__ = ["Domain", "GroundTruth", "as_generator"]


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

    def __post_init__(self):
        for name in ("commands", "velocities", "states", "observations"):
            array = np.array(getattr(self, name), dtype=float)
            array.flags.writeable = False
            object.__setattr__(self, name, array)
        if self.commands.shape != self.velocities.shape or self.commands.ndim != 1:
            raise ValueError("commands and velocities must be 1-D arrays of one length")
        if self.states.shape != self.observations.shape or self.states.ndim != 1:
            raise ValueError("states and observations must be 1-D arrays of one length")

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
    """

    name: str

    def simulate(self, duration: float, seed) -> Log: ...

    def ground_truth(self) -> GroundTruth: ...


def as_generator(seed) -> np.random.Generator:
    """A ``numpy.random.Generator`` from a seed, a SeedSequence or a Generator.

    Never touches numpy's global random state.
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None:
        raise ValueError("a seed is required: simulations are reproducible by construction")
    return np.random.default_rng(seed)
