"""The paper's two regressions on one learner, and the fitted model they produce.

* Direct (the sensor model, Section 3.2): the target y_k (a state estimate)
  is regressed on the basis evaluated at the input x_k (an observation),

      y_k ~ alpha + sum_j beta_j phi_j(x_k).

* Integrated (the action model, Section 3.3, Eq. 3): the target y_k (a state
  estimate at time t_k) is regressed on the time integrals of the basis
  evaluated on the command,

      y_k ~ W(0) + a_0 (t_k - t_0) + sum_j a_j  int_{t_0}^{t_k} phi_j(C(s)) ds,

  so that the action model is A(c) = a_0 + sum_j a_j phi_j(c). The command is
  piecewise constant, held between events, so each integral is the exact sum
  of phi_j(c) times the time the command c was held.

Both are :class:`~asami_prob.models.least_squares.WeightedLeastSquares` with
the same forgetting factor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .bases import Basis, _require_domain
from .constraints import ProjectionCache, as_constraints, constrained_least_squares, linear_constraints
from .least_squares import WeightedLeastSquares
from .selection import SelectsDegree, selection_for

__all__ = ["LinearModel", "DirectRegression", "IntegratedRegression", "integrated_features", "feature_row",
           "constant_and_features"]


def feature_row(basis: Basis, x: float):
    """The features of one input: the basis's fast scalar path where it has one."""
    fast = getattr(basis, "features_one", None)
    if fast is not None:
        return fast(x)
    return basis.features(np.array([x], dtype=float))[0]


_feature_row = feature_row  # the former name


def constant_and_features(basis: Basis, x: float) -> np.ndarray:
    """[1, phi_1(x), ..., phi_p(x)] for one scalar input: a model's full row, constant first.

    For a command it is also the rate at which the integrated features of
    Eq. 3 grow while that command is held.
    """
    row = np.empty(basis.n_features + 1)
    row[0] = 1.0
    row[1:] = feature_row(basis, x)
    return row


