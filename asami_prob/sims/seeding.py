"""Seeds: every simulation draws from a ``numpy.random.Generator`` made here, never from numpy's global state."""

from __future__ import annotations

import numpy as np

__all__ = ["as_generator"]


def as_generator(seed) -> np.random.Generator:
    """A ``numpy.random.Generator`` from a seed, a SeedSequence or a Generator.

    Never touches numpy's global random state.

    Examples
    --------
    >>> float(as_generator(0).uniform()) == float(np.random.default_rng(0).uniform())
    True
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None:
        raise ValueError("a seed is required: simulations are reproducible by construction")
    return np.random.default_rng(seed)
