"""Kalman-fused ASAMI: one filter estimates the state and both models jointly.

The paper's future work (Section 6) fuses the sensor and the action
information in one probabilistic state estimate. With linear-in-parameters
models the whole problem is a linear state-space model over the augmented
state

    x = [W, u, a],

W the state, a the action coefficients (A(c) = a_0 + sum_j a_j phi_j(c)) and
u the free sensor coefficients (below). Between two events the command c is
held, so

    W(t + dt) = W(t) + dt * [1, phi(c)] . a + w,    w ~ N(0, q_W dt)       (process)
    a(t + dt) = a(t) + v,                           v ~ N(0, q_c dt I)     (static when q_c = 0)

and each observation gives the pseudo-measurement

    0 = S(obs) - W + e,     e ~ N(0, r),   S(obs) = [1, psi(obs)] . s      (measurement)

linear in x: an ordinary Kalman filter with time-varying matrices
(filterpy's ``KalmanFilter``) is exact for it.

The gauge
---------
S and A are identifiable only up to a shift and a scale of W. Left to the
prior, the filter drifts towards x = 0, which fits every homogeneous
pseudo-measurement 0 = S(obs) - W perfectly (``gauge="prior"`` keeps that
behaviour for the tests that guard against it). By default the sensor model
is pinned instead at two reference readings,

    S(o_1) = 0,   S(o_2) = D,

by writing its coefficients as s = s_p + N u, with s_p the minimum-norm
solution of the two constraints and N an orthonormal basis of their null
space. The measurement becomes inhomogeneous,

    -[1, psi(obs)] . s_p = [1, psi(obs)] N u - W + e,

and the system fully observable. The units of W are then fractions of the
span D between the references, which is what makes the default noise
settings dimensionless. With static coefficients the filter is the exact
recursive solution of the weighted least-squares problem over all states and
coefficients (prior included); there is no A0, lambda or t_start.

Noise in the reading
--------------------
The pseudo-measurement puts all noise on S(obs) - W. But the noise arises in
the reading: S is evaluated at a noisy obs, and the joint fit then regresses
the state on noisy features (errors in variables), which bends the learned S
at the ends of its range. On the simulated Aibo this costs more than any
other source of error (``benchmarks/kalman_error_sources.py``). The default
``measurement="reading"`` therefore switches, once the filter predicts the
reading better than the reading's own noise, to the reading itself as the
measurement: obs = S^{-1}(W) + n with n ~ N(0, sigma_o**2). It is nonlinear in
(W, s), and linearised about the predicted reading o_hat = S^{-1}(W_hat) (an
extended Kalman update; the implicit function theorem gives the Jacobian:
d o_hat = (dW - [1, psi(o_hat)] . ds) / S'(o_hat)). sigma_o is estimated from
the readings themselves. With ``measurement="state"`` the filter stays
linear and exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.linalg import null_space

from ..models.bases import Basis
from ..models.least_squares import WeightedLeastSquares
from ..models.regressions import LinearModel, _feature_row, constant_and_features
from ..models.selection import selection_for
from .base import History, Snapshot, StreamingEstimator, finite, resolve_bases
from .classic import starting_action_model

#: Forgetting factor of the side regressions that degree selection tests (as classic ASAMI's):
#: the filter's early state estimates, made before the models are known, fade from the test.
SIDE_GAMMA = 0.999

__all__ = ["KalmanASAMI", "GaussianLinearModel", "pin_sensor", "default_references"]


@dataclass(frozen=True)
class GaussianLinearModel(LinearModel):
    """A linear model with a Gaussian posterior on [intercept, coefficients].

    ``model(x)`` is the posterior mean; ``model.std(x)`` its standard
    deviation; ``covariance`` has shape ``(1 + n_features, 1 + n_features)``.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> m = GaussianLinearModel(Polynomial(1, domain=(-1.0, 1.0)), 0.0, np.array([2.0]),
    ...                         covariance=np.diag([1.0, 4.0]))
    >>> m(np.array([1.0])), m.std(np.array([0.0, 1.0]))
    (array([2.]), array([1.        , 2.23606798]))
    """

    covariance: np.ndarray = None

    def __post_init__(self):
        super().__post_init__()
        cov = np.array(self.covariance, dtype=float)
        n = self.basis.n_features + 1
        if cov.shape != (n, n):
            raise ValueError(f"covariance must have shape {(n, n)}, got {cov.shape}")
        cov = 0.5 * (cov + cov.T)
        cov.flags.writeable = False
        object.__setattr__(self, "covariance", cov)

    def std(self, x):
        """Posterior standard deviation of the model at inputs ``x`` (same shape)."""
        x = np.asarray(x, dtype=float)
        flat = x.reshape(-1)
        g = np.column_stack([np.ones(flat.size), self.basis.features(flat)])
        var = np.einsum("ij,jk,ik->i", g, self.covariance, g)
        return np.sqrt(np.maximum(var, 0.0)).reshape(x.shape)


def default_references(observation_domain) -> tuple[float, float]:
    """The default reference readings: the 25 % and 75 % points of the observation domain."""
    low, high = observation_domain
    return (low + 0.25 * (high - low), low + 0.75 * (high - low))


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


class KalmanASAMI(StreamingEstimator):
    """Joint Kalman estimation of the state, the sensor model and the action model.

    Parameters
    ----------
    sensor : Basis
        Basis of the sensor model, e.g. ``Polynomial(3)``.
    action : Basis
        Basis of the action model, e.g. ``Polynomial(4)``.
    measurement_noise : float
        Standard deviation of S(obs) - W, in units of the span D.
    process_noise : float
        Random-walk standard deviation of W per sqrt(second), units of D.
    coefficient_noise : float
        Random-walk standard deviation per sqrt(second) of every coefficient
        (0: static coefficients, the exact least-squares solution; > 0 lets the
        models track wear or a change of terrain).
    references : (float, float) or None
        Reference readings o_1, o_2 with S(o_1) = 0, S(o_2) = D. Default: the
        25 % and 75 % points of the observation domain (for ``fit(log)`` the
        range of the log's readings).
    span : float
        D, the state difference between the references (1: W in units of it).
    prior_std : float
        Standard deviation of the broad zero-mean Gaussian prior on W(0), on
        the free sensor coefficients u (about the pinned minimum-norm model)
        and on the action coefficients, in units of D (D per second for a).
    a0 : None, {"identity", "sign", "constant"} or callable
        Optional: seeds the prior mean of the action coefficients with the
        least-squares fit of A0 over the command domain; the action prior
        standard deviation is then at least 10 times A0's largest value, so
        the prior stays broad.
    gauge : {"pinned", "prior"}
        ``"prior"`` leaves the gauge to the prior alone (the sensor
        coefficients all free, prior mean the pinned model): it collapses,
        and is there to show that.
    measurement : {"reading", "state"}
        ``"state"``: the linear pseudo-measurement 0 = S(obs) - W + e for
        every observation (the filter is then the exact recursive solution of
        a weighted least-squares problem). ``"reading"`` (default): the same
        until the switch, then the reading itself, obs = S^{-1}(W) + n,
        linearised about the predicted reading (an extended Kalman update;
        see the module docstring): the noise is where it arises, in the
        reading, which removes the errors-in-variables bias of regressing the
        state on a noisy reading.
    reading_noise : float or None
        Standard deviation of a reading, in the reading's units. Default:
        estimated as the run goes from triples of consecutive readings
        (:class:`ReadingNoise`).
    switch_ratio : float
        The reading measurement starts once the predicted reading's standard
        deviation falls below ``switch_ratio`` times the reading noise: the
        linearisation point is then better known than a reading tells.
    gate : float
        A reading update whose innovation exceeds ``gate`` standard
        deviations falls back to the pseudo-measurement.
    snapshot_interval : float
        Seconds between model snapshots in the history.

    Attributes
    ----------
    sensor_model, action_model : GaussianLinearModel
        Posterior means with ``std(x)``.
    history : History
        At each observation: the predicted W (``state_from_action``), the
        sensor model's reading of it before the update (``state_from_sensor``),
        the posterior W (``state``) and its standard deviation (``state_std``),
        and the innovation and its variance (``innovation``,
        ``innovation_variance``).
    filter : filterpy.kalman.KalmanFilter
        The filter itself.
    switch_time_ : float or None
        When the reading measurement started (seconds since the first event).

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Aibo
    >>> log = Aibo().simulate(duration=30.0, seed=1)
    >>> kf = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    >>> kf.sensor_model.std(np.array([20.0, 50.0])).shape
    (2,)
    """

    def __init__(
        self,
        sensor: Basis,
        action: Basis,
        measurement_noise: float = 0.2,
        process_noise: float = 0.01,
        coefficient_noise: float = 0.0,
        references=None,
        span: float = 1.0,
        prior_std: float = 10.0,
        a0=None,
        gauge: str = "pinned",
        measurement: str = "reading",
        reading_noise: float | None = None,
        switch_ratio: float = 1.0,
        gate: float = 4.0,
        snapshot_interval: float = 10.0,
    ):
        self.sensor = sensor
        self.action = action
        self.measurement_noise = measurement_noise
        self.process_noise = process_noise
        self.coefficient_noise = coefficient_noise
        self.references = references
        self.span = span
        self.prior_std = prior_std
        self.a0 = a0
        self.gauge = gauge
        self.measurement = measurement
        self.reading_noise = reading_noise
        self.switch_ratio = switch_ratio
        self.gate = gate
        self.snapshot_interval = snapshot_interval

    # ---- streaming -------------------------------------------------------
    def reset(self, observation_domain=None, command_domain=None) -> None:
        """Start a new run from the prior."""
        for name in ("measurement_noise", "prior_std", "snapshot_interval"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        for name in ("process_noise", "coefficient_noise"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be nonnegative and finite, got {value!r}")
        if self.measurement not in ("reading", "state"):
            raise ValueError(f"measurement must be 'reading' or 'state', got {self.measurement!r}")
        if self.reading_noise is not None and not (math.isfinite(self.reading_noise) and self.reading_noise > 0):
            raise ValueError(f"reading_noise must be positive, got {self.reading_noise!r}")
        for name in ("switch_ratio", "gate"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"{name} must be positive, got {value!r}")
        if self.gauge not in ("pinned", "prior"):
            raise ValueError(f"gauge must be 'pinned' or 'prior', got {self.gauge!r}")
        sensor, action = resolve_bases(self.sensor, self.action, observation_domain, command_domain)
        references = self.references if self.references is not None else default_references(sensor.domain)
        self.references_ = tuple(float(o) for o in references)
        # degree selection (AutoPolynomial): side regressions of the posterior state, as in the
        # classic estimator, hold the running sums the selectors test; the filter's state grows
        # or shrinks when a selected degree changes
        self._adaptive = hasattr(sensor, "selector") or hasattr(action, "selector")
        if self._adaptive:
            self._s_side = WeightedLeastSquares(sensor.n_features, SIDE_GAMMA)
            self._a_side = WeightedLeastSquares(action.n_features + 1, SIDE_GAMMA)
            self._s_select = selection_for(sensor, self._s_side, integrated=False)
            self._a_select = selection_for(action, self._a_side, integrated=True)
            self._sensor_spec, self._action_spec = sensor, action
            self._side_integrals = np.zeros(action.n_features + 1)
            self._side_integrand = None
            sensor, action = self._s_select.model_basis, self._a_select.model_basis
        self._sensor_basis, self._action_basis = sensor, action
        self._layout(sensor, action)
        dim = 1 + self._n_u + action.n_features + 1
        kf = KalmanFilter(dim_x=dim, dim_z=1)
        x = np.zeros(dim)
        x[self._iu] = self._u_prior_mean
        n_a = action.n_features + 1
        a_std = self.prior_std
        if self.a0 is not None:
            a0 = starting_action_model(self.a0)
            grid = np.linspace(*action.domain, 4 * n_a + 1)
            target = np.array([a0(c) for c in grid])
            design = np.column_stack([np.ones(grid.size), action.features(grid)])
            x[self._ia] = np.linalg.lstsq(design, target, rcond=None)[0]
            a_std = max(a_std, 10.0 * float(np.max(np.abs(target))))
        kf.x = x.reshape(-1, 1)
        variances = np.full(dim, self.prior_std**2)
        variances[self._ia] = a_std**2
        kf.P = np.diag(variances)
        kf.R = np.array([[self.measurement_noise**2]])
        self._r_state = kf.R.copy()
        self.filter = kf
        self._noise = ReadingNoise()
        self.switch_time_ = None
        width = self._sensor_basis.domain[1] - self._sensor_basis.domain[0]
        self._eps = 1e-6 * width
        self._secant = self.span / (self.references_[1] - self.references_[0])
        self._eye = np.eye(dim)
        self._integrand = None
        self._command = math.nan
        self._t0 = self._t = None
        self._next_snapshot = 0.0
        self.history = KalmanHistory()
        self._started = True

    def on_command(self, t: float, command: float) -> None:
        """A command issued at time ``t``, held until the next."""
        command = finite(command, "command")
        self._predict(t)
        self._noise.break_run()  # a new command may change the velocity: no triple across it
        self._command = command
        self._integrand = constant_and_features(self._action_basis, command)
        if self._adaptive:
            self._side_integrand = constant_and_features(self._action_spec, command)
            if self._a_select.new_command(self._t - self._t0, command):
                self._resize(self._s_select.model_basis, self._a_select.model_basis)

    def on_observation(self, t: float, observation: float) -> None:
        """A reading at time ``t``: predict to ``t``, then the measurement update."""
        observation = finite(observation, "observation")
        self._predict(t)
        self._noise.add(t, observation)
        kf = self.filter
        w_pred = float(kf.x[0, 0])
        w_pred_std = math.sqrt(max(kf.P[0, 0], 0.0))
        s = self._s_offset + self._s_null @ kf.x[self._iu, 0]
        psi = self._sensor_row(observation)
        s_pred = float(psi @ s)
        used_reading = self.measurement == "reading" and self._reading_update(observation, s)
        if not used_reading:
            self._state_update(psi)
        rel = t - self._t0
        self.history.record(rel, w_pred, s_pred)
        self.history.record_posterior(
            float(kf.x[0, 0]), math.sqrt(max(kf.P[0, 0], 0.0)), float(kf.y[0, 0]), float(kf.S[0, 0]), used_reading
        )
        if self._adaptive and w_pred_std < self.measurement_noise:
            # only once the state is predicted better than one measurement tells: before that
            # the predictions carry the prior, not the data, and would swamp the test
            self._select_degrees(rel, observation, w_pred, s_pred)
        if rel >= self._next_snapshot:
            self.history.snapshots.append(Snapshot(rel, self.sensor_model, self.action_model))
            while self._next_snapshot <= rel:
                self._next_snapshot += self.snapshot_interval

    def _sensor_row(self, observation: float) -> np.ndarray:
        return constant_and_features(self._sensor_basis, observation)

    def _state_update(self, psi: np.ndarray) -> None:
        """The linear pseudo-measurement 0 = S(obs) - W + e, e ~ N(0, r)."""
        kf = self.filter
        h = np.zeros((1, kf.dim_x))
        h[0, 0] = -1.0  # -W
        h[0, self._iu] = psi @ self._s_null  # + psi . N u
        z = np.array([[-(psi @ self._s_offset)]])  # = -psi . s_p
        kf.update(z, R=self._r_state, H=h)

    def _reading_update(self, observation: float, s: np.ndarray) -> bool:
        """The reading itself as the measurement: obs = S^{-1}(W) + n, n ~ N(0, sigma_o**2), linearised.

        By the implicit function theorem on S(o(W, s); s) = W, the predicted
        reading o_hat = S^{-1}(W_hat) moves by dW / S'(o_hat) with W and by
        -[1, psi(o_hat)] ds / S'(o_hat) with the sensor coefficients. The
        features are evaluated at o_hat, not at the noisy reading, which is
        what removes the errors-in-variables bias of the pseudo-measurement.
        Returns False (and updates nothing) where it does not apply: no
        reading-noise estimate yet, no inverse of S near the reading, S not
        monotonic there, a prediction still less certain than the reading
        (before the switch), or an innovation beyond ``gate`` sigmas.
        """
        sigma = self.reading_noise if self.reading_noise is not None else self._noise.std()
        if not sigma > 0:
            return False
        kf = self.filter
        o_hat = self._invert(s, float(kf.x[0, 0]), observation)
        if o_hat is None:
            return False
        slope = self._slope(s, o_hat)
        if slope * self._secant <= 0:  # not monotonic like the pinned secant: no unique inverse
            return False
        row = self._sensor_row(o_hat)
        h = np.zeros((1, kf.dim_x))
        h[0, 0] = 1.0 / slope  # d o_hat / dW
        h[0, self._iu] = -(row @ self._s_null) / slope  # d o_hat / du
        predicted_var = float(h[0] @ kf.P @ h[0])
        if self.switch_time_ is None:
            if math.sqrt(predicted_var) >= self.switch_ratio * sigma:
                return False
            self.switch_time_ = self._t - self._t0
        innovation = observation - o_hat
        if innovation * innovation > self.gate**2 * (predicted_var + sigma * sigma):
            return False
        # filterpy computes y = z - H x: pass z = y + H x so that y is the nonlinear innovation
        z = np.array([[innovation + float(h[0] @ kf.x[:, 0])]])
        kf.update(z, R=np.array([[sigma * sigma]]), H=h)
        return True

    def _slope(self, s: np.ndarray, o: float) -> float:
        """S'(o) by a central difference (exact to rounding for polynomials)."""
        eps = self._eps
        return float((self._sensor_row(o + eps) - self._sensor_row(o - eps)) @ s) / (2.0 * eps)

    def _invert(self, s: np.ndarray, w: float, start: float):
        """o with S(o) = w by Newton's method from the reading; None if it fails or leaves the domain."""
        low, high = self._sensor_basis.domain
        width = high - low
        o = start
        for _ in range(12):
            slope = self._slope(s, o)
            if slope == 0.0:
                return None
            step = (float(self._sensor_row(o) @ s) - w) / slope
            o -= step
            if not (low - 0.5 * width < o < high + 0.5 * width):
                return None
            if abs(step) < 1e-10 * width:
                return o
        return None

    # ---- the state's layout, and degree selection ------------------------
    def _layout(self, sensor: Basis, action: Basis) -> None:
        """Index ranges of x = [W, u, a] and the sensor's re-parametrisation s = s_p + N u."""
        offset, null = pin_sensor(sensor, self.references_, self.span)
        n_s, n_a = sensor.n_features + 1, action.n_features + 1
        if self.gauge == "pinned":
            self._s_offset, self._s_null = offset, null  # s = s_p + N u
            self._u_prior_mean = np.zeros(null.shape[1])
        else:  # the prior alone holds the gauge: s = u, starting at the pinned model
            self._s_offset, self._s_null = np.zeros(n_s), np.eye(n_s)
            self._u_prior_mean = offset
        self._n_u = self._s_null.shape[1]
        self._iu = slice(1, 1 + self._n_u)
        self._ia = slice(1 + self._n_u, 1 + self._n_u + n_a)

    def _select_degrees(self, rel: float, observation: float, w_pred: float, s_pred: float) -> None:
        """Feed the side regressions; resize the filter if a degree changed.

        As in classic ASAMI each model is judged by the other's information:
        the sensor side regression takes the state predicted before this
        reading (action-based), the action side regression the sensor model's
        reading of it.
        """
        self._s_side.update(_feature_row(self._sensor_spec, observation), w_pred)
        changed = self._s_select.observe(rel, observation, w_pred)
        self._a_side.update(self._side_integrals, s_pred)
        changed = self._a_select.observe(rel, math.nan, s_pred) or changed
        if changed:
            self._resize(self._s_select.model_basis, self._a_select.model_basis)

    def _resize(self, sensor: Basis, action: Basis) -> None:
        """Carry the posterior over to new sensor and action bases (nested polynomials).

        With z = [W, s, a] = M x + m the explicit coefficients, kept entries
        carry over, new coefficients get the broad prior N(0, prior_std**2)
        independent of the rest, dropped ones are marginalised out, and the
        sensor coefficients are projected onto the new pinned constraints:
        u' = N'^T (s' - s_p').
        """
        kf = self.filter
        old_ns, old_na = self._sensor_basis.n_features + 1, self._action_basis.n_features + 1
        m_old = np.zeros((1 + old_ns + old_na, kf.dim_x))
        m_old[0, 0] = 1.0
        m_old[1 : 1 + old_ns, self._iu] = self._s_null
        m_old[1 + old_ns :, self._ia] = np.eye(old_na)
        z_mean = m_old @ kf.x[:, 0]
        z_mean[1 : 1 + old_ns] += self._s_offset
        z_cov = m_old @ kf.P @ m_old.T
        new_ns, new_na = sensor.n_features + 1, action.n_features + 1
        keep = [0] + [1 + i for i in range(min(old_ns, new_ns))] + [1 + old_ns + i for i in range(min(old_na, new_na))]
        slots = [0] + [1 + i for i in range(min(old_ns, new_ns))] + [1 + new_ns + i for i in range(min(old_na, new_na))]
        n_z = 1 + new_ns + new_na
        mean = np.zeros(n_z)
        cov = np.eye(n_z) * self.prior_std**2  # new coefficients: the broad prior
        mean[slots] = z_mean[keep]
        cov[np.ix_(slots, slots)] = z_cov[np.ix_(keep, keep)]
        self._sensor_basis, self._action_basis = sensor, action
        self._layout(sensor, action)
        dim = 1 + self._n_u + new_na
        g = np.zeros((dim, n_z))
        g[0, 0] = 1.0
        g[self._iu, 1 : 1 + new_ns] = self._s_null.T
        g[self._ia, 1 + new_ns :] = np.eye(new_na)
        mean[1 : 1 + new_ns] -= self._s_offset
        new = KalmanFilter(dim_x=dim, dim_z=1)
        new.x = (g @ mean).reshape(-1, 1)
        new.P = g @ cov @ g.T
        new.R = self._r_state.copy()
        self.filter = new
        self._eye = np.eye(dim)
        if not math.isnan(self._command):
            self._integrand = constant_and_features(action, self._command)

    @property
    def degree_changes(self) -> dict[str, list[tuple[float, int]]]:
        """(time, new degree) of each change, per model, for bases that select their degree."""
        self._require_started()
        if not self._adaptive:
            return {"sensor": [], "action": []}
        return {"sensor": list(self._s_select.changes), "action": list(self._a_select.changes)}

    # ---- models ----------------------------------------------------------
    @property
    def sensor_model(self) -> GaussianLinearModel:
        """Posterior sensor model S(obs) = [1, psi(obs)] . (s_p + N u)."""
        self._require_started()
        kf = self.filter
        u = kf.x[self._iu, 0]
        s = self._s_offset + self._s_null @ u
        cov = self._s_null @ kf.P[self._iu, self._iu] @ self._s_null.T
        return GaussianLinearModel(self._sensor_basis, s[0], s[1:], covariance=cov)

    @property
    def action_model(self) -> GaussianLinearModel:
        """Posterior action model A(c) = [1, phi(c)] . a, state units (of D) per second."""
        self._require_started()
        kf = self.filter
        a = kf.x[self._ia, 0]
        return GaussianLinearModel(self._action_basis, a[0], a[1:], covariance=kf.P[self._ia, self._ia])

    # ---- internals -------------------------------------------------------
    def _predict(self, t: float) -> None:
        """Propagate the state from the previous event to ``t`` under the held command."""
        _, dt = self._clock(t)
        if dt == 0.0:
            return
        kf = self.filter
        if self._adaptive and self._side_integrand is not None:
            self._side_integrals += dt * self._side_integrand
        f = self._eye.copy()
        if self._integrand is not None:
            f[0, self._ia] = dt * self._integrand  # W += dt [1, phi(c)] . a   (exact, c held)
        q = np.zeros_like(f)
        q[0, 0] = self.process_noise**2 * dt
        if self.coefficient_noise > 0:
            idx = np.arange(1, kf.dim_x)
            q[idx, idx] = self.coefficient_noise**2 * dt
        kf.predict(F=f, Q=q)

    def __repr__(self) -> str:
        return (
            f"KalmanASAMI(sensor={self.sensor!r}, action={self.action!r}, "
            f"measurement_noise={self.measurement_noise!r}, process_noise={self.process_noise!r}, "
            f"coefficient_noise={self.coefficient_noise!r}, gauge={self.gauge!r})"
        )


class ReadingNoise:
    """Running estimate of the reading noise from triples of consecutive readings under one command.

    For readings (t_0, o_0), (t_1, o_1), (t_2, o_2) the residual of o_1 from the
    straight line through the other two, e = o_1 - (alpha o_0 + beta o_2) with
    alpha = (t_2 - t_1) / (t_2 - t_0), beta = (t_1 - t_0) / (t_2 - t_0), is free of
    any state moving at constant speed and has variance sigma**2 (1 + alpha**2 +
    beta**2) for independent noise of variance sigma**2. The estimate is the mean
    of e**2 / (1 + alpha**2 + beta**2) (it includes quantisation). Triples never
    span a command change. Fewer than ``minimum`` triples give no estimate (NaN).
    """

    def __init__(self, minimum: int = 20):
        self.minimum = minimum
        self.count = 0
        self._sum = 0.0
        self._last: list[tuple[float, float]] = []

    def break_run(self) -> None:
        self._last = []

    def add(self, t: float, o: float) -> None:
        self._last.append((t, o))
        if len(self._last) > 3:
            self._last.pop(0)
        if len(self._last) == 3:
            (t0, o0), (t1, o1), (t2, o2) = self._last
            if t2 > t0:
                alpha, beta = (t2 - t1) / (t2 - t0), (t1 - t0) / (t2 - t0)
                e = o1 - (alpha * o0 + beta * o2)
                self._sum += e * e / (1.0 + alpha * alpha + beta * beta)
                self.count += 1

    def std(self) -> float:
        return math.sqrt(self._sum / self.count) if self.count >= self.minimum else math.nan


class KalmanHistory(History):
    """History with the filter's posterior state, its std, and the innovations."""

    def __init__(self):
        super().__init__()
        self._state, self._state_std, self._innovation, self._innovation_var = [], [], [], []
        self._reading = []

    def record_posterior(self, state, state_std, innovation, innovation_variance, reading_update=False):
        self._state.append(state)
        self._state_std.append(state_std)
        self._innovation.append(innovation)
        self._innovation_var.append(innovation_variance)
        self._reading.append(reading_update)

    @property
    def reading_update(self) -> np.ndarray:
        """Whether each observation used the reading measurement (else the pseudo-measurement)."""
        return np.array(self._reading, dtype=bool)

    @property
    def state(self) -> np.ndarray:
        return np.array(self._state)

    @property
    def state_std(self) -> np.ndarray:
        return np.array(self._state_std)

    @property
    def innovation(self) -> np.ndarray:
        return np.array(self._innovation)

    @property
    def innovation_variance(self) -> np.ndarray:
        return np.array(self._innovation_var)

    def normalised_innovation_squared(self) -> np.ndarray:
        """y_k**2 / S_k at each observation: chi-square with 1 degree of freedom if the filter is consistent."""
        return self.innovation**2 / self.innovation_variance