@dataclass(frozen=True)
class LinearModel:
    """A fitted model f(x) = intercept + features(x) @ coefficients.

    Calling it maps an array of inputs of shape ``(n,)`` (or a scalar) to an
    array of outputs of the same shape.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> model = LinearModel(Polynomial(1, domain=(-1.0, 1.0)), 2.0, np.array([3.0]))
    >>> model(np.array([-1.0, 0.0, 1.0]))
    array([-1.,  2.,  5.])
    """

    basis: Basis
    intercept: float
    coefficients: np.ndarray

    def __post_init__(self):
        coefficients = np.array(self.coefficients, dtype=float).reshape(-1)
        if coefficients.shape != (self.basis.n_features,):
            raise ValueError(
                f"need {self.basis.n_features} coefficients for this basis, "
                f"got {coefficients.shape[0]}"
            )
        coefficients.flags.writeable = False
        object.__setattr__(self, "coefficients", coefficients)
        object.__setattr__(self, "intercept", float(self.intercept))

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        flat = x.reshape(-1)
        out = self.intercept + self.basis.features(flat) @ self.coefficients
        return out.reshape(x.shape)

    def value_one(self, x: float) -> float:
        """The model at one scalar input, as a float (the estimators' fast path)."""
        row = _feature_row(self.basis, x)
        total = self.intercept
        for phi, coef in zip(row, self.coefficients.tolist()):
            total += coef * phi
        return total

    def to_polynomial(self) -> np.ndarray:
        """The model in the power basis of the raw input: f(x) = sum_k c_k x**k.

        Only a :class:`~asami_prob.models.Polynomial` basis has such a form
        (Legendre polynomials P_1 .. P_d of the input scaled from its domain
        to [-1, 1]): the Legendre series ``intercept * P_0 + sum_j
        coefficients[j-1] * P_j`` on that domain is converted with
        :meth:`numpy.polynomial.Legendre.convert`; for the models measured
        below each c_k agrees with an exact rational conversion to ~1e-15
        relative.

        Returns
        -------
        ndarray, shape (degree + 1,)
            c_0, c_1, ..., c_degree, lowest power first (for
            :func:`numpy.polynomial.polynomial.polyval`; reverse it for
            :func:`numpy.polyval`).

        Raises
        ------
        ValueError
            For any basis other than ``Polynomial`` (an ``RBF`` is a sum of
            Gaussians and has no polynomial form), naming the basis type.

        Warnings
        --------
        The power basis is badly conditioned where the domain lies far from
        0 compared with its width, and at high degrees: the terms c_k x**k are
        large and cancel, so a relative error in them is amplified by
        sum_k |c_k x**k| / |f(x)|. Large inputs centred on 0 only spread the
        magnitudes of the c_k (c_4 ~ 1e-8 for commands in [-300, 300]),
        which double precision bears. Evaluate with Horner's rule in double
        precision (``numpy.polynomial.polynomial.polyval``), keep all 17
        significant digits of every c_k (``repr``; JSON does), and stay
        inside the domain; or better, evaluate the Legendre form itself.

        Measured (largest |power form - Legendre form| over 401 points of the
        domain, relative to the largest |f| there; models fitted by
        ClassicASAMI on ``Aibo().simulate(600.0, seed=1)`` with domains
        (15, 60) and (-300, 300); "amplification" is the largest
        sum_k |c_k x**k| over the domain divided by the largest |f|):

        =============================  =============  ==============  =======  ========
        model                          amplification  Horner, double  float32  6 digits
        =============================  =============  ==============  =======  ========
        quartic, commands [-300, 300]  1.8            5.6e-16         1.1e-7   7.9e-7
        cubic, readings [15, 60] px    17             9.0e-16         6.8e-7   8.0e-6
        =============================  =============  ==============  =======  ========

        ("float32": Horner's rule in single precision, as on a
        microcontroller; "6 digits": the c_k rounded to 6 significant
        digits.) KalmanASAMI's cubic sensor model there: amplification 37,
        2.5e-15 in double. With Legendre coefficients 1/j over readings
        [15, 60], double-precision Horner loses 3.4e-13 at degree 6, 8.3e-12
        at 8, 1.8e-10 at 10, 1.4e-8 at 12 and 7.9e-6 at 15; over [-300, 300]
        degree 15 still gives 1.4e-13. A narrow domain far from 0 is the
        worst case: over [1000, 1010] the same coefficients lose 9.5e-10 at
        degree 3, 7.4e-7 at degree 4 and 0.19 (nothing is left) at degree 6.

        Examples
        --------
        >>> from asami_prob.models import Polynomial
        >>> model = LinearModel(Polynomial(2, domain=(0.0, 10.0)), 1.0, np.array([2.0, 3.0]))
        >>> c = model.to_polynomial()
        >>> c.round(12)          # f(x) = 2 - 1.4 x + 0.18 x**2
        array([ 2.  , -1.4 ,  0.18])
        >>> x = np.array([0.0, 2.5, 10.0])
        >>> bool(np.allclose(np.polynomial.polynomial.polyval(x, c), model(x), rtol=1e-12))
        True
        """
        from numpy.polynomial import Legendre
        from numpy.polynomial import Polynomial as PowerSeries

        from .bases import Polynomial

        if not isinstance(self.basis, Polynomial):
            raise ValueError(
                f"to_polynomial needs a Polynomial basis; this model's basis is "
                f"{type(self.basis).__name__}, which has no polynomial form"
            )
        low, high = _require_domain(self.basis)
        legendre = np.concatenate(([self.intercept], self.coefficients))
        power = Legendre(legendre, domain=[low, high]).convert(kind=PowerSeries).coef
        out = np.zeros(self.basis.degree + 1)
        out[: power.size] = power  # convert may trim trailing zeros
        return out


