"""Feature maps (bases) for linear-in-parameters function approximators.

Every model in asami_prob has the form

    f(x) = intercept + sum_j coefficient_j * phi_j(x),

where the ``phi_j`` are the *non-constant* functions of a basis. The constant
is never part of a basis: the learners carry it separately (the paper's alpha
in Eq. 1 for the direct regression, the a_0 term of Eq. 3 for the integrated
one). This keeps one rule for every basis, polynomial or RBF.

A basis has a fixed input domain ``(low, high)``. A basis built without one
(``domain=None``) is *unresolved*: the estimators resolve it from the data
before fitting (see :func:`resolve_domain`), and calling ``features`` on it
raises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.polynomial import legendre

__all__ = ["Basis", "Polynomial", "RBF", "check_domain", "resolve_domain"]


@runtime_checkable
class Basis(Protocol):
    """A feature map with a fixed input domain.

    Attributes
    ----------
    domain : tuple of float or None
        ``(low, high)`` with ``low < high``; ``None`` until resolved.
    n_features : int
        Number of non-constant basis functions.

    Methods
    -------
    features(x)
        Array of shape ``(n, n_features)`` for inputs of shape ``(n,)``.
    with_domain(domain)
        A copy of the basis with the given domain.
    """

    domain: tuple[float, float] | None

    @property
    def n_features(self) -> int: ...

    def features(self, x: np.ndarray) -> np.ndarray: ...

    def with_domain(self, domain: tuple[float, float]) -> "Basis": ...


def check_domain(domain) -> tuple[float, float] | None:
    """Validate a domain: ``None`` or a pair of finite floats ``low < high``.

    Raises
    ------
    ValueError
        For a domain that is not a pair, is not finite, or is empty.
    """
    if domain is None:
        return None
    try:
        low, high = (float(v) for v in domain)
    except (TypeError, ValueError):
        raise ValueError(f"domain must be a pair (low, high), got {domain!r}") from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"domain must be finite, got {domain!r}")
    if not high > low:
        raise ValueError(f"domain is empty: need low < high, got ({low}, {high})")
    return (low, high)


def resolve_domain(basis: Basis, values: np.ndarray, what: str) -> Basis:
    """Give ``basis`` the domain ``[min(values), max(values)]`` if it has none.

    This is the documented rule for ``domain=None``: the domain is the range
    of the inputs the model will see in the data being fitted (the
    observations for a sensor model, the commands for an action model).

    Raises
    ------
    ValueError
        If the values are all equal or absent, so that no domain can be taken
        from them.
    """
    if basis.domain is not None:
        return basis
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0 or values.min() == values.max():
        raise ValueError(
            f"cannot take the {what} domain from the data: the {what}s span no "
            f"interval; give the basis a domain explicitly"
        )
    return basis.with_domain((float(values.min()), float(values.max())))


def _require_domain(basis) -> tuple[float, float]:
    if basis.domain is None:
        raise ValueError(
            f"{type(basis).__name__} has no domain yet: pass domain=(low, high) or "
            "let an estimator resolve it from the data"
        )
    return basis.domain


@dataclass(frozen=True)
class Polynomial:
    """Legendre polynomials P_1 .. P_degree of the input scaled to [-1, 1].

    The span is that of the monomials x, ..., x**degree (the paper's
    polynomial regression), but the Legendre basis on the scaled input is
    orthogonal over the domain, so the normal matrix stays well conditioned
    as the degree grows (monomials of an unscaled input such as a command in
    [-300, 300] reach 300**4 ~ 1e10).

    Parameters
    ----------
    degree : int
        Polynomial degree, at least 1.
    domain : (float, float) or None
        Input interval mapped onto [-1, 1]. Inputs outside it are allowed
        (the polynomial extrapolates).

    Examples
    --------
    >>> basis = Polynomial(2, domain=(0.0, 10.0))
    >>> basis.features(np.array([0.0, 5.0, 10.0]))
    array([[-1. ,  1. ],
           [ 0. , -0.5],
           [ 1. ,  1. ]])
    """

    degree: int
    domain: tuple[float, float] | None = None

    def __post_init__(self):
        if isinstance(self.degree, bool) or not isinstance(self.degree, (int, np.integer)):
            raise TypeError(f"degree must be an integer, got {self.degree!r}")
        if self.degree < 1:
            raise ValueError(f"degree must be at least 1, got {self.degree}")
        object.__setattr__(self, "degree", int(self.degree))
        object.__setattr__(self, "domain", check_domain(self.domain))

    @property
    def n_features(self) -> int:
        return self.degree

    def with_domain(self, domain) -> "Polynomial":
        return replace(self, domain=domain)

    def scale(self, x) -> np.ndarray:
        """Map inputs affinely so the domain becomes [-1, 1]."""
        low, high = _require_domain(self)
        return (2.0 * np.asarray(x, dtype=float) - (low + high)) / (high - low)

    def features(self, x) -> np.ndarray:
        """Features of shape ``(n, degree)`` for inputs of shape ``(n,)``."""
        z = np.atleast_1d(self.scale(x))
        if z.ndim != 1:
            raise ValueError(f"inputs must be one-dimensional, got shape {z.shape}")
        return legendre.legvander(z, self.degree)[:, 1:]

    def features_one(self, x: float) -> list[float]:
        """Features of one scalar input as a list (a fast path for estimators).

        Bonnet's recursion (n+1) P_{n+1} = (2n+1) z P_n - n P_{n-1}.
        """
        low, high = self.domain  # resolved by the caller
        z = (2.0 * x - (low + high)) / (high - low)
        out = [z]
        p_prev, p = 1.0, z
        for n in range(1, self.degree):
            p_prev, p = p, ((2 * n + 1) * z * p - n * p_prev) / (n + 1)
            out.append(p)
        return out


@dataclass(frozen=True)
class RBF:
    """Gaussian radial basis functions with centres spread evenly over the domain.

    phi_j(x) = exp(-(x - c_j)**2 / (2 * width**2)), with centres
    ``c_j = linspace(low, high, n_centers)``.

    Parameters
    ----------
    n_centers : int
        Number of Gaussian bumps, at least 2 (at least 1 with an explicit width).
    domain : (float, float) or None
        Interval over which the centres are spread.
    width : float or None
        Standard deviation of each bump, in input units. Default: the spacing
        between neighbouring centres, ``(high - low) / (n_centers - 1)``, so
        neighbouring bumps cross at exp(-1/8) ~ 0.88 of their peak and their
        sum is flat to within a few percent inside the domain.

    Examples
    --------
    >>> basis = RBF(3, domain=(0.0, 2.0))
    >>> basis.features(np.array([1.0])).round(3)
    array([[0.607, 1.   , 0.607]])
    """

    n_centers: int
    domain: tuple[float, float] | None = None
    width: float | None = None

    def __post_init__(self):
        if isinstance(self.n_centers, bool) or not isinstance(self.n_centers, (int, np.integer)):
            raise TypeError(f"n_centers must be an integer, got {self.n_centers!r}")
        minimum = 1 if self.width is not None else 2
        if self.n_centers < minimum:
            raise ValueError(
                f"n_centers must be at least {minimum}"
                + ("" if self.width is not None else " when the width is derived from the spacing")
                + f", got {self.n_centers}"
            )
        object.__setattr__(self, "n_centers", int(self.n_centers))
        if self.width is not None:
            width = float(self.width)
            if not (math.isfinite(width) and width > 0):
                raise ValueError(f"width must be positive and finite, got {self.width!r}")
            object.__setattr__(self, "width", width)
        object.__setattr__(self, "domain", check_domain(self.domain))

    @property
    def n_features(self) -> int:
        return self.n_centers

    def with_domain(self, domain) -> "RBF":
        return replace(self, domain=domain)

    @property
    def centers(self) -> np.ndarray:
        low, high = _require_domain(self)
        return np.linspace(low, high, self.n_centers)

    @property
    def resolved_width(self) -> float:
        """The width in use: the given one, or the spacing between centres."""
        if self.width is not None:
            return self.width
        low, high = _require_domain(self)
        return (high - low) / (self.n_centers - 1)

    def features(self, x) -> np.ndarray:
        """Features of shape ``(n, n_centers)`` for inputs of shape ``(n,)``."""
        x = np.atleast_1d(np.asarray(x, dtype=float))
        if x.ndim != 1:
            raise ValueError(f"inputs must be one-dimensional, got shape {x.shape}")
        u = (x[:, None] - self.centers[None, :]) / self.resolved_width
        return np.exp(-0.5 * u * u)

    def features_one(self, x: float) -> list[float]:
        """Features of one scalar input as a list."""
        return self.features(np.array([x]))[0].tolist()
