"""Units a user can read: two readings at known states fix the gauge in the user's units.

ASAMI learns the state only up to an affine map W_true = a + b W (the gauge). Two readings
taken once by hand at known states, ``units=((o_a, w_a), (o_b, w_b))``, fix it: a and b solve

    a + b S(o_a) = w_a,   a + b S(o_b) = w_b,

and the models in those units are

    S_u(o) = a + b S(o),   A_u(c) = b A(c),   D_u(w) = b D((w - a) / b),

states in the user's unit, velocities in that unit per second (the log's time unit). A
Gaussian model's covariance scales by b**2 (a and b are taken as exact: the two hand
measurements' own errors are not in the bands).
"""

from __future__ import annotations

import math

import numpy as np

from ..models.bases import RBF, Polynomial
from ..models.gaussian import GaussianLinearModel, scale_discrepancy
from ..models.regressions import LinearModel

__all__ = ["check_units", "unit_map", "sensor_in_units", "action_in_units", "drift_in_units"]


def check_units(units):
    """``None`` or ((o_a, w_a), (o_b, w_b)) as floats, finite, with o_a != o_b and w_a != w_b.

    Raises
    ------
    ValueError
        Naming what is wrong.
    """
    if units is None:
        return None
    try:
        (o_a, w_a), (o_b, w_b) = ((float(o), float(w)) for o, w in units)
    except (TypeError, ValueError):
        raise ValueError(f"units must be ((reading, state), (reading, state)), got {units!r}") from None
    if not all(math.isfinite(v) for v in (o_a, w_a, o_b, w_b)):
        raise ValueError(f"units must be finite, got {units!r}")
    if o_a == o_b or w_a == w_b:
        raise ValueError(f"the two known points need different readings and different states, got {units!r}")
    return ((o_a, w_a), (o_b, w_b))


def unit_map(sensor_model, units) -> tuple[float, float]:
    """(a, b) with a + b S(o_a) = w_a and a + b S(o_b) = w_b; (0, 1) without units.

    Examples
    --------
    >>> unit_map(lambda o: 2.0 * np.asarray(o), ((1.0, 10.0), (3.0, 30.0)))
    (0.0, 5.0)
    """
    if units is None:
        return 0.0, 1.0
    (o_a, w_a), (o_b, w_b) = units
    s_a, s_b = (float(v) for v in np.asarray(sensor_model(np.array([o_a, o_b])), dtype=float))
    if not (math.isfinite(s_a) and math.isfinite(s_b)) or s_a == s_b:
        raise ValueError(
            f"the learned sensor model gives the two known readings {o_a} and {o_b} the same state: "
            "it cannot be put in those units"
        )
    b = (w_a - w_b) / (s_a - s_b)
    return w_a - b * s_a, b


def _scaled(model: LinearModel, intercept: float, coefficients, factor: float, basis=None) -> LinearModel:
    basis = model.basis if basis is None else basis
    if isinstance(model, GaussianLinearModel):
        lazy = model.pending_discrepancy  # not computed yet: scaled when it is (the means never compute it)
        if lazy is not None:
            discrepancy, local = lazy.scaled(factor), None
        else:
            discrepancy, local = scale_discrepancy(model.discrepancy, model.local_discrepancy, factor)
        return GaussianLinearModel(basis, intercept, coefficients, covariance=factor * factor * model.covariance,
                                   discrepancy=discrepancy, local_discrepancy=local)
    return LinearModel(basis, intercept, coefficients)


def sensor_in_units(model: LinearModel, a: float, b: float) -> LinearModel:
    """S_u = a + b S."""
    return _scaled(model, a + b * model.intercept, b * model.coefficients, b)


def action_in_units(model: LinearModel, b: float) -> LinearModel:
    """A_u = b A."""
    return _scaled(model, b * model.intercept, b * model.coefficients, b)


def drift_in_units(model: LinearModel, a: float, b: float) -> LinearModel:
    """D_u(w) = b D((w - a) / b): the same basis family on the mapped state domain.

    A polynomial basis on (lo, hi) becomes one on (a + b lo, a + b hi) (sorted; for b < 0 the
    input reverses, P_k(-z) = (-1)**k P_k(z)); an RBF basis moves its centres and scales its width.
    """
    basis = model.basis
    lo, hi = (a + b * v for v in basis.domain)
    domain = (min(lo, hi), max(lo, hi))
    coefficients = b * np.asarray(model.coefficients)
    if isinstance(basis, Polynomial):
        if b < 0:
            coefficients = coefficients * (-1.0) ** np.arange(1, basis.degree + 1)
        new = Polynomial(basis.degree, domain)
    elif isinstance(basis, RBF):
        if b < 0:
            coefficients = coefficients[::-1]
        new = RBF(basis.n_centers, domain, abs(b) * basis.resolved_width)
    else:
        raise ValueError(f"a drift model on a {type(basis).__name__} basis cannot be put in other units")
    return _scaled(model, b * model.intercept, coefficients, b, basis=new)
