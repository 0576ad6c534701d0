"""A linear-in-parameters model with a Gaussian posterior on its coefficients."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .regressions import LinearModel

__all__ = ["GaussianLinearModel", "PinnedDiscrepancy", "LazyDiscrepancy", "scale_discrepancy"]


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


def scale_discrepancy(discrepancy, local_discrepancy, factor: float):
    """(discrepancy, local_discrepancy) of a model multiplied by ``factor``: the level by |factor|
    (a :class:`PinnedDiscrepancy` keeps its shape), the local model by factor."""
    if local_discrepancy is not None:
        local_discrepancy = LinearModel(local_discrepancy.basis, factor * local_discrepancy.intercept,
                                        factor * np.asarray(local_discrepancy.coefficients))
    return abs(factor) * discrepancy, local_discrepancy


class LazyDiscrepancy:
    """A model's discrepancy that is computed only when it is first needed.

    Pass it as ``GaussianLinearModel(..., discrepancy=LazyDiscrepancy(source))``: the model's means
    (``model(x)``, ``intercept``, ``coefficients``, ``coefficient_std``) never call ``source``;
    the first read of ``discrepancy`` or ``local_discrepancy`` (``std(x)`` reads them) calls it once
    and the model keeps the result. ``source()`` returns (discrepancy, local_discrepancy) in the
    source's units; ``factor`` multiplies them (:func:`scale_discrepancy`, the units' map). The
    source does its own caching (the Kalman estimator's is shared by its two models, and computed
    once for both: :class:`asami_prob.estimators.discrepancy.PendingEstimate`). It pickles with its
    source (a pickled unresolved model carries what the estimate needs, not its result).

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> calls = []
    >>> lazy = LazyDiscrepancy(lambda: calls.append(1) or (0.5, None))
    >>> m = GaussianLinearModel(Polynomial(1, domain=(-1.0, 1.0)), 0.0, np.array([2.0]),
    ...                         covariance=np.zeros((2, 2)), discrepancy=lazy.scaled(2.0))
    >>> m(np.array([1.0])), len(calls), m.std(np.array([0.0])), m.discrepancy, len(calls)
    (array([2.]), 0, array([1.]), 1.0, 1)
    """

    def __init__(self, source, factor: float = 1.0):
        if not callable(source):
            raise TypeError(f"source must be callable, got {source!r}")
        self.source = source
        self.factor = float(factor)

    def scaled(self, factor: float) -> "LazyDiscrepancy":
        """The same discrepancy multiplied by ``factor`` (still not computed)."""
        return LazyDiscrepancy(self.source, self.factor * float(factor))

    def resolve(self) -> tuple:
        """(discrepancy, local_discrepancy): ``source()`` times ``factor``."""
        discrepancy, local = self.source()
        if self.factor == 1.0:
            return discrepancy, local
        return scale_discrepancy(discrepancy, local, self.factor)

    def __repr__(self):
        return f"LazyDiscrepancy({self.source!r}, factor={self.factor!r})"


_LAZY_FIELDS = ("discrepancy", "local_discrepancy")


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
    ``discrepancy`` may be a :class:`LazyDiscrepancy` (``local_discrepancy`` then None): both are
    then computed on their first read (``std`` reads them), once, and never by the means.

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
        if isinstance(self.__dict__["discrepancy"], LazyDiscrepancy):
            if self.__dict__["local_discrepancy"] is not None:
                raise ValueError("a LazyDiscrepancy gives the local discrepancy too: pass local_discrepancy=None")
            self.__dict__["_lazy"] = self.__dict__.pop("discrepancy")
            del self.__dict__["local_discrepancy"]  # read through __getattr__, which resolves them
            return
        self._check_discrepancy()

    def _check_discrepancy(self):
        if isinstance(self.discrepancy, bool) or not isinstance(self.discrepancy, (int, float, np.integer, np.floating)):
            raise TypeError(f"discrepancy must be a number or a PinnedDiscrepancy, got {self.discrepancy!r}")
        discrepancy = self.discrepancy if isinstance(self.discrepancy, PinnedDiscrepancy) else float(self.discrepancy)
        if not (math.isfinite(discrepancy) and discrepancy >= 0.0):
            raise ValueError(f"discrepancy must be a nonnegative finite standard deviation, got {self.discrepancy!r}")
        object.__setattr__(self, "discrepancy", discrepancy)

    def __getattr__(self, name):
        # only reached for attributes not in the instance: the lazy discrepancy's two fields before it is resolved
        if name in _LAZY_FIELDS:
            lazy = self.__dict__.get("_lazy")
            if lazy is not None:
                discrepancy, local = lazy.resolve()
                self.__dict__["discrepancy"], self.__dict__["local_discrepancy"] = discrepancy, local
                self._check_discrepancy()
                del self.__dict__["_lazy"]
                return self.__dict__[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def pending_discrepancy(self) -> LazyDiscrepancy | None:
        """The :class:`LazyDiscrepancy` not yet computed, or None (a number, or computed already); never computes it."""
        return self.__dict__.get("_lazy")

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


# The two fields are read from the instance (or, while lazy, through __getattr__): no class-level default to shadow them.
del GaussianLinearModel.discrepancy, GaussianLinearModel.local_discrepancy
