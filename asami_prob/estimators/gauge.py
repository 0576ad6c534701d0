"""The gauge: fixing the shift and scale of the state that the two models leave free.

S and A are identifiable only up to an affine map of W: with W' = (W - a) / b,
S' = (S - a) / b and A' = A / b explain the same readings and commands. The
Kalman estimator fixes the gauge by pinning the sensor model at two reference
readings,

    S(o_1) = 0,   S(o_2) = D,

which it does by writing the sensor coefficients as s = s_p + N u, with s_p
the minimum-norm solution of the two constraints and N an orthonormal basis of
their null space (:func:`pin_sensor`). W is then in units of D, the state
difference between the references.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import null_space

from ..models.bases import Basis

__all__ = ["default_references", "reference_readings", "robust_reading_range", "pin_sensor", "secant_slope"]

#: Where the default references sit in the observation domain (fractions of its width).
REFERENCE_FRACTIONS = (0.25, 0.75)
#: The quantiles of a log's readings that bound the range the references are taken from.
ROBUST_QUANTILES = (0.01, 0.99)


def default_references(observation_domain) -> tuple[float, float]:
    """The default reference readings: the 25 % and 75 % points of the observation domain.

    Examples
    --------
    >>> default_references((0.0, 160.0))
    (40.0, 120.0)
    """
    low, high = observation_domain
    f1, f2 = REFERENCE_FRACTIONS
    return (low + f1 * (high - low), low + f2 * (high - low))


def reference_readings(references, fit_range, observation_domain) -> tuple[float, float]:
    """The references a run pins: those given, else the defaults over ``fit_range`` (``fit(log)``: the log's
    :func:`robust_reading_range`, or None), else over the sensor's ``observation_domain``.

    Examples
    --------
    >>> reference_readings(None, (20.0, 60.0), (0.0, 160.0)), reference_readings((1, 2), None, (0.0, 160.0))
    ((30.0, 50.0), (1.0, 2.0))
    """
    if references is None:
        references = default_references(fit_range if fit_range is not None else observation_domain)
    return tuple(float(o) for o in references)


def robust_reading_range(observations) -> tuple[float, float] | None:
    """The 1 % and 99 % quantiles of a log's readings: their range, unmoved by a few stray readings.

    A reading far outside the sensor's range (a wrong detection, a glitch) stretches the min-max
    range and with it the default references, which can then fall outside the data, where the
    pinned sensor model means nothing. Fewer than 1 % of stray readings on either side leave these
    quantiles within the clean data. Returns None when they coincide.

    Examples
    --------
    >>> clean = np.linspace(20.0, 50.0, 1000)
    >>> tuple(round(v, 1) for v in robust_reading_range(np.r_[clean, 1e4, -1e4]))
    (20.3, 49.7)
    """
    values = np.asarray(observations, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return None
    low, high = (float(q) for q in np.quantile(values, ROBUST_QUANTILES))
    return (low, high) if high > low else None


def pin_sensor(basis: Basis, references, span: float) -> tuple[np.ndarray, np.ndarray]:
    """Re-parametrise sensor coefficients so that S(o_1) = 0 and S(o_2) = span.

    Parameters
    ----------
    basis : Basis
        The sensor basis (resolved); S(o) = [1, psi(o)] . s.
    references : (float, float)
        o_1 and o_2, distinct.
    span : float
        D, nonzero.

    Returns
    -------
    offset : ndarray, shape (1 + p,)
        s_p, the minimum-norm s with K s = [0, D], K = [[1, psi(o_1)], [1, psi(o_2)]].
    null : ndarray, shape (1 + p, p - 1)
        Orthonormal basis N of the null space of K: every s = s_p + N u meets
        both constraints, and every such s is of that form.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> offset, null = pin_sensor(Polynomial(2, domain=(0.0, 1.0)), (0.25, 0.75), 1.0)
    >>> null.shape, bool(abs(float(np.r_[1.0, Polynomial(2, (0.0, 1.0)).features(np.array([0.75]))[0]] @ offset) - 1.0) < 1e-12)
    ((3, 1), True)
    """
    o1, o2 = (float(o) for o in references)
    if o1 == o2:
        raise ValueError(f"the two reference observations must differ, got {o1} twice")
    if not (math.isfinite(span) and span != 0):
        raise ValueError(f"span must be finite and nonzero, got {span!r}")
    k = np.column_stack([np.ones(2), basis.features(np.array([o1, o2]))])
    offset = np.linalg.lstsq(k, np.array([0.0, span]), rcond=None)[0]
    null = null_space(k)
    if null.shape[1] != k.shape[1] - 2:
        raise ValueError("the sensor basis cannot tell the two reference observations apart")
    return offset, null


def secant_slope(references, span: float) -> float:
    """D / (o_2 - o_1): the slope of the pinned sensor model's secant, whose sign S' must share."""
    o1, o2 = references
    return span / (o2 - o1)
