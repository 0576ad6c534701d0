"""numba's compile-and-cache for every compiled loop of the library, with one fallback.

Compiled code is cached on disk where numba finds a writable place (``NUMBA_CACHE_DIR``, the
package's ``__pycache__``, the user's cache); where it finds none, :func:`cached_njit` compiles
in memory instead, with one :class:`CacheWarning` per process, rather than fail (numba itself
raises "cannot cache function ...: no locator available"). The estimators' steps
(:mod:`asami_prob.estimators.kernels.jit`) and the simulators' loops
(:mod:`asami_prob.sims.compiled`) both compile through it.
"""

from __future__ import annotations

import warnings

from numba import njit

__all__ = ["CacheWarning", "cached_njit"]


class CacheWarning(UserWarning):
    """No writable place for numba's cache: the compiled code is compiled in memory at every start."""


_warned = False


def cached_njit(fn=None, **options):
    """``numba.njit(fn, cache=True, **options)``, or ``cache=False`` with one warning where nothing can be cached.

    Usable as ``@cached_njit``, ``@cached_njit(**options)`` or ``cached_njit(fn, **options)``.
    """
    if fn is None:
        return lambda f: cached_njit(f, **options)
    global _warned
    try:
        return njit(cache=True, **options)(fn)
    except RuntimeError as exc:  # "cannot cache function ...: no locator available"
        if not _warned:
            _warned = True
            warnings.warn(
                f"asami_prob: numba finds no writable cache directory ({exc}); the kernels are compiled in "
                "memory at each start (set NUMBA_CACHE_DIR to a writable directory to keep them)",
                CacheWarning, stacklevel=2,
            )
        return njit(cache=False, **options)(fn)
