"""Compiled cores of the estimators (numba), behind ``fit``, ``fit_many`` and the streaming calls.

One kernel per estimator, next to the readable implementation it mirrors and is tested against
(``tests/test_kernels.py``): :mod:`.classic` (Algorithm 1) and :mod:`.kalman` (the joint filter),
on the shared compiled pieces of :mod:`.linear`. An estimator runs on its kernel when its
``engine`` is ``"auto"`` (the default) and its configuration is one the kernel covers (plain
polynomial or RBF bases, no drift basis, ...); ``engine="python"`` runs the readable code, and
``engine="compiled"`` insists on the kernel (an error names what it does not cover).

The kernels are compiled on first use and cached on disk (numba's ``cache=True``, in
``__pycache__`` next to these files), so only the first run after an install pays the compile
time (measured in ``benchmarks/bench_estimators.py``).

numba's cache is keyed on each kernel module's own source file, so the settings a kernel needs
from elsewhere (the noise constants of :mod:`asami_prob.estimators.noise`) reach it in its
parameter vector, read at every ``reset``, never as globals frozen into the cached code. The
shared pieces of :mod:`.linear` are compiled into both kernels: after editing ``linear.py``,
touch ``classic.py`` and ``kalman.py`` here (or delete ``__pycache__/*.nbi``, ``*.nbc``) so that
they are compiled again. A fresh install has no cache.
"""

from __future__ import annotations

import math

__all__ = ["ENGINES", "Arrays", "check_engine", "raise_status", "snapshot_rows"]

#: The values of an estimator's ``engine`` parameter.
ENGINES = ("auto", "compiled", "python")


def check_engine(engine: str, unsupported: str | None) -> bool:
    """Whether to run on the kernel; ``unsupported`` names what the kernel does not cover (or None).

    Raises
    ------
    ValueError
        For an unknown engine, or ``"compiled"`` with a configuration the kernel does not cover.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "compiled" and unsupported is not None:
        raise ValueError(f"engine='compiled' does not cover {unsupported}: use engine='auto' or 'python'")
    return engine != "python" and unsupported is None


def raise_status(status: int, t: float, value: float, what: str, previous: float) -> None:
    """Raise the error the readable path raises for a kernel's status code (:mod:`.linear`'s ``ERR_*``)."""
    from .linear import ERR_ARITHMETIC, ERR_BACKWARDS, ERR_TIME, ERR_VALUE, OK

    if status == ERR_TIME:
        raise ValueError(f"time must be finite, got {float(t)!r}")
    if status == ERR_BACKWARDS:
        raise ValueError(f"time goes backwards: {float(t)} s after {previous} s")
    if status == ERR_VALUE:
        raise ValueError(f"{what} must be finite, got {float(value)!r}")
    if status == ERR_ARITHMETIC:
        raise FloatingPointError("overflow or invalid value: the fit has diverged numerically")
    if status != OK:
        raise RuntimeError(f"unknown kernel status {status}")


class Arrays:
    """A kernel's arrays as attributes (one object the estimator keeps; each call passes them)."""

    def __init__(self, **arrays):
        self.__dict__.update(arrays)


def snapshot_rows(t, interval: float, n_obs: int) -> int:
    """An upper bound on the snapshots of a replay: one per interval reached, at most one per observation."""
    if t.size == 0:
        return 0
    span = float(t[-1] - t[0])
    return int(min(n_obs, math.floor(span / interval) + 2)) if math.isfinite(span) else n_obs
