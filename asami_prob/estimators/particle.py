"""Particle-filter ASAMI: a Rao-Blackwellised particle filter, exact Kalman posteriors over the models per particle.

The paper's Section 6 names two ways to fuse the sensor and the action information: "Kalman
filtering or Monte Carlo particle filtering". :class:`~asami_prob.estimators.KalmanASAMI` is the
first; this is the second (issue 28).

The model
---------
The linear-in-parameters model of the Kalman estimator's ``measurement="state"`` (symbols of
:mod:`asami_prob.estimators.kalman`): W the state, a the action coefficients (A(c) = [1, phi(c)] . a),
u the free sensor coefficients of the pinned gauge (s = s_p + N u, S(o_1) = 0, S(o_2) = D;
:mod:`asami_prob.estimators.gauge`), all static. Between readings k-1 and k the held commands
integrate to G_k = sum dt [1, phi(c)], so

    W_k = W_{k-1} + G_k . a + w_k,   w_k ~ N(0, q_W^2 DT_k)   (DT_k: the time between the readings)   (1)

and reading k gives the pseudo-measurement

    W_k = S(o_k) + e_k = [1, psi(o_k)] . s_p + h_k . u + e_k,   h_k = [1, psi(o_k)] N,  e_k ~ N(0, r^2)   (2)

with the Kalman estimator's prior: W_0 ~ N(0, prior_std^2), u ~ N(0, prior_std^2 I), a from ``a0``.

What is sampled, and what is exactly linear given it
----------------------------------------------------
Summing (1), W_k = W_0 + Gamma_k . a + omega_k with Gamma_k = G_1 + .. + G_k (known: the commands and
times) and omega_k = w_1 + .. + w_k, the state's noise path. A particle i is a noise path omega_{1:k}^i.
Given it, (2) reads

    [1, psi(o_k)] . s_p - omega_k = phi_k . theta - e_k,   theta = [W_0, u, a],  phi_k = [1, -h_k, Gamma_k],   (3)

linear in theta with Gaussian noise: p(theta | omega_{1:k}, data) = N(m_i, P_i) exactly, by one Kalman
(recursive least-squares) update per reading. phi_k and r do not depend on the path, so with the
Gaussian likelihood P_i is the same for every particle and is kept once (only the means m_i differ,
O(dim) per particle and reading); the robust and quantised likelihoods below make it per particle.

Why the path of the noise and not the state itself: sampling W_{1:k} (and Rao-Blackwellising a and u
given it) was built first and fails on the Aibo (sensor error 744 mm against the Kalman estimator's 84 mm
on a 300 s log, 4663 resamplings in 5997 readings; 20 s, r = 0.2, q_W = 0.05: posterior mean of W -9.4
against -0.14). There q_W^2 dt / r^2 ~ 1e-4: the state's dynamics are nearly deterministic, so W's offset
acts as a static parameter that the particles sample once and never again. Here that offset (W_0) and the
integrated action (Gamma_k . a) are in the exact Gaussian part; the particles carry only the state's
noise, and as q_W -> 0 the filter becomes the Kalman filter itself (tested).

The proposal and the weights (one reading)
------------------------------------------
With d_i = [1, psi(o_k)] . s_p - omega_{k-1}^i - phi_k . m_i (= S_i(o_k) - W_pred,i) and
c_i = phi_k^T P_i phi_k + r^2, (3) says d_i = w_k + N(0, c_i), and w_k ~ N(0, v_w), v_w = q_W^2 DT_k. So the
predictive likelihood of the reading is N(d_i; 0, v_w + c_i), the particle's weight factor, and w_k is
drawn from its exact posterior (the locally optimal proposal),

    w_k ~ N(g d_i, g c_i),   g = v_w / (v_w + c_i),

after which theta takes its Kalman update with the innovation d_i - w_k: m_i += P_i phi_k (d_i - w_k) / c_i,
P_i -= (P_i phi_k)(P_i phi_k)^T / c_i.

Likelihoods that are not Gaussian (options)
-------------------------------------------
Each keeps the particle's conditional model Gaussian by one more variable drawn per particle:

* :class:`GrossOutliers` (fraction eps): the reading is an outlier with probability eps, whose
  residual is uniform over the states the sensor range maps to (density 1 / (|D / (o_2 - o_1)|
  (o_max - o_min))). The weight factor is the mixture (1 - eps) N(d_i; 0, v_w + c_i) + eps / width; an
  outlier leaves theta untouched and draws w_k from its prior. The component is drawn from its
  posterior probability computed with the reading's own noise (r^2 replaced by (S_i'(o) sigma_o)^2,
  sigma_o from reading triples): r is inflated for the errors in variables of (2), and with it a gross
  reading is hardly told from a good one (on tuning seeds 1-4, with r there, 3 of 4 trials diverged;
  with sigma_o, none). The indicator's probability and the weight then use different noise levels: an
  approximation, not the exact mixture filter.
* :class:`StudentT` (dof nu): e_k ~ N(0, r^2 / lambda), lambda ~ Gamma(nu / 2, rate nu / 2), so e_k is
  Student-t with nu degrees of freedom; lambda is drawn per particle from its prior and the particle is
  weighted by the Gaussian likelihood given it (importance sampling of the scale mixture; exact).
* :class:`Quantisation` (step q): the reading o is an interval, the true reading o* in
  [o - q/2, o + q/2]. The interval likelihood int p(data | o*) do* / q is sampled: o* is drawn
  uniformly in the interval per particle and (3) holds at o* (h_k and s_p evaluated there); exact as
  the particles grow, but each particle's sensor regression then sees o* with a uniform error, which
  the weights correct only slowly (measured: worse than ignoring the quantisation, docs/particle.md).

Resampling
----------
Systematic (:func:`~asami_prob.estimators.kernels.particle.systematic`) when the effective sample size
1 / sum w_i^2 falls below ``threshold * N`` (:class:`Resampling`): particle i is copied floor(N w_i) or
ceil(N w_i) times, N w_i on average (tested).

The randomness
--------------
Every random number comes from three numpy Generators built from ``seed`` at :meth:`reset` (normals,
uniforms, gammas: one stream each, ``SeedSequence(seed, spawn_key=(k,))``), drawn in the same order
whether the events come one by one or from ``fit``; the steps draw none. The same seed gives the same
models bit for bit, on both engines, streaming or not. numpy's global generator is never used.

The noise levels r and q_W are the Kalman estimator's (:mod:`asami_prob.estimators.noise`): given, or
tuned from reading triples (the same step, :func:`asami_prob.estimators.kernels.kalman._observe_noise`);
there is no innovation matching (the Kalman estimator matches on its reading updates only, which
``measurement="state"`` does not make either). With a robust likelihood the clipped sigma_o is used and
r, q_W follow it at every reading (as the Kalman estimator's ``robust=True``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..models.bases import Basis
from ..models.gaussian import GaussianLinearModel
from ..log.runs import run_labels
from .base import Snapshot, StreamingEstimator, as_events, resolve_bases
from .checks import number
from .gauge import reference_readings, robust_reading_range, secant_slope
from .kalman import action_prior
from .kernels import choose_engine, steps_for
from .kernels import particle as _steps
from .kernels.jit import plain, view
from .kernels.linear import pack_basis, supports_basis
from .layout import StateLayout
from .measurements import ReadingNoise
from .noise import FALLBACK_Q, FALLBACK_R
from . import noise as _noise
from .options import Noise, _Option

__all__ = ["ParticleASAMI", "Resampling", "StudentT", "GrossOutliers", "Quantisation", "DEFAULT_PARTICLES"]

#: The default particle count (``benchmarks/particle_filter.py``: see docs/particle.md).
DEFAULT_PARTICLES = 100


@dataclass(frozen=True)
class Resampling(_Option):
    """Systematic resampling when the effective sample size falls below ``threshold`` times the particle count.

    Parameters
    ----------
    threshold : float
        In [0, 1]: 0 never resamples, 1 at every reading (the ESS is at most N); 0.5 by default.

    Examples
    --------
    >>> Resampling().threshold
    0.5
    """

    threshold: float = 0.5

    def __post_init__(self):
        number("threshold", self.threshold, "lie in [0, 1]", lambda v: 0.0 <= v <= 1.0)


@dataclass(frozen=True)
class StudentT(_Option):
    """A heavy-tailed pseudo-measurement noise: Student-t with ``dof`` degrees of freedom and scale r.

    Examples
    --------
    >>> StudentT(dof=3.0).dof
    3.0
    """

    dof: float = 4.0

    def __post_init__(self):
        number("dof", self.dof, "be positive and finite", lambda v: math.isfinite(v) and v > 0)


@dataclass(frozen=True)
class GrossOutliers(_Option):
    """A mixture likelihood: a reading is a gross outlier (uniform over the sensor's range) with probability ``fraction``.

    Examples
    --------
    >>> GrossOutliers(0.05).fraction
    0.05
    """

    fraction: float = 0.05

    def __post_init__(self):
        number("fraction", self.fraction, "lie in (0, 1)", lambda v: 0.0 < v < 1.0)


@dataclass(frozen=True)
class Quantisation(_Option):
    """Readings are rounded to multiples of ``step`` (reading units): each stands for [o - step/2, o + step/2].

    Examples
    --------
    >>> Quantisation(4.0).step
    4.0
    """

    step: float

    def __post_init__(self):
        number("step", self.step, "be positive and finite", lambda v: math.isfinite(v) and v > 0)


def _stream_seeds(seed) -> list[np.random.Generator]:
    """Three independent Generators (normals, uniforms, gammas) from ``seed``: an int, a SeedSequence or a Generator."""
    if isinstance(seed, np.random.Generator):
        return list(seed.spawn(3))
    if isinstance(seed, np.random.SeedSequence):
        entropy, key = seed.entropy, tuple(seed.spawn_key)
    elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
        entropy, key = int(seed), ()
    else:
        raise TypeError(f"seed must be a nonnegative int, a numpy SeedSequence or Generator, got {seed!r}")
    return [np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy, spawn_key=key + (k,))))
            for k in range(3)]


class ParticleASAMI(StreamingEstimator):
    """Rao-Blackwellised particle filter over the state, with exact Gaussian posteriors over both models per particle.

    See the module docstring for the model, what is exactly linear given a state trajectory, and the
    robust likelihoods.

    Parameters
    ----------
    sensor, action : Basis
        Bases of the sensor and action models (plain ``Polynomial`` or ``RBF``).
    n_particles : int
        N, the particles (trajectories of W).
    seed : int, numpy SeedSequence or Generator
        Seeds the filter's random numbers (see the module docstring); the same int gives the same
        models bit for bit. A Generator is spawned from at each :meth:`reset` (so a second run differs).
    resampling : Resampling or None
        When to resample (None: ``Resampling()``, ESS below N / 2).
    likelihood : None, StudentT or GrossOutliers
        The pseudo-measurement's noise: None for Gaussian N(0, r^2).
    quantisation : Quantisation or None
        The readings' rounding step, for the interval likelihood.
    measurement_noise, process_noise, reading_noise, noise
        The noise levels r, q_W and sigma_o as the Kalman estimator's (:class:`~asami_prob.estimators.options.Noise`;
        None: tuned from the log).
    references : (float, float) or None
        o_1, o_2 of the pinned gauge S(o_1) = 0, S(o_2) = D (default: as the Kalman estimator's).
    span : float
        D.
    prior_std : float
        Prior standard deviation of W(0) and of u, units of D.
    a0 : None, {"identity", "sign", "constant"} or callable
        Seeds the action prior's mean, as the Kalman estimator's ``a0``.
    snapshot_interval : float
        Seconds between model snapshots.
    engine : {"auto", "compiled", "python"}
        The compiled steps (numba) or the same functions uncompiled; both give the same models.
    record_history : bool
        False: no history and no snapshots.

    Attributes
    ----------
    sensor_model, action_model : GaussianLinearModel
        The moment-matched Gaussian of the particle mixture: mean sum_i w_i s_i, covariance
        sum_i w_i (P_i + (s_i - mean)(s_i - mean)^T) (the bands ``std(x)``).
    history : History
        Per observation: ``state_from_action`` (the mixture mean of the predicted W),
        ``state_from_sensor`` (of S_i(obs) before the update), ``state`` and ``state_std`` (the posterior
        mixture), ``innovation`` and ``innovation_variance`` (of S_i(obs) - W_pred,i over the mixture),
        ``ess`` (after the reading's weights) and ``resampled`` (1.0 when it resampled after the reading).
    references_ : (float, float)
    resamples_ : int
        How many times it resampled.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Aibo
    >>> log = Aibo().simulate(duration=30.0, seed=1)
    >>> pf = ParticleASAMI(Polynomial(3), Polynomial(4), n_particles=50, seed=3).fit(log)
    >>> pf.sensor_model.std(np.array([20.0, 50.0])).shape
    (2,)
    """

    _STEP_MODULE = _steps
    history_columns = ("state_std", "innovation", "innovation_variance", "ess", "resampled")

    def __init__(
        self,
        sensor: Basis,
        action: Basis,
        n_particles: int = DEFAULT_PARTICLES,
        seed=0,
        resampling: Resampling | None = None,
        likelihood=None,
        quantisation: Quantisation | None = None,
        measurement_noise: float | None = None,
        process_noise: float | None = None,
        reading_noise: float | None = None,
        noise: Noise | None = None,
        references=None,
        span: float = 1.0,
        prior_std: float = 10.0,
        a0=None,
        snapshot_interval: float = 10.0,
        engine: str = "auto",
        record_history: bool = True,
    ):
        self.sensor = sensor
        self.action = action
        self.n_particles = n_particles
        self.seed = seed
        self.resampling = resampling
        self.likelihood = likelihood
        self.quantisation = quantisation
        self.measurement_noise = measurement_noise
        self.process_noise = process_noise
        self.reading_noise = reading_noise
        self.noise = noise
        self.references = references
        self.span = span
        self.prior_std = prior_std
        self.a0 = a0
        self.snapshot_interval = snapshot_interval
        self.engine = engine
        self.record_history = record_history

    # ---- the run ---------------------------------------------------------
    def _validate(self) -> None:
        if isinstance(self.n_particles, bool) or not isinstance(self.n_particles, (int, np.integer)) \
                or self.n_particles < 1:
            raise ValueError(f"n_particles must be a positive integer, got {self.n_particles!r}")
        for name, kinds in (("resampling", (Resampling,)), ("likelihood", (StudentT, GrossOutliers)),
                            ("quantisation", (Quantisation,))):
            value = getattr(self, name)
            if value is not None and not isinstance(value, kinds):
                accepted = " or ".join(k.__name__ for k in kinds)
                raise TypeError(f"{name} must be None or a {accepted}, got {value!r} ({type(value).__name__})")
        self._noise = Noise.resolve(self.noise, self.measurement_noise, self.process_noise, self.reading_noise)
        for name in ("prior_std", "snapshot_interval"):
            number(name, getattr(self, name), "be positive and finite", lambda v: math.isfinite(v) and v > 0)
        number("span", self.span, "be finite and nonzero", lambda v: math.isfinite(v) and v != 0)
        if not isinstance(self.record_history, bool):
            raise TypeError(f"record_history must be True or False, got {self.record_history!r}")

    _fit_range = None

    def reset(self, observation_domain=None, command_domain=None) -> None:
        """Start a new run: N identical particles at the prior, the random streams from ``seed``."""
        self._validate()
        sensor, action = resolve_bases(self.sensor, self.action, observation_domain, command_domain)
        for basis in (sensor, action):
            if not supports_basis(basis):
                raise ValueError(f"ParticleASAMI takes plain Polynomial or RBF bases, got {type(basis).__name__} "
                                 f"(degree selection is not offered)")
        engine = choose_engine(self.engine, None)
        self.references_ = reference_readings(self.references, self._fit_range, sensor.domain)
        self._layout = layout = StateLayout.pinned(sensor, action, self.references_, self.span)
        self._start_run()
        self._steps = steps_for(_steps, engine)
        self._normals, self._uniforms, self._gammas = _stream_seeds(self.seed)
        self._st = self._new_state()
        n = int(self.n_particles)
        self._rn, self._ru, self._rg = view(self._st, _steps.RN), view(self._st, _steps.RU), view(self._st, _steps.RG)
        self._n_uniforms = self._ru.size
        self._dof = self.likelihood.dof if isinstance(self.likelihood, StudentT) else 0.0
        self._n = n
        self._bind_events()

    def _new_state(self) -> np.ndarray:
        layout, noise, n = self._layout, self._noise, int(self.n_particles)
        a_mean, a_std = action_prior(self.a0, layout.action, self.prior_std)
        robust = self.likelihood is not None
        readings = ReadingNoise(clip=3.0 if robust else None)
        fixed_r, fixed_q = noise.measurement is not None, noise.process is not None
        secant = secant_slope(self.references_, self.span)
        low, high = layout.sensor.domain
        quantised = self.quantisation is not None
        outliers = isinstance(self.likelihood, GrossOutliers)
        dim = layout.dim
        mean = np.zeros(dim)
        mean[layout.ia] = a_mean
        variances = np.full(dim, self.prior_std**2)  # W_0 and u: prior_std; a: as the Kalman estimator's prior
        variances[layout.ia] = a_std**2
        shared = self.likelihood is None and self.quantisation is None
        return _steps.new_state(
            n, mean, np.diag(variances), shared,
            pack_basis(layout.sensor), pack_basis(layout.action), plain(layout.offset), plain(layout.null),
            noise.measurement if fixed_r else FALLBACK_R, noise.process if fixed_q else FALLBACK_Q,
            fixed_r and fixed_q, self.history_.keep,
            FIXED_R=noise.measurement, FIXED_Q=noise.process, READING_NOISE=noise.reading, SECANT=secant,
            ROBUST=robust, LOW=low, HIGH=high, MINIMUM_TRIPLES=readings.minimum, CLIP=readings.clip,
            SNAPSHOT_INTERVAL=self.snapshot_interval, R_RATIO=_noise.R_RATIO, Q_RATIO=_noise.Q_RATIO,
            THRESHOLD=(self.resampling or Resampling()).threshold,
            OUTLIER_FRACTION=self.likelihood.fraction if outliers else 0.0,
            OUTLIER_DENSITY=1.0 / (abs(secant) * (high - low)),
            DOF=self.likelihood.dof if isinstance(self.likelihood, StudentT) else 0.0,
            QUANTUM=self.quantisation.step if quantised else 0.0,
            N_UNIFORMS=_steps.uniforms_per_observation(n, quantised, outliers),
        )

    def fit(self, log, progress=None, screening=None, runs=None):
        """Consume a whole log (:meth:`StreamingEstimator.fit`); default references from its robust reading range.

        A log of several runs is refused (a ValueError): the particles do not restart their state between runs."""
        runs = run_labels(log) if runs is None else runs
        events = as_events(log)
        self._fit_range = robust_reading_range(events.observation)
        try:
            return super().fit(events, progress, screening, runs)
        finally:
            self._fit_range = None

    # ---- the events ----------------------------------------------------------
    def _bind_events(self) -> None:
        self.on_command = self._command_step
        step = self.history_.stepper(self._steps.observation, self._st, self._snapshot_step, self._refused)
        normals, uniforms, gammas = self._normals, self._uniforms, self._gammas
        rn, ru, rg, n, n_u, half = self._rn, self._ru, self._rg, self._n, self._n_uniforms, 0.5 * self._dof

        def on_observation(t, observation):
            normals.standard_normal(out=rn)  # this observation's random numbers, then its step
            uniforms.random(out=ru)
            if half > 0.0:
                rg[:] = gammas.standard_gamma(half, n)
            step(t, observation)

        self.on_observation = on_observation

    def _rebind(self, engine) -> None:
        self._steps = steps_for(_steps, engine or "python")
        self._rn, self._ru, self._rg = view(self._st, _steps.RN), view(self._st, _steps.RU), view(self._st, _steps.RG)
        self._bind_events()

    #: Observations per block of ``fit``'s random numbers (bounds the memory: N floats per observation and stream).
    BLOCK = 2048

    def _replay(self, events, progress=None) -> None:
        """``fit``'s replay: blocks of events through the steps' replay, each with its observations' random numbers."""
        t, commands, observations = plain(events.t), plain(events.command), plain(events.observation)
        observed = ~np.isnan(observations)
        st, replay_steps, n, k, half = self._st, self._steps.replay, self._n, self._n_uniforms, 0.5 * self._dof

        def chunk(part, rows, snapshots):
            done_rows, done_snap = 0, 0
            start, stop = part.start, part.stop
            while start < stop:
                ends = np.flatnonzero(np.cumsum(observed[start:stop]) >= self.BLOCK)
                end = stop if ends.size == 0 else start + int(ends[0]) + 1
                m = int(np.count_nonzero(observed[start:end]))
                normals = self._normals.standard_normal((m, n))
                uniforms = self._uniforms.random((m, k))
                gammas = self._gammas.standard_gamma(half, (m, n)) if half > 0.0 else np.zeros((1, 1))
                status, event, n_snap = replay_steps(st, t[start:end], commands[start:end], observations[start:end],
                                                     normals, uniforms, gammas, rows[done_rows:],
                                                     snapshots[done_snap:])
                done_snap += int(n_snap)
                if status != 0:
                    return status, start - part.start + int(event), done_snap
                done_rows += m if rows.shape[0] else 0
                start = end
            return 0, stop - part.start, done_snap

        self._replay_steps(events, progress, chunk, self._snapshot_width())

    # ---- the models ----------------------------------------------------------
    def _moments(self) -> tuple[np.ndarray, np.ndarray]:
        dim = self._layout.dim
        out = np.empty(dim * (dim + 1))
        self._steps.moments(self._st, out)
        return out[:dim], out[dim:].reshape(dim, dim)

    def _sensor_model_raw(self) -> GaussianLinearModel:
        self._require_started()
        return self._layout.models(*self._moments())[0]

    def _action_model_raw(self) -> GaussianLinearModel:
        self._require_started()
        return self._layout.models(*self._moments())[1]

    def _snapshot_models(self):
        return self._layout.models(*self._moments())

    def _collect_snapshots(self, rows) -> None:
        self.history_.add_snapshot_rows(functools.partial(self._snapshot_from_row, self._layout.dim), rows)

    def _snapshot_from_row(self, dim, row) -> Snapshot:
        return Snapshot(float(row[0]), *self._layout.models(row[1 : 1 + dim], row[1 + dim :].reshape(dim, dim)))

    def joint_posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """The moment-matched posterior over [W, s, a] (the sensor's explicit coefficients), as ``KalmanASAMI``'s.

        Shapes (1 + n_s + n_a,) and its square; singular along the two directions the references pin.
        """
        self._require_started()
        return self._layout.explicit(*self._moments())

    @property
    def resamples_(self) -> int:
        """How many times the filter resampled in this run."""
        self._require_started()
        return int(self._st[_steps.RESAMPLES])

    @property
    def particles_(self) -> dict:
        """The particles now: ``state`` (N,), ``weight`` (N,), ``action_mean`` (N, n_a), ``sensor_free_mean`` (N, n_u) (copies)."""
        self._require_started()
        st = self._st
        return {"noise_path": view(st, _steps.OMEGA).copy(), "weight": view(st, _steps.WT).copy(),
                "theta_mean": view(st, _steps.M).copy()}