class DirectRegression:
    """Weighted incremental regression of a target on the basis of the input.

    Used for the sensor model: input an observation, target a state estimate.
    Every estimator's direct regression is this class; the scalar methods
    (:meth:`features`, :meth:`value`, :meth:`update`) are its fast path for one
    point at a time.

    Parameters
    ----------
    basis : Basis
        With a resolved domain. A basis that
        :class:`~asami_prob.models.selection.SelectsDegree` chooses how many
        leading features are in use.
    gamma : float
        Forgetting factor of the learner.
    constraints : Constraint or sequence of them, optional
        Shape constraints on the model (:mod:`asami_prob.models.constraints`):
        :meth:`value` and :meth:`model` are then the constrained fit, solved
        from the running sums only when the unconstrained one breaks them.

    Attributes
    ----------
    learner : WeightedLeastSquares
        The running sums.
    selection : Selection
        Which leading features are in use.
    n_solves : int
        How many times the constrained problem was solved (with ``constraints``).

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> reg = DirectRegression(Polynomial(2, domain=(0.0, 4.0)), gamma=1.0)
    >>> for x in [0.0, 1.0, 2.0, 3.0, 4.0]:
    ...     reg.update(x, x * x)
    >>> reg.model()(np.array([1.5])).round(12), round(reg.value(1.5), 12)
    (array([2.25]), 2.25)
    """

    def __init__(self, basis: Basis, gamma: float = 1.0, constraints=None):
        _require_domain(basis)
        self.basis = basis
        self.learner = WeightedLeastSquares(basis.n_features, gamma)
        self.selection = selection_for(basis, self.learner, integrated=False)
        self.constraints = as_constraints(constraints)
        self._solution = self.learner.solution if not self.constraints else _Constrained(self, 0).solution

    @property
    def n_updates(self) -> int:
        return self.learner.n_updates

    def features(self, x: float):
        """phi(x) for one input (pass it to :meth:`value` and :meth:`update` to build it once)."""
        return _feature_row(self.basis, x)

    def value(self, x: float, row=None) -> float:
        """The current fit at one input, alpha + phi(x) . beta (Eq. 1), as a float.

        Raises
        ------
        ValueError
            Before the first update.
        """
        alpha, beta = self._solution(self.selection.n_active)
        total = alpha
        for p, b in zip(self.features(x) if row is None else row, beta.tolist()):  # stops at the active features
            total += b * p
        return total

    def update(
        self, x: float, target: float, weight: float = 1.0, t: float | None = None, row=None, gamma: float | None = None
    ) -> None:
        """Add the point (x, target) (Eq. 5).

        ``t`` (default: the point's index) dates any change of degree; ``row``
        is ``features(x)`` where the caller has it already; ``gamma`` this
        update's discount (default: the learner's).
        """
        self.learner.update(self.features(x) if row is None else row, target, weight, gamma)
        self.selection.observe(self.learner.n_updates if t is None else t, x, target)

    def model(self) -> LinearModel:
        """The current fit as a :class:`LinearModel` (Eq. 4), at the selected degree."""
        alpha, beta = self._solution(self.selection.n_active)
        return LinearModel(self.selection.model_basis, alpha, np.array(beta))

    @property
    def n_solves(self) -> int:
        return self._solution.__self__.n_solves if self.constraints else 0


def integrated_features(basis: Basis, t, command, t_eval) -> np.ndarray:
    """Integrals from t[0] to each t_eval of [1, phi_1(C(s)), ..., phi_p(C(s))].

    The command is piecewise constant: ``command[i]`` is held from ``t[i]``
    until ``t[i + 1]`` (the last one until the end). NaN commands mean
    "unchanged". This is the batch form of what :class:`IntegratedRegression`
    accumulates event by event (the features V_j of Eq. 3).

    Parameters
    ----------
    basis : Basis
    t : array_like, shape (m,)
        Nondecreasing command times.
    command : array_like, shape (m,)
    t_eval : array_like, shape (n,)
        Times at which to evaluate the integrals, each >= t[0].

    Returns
    -------
    ndarray, shape (n, 1 + p)
    """
    t = np.asarray(t, dtype=float)
    command = np.asarray(command, dtype=float)
    t_eval = np.asarray(t_eval, dtype=float)
    held = command.copy()
    for i in range(1, held.size):  # forward-fill "unchanged"
        if math.isnan(held[i]):
            held[i] = held[i - 1]
    if math.isnan(held[0]):
        raise ValueError("the first command must be given")
    if np.any(t_eval < t[0]):
        raise ValueError("t_eval must not precede the first command")
    g = np.column_stack([np.ones(held.size), basis.features(held)])  # integrand per segment
    # cumulative integral at each command time
    seg = np.diff(t)[:, None] * g[:-1]
    cum = np.vstack([np.zeros((1, g.shape[1])), np.cumsum(seg, axis=0)])
    idx = np.searchsorted(t, t_eval, side="right") - 1
    return cum[idx] + (t_eval - t[idx])[:, None] * g[idx]


