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

import functools
import math
import warnings

import numpy as np

from ..models.bases import Basis
from ..models.constraints import LinearConstraints, ProjectionCache, as_constraints, linear_constraints, project_gaussian
from ..models.gaussian import GaussianLinearModel
from ..models.regressions import DirectRegression, IntegratedRegression, constant_and_features
from ..models.selection import SelectsDegree
from ..models.spec import as_basis
from .base import ExtendedHistory, Snapshot, StreamingEstimator, as_events, resolve_bases
from ..screening import FitWarning
from .discrepancy import NO_ESTIMATE, mean_models, resolve_bands
from .divergence import DivergenceWarning, InnovationWatch, check_divergence
from .gauge import default_references, pin_sensor, reference_readings, robust_reading_range, secant_slope
from .layout import StateLayout
from .kernels import choose_engine, steps_for
from .kernels import kalman as _steps
from .kernels.jit import plain, view
from ..log.runs import run_labels
from .kalman_extended import MAX_DRIFT_SUBSTEPS, KalmanObjectPath  # noqa: F401
from .kalman_views import FilterView, NoiseView
from .kernels.linear import pack_basis, supports_basis
from .checks import number
from .options import LEARN, Lag, Noise, action_prior
from .robust_timing import fit_on_commands_clock
from .units import check_units
from . import noise as _noise
from .noise import NoiseSettings

#: Forgetting factor of the side regressions that degree selection tests (as classic ASAMI's):
#: the filter's early state estimates, made before the models are known, fade from the test.
SIDE_GAMMA = 0.999

__all__ = ["KalmanASAMI", "GaussianLinearModel", "pin_sensor", "default_references", "action_prior"]


