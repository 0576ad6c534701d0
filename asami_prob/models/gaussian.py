"""A linear-in-parameters model with a Gaussian posterior on its coefficients."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .regressions import LinearModel

__all__ = ["GaussianLinearModel", "PinnedDiscrepancy"]


class PinnedDiscrepancy(float):
    """A discrepancy standard deviation that vanishes at a pinned gauge's two references.

    The float itself is the level delta, the root mean square of the term over the run's readings;
    at a reading o the term is

        delta(o) = delta * sqrt(b(o) / mean_shape),

    b(o) = (o - o_1)(o_2 - o) / (o_2 - o_1)**2 between the references and |o - o_r| / |o_2 - o_1|
    past them (o_r the nearer one): the variance of a Brownian motion in o tied to zero at o_1 and
    o_2 (the Brownian bridge, and past a reference the free walk from it), scaled by
    1 / (o_2 - o_1). ``mean_shape`` is the mean of b over the run's readings, so that the term's
    variance averaged over the run is delta**2 (what the embedded fit measured). A pinned gauge
    *defines* S(o_1) = 0 and S(o_2) = D: the model's misfit in that gauge is a function that is
    zero there, and the bridge is the simplest continuous random function that is, with no
    length scale to choose. It is a float (``delta``), so arithmetic and comparisons see the
    level; multiplying it by a number (the units' map, :mod:`asami_prob.estimators.units`)
    scales the level and keeps the shape.

    Parameters
    ----------
    level : float
        delta, >= 0.
    references : (float, float)
        o_1, o_2 (distinct).
    mean_shape : float
        The mean of b over the readings the level was measured on, > 0.

    Examples
    --------
    >>> d = PinnedDiscrepancy(2.0, (0.0, 1.0), 0.25)
    >>> d.std(np.array([0.0, 0.5, 1.0, 2.0])), float(3.0 * d), (3.0 * d).references
    (array([0., 2., 0., 4.]), 6.0, (0.0, 1.0))
    """

    def __new__(cls, level, references, mean_shape):
        value = float(level)
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"level must be a nonnegative finite standard deviation, got {level!r}")
        o1, o2 = (float(r) for r in references)
        if not (math.isfinite(o1) and math.isfinite(o2)) or o1 == o2:
            raise ValueError(f"references must be two distinct finite readings, got {references!r}")
        mean_shape = float(mean_shape)
        if not (math.isfinite(mean_shape) and mean_shape > 0.0):
            raise ValueError(f"mean_shape must be positive and finite, got {mean_shape!r}")
        self = super().__new__(cls, value)
        self.references = (o1, o2)
        self.mean_shape = mean_shape
        return self

    @staticmethod
    def shape(x, references):
        """b(x), the bridge's variance shape (same shape as x): 0 at the references, 1/4 halfway."""
        o1, o2 = sorted(float(r) for r in references)
        x = np.asarray(x, dtype=float)
        width = o2 - o1
        inside = (x - o1) * (o2 - x) / (width * width)
        outside = np.minimum(np.abs(x - o1), np.abs(x - o2)) / width
        return np.where((x >= o1) & (x <= o2), inside, outside)

    def std(self, x):
        """delta(x), the term's standard deviation at readings ``x`` (same shape)."""
        return float(self) * np.sqrt(self.shape(x, self.references) / self.mean_shape)

    def __mul__(self, factor):
        if isinstance(factor, (int, float, np.floating, np.integer)) and not isinstance(factor, bool):
            return PinnedDiscrepancy(float(self) * abs(float(factor)), self.references, self.mean_shape)
        return NotImplemented

    __rmul__ = __mul__

    def __reduce__(self):
        return (PinnedDiscrepancy, (float(self), self.references, self.mean_shape))

    def __repr__(self):
        return f"PinnedDiscrepancy({float(self)!r}, references={self.references!r}, mean_shape={self.mean_shape!r})"


@dataclass(frozen=True)
class GaussianLinearModel(LinearModel):
    """A linear model with a Gaussian posterior on [intercept, coefficients].

    ``model(x)`` is the posterior mean; ``model.std(x)`` its standard
    deviation; ``covariance`` has shape ``(1 + n_features, 1 + n_features)``.

    ``discrepancy`` (default 0) is the standard deviation of the model's
    discrepancy, the misfit of the basis to the true function, in the model's
    output units (a constant, or a :class:`PinnedDiscrepancy`, a level whose
    term vanishes at a pinned gauge's references), and ``local_discrepancy`` (default None) an optional model
    of its local part, a function of x; independent of the coefficients,
    both are added in quadrature,
    ``std(x) = sqrt(g(x)^T P g(x) + discrepancy**2 + local_discrepancy(x)**2)``
    with g(x) = [1, phi(x)]; ``coefficient_std(x)`` is the coefficients' part
    alone (:mod:`asami_prob.estimators.discrepancy` estimates both from a run).

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> m = GaussianLinearModel(Polynomial(1, domain=(-1.0, 1.0)), 0.0, np.array([2.0]),
    ...                         covariance=np.diag([1.0, 4.0]))
    >>> m(np.array([1.0])), m.std(np.array([0.0, 1.0]))
    (array([2.]), array([1.        , 2.23606798]))
    """

    covariance: np.ndarray = None
    discrepancy: float = 0.0
    local_discrepancy: LinearModel | None = None

    def __post_init__(self):
        super().__post_init__()
        cov = np.array(self.covariance, dtype=float)
        n = self.basis.n_features + 1
        if cov.shape != (n, n):
            raise ValueError(f"covariance must have shape {(n, n)}, got {cov.shape}")
        cov = 0.5 * (cov + cov.T)
        cov.flags.writeable = False
        object.__setattr__(self, "covariance", cov)
        if isinstance(self.discrepancy, bool) or not isinstance(self.discrepancy, (int, float, np.integer, np.floating)):
            raise TypeError(f"discrepancy must be a number or a PinnedDiscrepancy, got {self.discrepancy!r}")
        discrepancy = self.discrepancy if isinstance(self.discrepancy, PinnedDiscrepancy) else float(self.discrepancy)
        if not (math.isfinite(discrepancy) and discrepancy >= 0.0):
            raise ValueError(f"discrepancy must be a nonnegative finite standard deviation, got {self.discrepancy!r}")
        object.__setattr__(self, "discrepancy", discrepancy)

    def coefficient_std(self, x):
        """Standard deviation of the model at ``x`` from the coefficients' posterior alone (same shape)."""
        x = np.asarray(x, dtype=float)
        flat = x.reshape(-1)
        g = np.column_stack([np.ones(flat.size), self.basis.features(flat)])
        var = np.einsum("ij,jk,ik->i", g, self.covariance, g)
        return np.sqrt(np.maximum(var, 0.0)).reshape(x.shape)

    def std(self, x):
        """Predictive standard deviation of the model at inputs ``x`` (same shape): coefficients and discrepancy."""
        if self.discrepancy == 0.0 and self.local_discrepancy is None:
            return self.coefficient_std(x)
        if isinstance(self.discrepancy, PinnedDiscrepancy):
            std = np.hypot(self.coefficient_std(x), self.discrepancy.std(x))
        else:
            std = np.hypot(self.coefficient_std(x), self.discrepancy)
        if self.local_discrepancy is not None:
            std = np.hypot(std, np.asarray(self.local_discrepancy(np.asarray(x, dtype=float)), dtype=float))
        return std