class IntegratedRegression:
    """Weighted incremental regression of a state estimate on integrated features (Eq. 3).

    Fed as events arrive: :meth:`set_command` when the command changes,
    :meth:`advance` as time passes, :meth:`update` with a target at the
    current time. The integrals are exact for a piecewise-constant command.
    Every estimator's integrated regression is this class.

    With a ``drift`` basis psi (no constant: the action model's a_0 holds it)
    the rate may depend on the state as well, dW/dt = A(C) + D(W) with
    D(W) = sum_j d_j psi_j(W), and the features gain the integrals
    int psi_j(W(s)) ds along a state trajectory the caller supplies
    (:meth:`advance` with the states at both ends of the interval; the
    trapezoid rule, exact where psi(W(s)) is linear in s).

    Parameters
    ----------
    basis : Basis
        With a resolved domain (over the commands).
    gamma : float
        Forgetting factor of the learner.
    drift : Basis, optional
        With a resolved domain (over the states). Not with a basis that
        selects its degree (the selection works on leading features).
    constraints : Constraint or sequence of them, optional
        Shape constraints on the action model A (over the command domain):
        :meth:`velocity`, :meth:`model`, :meth:`initial_state` and the drift
        are then the constrained fit (W(0) and any drift coefficients free),
        solved from the running sums only when the unconstrained one breaks them.

    Attributes
    ----------
    integrals : ndarray, shape (1 + p [+ q],)
        int_{t_0}^{t} [1, phi_1(C(s)), ..., phi_p(C(s)) [, psi_1(W(s)), ..., psi_q(W(s))]] ds so far.
    time : float
        Seconds integrated so far (under a command).
    learner : WeightedLeastSquares
    selection : Selection

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> reg = IntegratedRegression(Polynomial(1, domain=(-1.0, 1.0)), gamma=1.0)
    >>> position = 5.0
    >>> for command in [1.0, -1.0, 0.5]:
    ...     reg.set_command(command)
    ...     for _ in range(3):
    ...         reg.advance(0.5)
    ...         position += (0.2 + 2.0 * command) * 0.5   # true A(c) = 0.2 + 2c
    ...         reg.update(position)
    >>> model = reg.model()
    >>> model(np.array([0.0, 1.0])).round(12), round(reg.initial_state(), 12), round(reg.velocity(), 12)
    (array([0.2, 2.2]), 5.0, 1.2)
    """

    def __init__(self, basis: Basis, gamma: float = 1.0, drift: Basis | None = None, constraints=None):
        _require_domain(basis)
        self.basis = basis
        self.drift = drift
        n_c = basis.n_features + 1
        n_d = 0
        if drift is not None:
            _require_domain(drift)
            if isinstance(basis, SelectsDegree) or isinstance(drift, SelectsDegree):
                raise ValueError("a drift basis cannot be combined with degree selection: use fixed bases")
            n_d = drift.n_features
        self._n_c = n_c
        self.learner = WeightedLeastSquares(n_c + n_d, gamma)
        self.selection = selection_for(basis, self.learner, integrated=True)
        self.integrals = np.zeros(n_c + n_d)
        self.time = 0.0  # seconds integrated so far
        self._integrand = None
        self._velocity = None  # A_t(C) of the held command, until the fit or the command changes
        self.constraints = as_constraints(constraints)
        self._solution = self.learner.solution if not self.constraints else _Constrained(self, 1).solution

    @property
    def n_updates(self) -> int:
        return self.learner.n_updates

    def set_command(self, command: float, t: float | None = None) -> None:
        """Hold ``command`` from now on; ``t`` (default: :attr:`time`) dates a change of degree."""
        self._integrand = constant_and_features(self.basis, command)  # [1, phi(C)]
        self._velocity = None
        self.selection.new_command(self.time if t is None else t, command)

    def hold_integrand(self, integrand) -> None:
        """Hold the command whose [1, phi(C)] is ``integrand`` (None: none held), e.g. across a restart."""
        self._integrand = None if integrand is None else np.asarray(integrand, dtype=float)
        self._velocity = None

    @property
    def holding_command(self) -> bool:
        """Whether a command is held (time can only be integrated then)."""
        return self._integrand is not None

    @property
    def integrand(self) -> np.ndarray:
        """[1, phi(C)] of the held command: the rate at which :attr:`integrals` grow."""
        if self._integrand is None:
            raise ValueError("no command is held yet: call set_command first")
        return self._integrand

    def advance(self, dt: float, state_start: float | None = None, state_end: float | None = None) -> None:
        """Let ``dt`` seconds pass under the held command (exact integration).

        With a drift basis, ``state_start`` and ``state_end`` are the state at
        both ends of the interval (the trapezoid rule for int psi(W(s)) ds).
        """
        if dt == 0.0:
            return
        if self._integrand is None:
            raise ValueError("no command is held yet: call set_command first")
        if self.drift is None:
            self.integrals += dt * self._integrand  # int phi(C(s)) ds, exact for constant C
        else:
            if state_start is None or state_end is None:
                raise ValueError("a drift regression needs the state at both ends of each interval")
            n_c = self._n_c
            self.integrals[:n_c] += dt * self._integrand
            psi = np.add(_feature_row(self.drift, state_start), _feature_row(self.drift, state_end))
            self.integrals[n_c:] += (0.5 * dt) * psi  # int psi(W(s)) ds, trapezoid
        self.time += dt

    def update(self, target: float, weight: float = 1.0, t: float | None = None, gamma: float | None = None) -> None:
        """Add the point (integrals now, target); ``t`` (default: :attr:`time`) dates the point;
        ``gamma`` is this update's discount (default: the learner's)."""
        self.learner.update(self.integrals, target, weight, gamma)
        self._velocity = None
        self.selection.observe(self.time if t is None else t, math.nan, target)

    def velocity(self) -> float:
        """A_t(C): the current fit's velocity for the held command (solved once per change).

        Raises
        ------
        ValueError
            Before the first update or before a command is held.
        """
        if self._velocity is None:
            k = self.selection.n_active
            _, a = self._solution(k if self.drift is None else None)
            self._velocity = float(self.integrand[:k] @ a[:k])
        return self._velocity

    def drift_rate(self, state: float) -> float:
        """D_t(W) of the current fit at one state (0 without a drift basis)."""
        if self.drift is None:
            return 0.0
        _, a = self._solution(None)
        return float(np.dot(_feature_row(self.drift, state), a[self._n_c :]))

    def model(self) -> LinearModel:
        """The action model A(c) = a_0 + sum_j a_j phi_j(c) of the current fit, at the selected degree."""
        if self.drift is not None:
            _, a = self._solution(None)
            return LinearModel(self.basis, a[0], a[1 : self._n_c])
        _, a = self._solution(self.selection.n_active)
        return LinearModel(self.selection.model_basis, a[0], a[1:])

    def drift_model(self) -> LinearModel:
        """D(W) = sum_j d_j psi_j(W) of the current fit (intercept 0: its level is A's a_0)."""
        if self.drift is None:
            raise ValueError("this regression has no drift basis")
        _, a = self._solution(None)
        return LinearModel(self.drift, 0.0, a[self._n_c :])

    def initial_state(self) -> float:
        """The fitted W(0), the intercept of Eq. 3."""
        return self._solution(self.selection.n_active if self.drift is None else None)[0]

    @property
    def n_solves(self) -> int:
        """How many times the constrained problem was solved (0 without ``constraints``)."""
        return self._solution.__self__.n_solves if self.constraints else 0


