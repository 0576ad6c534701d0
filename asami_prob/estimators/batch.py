"""The offline optimum: the whole trajectory and both models as one convex problem (cvxpy).

Given a whole log, :class:`BatchASAMI` solves for the states W_1..W_K at the
observation times and the models at once: the maximum a posteriori estimate
of the Kalman estimator's linear state-space model
(:mod:`asami_prob.estimators.kalman`, ``measurement="state"``, static
coefficients), with the gauge fixed the same way (s = s_p + N u, S(o_1) = 0,
S(o_2) = D). With x = [W_0, u, a] and W_k the state at the k-th distinct
observation time,

    minimise   W_0**2 / p**2 + |u|**2 / p**2 + |a - a_p|**2 / p_a**2                     (prior)
             + sum_k rho((S(obs_k) - W_{n(k)}) / r)                                      (measurement)
             + sum_k (W_k - W_{k-1} - G_k . a)**2 / (q**2 dt_k)                          (process)

with S(obs) = [1, psi(obs)] . (s_p + N u), G_k = int [1, phi(C(s))] ds over
(t_{k-1}, t_k] (exact: the command is held between events; zero before the
first command) and dt_k = t_k - t_{k-1}; rho(e) = e**2 (``loss="squared"``)
or Huber's function (``loss="huber"``). Readings at one time share one state;
with q = 0 the process rows are equalities. Under the squared loss and no
constraints this is the negative log posterior of the Kalman estimator's model
(up to a factor 2 and a constant), so the filter's final mean of [W, u, a] is
this problem's solution at the last time (both are the exact solution of one
least-squares problem; ``tests/test_batch.py``).

Noise settings
--------------
``measurement_noise`` r and ``process_noise`` q as given, or derived the way the
Kalman estimator's self-tuned ones start (:mod:`asami_prob.estimators.noise`):
sigma_o from triples of consecutive readings under one command over the whole
log (:class:`~asami_prob.estimators.measurements.ReadingNoise`), r = R_RATIO
sigma_o |D / (o_2 - o_1)| and q = Q_RATIO sigma_o |D / (o_2 - o_1)| /
sqrt(mean reading interval); the fallbacks when too few triples exist. The
filter then adapts q to its innovations; the batch has no innovations and keeps
the starting value. The estimate over the whole log is used (the filter's is
over its first readings).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..models.bases import Basis
from ..models.constraints import as_constraints, linear_constraints
from ..models.gaussian import GaussianLinearModel
from ..log.runs import run_starts_of
from .base import StreamingEstimator, as_events, data_domains, resolve_bases
from .gauge import reference_readings, robust_reading_range, secant_slope
from .kalman import action_prior
from .layout import StateLayout
from .measurements import ReadingNoise
from .noise import FALLBACK_Q, FALLBACK_R, tuned_levels
from .units import check_units

__all__ = ["BatchASAMI", "ObservationGraph", "observation_graph", "batch_noise"]


class ObservationGraph:
    """The log reduced to what the batch problem needs: states at distinct times, and what links them.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Node times: the first event, then each distinct time of a used reading, then
        the last event if it is later (seconds since the first event).
    node : ndarray of int, shape (n,)
        The node of each used reading.
    observation : ndarray, shape (n,)
        The used readings.
    integrals : ndarray, shape (K - 1, 1 + p)
        G_k = int [1, phi(C(s))] ds between consecutive nodes.
    dt : ndarray, shape (K - 1,)
    """

    def __init__(self, t, node, observation, integrals, dt):
        self.t, self.node, self.observation, self.integrals, self.dt = t, node, observation, integrals, dt


def observation_graph(events, action: Basis, decimate: int = 1) -> ObservationGraph:
    """Nodes at the readings' times, with the exact integrals of [1, phi(C)] between them.

    Parameters
    ----------
    events : Events
    action : Basis
        The resolved action basis.
    decimate : int
        Keep every ``decimate``-th reading (the first included); the integrals
        still cover every command, so the process between kept readings is exact.

    Returns
    -------
    ObservationGraph
    """
    t = np.asarray(events.t, dtype=float)
    t = t - t[0]
    command = np.asarray(events.command, dtype=float)
    observation = np.asarray(events.observation, dtype=float)
    held = command.copy()  # the command in force after each event (NaN before the first)
    for i in range(1, held.size):
        if math.isnan(held[i]):
            held[i] = held[i - 1]
    integrand = np.zeros((t.size, action.n_features + 1))
    given = ~np.isnan(held)
    if given.any():
        integrand[given] = np.column_stack([np.ones(int(given.sum())), action.features(held[given])])
    # cumulative int [1, phi(C)] ds at each event (the segment after event i runs at integrand[i])
    cumulative = np.zeros_like(integrand)
    cumulative[1:] = np.cumsum(np.diff(t)[:, None] * integrand[:-1], axis=0)
    reading = np.flatnonzero(~np.isnan(observation))[::decimate]
    times = t[reading]
    node_times, first = np.unique(np.r_[0.0, times, t[-1]], return_index=True)
    node = np.searchsorted(node_times, times)
    event_of_node = np.searchsorted(t, node_times, side="right") - 1  # the last event at that time
    at_node = cumulative[event_of_node]
    return ObservationGraph(node_times, node, observation[reading], np.diff(at_node, axis=0), np.diff(node_times))


def batch_noise(events, secant: float, reading_noise: float | None = None) -> tuple[float, float, float]:
    """(sigma_o, r, q) as the Kalman estimator's tuned settings start, over the whole log (module docstring)."""
    noise = ReadingNoise()
    t = np.asarray(events.t, dtype=float)
    obs_times = []
    for ti, c, o in zip(t.tolist(), np.asarray(events.command).tolist(), np.asarray(events.observation).tolist()):
        if not math.isnan(c):
            noise.break_run()  # a new command may change the velocity: no triple across it
        if not math.isnan(o):
            noise.add(ti, o)
            obs_times.append(ti)
    sigma = reading_noise if reading_noise is not None else noise.std()
    if not sigma > 0 or len(obs_times) < 2 or obs_times[-1] <= obs_times[0]:
        return sigma, FALLBACK_R, FALLBACK_Q
    interval = (obs_times[-1] - obs_times[0]) / (len(obs_times) - 1)
    return (sigma, *tuned_levels(sigma, secant, interval))


