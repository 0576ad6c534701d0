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

__all__ = ["CacheWarning", "cached_njit", "cache_is_warm", "interrupted"]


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


def cache_is_warm(source_file) -> bool:
    """Whether numba's disk cache holds compiled code of ``source_file`` (its index files, ``*.nbi``).

    Looked for where numba puts them: under ``NUMBA_CACHE_DIR`` when set (numba then uses that
    folder alone, so a warm ``__pycache__`` beside the source does not count), else in the
    ``__pycache__`` beside the source. A heuristic for saying so before a first compile: numba's
    user-wide fallback cache (an unwritable install) is not looked in, so there it answers False.

    Parameters
    ----------
    source_file : str or path
        A module's file, e.g. ``asami_prob.estimators.kernels.classic.__file__``.
    """
    import os
    from pathlib import Path

    path = Path(source_file)
    # numba's first locator, when NUMBA_CACHE_DIR is set, is that folder (numba.core.caching)
    places = [Path(os.environ["NUMBA_CACHE_DIR"])] if os.environ.get("NUMBA_CACHE_DIR") else [path.parent / "__pycache__"]
    return any(next(place.rglob(f"{path.stem}.*.nbi"), None) is not None for place in places if place.is_dir())


def interrupted(exc: BaseException) -> bool:
    """Whether ``exc`` is a Ctrl-C: a :class:`KeyboardInterrupt`, or one that came inside compiled code.

    A SIGINT that arrives while a numba-compiled function runs is raised when control returns to
    Python; the dispatcher then returns a result with the exception set, and Python reports
    ``SystemError: CPUDispatcher(...) returned a result with an exception set``, the
    KeyboardInterrupt as its cause. Both are the user's interrupt.

    >>> interrupted(KeyboardInterrupt()), interrupted(ValueError())
    (True, False)
    >>> try:
    ...     try:
    ...         raise KeyboardInterrupt
    ...     except KeyboardInterrupt as inner:
    ...         raise SystemError("returned a result with an exception set") from inner
    ... except SystemError as exc:
    ...     interrupted(exc)
    True
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        if not isinstance(exc, SystemError):
            return False
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False
