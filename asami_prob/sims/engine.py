"""How a domain simulates: the compiled loop where it covers the domain, else the readable one.

The one place above both engines: :func:`.base.explore` (the readable loop) and
:mod:`.compiled` (the kernel), neither of which imports the other. numba is imported with the
first simulation, not with the package. The ``simulate`` of every domain in
:data:`~asami_prob.sims.DOMAINS` and of the random machines is :class:`SimulatedDomain`'s; a
domain gives its :class:`Exploration`.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

from ..log import Log
from .base import explore
from .policy import Policy

__all__ = ["Exploration", "SimulatedDomain", "simulate_domain"]


class Exploration(NamedTuple):
    """What a domain passes to both loops, the readable one and the compiled one.

    Parameters
    ----------
    read : callable
        ``read(state, rng) -> reading`` (:func:`.base.explore`'s ``read``).
    initial : (float, float)
        The interval the initial state is drawn from.
    sample_interval, sample_jitter, noise_std, noise_time : float
        The sampling and the rate noise, as :func:`.base.explore`.
    sensor_lag : float
        The sensing lag, s (0: none).
    velocity, step : callable or None
        The readable loop's scalar functions for the domain's class itself (faster than its
        methods, the same numbers); a subclass, or None, calls ``state_velocity`` and ``_step``.

    Examples
    --------
    >>> from asami_prob.sims import Aibo
    >>> Aibo()._exploration().initial
    (1800.0, 3000.0)
    """

    read: Callable
    initial: tuple[float, float]
    sample_interval: float
    sample_jitter: float
    noise_std: float
    noise_time: float
    sensor_lag: float = 0.0
    velocity: Callable | None = None
    step: Callable | None = None


class SimulatedDomain:
    """Every domain's ``simulate`` and ``exploration_policy``, written once (a mixin).

    A domain class names its kernel in :data:`~asami_prob.sims.compiled.DOMAIN_KERNELS` as a class
    keyword, ``class Aibo(SimulatedDomain, kernel="aibo")``: the compiled loop covers that class
    itself; a subclass (which may override ``read``, ``_step`` or ``state_velocity``, which the
    kernel would not see) runs the readable loop. The class gives ``_exploration()`` (an
    :class:`Exploration`), ``state_velocity``, ``_step``, and ``policy`` with
    ``_default_policy()`` (or its own ``exploration_policy``).

    Examples
    --------
    >>> import numpy as np
    >>> from asami_prob.sims import Aibo, Tank
    >>> isinstance(Aibo(), SimulatedDomain), isinstance(Tank(), SimulatedDomain)
    (True, True)
    >>> class MyTank(Tank):   # runs the readable loop: the kernel would not see its own methods
    ...     pass
    >>> bool(np.array_equal(MyTank().simulate(60.0, seed=0).state, Tank().simulate(60.0, seed=0).state))
    True
    """

    def __init_subclass__(cls, kernel: str | None = None, **kwargs):
        super().__init_subclass__(**kwargs)
        if kernel is not None:
            cls._kernel, cls._kernel_class = kernel, cls

    @property
    def exploration_policy(self) -> Policy:
        """The policy in use: ``policy``, or the default for this setting."""
        return self.policy if self.policy is not None else self._default_policy()

    def simulate(self, duration: float, seed, *, engine: str = "auto") -> Log:
        """Simulate ``duration`` seconds of exploration.

        Parameters
        ----------
        duration : float
            Seconds (a random machine's: its time unit), positive.
        seed : int, SeedSequence or Generator
            The same seed gives a bit-identical log.
        engine : {"auto", "compiled", "python"}
            ``"python"``: the readable loop, :func:`~asami_prob.sims.base.explore` with this
            object's methods. ``"compiled"``: the compiled loop of
            :mod:`~asami_prob.sims.compiled`, the same log bit for bit, for the domain's class
            itself (not a subclass) with a policy it compiles (``BackAndForth``, ``Constant``,
            ``RandomLevels``, ``Ramp``; an error otherwise). ``"auto"`` (the default): the
            compiled loop where it applies.

        Returns
        -------
        Log
            One event per reading (observation), plus one per command change that falls
            between readings (command only). ``state`` is the true state at each event, in
            ``state_unit``.
        """
        return simulate_domain(self, duration, seed, engine)


def simulate_domain(domain, duration: float, seed, engine: str) -> Log:
    """A :class:`SimulatedDomain`'s log: the compiled loop where it covers the domain, else :func:`explore`.

    One place for what every domain passes twice, to the readable loop and to the compiled one:
    its ``_exploration()`` and ``exploration_policy``.
    """
    from . import compiled  # here, not at import: numba is loaded with the first simulation

    cls, settings, policy = domain._kernel_class, domain._exploration(), domain.exploration_policy
    own = type(domain) is cls
    velocity = settings.velocity if own and settings.velocity is not None else domain.state_velocity
    step = settings.step if own and settings.step is not None else domain._step

    def python(duration: float, seed) -> Log:  # the readable reference loop
        return explore(duration, seed, policy, settings.initial, velocity, step, settings.read,
                       settings.sample_interval, settings.sample_jitter, settings.noise_std, settings.noise_time,
                       settings.sensor_lag)

    if not compiled.use_compiled(engine, compiled.unsupported(domain, cls, policy)):
        return python(duration, seed)
    code, parameters = compiled.DOMAIN_KERNELS[domain._kernel]
    return compiled.run(code, parameters(domain), policy, duration, seed, settings.initial, settings.sample_interval,
                        settings.sample_jitter, settings.noise_std, settings.noise_time, python, settings.sensor_lag)
