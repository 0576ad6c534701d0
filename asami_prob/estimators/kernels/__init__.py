"""The estimators' steps, written once (:mod:`.jit`), and the two engines that run them.

Each estimator's numerical steps live in one module here, as plain functions over one state
vector: :mod:`.classic` (Algorithm 1), :mod:`.kalman` (the joint filter), on the shared
pieces of :mod:`.linear` (basis features, the weighted least squares of Eqs. 1-5, the clock,
the snapshot schedule). :func:`steps_for` binds a module's steps to an engine: compiled by
numba (``engine="auto"``, the default, or ``"compiled"``), or the very same functions run
uncompiled (``engine="python"``, the readable engine: step through it in a debugger). A
configuration the steps do not cover (a drift basis, shape constraints, degree selection,
the divergence and robust options of classic ASAMI, a subclass that changes a step) runs on
the estimators' extended object path instead; ``engine="compiled"`` then raises, naming it.

The compiled steps are cached on disk (numba's ``cache=True``; see :mod:`.jit` for a machine
with no writable cache), so only the first run after an install pays the compile time
(measured in ``benchmarks/bench_estimators.py``). numba's cache is keyed on each module's own
source file: after editing ``linear.py`` or ``jit.py``, delete ``__pycache__/*.nbi``,
``*.nbc`` here so that the modules using them are compiled again.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .jit import readable

__all__ = ["ENGINES", "choose_engine", "steps_for", "raise_status", "snapshot_rows"]

#: The values of an estimator's ``engine`` parameter.
ENGINES = ("auto", "compiled", "python")


def choose_engine(engine: str, unsupported: str | None) -> str | None:
    """The engine the steps run on (``"compiled"`` or ``"python"``), or None for the extended object path.

    ``unsupported`` names what of the configuration the steps do not cover (or is None).

    Raises
    ------
    ValueError
        For an unknown engine, or ``"compiled"`` with a configuration the steps do not cover.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "compiled" and unsupported is not None:
        raise ValueError(f"engine='compiled' does not cover {unsupported}: use engine='auto' or 'python'")
    if unsupported is not None:
        return None
    return "python" if engine == "python" else "compiled"


class Steps:
    """A step module's functions (its ``STEPS``) on one engine, as attributes.

    ``variant``: a key of the module's ``VARIANTS``, which names, for some of the steps, the step
    that stands in for it in that configuration (a lag-free Kalman filter's, compiled without the lags).
    """

    def __init__(self, module, engine: str, variant: str | None = None):
        self.engine = engine
        chosen = {} if variant is None else module.VARIANTS[variant]
        for name in module.STEPS:
            compiled = getattr(module, chosen.get(name, name))
            setattr(self, name, compiled if engine == "compiled" else _quiet(readable(compiled)))


def _quiet(fn):
    """The readable engine's step: numpy's scalars overflow to inf and NaN as the compiled code does, silently."""

    @functools.wraps(fn)
    def run(*args):
        with np.errstate(all="ignore"):
            return fn(*args)

    return run


_bound: dict = {}


def steps_for(module, engine: str, variant: str | None = None) -> Steps:
    """The steps of ``module`` on ``engine`` (built once per module, engine and variant; see :class:`Steps`)."""
    key = (module.__name__, engine, variant)
    found = _bound.get(key)
    if found is None:
        found = _bound[key] = Steps(module, engine, variant)
    return found


def raise_status(status: int, t: float, value: float, what: str, previous: float) -> None:
    """Raise the error the readable path raises for a kernel's status code (:mod:`.linear`'s ``ERR_*``)."""
    from .linear import DUE, ERR_ARITHMETIC, ERR_BACKWARDS, ERR_FEATURES, ERR_TIME, ERR_VALUE, OK

    if status == ERR_TIME:
        raise ValueError(f"time must be finite, got {float(t)!r}")
    if status == ERR_BACKWARDS:
        raise ValueError(f"time goes backwards: {float(t)} s after {previous} s")
    if status == ERR_VALUE:
        raise ValueError(f"{what} must be finite, got {float(value)!r}")
    if status == ERR_FEATURES:
        raise ValueError(f"features and target must be finite (the {what} {float(value)!r} at t = {float(t)!r} s)")
    if status == ERR_ARITHMETIC:
        raise FloatingPointError("overflow or invalid value: the fit has diverged numerically")
    if status not in (OK, DUE):
        raise RuntimeError(f"unknown kernel status {status}")


def snapshot_rows(t, interval: float, n_obs: int) -> int:
    """An upper bound on the snapshots of a replay: one per interval reached, at most one per observation."""
    if t.size == 0:
        return 0
    span = float(t[-1] - t[0])
    return int(min(n_obs, math.floor(span / interval) + 2)) if math.isfinite(span) else n_obs

