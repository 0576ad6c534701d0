"""Classic ASAMI: the paper's Algorithm 1, two state estimates that train each other.

Algorithm 1 of the paper, as implemented here (``rel`` is the time since the
run's first event)::

    W_a <- 0
    for each event (time passes from the previous event to this one):
        if rel < 2 t_start:  W_a <- W_a + A_0(C) dt        # ramp-up: the preset model
        else:                W_a <- W_a + A_t(C) dt        # the learned one
        if an observation obs is made:
            if rel > t_start:
                W_s <- S_t(obs)
                UPDATE A_t with (t, W_s)                   # integrated regression, Eq. 3
                W_a <- (1 - lambda) W_a + lambda W_s       # the pull
            UPDATE S_t with (obs, W_a)                     # direct regression, Eqs. 1-2

Both UPDATEs are the weighted incremental regression of Eqs. 4-5 with the
forgetting factor gamma. The command is piecewise constant, so the
integration of W_a and of the action features is exact between events (the
switch from A_0 to A_t at 2 t_start falls exactly where it is due, even
mid-interval), and A_t is held fixed between two observations, as it is in
the algorithm.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np

from ..models.bases import Basis
from ..models.spec import as_basis
from ..models.gaussian import GaussianLinearModel
from ..models.regressions import DirectRegression, IntegratedRegression, LinearModel, integrated_features
from ..models.sandwich import Sandwich, sandwich_covariance
from ..screening import screen_for_fit
from .base import ExtendedHistory, Snapshot, StreamingEstimator, as_events, finite, resolve_bases
from . import divergence
from .divergence import DisagreementGate, DisagreementWatch, DivergenceWarning, ReadingGate, check_divergence
from .kernels import choose_engine, raise_status, steps_for
from .kernels import classic as _steps
from .kernels.jit import plain, view
from .kernels.linear import pack_basis, supports_basis
from .kernels.linear import RCOND as _RCOND
from .checks import number
from .options import PAPER_GAMMA, Forgetting, starting_action_model
from .robust_timing import fit_on_commands_clock
from .units import check_units

__all__ = ["ClassicASAMI", "starting_action_model", "PAPER_GAMMA", "PAPER_LAM"]

#: The paper's per-observation settings (Table 1): the defaults of gamma and lam.
PAPER_LAM = 1.0 / 30.0


#: The ramp-up stated in readings (``t_start=None``): t_start is the time of this reading.
START_READINGS = _steps.START_READINGS

#: The time that scales a drift basis's default domain when ``t_start`` is stated in readings
#: (the paper's t_start; for a polynomial basis it sets only the conditioning).
DRIFT_SCALE_TIME = 20.0

#: Robust classic ASAMI's model-free reading gate (:class:`~asami_prob.estimators.divergence.ReadingGate`).
_READING_GATE = True

#: The object path's steps: a subclass that overrides one runs on the object path.
_OBJECT_STEPS = ("on_command", "on_observation", "_observation_objects", "_command_objects", "_combine", "_pull",
                 "_discount", "_grow", "_velocity", "_advance")


def _classic_snapshot(bases, row) -> Snapshot:
    """A snapshot from a row of the steps (:func:`~asami_prob.estimators.kernels.classic.snapshot`)."""
    sensor_basis, action_basis = bases
    n_s1 = sensor_basis.n_features + 1
    sensor = None if math.isnan(row[1]) else LinearModel(sensor_basis, row[1], row[2 : 1 + n_s1])
    a = row[1 + n_s1 + 1 :]  # the action regression's first coefficient is W at the start
    action = None if math.isnan(row[1 + n_s1]) else LinearModel(action_basis, a[0], a[1:])
    return Snapshot(float(row[0]), sensor, action)


class ClassicASAMI(StreamingEstimator):
    """The paper's ASAMI (Algorithm 1).

    Parameters
    ----------
    sensor : Basis
        Basis of the sensor model S (observation -> state), e.g. ``Polynomial(3)``.
    action : Basis
        Basis of the action model A (command -> state velocity), e.g. ``Polynomial(4)``.
    a0 : {"identity", "sign", "constant"} or callable
        The preset action model used until 2 t_start.
    gamma : float or None
        Forgetting factor of both regressions *per observation* (the paper's
        form; None: its value, 0.999). A shorthand for ``forgetting=Forgetting(gamma)``.
    lam : float
        Strength of the pull of W_a towards W_s *per observation* (the
        paper's, 1/30). Not used when ``pull_rate`` is given.
    t_start : float or None
        Length of each ramp-up phase, in the log's time unit (paper: 20 s). None (the default):
        stated in readings instead, t_start = the time (since the run's start) of its
        ``START_READINGS``-th reading (400: the paper's 20 s at 20 Hz), the same in any time
        unit; under ``fit(log)``, of its ``min(400, n // 4)``-th reading, n the log's readings,
        so that a log of fewer than 1600 readings still learns from its last three quarters
        (``benchmarks/tune_on_random_machines.py --grid classic-start``, tuning machines). After
        a divergence restart the ramp-up is counted again, 400 readings. A number is read in the log's unit, so the paper's 20 on a log in minutes is 20
        minutes. The default was 20 until issue 23, and a log in minutes shorter than 20 minutes
        then had no action model (issue 23: 16 of 500 random machines crashed).
    half_life : float or None
        Forgetting stated in time instead: a point's weight halves every
        ``half_life`` seconds, whatever the frame rate (each update discounts
        by 2**(-dt / half_life), dt the time since that regression's previous
        update). The paper's gamma = 0.999 at 20 Hz is half_life = 34.6 s.
        A shorthand for ``forgetting=Forgetting(half_life=...)``; ``gamma`` must then
        not be given (an error otherwise). Degree selection's noise estimate then
        discounts by 0.999 per observation.
    pull_rate : float or None
        The pull stated in time: per second, lambda = 1 - exp(-pull_rate dt)
        at an observation dt seconds after the previous one. The paper's
        lambda = 1/30 at 20 Hz is pull_rate = 0.678 per second. ``lam`` must
        then be left at its default.
    units : ((float, float), (float, float)) or None
        Two readings at known states, ((o_a, w_a), (o_b, w_b)), measured once by
        hand: the models are then in those units (states, and states per second).
        Without it, the estimator's own units (set by A_0). The history stays in
        the own units; :meth:`to_units` maps it.

    Every time setting is in the log's time unit (seconds in the log
    format): with ``half_life`` and ``pull_rate`` a fit is the same at any
    frame rate, and times, ``t_start`` and ``half_life`` multiplied by 60 with
    ``pull_rate`` divided by 60 give the same sensor model and an action model
    divided by 60 (tested). With ``gamma`` and ``lam`` (kept so that the
    paper's Table 1 stays bit-identical) the fit depends on the frame rate.
    snapshot_interval : float
        Seconds between model snapshots in the history.
    drift : Basis or None
        None (the paper's ASAMI): the rate depends on the command alone. A
        basis psi: the rate also depends on the state, dW/dt = A(C) + D(W)
        with D(W) = sum_j d_j psi_j(W); the integrated regression gains the
        features int psi(W_a(s)) ds along W_a, and after the ramp-up W_a
        integrates A_t(C) + D_t(W_a) (Heun's rule between events). Without a
        domain the basis is given (-m, m), m = t_start max |A_0(c)| over the
        command domain (t_start = 20 when it is stated in readings): the scale of W_a at the end of the first ramp-up (for
        a polynomial basis this sets only the conditioning: the span is the
        same on any domain). See :attr:`drift_model` for what is identifiable.
    engine : {"auto", "compiled", "python"}
        ``"auto"``: the compiled kernel (:mod:`asami_prob.estimators.kernels.classic`) where it
        covers the configuration (plain ``Polynomial`` / ``RBF`` bases, no ``drift``), else the
        readable code; ``"python"``: always the readable code; ``"compiled"``: the kernel or an
        error. Both give the same models to rounding (tested).
    record_history : bool
        False: no history and no snapshots are kept, so the estimator's memory does not grow
        with the run (a robot's main loop).
    sensor_constraints, action_constraints : Constraint or sequence of them, optional
        Shape constraints on S_t (over the observation domain) and A_t (over the
        command domain), :mod:`asami_prob.models.constraints`: e.g.
        ``Monotone("decreasing")`` for a sensor, ``[Monotone(), FixedValue(0.0, 0.0)]``
        for an action model. Values (``FixedValue``, ``Bounds``) are in the
        estimator's own units. The regressions then solve the constrained fit
        (from their running sums, only when the unconstrained one breaks a
        constraint), and Algorithm 1 runs on it: W_s and W_a are built from the
        constrained models (the readable code path: the compiled kernel does not
        take constraints).
    divergence : {None, "detect", "restart"}
        None (default): nothing. ``"detect"``: a :class:`~asami_prob.estimators.divergence.DivergenceDetector`
        watches the normalised squared disagreement z = (W_s - W_a)**2 / v of the two estimates (v a
        running variance of W_s, weight 1/1000 per observation, from its 1000th value); a divergence is
        a level (weight 1/400) above 0.2 for 200 observations in a row, after 600 values. The history
        gains ``divergence`` (the level) and ``diverged`` (True where declared); a
        :class:`~asami_prob.estimators.divergence.DivergenceWarning` is issued; ``restarts_`` lists the
        times. ``"restart"``: also restart from the starting model there (regressions emptied, W_a = 0,
        the ramp-up with A_0 run again from that time; the history and its times go on). Settings
        chosen on tuning seeds (``benchmarks/divergence_restart.py``). It runs on either engine (the watch in Python between the steps).
    robust : bool
        Outliers: after 3 t_start, a reading whose disagreement |W_s - W_a| exceeds 4 times a running
        scale (an exponentially weighted mean of the disagreement, each value clipped at 4 times the
        scale, so that a lasting change re-enters) is refused: neither regression is updated and W_a
        is not pulled. ``history.rejected`` marks them. The extended object path.
    forgetting : Forgetting or None
        The forgetting as an object (:class:`~asami_prob.estimators.options.Forgetting`): per
        observation or a half-life. Not with ``gamma`` or ``half_life`` (an error).
    bands : None, "sandwich" or Sandwich
        None (default): the models are plain ``LinearModel``. ``"sandwich"`` (``Sandwich()``) or a
        :class:`~asami_prob.models.sandwich.Sandwich`: after ``fit``, ``GaussianLinearModel`` with
        the block sandwich covariance of each regression (:func:`classic_sandwich`), ``std(x)``
        as on the Kalman estimator's models. These are least-squares intervals conditional on
        the regressions' targets (each model's targets are the other's state estimates): they
        carry neither the gauge nor the targets' errors, and cover the truth far below their
        level (docs/uncertainty.md). Not with a drift, constraints, ``robust`` or a restart.

    Attributes
    ----------
    sensor_model : LinearModel
        S_t, observations to states in the estimator's own units.
    action_model : LinearModel
        A_t, commands to state velocities (state units per second).
    drift_model : LinearModel
        D_t, states to rates (with ``drift``).
    history : History
        W_a and W_s at each observation (the paper's Figure 9) and snapshots.

    References
    ----------
    D. Stronger and P. Stone, "Towards autonomous sensor and actuator model
    induction on a mobile robot", Connection Science 18(2), 2006.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Aibo
    >>> log = Aibo().simulate(duration=60.0, seed=1)
    >>> asami = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log)
    >>> asami.sensor_model(np.array([20.0, 50.0])).shape
    (2,)
    """

    _STEP_MODULE = _steps

    def __init__(
        self,
        sensor: Basis,
        action: Basis,
        a0="identity",
        gamma: float | None = None,
        lam: float = 1.0 / 30.0,
        t_start: float | None = None,
        snapshot_interval: float = 10.0,
        drift: Basis | None = None,
        half_life: float | None = None,
        pull_rate: float | None = None,
        units=None,
        engine: str = "auto",
        record_history: bool = True,
        sensor_constraints=None,
        action_constraints=None,
        divergence=None,
        robust: bool = False,
        forgetting: Forgetting | None = None,
        bands=None,
    ):
        self.sensor = sensor
        self.action = action
        self.a0 = a0
        self.gamma = gamma
        self.lam = lam
        self.t_start = t_start
        self.snapshot_interval = snapshot_interval
        self.drift = drift
        self.half_life = half_life
        self.pull_rate = pull_rate
        self.units = units
        self.engine = engine
        self.record_history = record_history
        self.sensor_constraints = sensor_constraints
        self.action_constraints = action_constraints
        self.divergence = divergence
        self.robust = robust
        self.forgetting = forgetting
        self.bands = bands

    # ---- streaming -------------------------------------------------------
    def reset(self, observation_domain=None, command_domain=None) -> None:
        """Start a new run (all learned data is forgotten).

        Parameters
        ----------
        observation_domain, command_domain : (float, float), optional
            Domains for the sensor and action bases, where they have none.
        """
        check_units(self.units)
        if not (self.bands is None or self.bands == "sandwich" or isinstance(self.bands, Sandwich)):
            raise TypeError(f"bands must be None, 'sandwich' or a Sandwich, got {self.bands!r}")
        self._sandwich = None  # (sensor covariance, action covariance): set by fit with bands=Sandwich()
        number("lam", self.lam, "lie in [0, 1]", lambda v: 0.0 <= v <= 1.0)
        if not isinstance(self.robust, bool):
            raise TypeError(f"robust must be True or False, got {self.robust!r} ({type(self.robust).__name__})")
        number("t_start", self.t_start, "be a nonnegative number of seconds (or None: stated in readings)",
               lambda v: math.isfinite(v) and v >= 0, none=True)
        self._t_start = math.nan if self.t_start is None else float(self.t_start)  # NaN: not reached yet
        number("snapshot_interval", self.snapshot_interval, "be positive", lambda v: v > 0)
        number("pull_rate", self.pull_rate, "be a nonnegative rate per second", lambda v: math.isfinite(v) and v >= 0,
               none=True)
        self._forgetting = Forgetting.resolve(self.forgetting, self.gamma, self.half_life)
        if self.pull_rate is not None and self.lam != PAPER_LAM:
            raise ValueError(f"give lam (per observation) or pull_rate (per second), not both: lam={self.lam!r}")
        self._a0 = starting_action_model(self.a0)
        sensor, action = resolve_bases(self.sensor, self.action, observation_domain, command_domain)
        self._start_run()
        engine = choose_engine(self.engine, self._steps_unsupported(sensor, action))
        self._kernel = engine == "compiled"
        if engine is None:
            self._start_objects(sensor, action)
            if self.divergence is not None or self.robust:  # the options' history columns and state
                self._start_options()
        else:
            self._start_steps(sensor, action, engine)
        self._bind_events()

    # ---- the steps (both engines) ------------------------------------------
    def _steps_unsupported(self, sensor, action) -> str | None:
        """What of this configuration the steps do not cover, or None."""
        overridden = [name for name in _OBJECT_STEPS if getattr(type(self), name) is not getattr(ClassicASAMI, name)]
        if overridden:  # a subclass that changes a step of the algorithm (the scalar-fused ablation)
            return f"{type(self).__name__}'s own {', '.join(overridden)}"
        if self.drift is not None:
            return "a drift basis"
        for basis in (sensor, action):
            if not supports_basis(basis):
                return f"the basis {type(basis).__name__}"
        for name in ("sensor_constraints", "action_constraints", "robust"):
            if getattr(self, name, None):
                return f"{name}={getattr(self, name)!r}"
        return None

    def _start_steps(self, sensor, action, engine: str) -> None:
        self._bases = (sensor, action)
        self._steps = steps_for(_steps, engine)
        self._st = _steps.new_state(pack_basis(sensor), pack_basis(action), self.t_start,
                                    self._forgetting.per_observation, self.lam, self._forgetting.half_life,
                                    self.pull_rate, self.snapshot_interval, self.history_.keep)
        if self.divergence is not None:  # the watch runs after each observation's step
            check_divergence(self.divergence)
            self.history_ = ExtendedHistory(self.history_columns, keep=self.history_.keep,
                                            pending={"divergence": math.nan, "diverged": False})
            self._watch = DisagreementWatch()

    def _watch_step(self, t: float) -> None:
        """After an observation's step, with ``divergence``: W_a (before the pull) and W_s to the watch."""
        st = self._st
        self._watch_divergence(t, 0.0, float(st[_steps.W_A_BEFORE]), float(st[_steps.W_S]))

    def _command_step(self, t: float, command: float) -> None:
        command = float(command)
        status = self._steps.command(self._st, float(t), command, self._a0(command) if math.isfinite(command) else 0.0)
        if status:
            raise_status(status, t, command, "command", self._st[_steps.T])

    def _snapshot_width(self) -> int:
        sensor, action = self._bases
        return 1 + (sensor.n_features + 1) + (action.n_features + 2)

    def _replay(self, events, progress=None) -> None:
        """``fit``'s replay: the whole log through the steps' replay (event by event on the object path or with
        the divergence watch)."""
        if self.t_start is None and not self._in_runs:  # stated in readings: fit knows how many the log has
            self._fit_start(events)
        if self._steps is None or self.divergence is not None:
            return super()._replay(events, progress)
        commands = plain(events.command)
        a0 = np.zeros(commands.size)
        given = np.flatnonzero(np.isfinite(commands))
        a0[given] = [self._a0(c) for c in commands[given].tolist()]  # A_0(C) of each command
        t, observations = plain(events.t), plain(events.observation)
        st, replay_steps = self._st, self._steps.replay

        def chunk(part, rows, snapshots):
            return replay_steps(st, t[part], commands[part], observations[part], a0[part], rows, snapshots)

        self._replay_steps(events, progress, chunk, self._snapshot_width())

    def _prepare_runs(self, events) -> None:
        """Several runs: t_start stated in readings is counted on the whole log."""
        if self.t_start is None:
            self._fit_start(events)

    def _runs_unsupported(self) -> str | None:
        if self._steps is None:
            return ("this configuration runs on the readable object path (a drift basis, constraints, robust, "
                    "degree selection or a subclass's own step), which does not restart its state between runs")
        return None

    def _new_run(self, events) -> None:
        """A new run at ``events``' first event: W_a restarts, the regressions go on learning.

        W_a = S_t(first reading of the run), the current sensor model's reading (0 before there is
        one): the state in the units the models have. The sensor regression (S_t, Eqs. 1-2) is
        shared by every run as it is. The action regression (Eq. 3) fits W_s = alpha + V . a, its
        intercept alpha the state at the run's start: each run has its own. Its running mean starts
        again (total weight 0, so the run's first point is the mean) while its co-moment, which
        holds what the runs say about a, is kept: the slopes are then the pooled within-run
        least-squares fit (one intercept per run, a shared), and alpha this run's. The integrals V
        restart at 0; the clock jumps to the run's start (nothing is integrated over the gap); the
        ramp-up is not run again.
        """
        st = self._st
        readings = events.observation[np.isfinite(events.observation)]
        model = self._model(0) if readings.size else None
        st[_steps.W_A] = 0.0 if model is None else float(model(readings[:1])[0])
        st[_steps.A_N] = 0.0
        view(st, _steps.INTEGRALS)[:] = 0.0
        st[_steps.T] = max(float(st[_steps.T]), float(events.t[0]))

    def _fit_start(self, events) -> None:
        """``fit``'s t_start stated in readings: the time of the log's ``min(START_READINGS, n // 4)``-th reading."""
        readings = np.flatnonzero(~np.isnan(events.observation))
        if readings.size == 0:
            return
        k = min(START_READINGS, max(1, readings.size // 4))
        value = float(events.t[readings[k - 1]] - events.t[0])
        if self._steps is None:
            self._set_start(value)
        else:
            self._st[_steps.T_START] = value

    def _solution(self, which: int) -> np.ndarray | None:
        """[alpha, beta] of the sensor (0) or action (1) regression from the steps' state, or None without data."""
        basis = self._bases[which]
        out = np.empty(basis.n_features + 1 + which)
        return out if self._steps.solve(self._st, which, out) else None

    def _undetermined(self, events) -> list[str]:
        """A regression whose normal matrix is singular: its model is one of many that fit the data.

        The test is the learner's own (smallest over largest eigenvalue of M^T D M below 1e-12,
        where the solve falls back to the minimum-norm solution). Measured on the simulated
        domains' trials: 1.4e-5 and more for cubic, degree-7 and 9-centre RBF sensor bases,
        3.9e-4 and more for the quartic action; -7e-17 for ``Polynomial(50)`` on the Aibo's
        integer readings (45 distinct values for 51 coefficients).
        """
        messages = []
        readings = events.observation[~np.isnan(events.observation)]
        for what, which, distinct in (("sensor", 0, np.unique(readings).size), ("action", 1, None)):
            normal = self._normal_matrix(which)
            if normal is None:
                continue
            eigenvalues = np.linalg.eigvalsh(normal)
            if not (eigenvalues[0] > _RCOND * eigenvalues[-1]):
                n = normal.shape[0] + 1
                extra = f" ({distinct} distinct readings for {n} coefficients)" if distinct else ""
                messages.append(
                    f"the {what} model's {n} coefficients are not determined by the data"
                    f"{extra}: smallest / largest eigenvalue of its normal matrix {eigenvalues[0] / eigenvalues[-1]:.1e};"
                    f" use a basis with fewer functions"
                )
        return messages

    def _normal_matrix(self, which: int):
        """M^T D M of one regression (centred), or None before its first update."""
        if self._steps is None:
            learner = (self._sensor_regression, self._action_regression)[which].learner
            return learner.normal_matrix() if learner.n_updates else None
        st = self._st
        if st[(_steps.S_COUNT, _steps.A_COUNT)[which]] == 0.0:
            return None
        return view(st, (_steps.S_COM, _steps.A_COM)[which])[:-1, :-1].copy()

    def _collect_snapshots(self, rows) -> None:
        self.history_.add_snapshot_rows(functools.partial(_classic_snapshot, self._bases), rows)

    # ---- the extended object path: drift, constraints, degree selection, robust, divergence ----
    def _start_objects(self, sensor, action) -> None:
        """The regressions as objects, for what the steps do not cover."""
        drift = as_basis(self.drift, "drift", none=True)
        if drift is not None and drift.domain is None:
            grid = np.linspace(*action.domain, 61)
            span = DRIFT_SCALE_TIME if self.t_start is None else self.t_start
            m = span * max(abs(self._a0(float(c))) for c in grid)
            drift = drift.with_domain((-m, m) if m > 0 else (-1.0, 1.0))
        self._sensor_regression = DirectRegression(  # S_t, Eqs. 1-2
            sensor, self._forgetting.per_observation, constraints=getattr(self, "sensor_constraints", None))
        self._action_regression = IntegratedRegression(  # A_t (+ D_t), Eq. 3
            action, self._forgetting.per_observation, drift=drift, constraints=getattr(self, "action_constraints", None))
        self._bases = (self._sensor_regression.basis, self._action_regression.basis)
        self._last_update = {"sensor": None, "action": None, "observation": None}  # times, for the per-second forms
        self._a0_velocity = math.nan  # A_0(C)
        self._w_a = 0.0  # W_a <- 0
        self._steps = None

    def _command_objects(self, t: float, command: float) -> None:
        command = finite(command, "command")
        self._advance(t)
        self._action_regression.set_command(command, t=self._t - self._t0)
        self._a0_velocity = self._a0(command)

    def _observation_objects(self, t: float, observation: float) -> None:
        observation = finite(observation, "observation")
        self._advance(t)
        rel = t - self._t0
        sensor, action = self._sensor_regression, self._action_regression
        w_a_before = self._w_a
        w_s = math.nan
        may_refuse = self.robust and self._refusal_run < divergence.MAX_RUN  # never two refused in a row
        if self.robust and self._reading_gate is not None and self._reading_gate.refuses(rel, observation, may_refuse):
            return self._refuse(t, rel, w_a_before, w_s)  # robust: far from the readings' own line
        row = sensor.features(observation)
        if rel > self._t_start and sensor.n_updates:
            w_s = sensor.value(observation, row)  # W_s <- S_t(obs)
            if self.robust and self._gate.refuses(rel, w_s - w_a_before, may_refuse):  # robust: nothing updated
                return self._refuse(t, rel, w_a_before, w_s)
            action_target, self._w_a = self._combine(self._w_a, w_s, self._pull(rel))
            action.update(action_target, t=rel, gamma=self._discount("action", rel))  # UPDATE A_t with (t, W_s), Eq. 3
        self._refusal_run = 0
        sensor.update(observation, self._w_a, t=rel, row=row, gamma=self._discount("sensor", rel))  # UPDATE S_t
        self._last_update["observation"] = rel
        if math.isnan(self._t_start) and sensor.n_updates >= START_READINGS:  # t_start stated in readings: reached
            self._set_start(rel)
        if self.divergence is not None:  # may restart; the history's time goes on from the first event
            rel = self._watch_divergence(t, rel, w_a_before, w_s)
        self.history_.record(t=rel, state_from_action=w_a_before, state_from_sensor=w_s, state=self._w_a)
        self._snapshot(rel)

    def _combine(self, w_a: float, w_s: float, lam: float) -> tuple[float, float]:
        """The target of the action regression and the new W_a, from W_a, W_s and this observation's lambda.

        Classic ASAMI: A_t learns from W_s; W_a <- (1 - lambda) W_a + lambda W_s (the pull).
        """
        return w_s, (1.0 - lam) * w_a + lam * w_s

    def _pull(self, rel: float) -> float:
        """lambda at this observation: the paper's per-observation value, or 1 - exp(-pull_rate dt)."""
        if self.pull_rate is None:
            return self.lam
        previous = self._last_update["observation"]
        dt = 0.0 if previous is None else rel - previous
        return -math.expm1(-self.pull_rate * dt)

    def _discount(self, which: str, rel: float):
        """gamma of this update of one regression: None (the learner's own) or 2**(-dt / half_life)."""
        half_life = self._forgetting.half_life
        if half_life is None:
            return None
        previous = self._last_update[which]
        self._last_update[which] = rel
        return 1.0 if previous is None else 2.0 ** (-(rel - previous) / half_life)

    def _grow(self, dt: float) -> None:
        """Hook for subclasses: time ``dt`` passes under the held command (nothing here)."""

    # ---- the options: robust gate, divergence ------------------------------
    divergence = None  # class defaults, for subclasses whose signature has neither
    robust = False

    def _start_options(self) -> None:
        """The history with the options' columns; the gate and the detector (at every reset)."""
        check_divergence(self.divergence)
        pending = {}
        if self.robust:
            pending["rejected"] = False
            self._gate = DisagreementGate(warmup=3.0 * self._t_start if math.isfinite(self._t_start) else math.inf)
            self._reading_gate = ReadingGate() if _READING_GATE else None
        self._refusal_run = 0  # readings refused in a row, by either gate
        if self.divergence is not None:
            pending.update(divergence=math.nan, diverged=False)
            self._watch = DisagreementWatch()
        self.history_ = ExtendedHistory(self.history_columns, keep=self.history_.keep, pending=pending)

    def _set_start(self, value: float) -> None:
        """t_start stated in readings, now known (``value``, the log's time unit); the robust gate's warmup with it."""
        self._t_start = value
        if self.robust:
            self._gate.warmup = 3.0 * value

    def _refuse(self, t: float, rel: float, w_a: float, w_s: float) -> None:
        """Record a refused reading (nothing learned from it, W_a not pulled)."""
        self._refusal_run += 1
        history = self.history_
        if self.divergence is not None:
            rel = self._watch_divergence(t, rel, w_a, w_s)
        history.pending["rejected"] = True
        history.record(t=rel, state_from_action=w_a, state_from_sensor=w_s, state=self._w_a)
        history.pending["rejected"] = False
        self._snapshot(rel)

    def _watch_divergence(self, t: float, rel: float, w_a: float, w_s: float) -> float:
        """Feed the detector; restart if it fires in ``"restart"`` mode. Returns the time since the first event."""
        watch = self._watch
        if watch.origin is None:
            watch.origin = self._t0 if self._steps is None else float(self._st[_steps.ORIGIN])
        diverged = watch.update(w_a, w_s)
        self.history_.pending.update(divergence=watch.detector.level, diverged=diverged)
        since_start = t - watch.origin
        if diverged:
            watch.times.append(since_start)
            restart = self.divergence == "restart"
            warnings.warn(
                f"{type(self).__name__}: divergence at t = {since_start:.6g} s (W_s and W_a disagree persistently)"
                + ("; restarting from the starting model" if restart else ""),
                DivergenceWarning, stacklevel=2,
            )
            if restart:
                self._restart(t)
        return since_start

    def _restart(self, t: float) -> None:
        """Start again from the starting model at ``t``: the history, the clock and the held command go on."""
        if self._steps is not None:
            sensor, action = self._bases
            _steps.restart(self._st, _steps.new_state(
                pack_basis(sensor), pack_basis(action), self.t_start, self._forgetting.per_observation, self.lam,
                self._forgetting.half_life,
                self.pull_rate, self.snapshot_interval, self.history_.keep))
            self._watch.restart()
            return
        history, next_snapshot, watch = self.history_, self._next_snapshot, self._watch
        action = self._action_regression
        integrand = action.integrand if action.holding_command else None
        a0_velocity = self._a0_velocity
        self.reset(self._sensor_regression.basis.domain, self._action_regression.basis.domain)
        self.history_, self._next_snapshot = history, next_snapshot
        watch.restart()
        self._watch = watch
        self._t0 = self._t = t  # the ramp-up runs again from here
        self._action_regression.hold_integrand(integrand)  # the command still held
        self._a0_velocity = a0_velocity

    @property
    def restarts_(self) -> list[float]:
        """Times (since the first event) where a divergence was declared (and, with ``"restart"``, restarted)."""
        self._require_started()
        return list(self._watch.times) if self.divergence is not None else []

    # ---- models ----------------------------------------------------------
    def _model(self, which: int) -> LinearModel | None:
        """S_t (0) or A_t (1), in the estimator's own units, or None before its first update."""
        self._require_started()
        if self._steps is None:
            regression = (self._sensor_regression, self._action_regression)[which]
            return regression.model() if regression.n_updates else None
        solution = self._solution(which)
        if solution is None:
            return None
        solution = solution[which:]  # the action regression's first coefficient is W at the start (Eq. 3)
        return LinearModel(self._bases[which], solution[0], solution[1:])

    def _sensor_model_raw(self) -> LinearModel:
        """S_t: observations to states (estimator units). Raises before any observation."""
        model = self._model(0)
        if model is None:
            raise ValueError("no sensor model yet: no observation has been seen")
        return self._with_band(model, 0)

    def _action_model_raw(self) -> LinearModel:
        """A_t: commands to state velocities. Raises before any observation after t_start."""
        model = self._model(1)
        if model is None:
            raise ValueError(
                f"no action model yet: it is learned from observations after t_start ({self._start_text()})"
            )
        return self._with_band(model, 1)

    def _with_band(self, model: LinearModel, which: int) -> LinearModel:
        """The model with the sandwich covariance of its regression (``bands=Sandwich()``, after fit), else as is."""
        sandwich = getattr(self, "_sandwich", None)
        if sandwich is None or sandwich[which] is None:
            return model
        return GaussianLinearModel(model.basis, model.intercept, model.coefficients, covariance=sandwich[which])

    def fit(self, log, progress=None, screening=None, runs=None):
        """Consume a whole log (see :meth:`StreamingEstimator.fit`); with ``bands=Sandwich()`` also the
        sandwich covariances of both regressions (:func:`classic_sandwich`; not for a log of several runs); with
        ``robust=True`` the readings' clock checked and corrected (:mod:`~asami_prob.estimators.robust_timing`,
        ``clock_rate_``)."""
        return fit_on_commands_clock(self, self._fit_once, log, progress, screening, runs)

    def _fit_once(self, log, progress=None, screening=None, runs=None):
        super().fit(log, progress, screening, runs)
        if self.bands is not None:
            events, _ = screen_for_fit(as_events(log), screening)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the screening's warnings were issued once by the fit
                bands = Sandwich() if self.bands == "sandwich" else self.bands
                self._sandwich = classic_sandwich(self, events, bands.blocks)
        return self

    def _drift_model_raw(self) -> LinearModel:
        """D_t: states to rates (state units per second), with the ``drift`` option.

        What is identifiable: only A + D is observed, so D's level is not (its
        constant is A's a_0; the reported D has intercept 0 on its basis), and
        like A it is in the estimator's own units. Its slope D'(W) has unit
        1/s and is invariant under the affine gauge W' = (W - a) / b: a linear
        D gives the plant's time constant, -1 / D'.
        """
        self._require_started()
        if self.drift is None:
            raise ValueError("no drift model: construct the estimator with drift=a basis")
        if not self._action_regression.n_updates:
            raise ValueError(f"no drift model yet: it is learned from observations after t_start ({self._start_text()})")
        return self._action_regression.drift_model()

    def _start_text(self) -> str:
        if self.t_start is not None:
            return f"{self.t_start:g} in the log's time unit"
        return f"the time of the run's {START_READINGS}th reading"

    @property
    def t_start_(self) -> float | None:
        """The ramp-up's t_start in use, in the log's time unit (None: its reading not reached yet)."""
        self._require_started()
        value = self._t_start if self._steps is None else float(self._st[_steps.T_START])
        return None if math.isnan(value) else value

    @property
    def degree_changes(self) -> dict[str, list[tuple[float, int]]]:
        """(time, new degree) of each change, per model, for bases that select their degree."""
        self._require_started()
        if self._steps is not None:  # fixed bases
            return {"sensor": [], "action": []}
        return {
            "sensor": list(self._sensor_regression.selection.changes),
            "action": list(self._action_regression.selection.changes),
        }

    # ---- internals -------------------------------------------------------
    def _drift_rate(self, w: float) -> float:
        return self._action_regression.drift_rate(w) if self._action_regression.n_updates else 0.0

    def _velocity(self) -> float:
        """A_t(C), the learned velocity of the held command; A_0(C) while nothing is learned."""
        if self._action_regression.n_updates:
            return self._action_regression.velocity()
        return self._a0_velocity  # nothing learned: A_t = A_0

    def _advance(self, t: float) -> None:
        """Let time run from the previous event to ``t``: integrate W_a and the action features."""
        previous, dt = self._clock(t)
        if dt == 0.0 or not self._action_regression.holding_command:
            return  # before the first command nothing is known to move the state
        t = self._t
        w_start = self._w_a
        switch = math.inf if math.isnan(self._t_start) else self._t0 + 2.0 * self._t_start  # NaN: not reached yet
        ramp = min(t, switch) - previous
        if ramp > 0:
            self._w_a += self._a0_velocity * ramp  # W_a <- W_a + A_0(C) dt
        learned = t - max(previous, switch)
        if learned > 0:
            if self.drift is None:
                self._w_a += self._velocity() * learned  # W_a <- W_a + A_t(C) dt
            else:  # dW_a/dt = A_t(C) + D_t(W_a), Heun's rule
                v = self._velocity()
                k1 = v + self._drift_rate(self._w_a)
                k2 = v + self._drift_rate(self._w_a + learned * k1)
                self._w_a += 0.5 * learned * (k1 + k2)
        if self.drift is None:
            self._action_regression.advance(dt)  # int phi(C(s)) ds, exact for constant C
        else:
            self._action_regression.advance(dt, w_start, self._w_a)  # and int psi(W_a(s)) ds
        self._grow(dt)

    def _snapshot_models(self):
        return self._model(0), self._model(1)


def classic_sandwich(estimator: ClassicASAMI, events, blocks: int | None):
    """The sandwich covariances of a fitted classic ASAMI's sensor and action regressions, rebuilt from its run.

    Sensor (Eqs. 1-2): at every observation, the row [1, psi(obs)], the target W_a after the pull
    (``history.state``). Action (Eq. 3): at every observation where W_s was formed (``history.
    state_from_sensor`` finite), the row [1, t, int phi(C) dt] (the command held between events),
    the target W_s. Weights: gamma**(rows after it) per observation, or 2**(-age / half_life).
    Returns (sensor covariance of [intercept, coefficients], action covariance of [a_0, a]) in the
    estimator's own units; None for a regression this does not rebuild (a drift basis,
    constraints, refused readings, a restart).
    """
    history = estimator.history
    if (estimator.drift is not None or estimator.sensor_constraints is not None or estimator.action_constraints
            is not None or "rejected" in history.columns or estimator.restarts_
            or len(getattr(estimator, "runs_", [0])) > 1):
        return None, None
    sensor, action = estimator._bases
    seen = np.isfinite(events.observation)
    t_obs = events.t[seen] - events.t[0]
    if t_obs.size != history.t.size or not np.allclose(t_obs, history.t):
        return None, None  # the history does not line up with the observations
    forgetting = estimator._forgetting

    def weights(times):
        if forgetting.half_life is not None:
            return 2.0 ** (-(times[-1] - times) / forgetting.half_life)
        return forgetting.per_observation ** np.arange(times.size - 1, -1, -1, dtype=float)

    readings = events.observation[seen]
    x_s = np.column_stack([np.ones(readings.size), sensor.features(readings)])
    s_model = estimator._model(0)
    cov_s = sandwich_covariance(x_s, history.state, weights(history.t), np.r_[s_model.intercept, s_model.coefficients],
                                blocks)
    used = np.isfinite(history.state_from_sensor)
    a_model = estimator._model(1)
    cov_a = None
    commanded = np.flatnonzero(np.isfinite(events.command))
    if used.sum() > action.n_features + 2 and a_model is not None and commanded.size:
        t_cmd = events.t[commanded] - events.t[0]
        times = history.t[used]
        later = times >= t_cmd[0]
        features = integrated_features(action, t_cmd, events.command[commanded], times[later])
        x_a = np.column_stack([np.ones(features.shape[0]), features])
        solution = estimator._solution(1) if estimator._steps is not None else None
        if solution is None:
            w0 = estimator._action_regression.initial_state()
        else:
            w0 = solution[0]
        # the intercept (W at the integration's start) is the regression's own; re-fit it to these rows' origin
        coef = np.r_[w0, a_model.intercept, a_model.coefficients]
        y = history.state_from_sensor[used][later]
        d = weights(times)[later]
        coef[0] = np.sum(d * (y - x_a[:, 1:] @ coef[1:])) / np.sum(d)
        cov_a = sandwich_covariance(x_a, y, d, coef, blocks)[1:, 1:]
    return cov_s, cov_a
