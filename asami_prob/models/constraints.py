"""Shape constraints on learned models, and the constrained least squares that imposes them (cvxpy).

A learned model f(x) = [1, phi(x)] . theta (theta = [intercept, coefficients])
is often known to have a shape: a sensor that can be inverted is monotone over
its range, an action model is monotone in the command and sometimes zero at
zero, a quantity has physical bounds. Each constraint here is linear in theta
on a fixed set of points, so that a constrained fit stays a convex quadratic
program:

* :class:`Monotone` ``("increasing" | "decreasing")``: f(x_{i+1}) >= f(x_i)
  (or <=) between consecutive points of an even grid over the basis's domain;
* :class:`FixedValue` ``(at, value)``: f(at) = value;
* :class:`Bounds` ``(low, high)``: low <= f(x_i) <= high on the grid.

Why a grid and not a sum-of-squares certificate
-----------------------------------------------
For a polynomial, f' >= 0 on [a, b] holds exactly iff f' = sigma_0 + (x - a)
(b - x) sigma_1 with sigma_0, sigma_1 sums of squares (Lukacs), a semidefinite
program. The grid is chosen instead because (1) it works for every basis of
the package (``RBF`` and ``AutoPolynomial`` included), not polynomials alone;
(2) it keeps the problem a small QP, which the estimators re-solve after an
update (a semidefinite cone is an order slower and, with SCS, far less
accurate); (3) what it guarantees, order between grid points, is what the
users of a model read (a sensor model is inverted and evaluated on a grid of
readings). Between grid points a polynomial of degree d can still dip; with
the default 64 points, ``tests/test_constraints.py`` checks that the largest
decrease of a constrained cubic on a 2001-point grid is below 1e-3 of its range.

The constrained fit
-------------------
With the learner's running statistics (weighted means vbar, ybar, total
weight N, centred comoment C = M^T D M; :class:`~asami_prob.models.WeightedLeastSquares`)
the weighted sum of squares of any theta = [alpha, beta] is, exactly,

    sum_k D_kk (y_k - alpha - v_k . beta)**2
        = N (d_alpha + vbar . d_beta)**2 + d_beta^T C d_beta + RSS(theta*),     (C1)

with d = theta - theta* and theta* the unconstrained solution (Eq. 4). The
constrained fit is therefore the projection of theta* onto the constraint set
in that metric (:func:`constrained_least_squares`), and needs no data beyond
the running sums: memory stays independent of the log's length. It is solved
only when theta* breaks a constraint. The same projection in a posterior's
metric, (theta - m)^T Sigma^{-1} (theta - m), gives the constrained posterior
mean of a Gaussian (:func:`project`), which the Kalman estimator reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from .bases import Basis, _require_domain

__all__ = [
    "Constraint",
    "Monotone",
    "FixedValue",
    "Bounds",
    "LinearConstraints",
    "linear_constraints",
    "project",
    "constrained_least_squares",
    "ProjectionCache",
    "project_gaussian",
    "least_squares_factor",
    "as_constraints",
]

#: Grid points of a monotonicity or bounds constraint, by default.
GRID_POINTS = 64
#: Relative slack within which a constraint counts as met (rounding, and the solver's own tolerance).
SLACK = 1e-9


def _model_rows(basis: Basis, x: np.ndarray) -> np.ndarray:
    """[1, phi(x_i)] for each point: the rows that give f(x_i) = rows @ theta."""
    return np.column_stack([np.ones(x.size), basis.features(np.asarray(x, dtype=float))])


def _grid(basis: Basis, n_points: int) -> np.ndarray:
    low, high = _require_domain(basis)
    return np.linspace(low, high, n_points)


@dataclass(frozen=True)
class LinearConstraints:
    """G theta <= h and E theta = f, on the coefficients theta = [intercept, coefficients] of one model.

    Attributes
    ----------
    inequality : ndarray, shape (m, 1 + p)
    upper : ndarray, shape (m,)
    equality : ndarray, shape (q, 1 + p)
    value : ndarray, shape (q,)
    """

    inequality: np.ndarray
    upper: np.ndarray
    equality: np.ndarray
    value: np.ndarray

    @classmethod
    def empty(cls, n: int) -> "LinearConstraints":
        return cls(np.zeros((0, n)), np.zeros(0), np.zeros((0, n)), np.zeros(0))

    @property
    def n(self) -> int:
        return self.inequality.shape[1]

    def __bool__(self) -> bool:
        return bool(self.upper.size or self.value.size)

    def stack(self, other: "LinearConstraints") -> "LinearConstraints":
        return LinearConstraints(
            np.vstack([self.inequality, other.inequality]),
            np.concatenate([self.upper, other.upper]),
            np.vstack([self.equality, other.equality]),
            np.concatenate([self.value, other.value]),
        )

    def embed(self, n: int, start: int) -> "LinearConstraints":
        """The same constraints on a longer vector z, of which theta is z[start : start + self.n]."""
        def wide(matrix):
            out = np.zeros((matrix.shape[0], n))
            out[:, start : start + self.n] = matrix
            return out

        return LinearConstraints(wide(self.inequality), self.upper, wide(self.equality), self.value)

    def substitute(self, matrix: np.ndarray, offset: np.ndarray) -> "LinearConstraints":
        """The constraints on u where theta = matrix @ u + offset (the pinned gauge: s = s_p + N u)."""
        return LinearConstraints(
            self.inequality @ matrix,
            self.upper - self.inequality @ offset,
            self.equality @ matrix,
            self.value - self.equality @ offset,
        )

    def violation(self, theta: np.ndarray) -> float:
        """The largest breach of a row, relative to |row| |theta| + |bound| (0 when every constraint holds)."""
        worst = 0.0
        theta = np.asarray(theta, dtype=float)
        size = float(np.linalg.norm(theta))
        if self.upper.size:
            excess = self.inequality @ theta - self.upper
            scale = np.linalg.norm(self.inequality, axis=1) * size + np.abs(self.upper) + 1e-300
            worst = max(worst, float(np.max(excess / scale)))
        if self.value.size:
            miss = np.abs(self.equality @ theta - self.value)
            scale = np.linalg.norm(self.equality, axis=1) * size + np.abs(self.value) + 1e-300
            worst = max(worst, float(np.max(miss / scale)))
        return max(worst, 0.0)

    def satisfied_by(self, theta: np.ndarray, slack: float = SLACK) -> bool:
        return self.violation(theta) <= slack


@runtime_checkable
class Constraint(Protocol):
    """A shape constraint: linear in a model's coefficients on its basis.

    Methods
    -------
    linear(basis) -> LinearConstraints
        The constraint on theta = [intercept, coefficients] of a model on ``basis``
        (resolved: with a domain).
    """

    def linear(self, basis: Basis) -> LinearConstraints: ...


@dataclass(frozen=True)
class Monotone:
    """f increasing (or decreasing) over the basis's domain, on a grid of points.

    Parameters
    ----------
    direction : {"increasing", "decreasing"}
    n_points : int
        Points of the even grid over the domain (ends included): f(x_{i+1}) - f(x_i)
        >= 0 (increasing) between each consecutive pair.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> rows = Monotone("increasing", n_points=3).linear(Polynomial(1, domain=(0.0, 2.0)))
    >>> rows.inequality, rows.upper      # -(f(1) - f(0)) <= 0, -(f(2) - f(1)) <= 0
    (array([[-0., -1.],
           [-0., -1.]]), array([0., 0.]))
    """

    direction: str = "increasing"
    n_points: int = GRID_POINTS

    def __post_init__(self):
        if self.direction not in ("increasing", "decreasing"):
            raise ValueError(f"direction must be 'increasing' or 'decreasing', got {self.direction!r}")
        if isinstance(self.n_points, bool) or not isinstance(self.n_points, (int, np.integer)) or self.n_points < 2:
            raise ValueError(f"n_points must be an integer of at least 2, got {self.n_points!r}")

    def linear(self, basis: Basis) -> LinearConstraints:
        rows = _model_rows(basis, _grid(basis, self.n_points))
        step = np.diff(rows, axis=0)  # f(x_{i+1}) - f(x_i) = step @ theta
        step[:, 0] = 0.0  # the intercept cancels exactly
        sign = -1.0 if self.direction == "increasing" else 1.0  # increasing: -(step @ theta) <= 0
        n = rows.shape[1]
        return LinearConstraints(sign * step, np.zeros(step.shape[0]), np.zeros((0, n)), np.zeros(0))


@dataclass(frozen=True)
class FixedValue:
    """f(at) = value (e.g. an action model that is zero at the zero command: ``FixedValue(0.0, 0.0)``).

    The value is in the model's units: the estimator's own (or, for the Kalman
    and batch estimators, units of the span D between the references).

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> FixedValue(1.0, 2.0).linear(Polynomial(1, domain=(0.0, 2.0))).equality
    array([[1., 0.]])
    """

    at: float
    value: float = 0.0

    def __post_init__(self):
        for name in ("at", "value"):
            if not math.isfinite(float(getattr(self, name))):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")

    def linear(self, basis: Basis) -> LinearConstraints:
        rows = _model_rows(basis, np.array([float(self.at)]))
        n = rows.shape[1]
        return LinearConstraints(np.zeros((0, n)), np.zeros(0), rows, np.array([float(self.value)]))


@dataclass(frozen=True)
class Bounds:
    """low <= f(x) <= high on a grid over the basis's domain (either bound may be None).

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> Bounds(0.0, None, n_points=2).linear(Polynomial(1, domain=(0.0, 2.0))).inequality
    array([[-1.,  1.],
           [-1., -1.]])
    """

    low: float | None = None
    high: float | None = None
    n_points: int = GRID_POINTS

    def __post_init__(self):
        if self.low is None and self.high is None:
            raise ValueError("give low, high or both")
        if self.low is not None and self.high is not None and not self.low <= self.high:
            raise ValueError(f"low must not exceed high, got {self.low!r} > {self.high!r}")
        if isinstance(self.n_points, bool) or not isinstance(self.n_points, (int, np.integer)) or self.n_points < 1:
            raise ValueError(f"n_points must be a positive integer, got {self.n_points!r}")

    def linear(self, basis: Basis) -> LinearConstraints:
        rows = _model_rows(basis, _grid(basis, self.n_points) if self.n_points > 1 else np.array([basis.domain[0]]))
        blocks, bounds = [], []
        if self.high is not None:
            blocks.append(rows)  # f(x_i) <= high
            bounds.append(np.full(rows.shape[0], float(self.high)))
        if self.low is not None:
            blocks.append(-rows)  # -f(x_i) <= -low
            bounds.append(np.full(rows.shape[0], -float(self.low)))
        n = rows.shape[1]
        return LinearConstraints(np.vstack(blocks), np.concatenate(bounds), np.zeros((0, n)), np.zeros(0))


def as_constraints(constraints) -> tuple:
    """None, one constraint or a sequence of them, as a tuple (checked)."""
    if constraints is None:
        return ()
    if isinstance(constraints, Constraint):
        constraints = (constraints,)
    constraints = tuple(constraints)
    for c in constraints:
        if not isinstance(c, Constraint):
            raise TypeError(f"a constraint must have a linear(basis) method (Monotone, FixedValue, Bounds), got {c!r}")
    return constraints


def linear_constraints(constraints, basis: Basis) -> LinearConstraints:
    """Every constraint of ``constraints`` (None, one, or a sequence) on a model of ``basis``, stacked."""
    out = LinearConstraints.empty(basis.n_features + 1)
    for c in as_constraints(constraints):
        out = out.stack(c.linear(basis))
    return out


# ---- the projection -------------------------------------------------------------------------------
@dataclass
class ProjectionCache:
    """Compiled cvxpy problems by shape, re-solved with new parameters (DPP: ~1 ms instead of ~5 ms).

    Not pickled (it is rebuilt on first use); not for concurrent use from several threads.
    """

    problems: dict = field(default_factory=dict)

    def __getstate__(self):
        return {"problems": {}}

    def problem(self, n: int, m: int, q: int):
        key = (n, m, q)
        entry = self.problems.get(key)
        if entry is None:
            entry = self.problems[key] = _build_problem(n, m, q)
        return entry


def _build_problem(n: int, m: int, q: int):
    import cvxpy as cp

    xi = cp.Variable(n)
    factor = cp.Parameter((n, n))
    parts = {"xi": xi, "factor": factor}
    constraints = []
    if m:
        parts["g"], parts["h"] = cp.Parameter((m, n)), cp.Parameter(m)
        constraints.append(parts["g"] @ xi <= parts["h"])
    if q:
        parts["e"], parts["f"] = cp.Parameter((q, n)), cp.Parameter(q)
        constraints.append(parts["e"] @ xi == parts["f"])
    parts["problem"] = cp.Problem(cp.Minimize(cp.sum_squares(factor @ xi)), constraints)
    return parts


def project(center, factor, constraints: LinearConstraints, cache: ProjectionCache | None = None) -> np.ndarray:
    """argmin ||factor @ (theta - center)||**2 subject to ``constraints``: a projection, as a QP (cvxpy, Clarabel).

    For a Gaussian N(m, Sigma) with Sigma = L L^T, ``factor = L^{-1}`` gives the
    projection in the posterior's metric (the constrained posterior mean); for
    a least-squares problem, factor^T factor is the normal matrix (Eq. C1).

    The problem is solved in scaled coordinates, theta = center + S xi with S
    the inverse column norms of ``factor``, each constraint row normalised, so
    that the solver sees numbers of order one whatever the model's units.

    Parameters
    ----------
    center : ndarray, shape (n,)
    factor : ndarray, shape (k, n)
        Of full column rank for a unique answer (the caller adds a ridge where
        its metric is singular).
    constraints : LinearConstraints
        On theta (n columns).
    cache : ProjectionCache, optional
        Compiled problems to reuse.

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ValueError
        When the constraints cannot all hold (infeasible), or the solver fails.
    """
    center = np.asarray(center, dtype=float)
    factor = np.asarray(factor, dtype=float)
    n = center.size
    if factor.shape[0] != n:  # square it: the QP only needs factor^T factor
        factor = np.linalg.qr(factor, mode="r") if factor.shape[0] > n else np.vstack([factor, np.zeros((n - factor.shape[0], n))])
    norms = np.linalg.norm(factor, axis=0)
    norms[norms == 0] = 1.0
    scale = 1.0 / norms  # theta = center + scale * xi
    cache = cache if cache is not None else ProjectionCache()
    g = constraints.inequality * scale
    h = constraints.upper - constraints.inequality @ center
    e = constraints.equality * scale
    f = constraints.value - constraints.equality @ center
    gn = np.linalg.norm(g, axis=1)
    gn[gn == 0] = 1.0
    en = np.linalg.norm(e, axis=1)
    en[en == 0] = 1.0
    parts = cache.problem(n, h.size, f.size)
    parts["factor"].value = factor * scale
    if h.size:
        parts["g"].value, parts["h"].value = g / gn[:, None], h / gn
    if f.size:
        parts["e"].value, parts["f"].value = e / en[:, None], f / en
    problem = parts["problem"]
    try:
        problem.solve(solver="CLARABEL", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    except Exception as exc:  # the solver's own error types
        raise ValueError(f"the constrained fit failed: {exc}") from exc
    if problem.status not in ("optimal", "optimal_inaccurate") or parts["xi"].value is None:
        raise ValueError(f"the constrained fit has no solution (solver status {problem.status!r}): "
                         "the constraints contradict each other on this basis")
    return center + scale * np.asarray(parts["xi"].value, dtype=float)


def least_squares_factor(learner, n_active: int | None = None, ridge: float = 1e-12) -> np.ndarray:
    """F with F^T F the normal matrix of [alpha, beta] (Eq. C1), from the running statistics.

    F = [[sqrt(N), sqrt(N) vbar^T], [0, C^{1/2}]]: the centred form, which never
    forms N vbar vbar^T + C (whose entries can dwarf C's). A ridge of ``ridge``
    times C's largest eigenvalue keeps it of full rank with fewer distinct
    points than unknowns (the constrained solution is then the one nearest
    theta* in that ridge's metric along the unidentified directions).

    Returns
    -------
    ndarray, shape (1 + k, 1 + k)
    """
    k = learner.n_features if n_active is None else n_active
    total = learner.total_weight
    vbar = learner.feature_mean[:k]
    c = learner.normal_matrix()[:k, :k]
    lam, u = np.linalg.eigh(0.5 * (c + c.T))
    floor = ridge * max(float(lam.max()), 1e-300)
    root = np.sqrt(np.maximum(lam, floor))[:, None] * u.T  # C^{1/2} (up to rotation)
    f = np.zeros((1 + k, 1 + k))
    f[0, 0] = math.sqrt(total)
    f[0, 1:] = math.sqrt(total) * vbar
    f[1:, 1:] = root
    return f


def constrained_least_squares(
    learner, constraints: LinearConstraints, n_active: int | None = None, cache: ProjectionCache | None = None
) -> tuple[float, np.ndarray, bool]:
    """The weighted least-squares fit under linear constraints on theta = [alpha, beta], from running sums.

    Parameters
    ----------
    learner : WeightedLeastSquares
    constraints : LinearConstraints
        On [alpha, beta_1, ..., beta_k] (1 + k columns).
    n_active : int, optional
        Fit the first k features only (default: all).
    cache : ProjectionCache, optional

    Returns
    -------
    alpha : float
    beta : ndarray, shape (k,)
    solved : bool
        False when the unconstrained solution (Eq. 4) already met every
        constraint and was returned as it is; True when the QP was solved.

    Examples
    --------
    >>> from asami_prob.models import WeightedLeastSquares
    >>> wls = WeightedLeastSquares(1)
    >>> for x, y in [(0.0, 1.0), (1.0, 0.0), (2.0, 1.0)]:
    ...     wls.update([x], y)
    >>> rows = LinearConstraints(np.array([[0.0, -1.0]]), np.array([-0.5]), np.zeros((0, 2)), np.zeros(0))
    >>> alpha, beta, solved = constrained_least_squares(wls, rows)   # slope >= 0.5
    >>> round(alpha, 6), beta.round(6), solved
    (0.166667, array([0.5]), True)
    """
    alpha, beta = learner.solution(n_active)
    theta = np.r_[alpha, beta]
    if not constraints or constraints.satisfied_by(theta):
        return alpha, beta.copy(), False
    theta = project(theta, least_squares_factor(learner, n_active), constraints, cache)
    return float(theta[0]), theta[1:], True


def constraints_for(constraints: Sequence | None, basis: Basis) -> LinearConstraints | None:
    """linear_constraints, or None when there are none (the unconstrained fast path)."""
    if not as_constraints(constraints):
        return None
    return linear_constraints(constraints, basis)


def project_gaussian(
    mean, covariance, constraints: LinearConstraints, cache: ProjectionCache | None = None
) -> np.ndarray:
    """The constrained mean of N(mean, covariance): argmin (x - mean)^T Sigma^{-1} (x - mean) under ``constraints``.

    The projection of the posterior mean onto the constraint set in the
    posterior's metric (the mode of the Gaussian truncated to the set). It
    is not solved when ``mean`` meets every constraint already.

    Parameters
    ----------
    mean : ndarray, shape (n,)
    covariance : ndarray, shape (n, n)
        Symmetric positive definite (a jitter of 1e-12 of its largest diagonal
        entry is added if its Cholesky factorisation fails).
    constraints : LinearConstraints
        On x (n columns).
    cache : ProjectionCache, optional

    Returns
    -------
    ndarray, shape (n,)

    Examples
    --------
    >>> rows = LinearConstraints(np.zeros((0, 2)), np.zeros(0), np.array([[1.0, 0.0]]), np.array([1.0]))
    >>> project_gaussian(np.zeros(2), np.array([[1.0, 0.5], [0.5, 1.0]]), rows).round(6)   # condition x_0 = 1
    array([1. , 0.5])
    """
    from scipy.linalg import cho_factor, solve_triangular

    mean = np.asarray(mean, dtype=float)
    if not constraints or constraints.satisfied_by(mean):
        return mean.copy()
    sigma = 0.5 * (np.asarray(covariance, dtype=float) + np.asarray(covariance, dtype=float).T)
    try:
        lower = cho_factor(sigma, lower=True)[0]
    except np.linalg.LinAlgError:
        jitter = 1e-12 * float(np.max(np.diag(sigma)))
        lower = cho_factor(sigma + jitter * np.eye(mean.size), lower=True)[0]
    lower = np.tril(lower)
    factor = solve_triangular(lower, np.eye(mean.size), lower=True)  # L^{-1}: ||L^{-1} d||^2 = d^T Sigma^{-1} d
    return project(mean, factor, constraints, cache)
