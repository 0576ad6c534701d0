"""How a domain simulates: the compiled loop where it covers the domain, else the readable one.

The one place above both engines: :func:`.base.explore` (the readable loop) and
:mod:`.compiled` (the kernel), neither of which imports the other. numba is imported with the
first simulation, not with the package.
"""

from __future__ import annotations

from ..log import Log
from .base import explore

__all__ = ["simulate_domain"]


def simulate_domain(
    domain, cls, kind: str, duration: float, seed, engine: str, read, policy, initial, sample_interval,
    sample_jitter, noise_std, noise_time, sensor_lag: float = 0.0, velocity=None, step=None,
) -> Log:
    """A domain's ``simulate``: the compiled loop where it covers the domain, else :func:`explore`.

    One place for what every domain passes twice, to the readable loop and to the compiled one:
    ``read(state, rng)``, the policy, the initial interval, the sampling and the rate noise (as
    :func:`explore`), the sensing lag; ``velocity`` and ``step`` the readable loop's scalar
    functions (default: ``domain.state_velocity`` and ``domain._step``). ``cls`` is the domain's
    own class (a subclass runs the readable loop: it may override ``_step``, ``read`` or
    ``state_velocity``), ``kind`` its name in :data:`~asami_prob.sims.compiled.DOMAIN_KERNELS`
    (``"aibo"``, ``"temperature"``, ``"throttle"``, ``"machine"``).
    """
    from . import compiled  # here, not at import: numba is loaded with the first simulation

    def python(duration: float, seed) -> Log:  # the readable reference loop
        return explore(duration, seed, policy, initial, velocity or domain.state_velocity, step or domain._step, read,
                       sample_interval, sample_jitter, noise_std, noise_time, sensor_lag)

    if not compiled.use_compiled(engine, compiled.unsupported(domain, cls, policy)):
        return python(duration, seed)
    code, parameters = compiled.DOMAIN_KERNELS[kind]
    return compiled.run(code, parameters(domain), policy, duration, seed, initial, sample_interval, sample_jitter,
                        noise_std, noise_time, python, sensor_lag)