class BatchASAMI(StreamingEstimator):
    """The MAP estimate of the whole trajectory and both models from a whole log, as one convex problem.

    The reference the online estimators are measured against: it sees every
    reading before it commits to any state. See the module docstring for the
    problem. It does not stream (``on_command``/``on_observation`` raise):
    ``fit(log)`` solves.

    Parameters
    ----------
    sensor, action : Basis
        Bases of S and A (domains from the log where they have none).
    measurement_noise, process_noise : float or None
        r (units of D) and q (D per sqrt(second)); None: derived from the log
        (module docstring). q = 0 makes the process exact (equalities).
    references : (float, float) or None
        o_1, o_2 with S(o_1) = 0, S(o_2) = D; default the 25 % and 75 % points
        of the robust range of the log's readings, as the Kalman fit.
    span : float
        D.
    prior_std : float
        As the Kalman estimator's: prior standard deviation of W_0, u and a.
    a0 : None, {"identity", "sign", "constant"} or callable
        Seeds the action prior's mean, as in the Kalman estimator.
    loss : {"squared", "huber"}
        On the measurement residuals (S(obs) - W) / r; Huber's is quadratic up
        to ``huber_threshold`` and linear beyond (robust to outlying readings).
    huber_threshold : float
        In standard deviations r.
    sensor_constraints, action_constraints : Constraint or sequence of them, optional
        Shape constraints (:mod:`asami_prob.models.constraints`) on S and A,
        in units of D, imposed inside the problem.
    decimate : int
        Use every ``decimate``-th reading only (long logs: the problem's size
        falls by that factor; the process between kept readings stays exact).
    reading_noise : float or None
        sigma_o for the derived noise settings (default: estimated from the log).
    units : ((float, float), (float, float)) or None
        As the other estimators.
    snapshot_interval : float
        Accepted for the protocols' common settings; a batch fit has no
        learning curve (no snapshots).
    solver : str
        The cvxpy solver (default Clarabel, an interior-point method).

    Attributes
    ----------
    sensor_model, action_model : GaussianLinearModel
        The MAP models (``std`` is that of the Gaussian posterior at the MAP
        for the squared loss without constraints: the inverse Hessian's blocks;
        zero otherwise, not computed).
    states_ : ndarray, shape (n,)
        The MAP state at each used reading (units of D).
    final_state_ : float
        The MAP state at the log's last event.
    references_, measurement_noise_, process_noise_ : as used
    solve_seconds_ : float
        Time in cvxpy (building and solving).
    history : History
        At each used reading: ``state`` the MAP W, ``state_from_sensor`` the
        fitted S(obs), ``state_from_action`` NaN.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Aibo
    >>> batch = BatchASAMI(Polynomial(3), Polynomial(4)).fit(Aibo().simulate(20.0, seed=1))
    >>> batch.sensor_model(np.array([20.0, 50.0])).shape, batch.states_.shape
    ((2,), (398,))
    """

    def __init__(
        self,
        sensor: Basis,
        action: Basis,
        measurement_noise: float | None = None,
        process_noise: float | None = None,
        references=None,
        span: float = 1.0,
        prior_std: float = 10.0,
        a0=None,
        loss: str = "squared",
        huber_threshold: float = 1.345,
        sensor_constraints=None,
        action_constraints=None,
        decimate: int = 1,
        reading_noise: float | None = None,
        units=None,
        snapshot_interval: float = 10.0,
        solver: str = "CLARABEL",
    ):
        self.sensor = sensor
        self.action = action
        self.measurement_noise = measurement_noise
        self.process_noise = process_noise
        self.references = references
        self.span = span
        self.prior_std = prior_std
        self.a0 = a0
        self.loss = loss
        self.huber_threshold = huber_threshold
        self.sensor_constraints = sensor_constraints
        self.action_constraints = action_constraints
        self.decimate = decimate
        self.reading_noise = reading_noise
        self.units = units
        self.snapshot_interval = snapshot_interval
        self.solver = solver

    # ---- not a streaming estimator ------------------------------------------------
    def reset(self, observation_domain=None, command_domain=None) -> None:
        """Not offered: a batch fit needs the whole log (``fit(log)``)."""
        raise NotImplementedError("BatchASAMI solves a whole log at once: call fit(log)")

    def on_command(self, t: float, command: float) -> None:
        raise NotImplementedError("BatchASAMI solves a whole log at once: call fit(log)")

    def on_observation(self, t: float, observation: float) -> None:
        raise NotImplementedError("BatchASAMI solves a whole log at once: call fit(log)")

    def _validate(self) -> None:
        check_units(self.units)
        for name in ("measurement_noise", "process_noise", "reading_noise"):
            value = getattr(self, name)
            if value is None:
                continue
            low_ok = value >= 0 if name == "process_noise" else value > 0
            if not (math.isfinite(value) and low_ok):
                raise ValueError(f"{name} must be {'nonnegative' if name == 'process_noise' else 'positive'} "
                                 f"and finite, got {value!r}")
        for name in ("prior_std", "huber_threshold", "snapshot_interval"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        if self.loss not in ("squared", "huber"):
            raise ValueError(f"loss must be 'squared' or 'huber', got {self.loss!r}")
        if isinstance(self.decimate, bool) or not isinstance(self.decimate, (int, np.integer)) or self.decimate < 1:
            raise ValueError(f"decimate must be a positive integer, got {self.decimate!r}")
        as_constraints(self.sensor_constraints)
        as_constraints(self.action_constraints)

    # ---- the fit -----------------------------------------------------------------
    def fit(self, log, progress=None, runs=None):
        """Solve the MAP problem for a whole log (a :class:`~asami_prob.Log` or its Events); returns self.

        ``progress`` (if given) is called with 1.0 when done.
        """
        import cvxpy as cp

        self._validate()
        events = as_events(log)
        if run_starts_of(log, runs, len(events.t)).size > 1:
            raise ValueError("the log has several runs (its segment column): BatchASAMI solves one run, with one "
                             "initial state; fit one run, or use KalmanASAMI or ClassicASAMI")
        observation_domain, command_domain = data_domains(events)
        sensor, action = resolve_bases(self.sensor, self.action, observation_domain, command_domain)
        robust = None if self.references is not None else robust_reading_range(events.observation)
        self.references_ = reference_readings(self.references, robust, sensor.domain)
        layout = StateLayout.pinned(sensor, action, self.references_, self.span)  # s = s_p + N u
        graph = observation_graph(events, action, self.decimate)
        secant = secant_slope(self.references_, self.span)
        sigma_o, r, q = batch_noise(events, secant, self.reading_noise)
        r = self.measurement_noise if self.measurement_noise is not None else r
        q = self.process_noise if self.process_noise is not None else q
        self.reading_noise_, self.measurement_noise_, self.process_noise_ = sigma_o, float(r), float(q)
        a_mean, a_std = action_prior(self.a0, action, self.prior_std)

        start = time.perf_counter()
        n_nodes = graph.t.size
        w = cp.Variable(n_nodes)
        u = cp.Variable(layout.n_u)
        a = cp.Variable(layout.n_a)
        rows = np.column_stack([np.ones(graph.observation.size), sensor.features(graph.observation)])  # [1, psi(obs_k)]
        pick = _selection(graph.node, n_nodes)  # W_{n(k)} = pick @ W
        # measurement: (S(obs_k) - W_{n(k)}) / r, S(obs) = rows (s_p + N u)
        residual = ((rows @ layout.null) @ u + rows @ layout.offset - pick @ w) / r
        if self.loss == "squared":
            objective = cp.sum_squares(residual)
        else:  # huber(e, M) = e**2 inside M, 2 M |e| - M**2 beyond: the same scale as the squared loss
            objective = cp.sum(cp.huber(residual, self.huber_threshold))
        # prior
        objective += cp.square(w[0] / self.prior_std) + cp.sum_squares(u / self.prior_std)
        objective += cp.sum_squares((a - a_mean) / a_std)
        constraints = []
        drift = cp.diff(w) - graph.integrals @ a  # W_k - W_{k-1} - G_k . a
        if graph.dt.size:
            if q > 0:
                objective += cp.sum_squares(cp.multiply(1.0 / (q * np.sqrt(graph.dt)), drift))  # process
            else:
                constraints.append(drift == 0)
        constraints += self._shape_constraints(layout, u, a)
        problem = cp.Problem(cp.Minimize(objective), constraints)
        try:
            problem.solve(solver=self.solver)
        except cp.SolverError as exc:
            raise ValueError(f"the batch problem could not be solved: {exc}") from exc
        if problem.status not in ("optimal", "optimal_inaccurate") or w.value is None:
            raise ValueError(f"the batch problem has no solution (solver status {problem.status!r})")
        self.solve_seconds_ = time.perf_counter() - start
        self.status_ = problem.status

        self._layout = layout
        self._u, self._a = np.asarray(u.value, dtype=float), np.asarray(a.value, dtype=float)
        node_states = np.asarray(w.value, dtype=float)
        self.states_ = node_states[graph.node]
        self.final_state_ = float(node_states[-1])
        self.node_times_ = graph.t
        self._covariance = self._posterior_covariance(graph, rows, layout, r, q, a_std)
        self._start_run()
        s = layout.sensor_coefficients(self._u)
        fitted = rows @ s
        for t, s_obs, w_k in zip((graph.t[graph.node]).tolist(), fitted.tolist(), self.states_.tolist()):
            self.history_.record(t=t, state_from_action=math.nan, state_from_sensor=s_obs, state=w_k)
        if progress is not None:
            progress(1.0)
        return self

    def _shape_constraints(self, layout: StateLayout, u, a) -> list:
        out = []
        sensor_c, action_c = as_constraints(self.sensor_constraints), as_constraints(self.action_constraints)
        if sensor_c:
            on_u = linear_constraints(sensor_c, layout.sensor).substitute(layout.null, layout.offset)
            out += _cvxpy_rows(on_u, u)
        if action_c:
            out += _cvxpy_rows(linear_constraints(action_c, layout.action), a)
        return out

    def _posterior_covariance(self, graph, rows, layout, r, q, a_std):
        """Covariance of (u, a) under the Gaussian posterior (squared loss, no constraints, q > 0), else None.

        The Hessian of the objective over [W, u, a] is sparse; the (u, a) block of its inverse
        is the Schur complement of the W block, solved with a sparse factorisation.
        """
        if self.loss != "squared" or self.sensor_constraints or self.action_constraints or not q > 0:
            return None
        from scipy.sparse import csc_matrix, diags, hstack, vstack
        from scipy.sparse.linalg import splu

        n_nodes, n_u, n_a = graph.t.size, layout.n_u, layout.n_a
        pick = _selection(graph.node, n_nodes)
        # whitened residuals J [W, u, a]: the measurement rows, then the process rows
        jac_meas = hstack([-pick, csc_matrix(rows @ layout.null), csc_matrix((rows.shape[0], n_a))]) / r
        step = diags([-np.ones(n_nodes - 1), np.ones(n_nodes - 1)], [0, 1], shape=(n_nodes - 1, n_nodes))
        jac_proc = diags(1.0 / (q * np.sqrt(graph.dt))) @ hstack(
            [step, csc_matrix((n_nodes - 1, n_u)), csc_matrix(-graph.integrals)])
        precision = np.zeros(n_nodes + n_u + n_a)  # the prior's, on W_0, u and a
        precision[0] = precision[n_nodes : n_nodes + n_u] = self.prior_std**-2
        precision[n_nodes + n_u :] = a_std**-2
        jac = vstack([jac_meas, jac_proc]).tocsc()
        hessian = (jac.T @ jac + diags(precision)).tocsc()  # of the negative log posterior
        ww = hessian[:n_nodes, :n_nodes].tocsc()
        cross = hessian[:n_nodes, n_nodes:].toarray()
        schur = hessian[n_nodes:, n_nodes:].toarray() - cross.T @ splu(ww).solve(cross)  # W marginalised
        return np.linalg.inv(0.5 * (schur + schur.T))  # covariance of (u, a)

    # ---- models ------------------------------------------------------------------
    def _sensor_model_raw(self) -> GaussianLinearModel:
        self._require_started()
        layout = self._layout
        s = layout.sensor_coefficients(self._u)
        cov = np.zeros((layout.n_s, layout.n_s))
        if self._covariance is not None:
            cov = layout.null @ self._covariance[: layout.n_u, : layout.n_u] @ layout.null.T
        return GaussianLinearModel(layout.sensor, s[0], s[1:], covariance=cov)

    def _action_model_raw(self) -> GaussianLinearModel:
        self._require_started()
        layout = self._layout
        a = self._a
        cov = np.zeros((layout.n_a, layout.n_a))
        if self._covariance is not None:
            cov = self._covariance[layout.n_u :, layout.n_u :]
        return GaussianLinearModel(layout.action, a[0], a[1:], covariance=cov)

    def _snapshot_models(self):
        return None, None


def _selection(node: np.ndarray, n_nodes: int):
    """The sparse matrix with pick @ W = W[node]."""
    from scipy.sparse import csr_matrix

    return csr_matrix((np.ones(node.size), (np.arange(node.size), node)), shape=(node.size, n_nodes))


def _cvxpy_rows(rows, variable) -> list:
    out = []
    if rows.upper.size:
        out.append(rows.inequality @ variable <= rows.upper)
    if rows.value.size:
        out.append(rows.equality @ variable == rows.value)
    return out