class _Constrained:
    """The constrained solution of a regression's learner, cached until the learner's next update.

    ``offset`` is where the model's [constant, coefficients] start in the learner's
    [alpha, beta]: 0 for the direct regression (the model is alpha + phi . beta),
    1 for the integrated one (alpha is W(0), the model is beta[:1 + p]).
    """

    def __init__(self, regression, offset: int):
        self.regression = regression
        self.offset = offset
        self.cache = ProjectionCache()
        self.rows = {}  # model basis size -> LinearConstraints on the learner's [alpha, beta]
        self.n_solves = 0
        self._value = {}  # k -> (the learner's unconstrained solution it was made from, the solution)

    def _rows(self, k: int):
        rows = self.rows.get(k)
        if rows is None:
            reg = self.regression
            full = k == reg.learner.n_features or reg.drift is not None
            basis = reg.basis if full else reg.selection.model_basis  # the model's basis at k features
            model = linear_constraints(reg.constraints, basis)
            rows = self.rows[k] = model.embed(1 + k, self.offset)
        return rows

    def solution(self, n_active: int | None = None):
        learner = self.regression.learner
        k = learner.n_features if n_active is None else n_active
        unconstrained = learner.solution(k)
        entry = self._value.get(k)
        if entry is None or entry[0] is not unconstrained:  # updated since: the learner made a new tuple
            alpha, beta, solved = constrained_least_squares(learner, self._rows(k), k, self.cache)
            self.n_solves += solved
            beta.flags.writeable = False
            entry = self._value[k] = (unconstrained, (alpha, beta))
        return entry[1]
