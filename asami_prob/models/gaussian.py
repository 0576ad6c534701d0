"""A linear-in-parameters model with a Gaussian posterior on its coefficients."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .regressions import LinearModel

__all__ = ["GaussianLinearModel"]


@dataclass(frozen=True)
class GaussianLinearModel(LinearModel):
    """A linear model with a Gaussian posterior on [intercept, coefficients].

    ``model(x)`` is the posterior mean; ``model.std(x)`` its standard
    deviation; ``covariance`` has shape ``(1 + n_features, 1 + n_features)``.

    ``discrepancy`` (default 0) is the standard deviation of the model's
    discrepancy, the misfit of the basis to the true function, in the model's
    output units, and ``local_discrepancy`` (default None) an optional model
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
        discrepancy = float(self.discrepancy)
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
        std = np.hypot(self.coefficient_std(x), self.discrepancy)
        if self.local_discrepancy is not None:
            std = np.hypot(std, np.asarray(self.local_discrepancy(np.asarray(x, dtype=float)), dtype=float))
        return std