class KalmanASAMI(KalmanObjectPath, StreamingEstimator):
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
        Reference readings o_1, o_2 with S(o_1) = 0, S(o_2) = D. Default: under
        ``fit(log)``, the 25 % and 75 % points of the robust range of the log's
        readings (their 1 % and 99 % quantiles: a few stray readings do not move
        them); streaming, those of the sensor basis's domain.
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
    drift : Basis or None
        None: the rate depends on the command alone. A basis psi: the rate
        also depends on the state, dW/dt = A(c) + D(W), D(W) = psi(W) . d,
        with d appended to the filter's state and an extended prediction
        (exponential-Euler substeps, exact for a linear D; Jacobian dW'/dW =
        e^{h D'(W)} ~ 1 + h D'(W)). Without a domain the basis is given the states the pinned
        secant maps the observation domain to (in units of D). Not with
        degree selection. See :attr:`drift_model`. The prior of d keeps D at zero until the
        data say otherwise: d is held at 0 for the first ``DRIFT_PRIOR_AFTER`` readings, then
        given a zero-mean prior whose slope D' has standard deviation 1 / (``DRIFT_PRIOR_READINGS``
        mean reading intervals) (:func:`drift_prior_std`), not ``prior_std``; see
        ``docs/structure.md``, "Drift that converges".
    passes : int or None
        How many times ``fit`` replays the log; each pass after the first starts from the previous
        pass's coefficients (u, a, d) as the prior mean, with the prior's width unchanged (the data
        are counted once; only the point the extended filter linearises about moves). None
        (default): 2 with a ``drift`` basis (the drift's extended prediction, started far from its
        solution, can lock onto a wrong one in the first minutes), else 1. Streaming
        (``on_command`` / ``on_observation``) is always one pass, so with a drift basis ``fit``
        and a streamed run differ by design. The history, ``fit_report_`` and the warnings are
        the last pass's (docs/structure.md, "Drift that converges").
    units : ((float, float), (float, float)) or None
        Two readings at known states, ((o_a, w_a), (o_b, w_b)), measured once by
        hand: the models are then in those units (states, and states per second),
        bands included. Without it, units of D, the state difference between the
        references. The filter runs in its own units either way (the history, the
        noise settings); :meth:`to_units` maps states.
    robust : bool
        Outliers: a reading whose innovation exceeds ``gate`` standard deviations is
        not used at all (by default a reading the reading update gates falls back to
        the pseudo-measurement, which has no gate). ``history.rejected`` marks them.
    engine : {"auto", "compiled", "python"}
        ``"auto"``: the compiled kernel (:mod:`asami_prob.estimators.kernels.kalman`) where it
        covers the configuration (plain ``Polynomial`` / ``RBF`` bases, no ``drift``), else the
        readable filter on filterpy; ``"python"``: always the readable filter; ``"compiled"``: the
        kernel or an error. Both give the same models to rounding (tested). On the kernel,
        ``filter_.x`` and ``filter_.P`` are the kernel's own arrays (current after every event);
        of filterpy's per-step attributes only ``y`` and ``S`` are kept up to date.
    record_history : bool
        False: no history and no snapshots are kept (memory independent of the run's length).
    sensor_constraints, action_constraints : Constraint or sequence of them, optional
        Shape constraints on S and A (:mod:`asami_prob.models.constraints`), in the
        filter's units (D; D per second). The reported models (``sensor_model``,
        ``action_model``, ``drift_model``, the snapshots) then have as their mean
        the projection of the Gaussian posterior mean of x = [W, u, a (, d)] onto the
        constraint set in the posterior's metric, argmin (x - m)^T P^{-1} (x - m)
        (a QP, :func:`~asami_prob.models.constraints.project_gaussian`), solved only
        when m breaks a constraint; their covariance stays the posterior's. The
        projection is NOT fed back into the filter: the filter stays the exact
        recursive solution of its least-squares problem, its innovations and
        bands unbiased by a constraint it was never told about.
    divergence : {None, "detect", "restart"}
        None (default): nothing. ``"detect"``: a :class:`~asami_prob.estimators.divergence.DivergenceDetector`
        watches the normalised innovation squared y**2 / S (chi-square(1), mean 1, for a consistent
        filter; refused readings included): a divergence is its level (weight 1/200) above 3 for 200
        observations in a row, after 1000 (:data:`~asami_prob.estimators.divergence.KALMAN_SETTINGS`,
        set from the chi-square law, not tuned). The history gains ``divergence`` and ``diverged``, a
        :class:`~asami_prob.estimators.divergence.DivergenceWarning` is issued, ``restarts_`` lists the
        times. ``"restart"``: also restart the filter from its prior there (noise estimates
        included); the history, the clock and the held command go on. The readable code path.
    noise : Noise or None
        The noise levels as one object (:class:`~asami_prob.estimators.options.Noise`), instead of
        their shorthands.
    lag : Lag or None
        First-order lags of the plant as extra filter states
        (:class:`~asami_prob.estimators.options.Lag`; None, the default: none). Actuation lag: a
        rate r with dr/dt = (A(c) - r) / tau_a, dW/dt = r; sensing lag: the sensor reads L with
        dL/dt = (W - L) / tau_s (the pseudo-measurement is then 0 = S(obs) - L + e, the reading
        obs = S^{-1}(L) + n). Each tau known (fixed) or learned (log tau a filter state, its
        prior in :class:`~asami_prob.estimators.options.Lag`); the prediction is the exact
        transition over each interval (:func:`~asami_prob.estimators.kernels.lag._lag_coefficients`),
        extended in log tau. Priors: r(0) ~ N(0, prior_std**2), L(0) = W(0) + N(0, (prior_std / 10)**2).
        A learned tau is held, after each update, between 0.1 of the mean reading interval and 10 times
        the time elapsed (:func:`~asami_prob.estimators.kernels.kalman._bound_log_taus`).
        On the steps only: not with ``drift`` or degree selection (a ValueError). The learned
        time constants: :attr:`time_constants_`, :attr:`lag_`.

    bands : {"coefficients", "discrepancy"} or Discrepancy
        What ``std(x)`` of the models carries. ``"discrepancy"`` (default,
        ``Discrepancy()``): the coefficients' posterior and the bases' misfit, estimated from an embedded richer fit of the log ``fit`` replayed
        (:mod:`asami_prob.estimators.discrepancy`; a streaming run and the snapshots carry
        the coefficients' part only), run on the first band asked for (``std``, a model's
        ``discrepancy``, :attr:`bands_estimate_`), not by ``fit``: the means cost nothing extra.
        Its coverage: docs/uncertainty.md (``benchmarks/band_coverage.py``). ``"coefficients"``:
        the coefficients' posterior alone (far too narrow on every domain measured). The means
        are the same either way, bit for bit.

    Attributes
    ----------
    sensor_model, action_model : GaussianLinearModel
        Posterior means with ``std(x)`` (see ``bands``) and ``coefficient_std(x)``.
    history : History
        At each observation: the predicted W (``state_from_action``; with a sensing lag the
        predicted L, the state the sensor reads, so that it compares with the next column), the
        sensor model's reading of it before the update (``state_from_sensor``),
        the posterior W (``state``) and its standard deviation (``state_std``),
        the innovation and its variance (``innovation``, ``innovation_variance``),
        whether the reading was the measurement (``reading_update``) and whether
        the robust gate refused it (``rejected``).
    filter_ : filterpy.kalman.KalmanFilter
        The filter itself (also readable as ``filter``).
    references_ : (float, float)
        The reference readings in use.
    switch_time_ : float or None
        When the reading measurement started (seconds since the first event).
    time_constants_ : dict
        With ``lag``: ``{"actuation": (tau, std), "sensing": (tau, std)}`` in seconds, for the lags
        present (std 0 for a fixed tau); empty without. ``lag_``: the same as a fitted ``Lag``.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Aibo
    >>> log = Aibo().simulate(duration=30.0, seed=1)
    >>> kf = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    >>> kf.sensor_model.std(np.array([20.0, 50.0])).shape
    (2,)

    Several sensors of one state: ``KalmanASAMI(sensors={"camera": Polynomial(3), "ir":
    Polynomial(3)}, action=Polynomial(4))`` builds a
    :class:`~asami_prob.estimators.several.SeveralSensorKalman` (its models at
    ``sensor_models[name]``).
    """

    def __new__(cls, *args, **kwargs):
        """``KalmanASAMI(sensors={name: basis, ..}, action=...)``: the filter of several sensors of one state."""
        if cls is KalmanASAMI and "sensors" in kwargs:
            from .several import SeveralSensorKalman

            return SeveralSensorKalman(*args, **kwargs)  # not a KalmanASAMI: its own __init__, not this one's
        return super().__new__(cls)

    def __init__(
        self,
        sensor: Basis,
        action: Basis,
        measurement_noise: float | None = None,
        process_noise: float | None = None,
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
        drift: Basis | None = None,
        units=None,
        robust: bool = False,
        sensor_constraints=None,
        action_constraints=None,
        engine: str = "auto",
        record_history: bool = True,
        divergence=None,
        noise: Noise | None = None,
        bands="discrepancy",
        lag: Lag | None = None,
        passes: int | None = None,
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
        self.drift = drift
        self.units = units
        self.robust = robust
        self.sensor_constraints = sensor_constraints
        self.action_constraints = action_constraints
        self.engine = engine
        self.record_history = record_history
        self.divergence = divergence
        self.noise = noise
        self.bands = bands
        self.lag = lag
        self.passes = passes

    _STEP_MODULE = _steps

    history_columns = ("state_std", "innovation", "innovation_variance", "reading_update", "rejected")

    # ---- streaming -------------------------------------------------------
    def reset(self, observation_domain=None, command_domain=None) -> None:
        """Start a new run from the prior."""
        self._validate()
        sensor, action = resolve_bases(self.sensor, self.action, observation_domain, command_domain)
        self.references_ = reference_readings(self.references, self._fit_range, sensor.domain)
        # degree selection (a basis that SelectsDegree): side regressions of the filter's own
        # estimates, as in the classic estimator, hold the running sums the selectors test; the
        # filter's state grows or shrinks when a selected degree changes
        self._adaptive = isinstance(sensor, SelectsDegree) or isinstance(action, SelectsDegree)
        self._drift = self._resolve_drift(sensor)
        if self._adaptive and self._drift is not None:
            raise ValueError("a drift basis cannot be combined with degree selection: use fixed bases")
        if self._lag is not None and (self._adaptive or self._drift is not None):
            raise ValueError(f"lag={self.lag!r} cannot be combined with "
                             f"{'degree selection' if self._adaptive else 'a drift basis (drift=)'} yet: the lag "
                             f"states run on the filter's steps, which do not cover it")
        if self._adaptive:
            self._sensor_side = DirectRegression(sensor, SIDE_GAMMA)
            self._action_side = IntegratedRegression(action, SIDE_GAMMA)
            sensor, action = self._sensor_side.selection.model_basis, self._action_side.selection.model_basis
        self._layout = self._make_layout(sensor, action)
        layout = self._layout
        # the prior: W(0) ~ N(0, prior_std**2); u about the pinned model; a from A0 if given
        x = np.zeros(layout.dim)
        x[layout.iu] = self._u_prior_mean(layout)
        x[layout.ia], a_std = action_prior(self.a0, action, self.prior_std)
        variances = np.full(layout.dim, self.prior_std**2)  # W(0), u: prior_std
        variances[layout.ia] = a_std**2
        variances[layout.id] = 0.0  # d: held at 0 until the drift prior is given (drift_prior_std)
        prior = np.diag(variances)
        if self._lag is not None:
            prior = self._lag_prior(layout, x, prior)
        if self._pass_start is not None and self._pass_start.size == layout.dim:  # a later pass of fit
            x[1:] = self._pass_start[1:]  # the previous pass's u, a, d: the prior's mean, its width unchanged
        self._start_run()
        unsupported = self._steps_unsupported(sensor, action)
        if self._lag is not None and unsupported is not None:
            raise ValueError(f"lag={self.lag!r} runs on the filter's steps only, which do not cover {unsupported}")
        engine = choose_engine(self.engine, unsupported)
        self._kernel = engine == "compiled"
        if engine is None:
            self._start_objects(sensor, x, prior)
        else:
            self._start_steps(engine, x, prior)
        self._bind_events()

    def _lag_prior(self, layout: StateLayout, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The lag states' prior, in place in x and returned P: r(0) ~ N(0, prior_std^2) (its variance is
        already there), L(0) = W(0) + N(0, (prior_std / 10)^2), log tau ~ N(log prior_tau, prior_log_std^2)."""
        if layout.il is not None:
            p[layout.il, 0] = p[0, layout.il] = p[0, 0]
            p[layout.il, layout.il] = p[0, 0] + (0.1 * self.prior_std) ** 2
        for index in (layout.ita, layout.its):
            if index is not None:
                x[index] = math.log(self._prior_tau)
                p[index, index] = self._lag.prior_log_std**2
        return p

    _fit_range = None
    _fit_interval = None

    @property
    def _prior_tau(self) -> float:
        """The learned lags' prior median, seconds: ``lag.prior_tau``, else two reading intervals (1 s streaming)."""
        if self._lag.prior_tau is not None:
            return float(self._lag.prior_tau)
        return 2.0 * self._fit_interval if self._fit_interval is not None else 1.0

    _pass_start = None  # fit's later passes: the previous pass's mean x

    def _n_passes(self) -> int:
        """How many times ``fit`` replays the log (the ``passes`` option; a ValueError if it is not valid)."""
        if self.passes is None:
            return 2 if self.drift is not None else 1
        if not (isinstance(self.passes, int) and not isinstance(self.passes, bool) and self.passes >= 1):
            raise ValueError(f"passes must be None or an integer >= 1, got {self.passes!r}")
        return self.passes

    def fit(self, log, progress=None, screening=None, runs=None):
        """Consume a whole log (see :meth:`StreamingEstimator.fit`).

        Default references: the 25 % and 75 % points of the robust range of the
        log's readings (:func:`~asami_prob.estimators.gauge.robust_reading_range`,
        the 1 % and 99 % quantiles), so that a few stray readings do not move the gauge.
        A log of several runs: at each run's first event the state restarts (:meth:`_new_run`).
        With ``robust=True`` the readings' clock is checked and corrected
        (:mod:`~asami_prob.estimators.robust_timing`, ``clock_rate_``; not on a log of several runs).
        """
        return fit_on_commands_clock(self, self._fit_once, log, progress, screening, runs)

    def _fit_once(self, log, progress=None, screening=None, runs=None):
        runs = run_labels(log) if runs is None else runs
        events = as_events(log)
        self._fit_range = robust_reading_range(events.observation)
        times = np.asarray(events.t)[np.isfinite(np.asarray(events.observation, dtype=float))]
        gaps = np.diff(times)
        gaps = gaps[gaps > 0]
        self._fit_interval = float(np.median(gaps)) if gaps.size else None  # a learned lag's default prior
        n_passes = self._n_passes()
        try:
            for k in range(n_passes):
                inner = None if progress is None else (lambda f, k=k: progress((k + f) / n_passes))
                with warnings.catch_warnings():
                    if k + 1 < n_passes:  # the earlier passes' warnings: said again by the last pass
                        warnings.simplefilter("ignore", FitWarning)
                        warnings.simplefilter("ignore", DivergenceWarning)
                    super().fit(events, inner, screening, runs)
                if k + 1 < n_passes:
                    self._pass_start = np.array(self.filter_.x[:, 0], dtype=float)
        finally:
            self._fit_range = None
            self._fit_interval = None
            self._pass_start = None
        bands = resolve_bands(self.bands)
        if bands is not None:  # the bases' misfit, from an embedded richer fit of the same events, run when first asked for
            self._bands_estimate = bands.prepare(self, events)
        return self

    def _validate(self) -> None:
        resolve_bands(self.bands)
        self._bands_estimate = NO_ESTIMATE  # a PendingEstimate of (delta_S, delta_A, covariance scale, d_S, d_A): by fit
        check_units(self.units)
        as_constraints(getattr(self, "sensor_constraints", None))  # a TypeError for anything else
        as_constraints(getattr(self, "action_constraints", None))
        self._noise = Noise.resolve(self.noise, self.measurement_noise, self.process_noise, self.reading_noise)
        lag = getattr(self, "lag", None)
        if lag is not None and not isinstance(lag, Lag):
            raise TypeError(f"lag must be a Lag (e.g. Lag(actuation='learn')) or None, got {lag!r} "
                            f"({type(lag).__name__})")
        self._lag = lag if lag is not None and lag.active else None
        for name in ("prior_std", "snapshot_interval", "span"):
            number(name, getattr(self, name), "be positive and finite" if name != "span" else "be finite and nonzero",
                   (lambda v: math.isfinite(v) and v > 0) if name != "span" else (lambda v: math.isfinite(v) and v != 0))
        number("coefficient_noise", self.coefficient_noise, "be nonnegative and finite",
               lambda v: math.isfinite(v) and v >= 0)
        if self.measurement not in ("reading", "state"):
            raise ValueError(f"measurement must be 'reading' or 'state', got {self.measurement!r}")
        for name in ("switch_ratio", "gate"):
            number(name, getattr(self, name), "be positive", lambda v: v > 0)
        self._n_passes()  # a ValueError for anything but None or an integer >= 1
        if not isinstance(self.robust, bool):
            raise TypeError(f"robust must be True or False, got {self.robust!r} ({type(self.robust).__name__})")
        if self.gauge not in ("pinned", "prior"):
            raise ValueError(f"gauge must be 'pinned' or 'prior', got {self.gauge!r}")

    def _resolve_drift(self, sensor: Basis):
        drift = as_basis(self.drift, "drift", none=True)
        if drift is None or drift.domain is not None:
            return drift
        slope = secant_slope(self.references_, self.span)
        ends = sorted(slope * (o - self.references_[0]) for o in sensor.domain)  # W = D (o - o_1) / (o_2 - o_1)
        return drift.with_domain(tuple(ends))

    def _make_layout(self, sensor: Basis, action: Basis) -> StateLayout:
        lag = getattr(self, "_lag", None)
        if self.gauge == "pinned":
            return StateLayout.pinned(sensor, action, self.references_, self.span, self._drift, lag)  # s = s_p + N u
        pin_sensor(sensor, self.references_, self.span)  # the references must still be usable
        return StateLayout.free(sensor, action, self._drift, lag)  # the prior alone holds the gauge: s = u

    def _u_prior_mean(self, layout: StateLayout) -> np.ndarray:
        """The prior mean of u: the pinned minimum-norm model (0 when pinned, s_p when free)."""
        if self.gauge == "pinned":
            return np.zeros(layout.n_u)
        return pin_sensor(layout.sensor, self.references_, self.span)[0]

    # ---- the steps (both engines) ------------------------------------------
    def _steps_unsupported(self, sensor, action) -> str | None:
        """What of this configuration the steps do not cover, or None."""
        steps = ("on_command", "on_observation", "_predict", "_make_measurement", "_make_layout", "_command_objects",
                 "_observation_objects")
        overridden = [name for name in steps if getattr(type(self), name) is not getattr(KalmanASAMI, name)]
        if overridden:  # a subclass that changes a step of the filter
            return f"{type(self).__name__}'s own {', '.join(overridden)}"
        if self._adaptive:
            return "degree selection"
        if self._drift is not None:
            return "a drift basis"
        for basis in (sensor, action):
            if not supports_basis(basis):
                return f"the basis {type(basis).__name__}"
        return None

    def _start_steps(self, engine: str, x: np.ndarray, p: np.ndarray) -> None:
        """The state vector of the steps: the prior, the pinned sensor, the settings, the noise levels."""
        self._prior = (x, p)
        self._st = st = self._new_state(x, p)
        lag_free = st[_steps.LAG_R] < 0.0 and st[_steps.LAG_L] < 0.0  # then steps compiled without the lags
        self._steps = steps_for(_steps, engine, "lag-free" if lag_free else None)
        self.filter_ = FilterView(self._st)
        self.noise_ = NoiseView(self._st)
        if self.divergence is not None:  # the watch runs after each observation's step
            self._start_watch()

    def _new_state(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The steps' state vector of a run starting from the prior (x, P)."""
        layout = self._layout
        noise = self._noise
        fixed = NoiseSettings(noise.measurement, noise.process, noise.reading,
                              secant_slope(self.references_, self.span), robust=self.robust)
        low, high = layout.sensor.domain
        return _steps.new_state(
            x, p, pack_basis(layout.sensor), pack_basis(layout.action), plain(layout.offset), plain(layout.null),
            fixed.r, fixed.q, fixed.tuned, self.history_.keep,
            lag_slots=(layout.measured, layout.ir, layout.il, layout.ita, layout.its),
            taus=self._fixed_taus(), log_tau_noise=0.0 if self._lag is None else self._lag.log_tau_noise,
            READING_MODE=self.measurement == "reading", FIXED_R=noise.measurement,
            FIXED_Q=noise.process, READING_NOISE=noise.reading,
            SECANT=secant_slope(self.references_, self.span), SWITCH_RATIO=self.switch_ratio, GATE=self.gate,
            ROBUST=bool(self.robust), EPS=1e-6 * (high - low), LOW=low, HIGH=high,
            COEFFICIENT_NOISE=self.coefficient_noise, MINIMUM_TRIPLES=fixed.readings.minimum,
            CLIP=fixed.readings.clip, SNAPSHOT_INTERVAL=self.snapshot_interval,
            # read now, not frozen into the compiled code: a change of noise.py reaches the steps
            R_RATIO=_noise.R_RATIO, Q_RATIO=_noise.Q_RATIO, ADAPT_RATE=_noise.ADAPT_RATE,
            NIS_CLIP=_noise.NIS_CLIP, MAX_REJECTIONS=_noise.MAX_REJECTIONS,
        )

    def _fixed_taus(self):
        """(tau_a, tau_s) where fixed, None where learned or absent."""
        lag = self._lag
        if lag is None:
            return None, None
        return tuple(None if v is None or v == LEARN else float(v) for v in (lag.actuation, lag.sensing))

    def _watch_step(self, t: float) -> None:
        """After an observation's step, with ``divergence``: its normalised innovation squared to the watch."""
        st = self._st
        self._watch_divergence(t, float(st[_steps.INNOVATION] ** 2 / st[_steps.INNOVATION_VARIANCE]))

    def _replay(self, events, progress=None) -> None:
        """``fit``'s replay: the whole log through the steps' replay (or event by event on the object path)."""
        if self._steps is None or self.divergence is not None:  # event by event (the watch between events)
            return super()._replay(events, progress)
        t, commands, observations = plain(events.t), plain(events.command), plain(events.observation)
        st, replay_steps = self._st, self._steps.replay

        def chunk(part, rows, snapshots):
            return replay_steps(st, t[part], commands[part], observations[part], rows, snapshots)

        self._replay_steps(events, progress, chunk, self._snapshot_width())

    def _runs_unsupported(self) -> str | None:
        if self._steps is None:
            return ("this configuration runs on the readable filterpy path (a drift basis, degree selection or a "
                    "subclass's own step), which does not restart its state between runs")
        return None

    def _new_run(self, events) -> None:
        """A new run at ``events``' first event: the state restarts, the models and their covariance go on.

        The plant's states (W, and with lags the rate r and the sensed L) get the prior's variance
        again and no correlation with the coefficients (a new start owes nothing to the last run's
        end); W's mean is the current sensor model's reading of the run's first reading, so that
        the reading update linearises where the state is (the prior mean's pull, weight
        1/prior_std**2, is negligible). The gauge is the pinned sensor's, so this W is in the
        units the coefficients are in. The clock jumps to the run's start (no prediction over
        the gap); no reading triple of the noise estimate spans two runs.
        """
        st, layout = self._st, self._layout
        x, p = view(st, _steps.X), view(st, _steps.P)
        prior_x, prior_p = self._prior
        slots = [0] + [i for i in (layout.ir, layout.il) if i is not None]
        readings = events.observation[np.isfinite(events.observation)]
        w0 = float(prior_x[0])
        if readings.size:
            s = layout.sensor_coefficients(x[layout.iu])
            w0 = float(s[0] + layout.sensor.features(readings[:1])[0] @ s[1:])  # S(first reading)
        st[_steps.T] = max(float(st[_steps.T]), float(events.t[0]))
        st[_steps.TRIPLE_LENGTH] = 0.0
        st[_steps.REJECTION_RUN] = 0.0
        x[slots] = prior_x[slots]
        x[0] = w0
        if layout.il is not None:
            x[layout.il] = w0
        block = prior_p[np.ix_(slots, slots)]
        p[slots, :] = 0.0
        p[:, slots] = 0.0
        p[np.ix_(slots, slots)] = block

    def _undetermined(self, events) -> list[str]:
        """Coefficients the readings left where the prior put them: posterior std above 0.1 of the prior's.

        Measured on the simulated domains' trials: at most 0.021 (a 9-centre RBF sensor basis),
        0.0024 for the cubic sensor and quartic action; 0.57 for ``Polynomial(50)`` on the Aibo's
        45 distinct readings, and about 1 on a run of a few events.
        """
        messages = []
        layout, p = self._layout, self.filter_.P
        prior = np.full(layout.dim, self.prior_std)  # W(0), u (and d): prior_std; a: as the prior set it
        prior[layout.ia] = action_prior(self.a0, layout.action, self.prior_std)[1]
        for what, index in (("sensor", layout.iu), ("action", layout.ia)):
            ratio = np.sqrt(np.maximum(np.diag(p)[index], 0.0)) / prior[index]
            if ratio.size and not ratio.max() <= 0.1:
                messages.append(
                    f"the {what} model is not determined by the data: a coefficient's posterior standard "
                    f"deviation is {ratio.max():.2f} of its prior's; use a basis with fewer functions or a "
                    f"longer run"
                )
        return messages

    def _collect_snapshots(self, rows) -> None:
        self.history_.add_snapshot_rows(functools.partial(self._snapshot_from_row, self._layout), rows)
        if self._rows_on_x(self._layout) is not None:  # constrained: projected as they come (n_projections_ counts)
            self.history_.snapshots

    def _snapshot_from_row(self, layout, row) -> Snapshot:
        """A snapshot from a row of the steps, [rel, x, P] (:func:`~asami_prob.estimators.kernels.kalman.snapshot`)."""
        dim = layout.dim
        x, p = row[1 : 1 + dim], row[1 + dim :].reshape(dim, dim)
        x = self._reported_mean(x, p)  # projected where there are shape constraints
        return Snapshot(float(row[0]), *layout.models(x, p))

    # ---- divergence ------------------------------------------------------
    def _start_watch(self) -> None:
        check_divergence(self.divergence)
        self.history_ = ExtendedHistory(
            self.history_columns, keep=self.history_.keep, pending={"divergence": math.nan, "diverged": False}
        )
        self._watch = InnovationWatch()

    def _watch_divergence(self, t: float, nis: float) -> None:
        """Feed the detector; restart from the prior if it fires in ``"restart"`` mode."""
        watch = self._watch
        if watch.origin is None:
            watch.origin = self._t0 if self._steps is None else float(self._st[_steps.T0])
        diverged = watch.detector.update(nis)
        self.history_.pending.update(divergence=watch.detector.level, diverged=diverged)
        if not diverged:
            return
        watch.times.append(t - watch.origin)
        restart = self.divergence == "restart"
        warnings.warn(
            f"KalmanASAMI: divergence at t = {t - watch.origin:.6g} s (innovations persistently outside their band)"
            + ("; restarting from the prior" if restart else ""),
            DivergenceWarning, stacklevel=2,
        )
        if restart and self._steps is not None:
            _steps.restart(self._st, self._new_state(*self._prior))
            watch.detector.reset()
        elif restart:
            saved = self.history_, self._next_snapshot, self._t0, self._t, self._command
            self.reset(self._layout.sensor.domain, self._layout.action.domain)
            self.history_, self._next_snapshot, self._t0, self._t, command = saved
            watch.detector.reset()
            self._watch = watch
            if not math.isnan(command):
                self._command = command
                self._integrand = constant_and_features(self._layout.action, command)

    @property
    def restarts_(self) -> list[float]:
        """Times (since the first event) where a divergence was declared (and, with ``"restart"``, restarted)."""
        self._require_started()
        return list(self._watch.times) if self.divergence is not None else []

    @property
    def degree_changes(self) -> dict[str, list[tuple[float, int]]]:
        """(time, new degree) of each change, per model, for bases that select their degree."""
        self._require_started()
        if not self._adaptive:
            return {"sensor": [], "action": []}
        return {
            "sensor": list(self._sensor_side.selection.changes),
            "action": list(self._action_side.selection.changes),
        }

    # ---- models ----------------------------------------------------------
    @property
    def filter(self):
        """The filter (``filter_``)."""
        self._require_started()
        return self.filter_

    @property
    def switch_time_(self) -> float | None:
        """When the reading measurement started (seconds since the first event), or None."""
        self._require_started()
        if self._steps is not None:
            switch = self._st[_steps.SWITCH_TIME]
            return None if math.isnan(switch) else float(switch)
        return getattr(self._measurement, "switch_time", None)

    def _sensor_model_raw(self) -> GaussianLinearModel:
        """Posterior sensor model S(obs) = [1, psi(obs)] . (s_p + N u)."""
        self._require_started()
        kf, layout = self.filter_, self._layout
        s = layout.sensor_coefficients(self._reported_mean()[layout.iu])
        cov = layout.null @ kf.P[layout.iu, layout.iu] @ layout.null.T
        delta, local = self._bands_estimate.lazy("sensor")  # computed on the model's first band, not here
        scale = self._bands_estimate.scale
        if scale != 1.0:
            cov = scale * cov
        return GaussianLinearModel(layout.sensor, s[0], s[1:], covariance=cov, discrepancy=delta, local_discrepancy=local)

    def _action_model_raw(self) -> GaussianLinearModel:
        """Posterior action model A(c) = [1, phi(c)] . a, state units (of D) per second."""
        self._require_started()
        kf, layout = self.filter_, self._layout
        a = self._reported_mean()[layout.ia]
        delta, local = self._bands_estimate.lazy("action")  # computed on the model's first band, not here
        scale = self._bands_estimate.scale
        cov = kf.P[layout.ia, layout.ia]
        if scale != 1.0:
            cov = scale * cov
        return GaussianLinearModel(layout.action, a[0], a[1:], covariance=cov, discrepancy=delta, local_discrepancy=local)

    def _frozen_means(self):
        """A callable returning (S, A) as LinearModels of the posterior means of now (copied now, built when called):
        what a lazy discrepancy estimate compares its richer fit with."""
        self._require_started()
        return functools.partial(mean_models, self._layout, np.array(self._reported_mean(), dtype=float))

    @property
    def bands_estimate_(self) -> tuple:
        """The discrepancy estimate of the last ``fit``: (delta_S, delta_A, covariance scale, d_S, d_A).

        Computed on its first read (or the first ``std`` of either model), once: ``fit`` only stores
        what it needs (:class:`~asami_prob.estimators.discrepancy.PendingEstimate`). (0, 0, 1, None,
        None) with ``bands="coefficients"`` and for a streaming run.
        """
        self._require_started()
        return self._bands_estimate.value

    def _drift_model_raw(self):
        """Posterior drift model D(W) = psi(W) . d, with ``std(W)``; the ``drift`` option.

        What is identifiable: only A + D is observed, so D's level is not (the
        reported D has intercept 0 on its basis: its constant is in A's a_0).
        W is in units of the span D between the references, so D is in those
        units per second. Its slope D'(W) (1/s) is invariant under the affine
        gauge: a linear D gives the plant's time constant, -1 / D'.
        """
        self._require_started()
        if self._drift is None:
            raise ValueError("no drift model: construct the estimator with drift=a basis")
        kf, layout = self.filter_, self._layout
        d = self._reported_mean()[layout.id]
        cov = np.zeros((layout.n_d + 1, layout.n_d + 1))
        cov[1:, 1:] = kf.P[layout.id, layout.id]
        return GaussianLinearModel(layout.drift, 0.0, d, covariance=cov)

    @property
    def time_constants_(self) -> dict:
        """The lags' time constants, seconds: ``{"actuation": (tau, std), "sensing": (tau, std)}`` for each lag.

        A learned tau is exp of the posterior mean of log tau (the posterior median), its std by the
        delta method, tau sqrt(Var log tau); a fixed tau has std 0. Empty without lags.
        """
        self._require_started()
        layout, out = self._layout, {}
        if self._lag is None:
            return out
        x, p = self.filter_.x[:, 0], self.filter_.P
        for name, index, fixed in (("actuation", layout.ita, self._lag.actuation),
                                   ("sensing", layout.its, self._lag.sensing)):
            if fixed is None:
                continue
            if index is None:
                out[name] = (float(fixed), 0.0)
            else:
                tau = math.exp(float(x[index]))
                out[name] = (tau, tau * math.sqrt(max(float(p[index, index]), 0.0)))
        return out

    @property
    def lag_(self):
        """The lags as fitted: a :class:`~asami_prob.estimators.options.Lag` with the learned taus in seconds
        (None without lags); their standard deviations are in :attr:`time_constants_`."""
        self._require_started()
        if self._lag is None:
            return None
        taus = self.time_constants_
        return Lag(actuation=taus["actuation"][0] if "actuation" in taus else None,
                   sensing=taus["sensing"][0] if "sensing" in taus else None,
                   prior_log_std=self._lag.prior_log_std, log_tau_noise=self._lag.log_tau_noise)

    def _snapshot_models(self):
        return self._sensor_model_raw(), self._action_model_raw()

    def joint_posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """The filter's posterior over [W, s, a (, d)], the state and all model coefficients, in its own units.

        s = s_p + N u are the sensor's coefficients ([intercept, coefficients] of ``sensor_model``),
        whatever the filter's internal parametrisation u of the gauge; the covariance is singular
        along the two directions the references pin. Shapes (1 + n_s + n_a (+ n_d),) and its square.
        """
        self._require_started()
        return self._layout.explicit(self.filter_.x[:, 0], self.filter_.P)

    # ---- shape constraints on the reported models -------------------------
    _projection = None  # (key of the posterior, its constrained mean)
    _constraint_rows = None  # (layout, LinearConstraints on x or None)
    #: How many times the posterior mean was projected (it broke a constraint).
    n_projections_ = 0

    def _reported_mean(self, x=None, p=None) -> np.ndarray:
        """The mean x (default: the filter's), or its projection onto the constraint set in the metric P^{-1}."""
        kf, layout = self.filter_, self._layout
        if x is None:
            x, p = kf.x[:, 0], kf.P
        rows = self._rows_on_x(layout)
        if rows is None:
            return x
        key = (x.tobytes(), p.tobytes())
        if self._projection is not None and self._projection[0] == key:
            return self._projection[1]
        if rows.satisfied_by(x):
            mean = x
        else:
            if getattr(self, "_projection_cache", None) is None:
                self._projection_cache = ProjectionCache()
            mean = project_gaussian(x, p, rows, self._projection_cache)
            self.n_projections_ += 1
        self._projection = (key, mean)
        return mean

    def _rows_on_x(self, layout: StateLayout):
        """The constraints on the reported models as linear constraints on x = [W, u, a (, d)]."""
        if self._constraint_rows is not None and self._constraint_rows[0] is layout:
            return self._constraint_rows[1]
        sensor_c = as_constraints(getattr(self, "sensor_constraints", None))
        action_c = as_constraints(getattr(self, "action_constraints", None))
        rows = None
        if sensor_c or action_c:
            rows = LinearConstraints.empty(layout.dim)
            if sensor_c:  # on s = s_p + N u, so on u, then placed at u's slots
                on_u = linear_constraints(sensor_c, layout.sensor).substitute(layout.null, layout.offset)
                rows = rows.stack(on_u.embed(layout.dim, layout.iu.start))
            if action_c:
                rows = rows.stack(linear_constraints(action_c, layout.action).embed(layout.dim, layout.ia.start))
        self._constraint_rows = (layout, rows)
        return rows

