"""Running the learned plant on a log: free-run simulation and k-steps-ahead prediction.

:func:`predict` takes learned models (a fitted estimator, or what
:func:`asami_prob.load_models` returns) and a log, and runs the learned plant

    dW/dt = A(C(t)) [+ D(W)],   reading = S^-1(W)

two ways, as system identification judges a model:

* **free run** (simulation): from an initial state taken from the log's first
  readings, driven by the log's commands alone; no later reading is used.
* **k steps ahead**: a Kalman filter with the models frozen runs over the
  log's readings; each reading is predicted from the filter's estimate at the
  last reading at least ``k`` time units earlier, integrated over the logged
  commands. ``k`` is in the log's unit of time.

Predicted states are mapped to predicted readings by inverting the sensor
model on a grid over the reading range it was learned on
(:func:`asami_prob.diagnostics.invert_sensor_on_grid`).

Nothing here reads a log's ``state`` column.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .log import Events, held_commands
from .log.runs import run_slices, run_starts_of
from .screening import second_difference_noise

__all__ = ["Plant", "Prediction", "predict", "plant_of", "reading_noise_estimate", "invert_sensor_on_grid", "INIT_READINGS",
           "split_runs"]

#: Points of the grid the sensor model is inverted on.
GRID = 1001
#: Readings whose line in time gives the free run's initial state.
INIT_READINGS = 5
#: Heun substeps per event interval when the plant has a drift model.
DRIFT_SUBSTEPS = 2
#: A predicted reading this many learned reading ranges away counts as non-finite (an overflow in all but name).
RUNAWAY = 1e3
#: The process-noise grid of the frozen filter: factors of q_0 (see :func:`predict`).
Q_FACTORS = 10.0 ** np.arange(-4.0, 4.5, 0.5)


@dataclass(frozen=True)
class Plant:
    """The learned plant: the models and the ranges they were learned on.

    Attributes
    ----------
    sensor_model, action_model : callable
        Reading -> state, command -> state rate (state units per time unit).
        Either may have ``std(x)`` (a Gaussian posterior).
    drift_model : callable or None
        State -> rate, or None.
    reading_range, command_range : (float, float)
        Where the models were learned (the sensor inverse is searched on the first).

    Examples
    --------
    >>> from asami_prob.models import Polynomial, LinearModel
    >>> s = LinearModel(Polynomial(1, domain=(0.0, 10.0)), 5.0, np.array([5.0]))  # S(o) = o
    >>> Plant(s, s, None, (0.0, 10.0), (0.0, 10.0)).sensor_model(np.array([2.0]))
    array([2.])
    """

    sensor_model: object
    action_model: object
    drift_model: object
    reading_range: tuple[float, float]
    command_range: tuple[float, float]


def _domain(model) -> tuple[float, float] | None:
    dom = getattr(getattr(model, "basis", None), "domain", None)
    return None if dom is None else (float(dom[0]), float(dom[1]))


def plant_of(models) -> Plant:
    """The :class:`Plant` of a fitted estimator, a :class:`~asami_prob.LearnedModels` or a Plant.

    Raises
    ------
    TypeError
        If ``models`` has no ``sensor_model`` and ``action_model``.
    ValueError
        If the estimator has not been fitted, or no reading range is known.
    """
    if isinstance(models, Plant):
        return models
    if not (hasattr(type(models), "sensor_model") or hasattr(models, "sensor_model")):
        raise TypeError(
            f"models must be a fitted estimator or what asami_prob.load_models returns, got {type(models).__name__}"
        )
    try:
        sensor, action = models.sensor_model, models.action_model
    except (AttributeError, RuntimeError, ValueError) as exc:
        raise ValueError(f"models: no sensor and action models yet (fit the estimator first): {exc}") from None
    if sensor is None or action is None:
        raise ValueError("models: no sensor and action models yet (fit the estimator first)")
    drift = None
    if hasattr(models, "get_params"):  # an estimator: a drift model only if built with one
        if models.get_params().get("drift") is not None:
            drift = models.drift_model
    else:
        drift = getattr(models, "drift_model", None)
    domains = getattr(models, "domains", None) or {}
    reading_range = domains.get("observation") or _domain(sensor)
    command_range = domains.get("command") or _domain(action)
    if reading_range is None:
        raise ValueError("models: the reading range the sensor model was learned on is not known")
    if command_range is None:
        command_range = (-math.inf, math.inf)
    return Plant(sensor, action, drift, tuple(map(float, reading_range)), tuple(map(float, command_range)))


@dataclass(frozen=True)
class Prediction:
    """What :func:`predict` returns. Every array has one entry per reading of the log, in order.

    Attributes
    ----------
    t : ndarray, shape (n,)
        The readings' times (the log's time unit).
    readings : ndarray, shape (n,)
        The measured readings.
    state, state_std : ndarray, shape (n,)
        Free run: the predicted state and its standard deviation (the initial
        state's uncertainty and the models' posterior, where they have one;
        0 for models without std). NaN before the free run's start.
    reading, reading_low, reading_high : ndarray, shape (n,)
        Free run: the predicted reading S^-1(state), and the readings at
        state -/+ 2 sqrt(state_std**2 + sensor std**2), widened by twice the
        reading noise in quadrature: an approximately 95 % band for a measured
        reading (as wide as the reading noise alone for models without std).
    k : float or None
        The horizon of the k-step prediction, time units.
    k_reading, k_state : ndarray, shape (n,)
        The reading (and state) predicted ``k`` ahead; NaN for the readings with
        no filter estimate at least ``k`` earlier.
    k_reading_low, k_reading_high : ndarray, shape (n,)
        Its band, as for the free run (with the filter's variance).
    start : float
        Time the free run starts at (the first reading after the first command,
        or the first reading).
    initial_state, initial_std : float
        The free run's initial state and its standard deviation.
    reading_noise : float
        The reading noise used (reading units; see :func:`reading_noise_estimate`).
    process_noise : float or None
        The frozen filter's process noise (state units squared per time unit).
    nis_mean : float or None
        The frozen filter's mean normalised innovation squared.
    n_nonfinite : int
        Predictions that should have been made (free run from ``start``, k-step
        where an origin exists) and are not finite numbers, or lie more than
        :data:`RUNAWAY` learned reading ranges away (the plant ran away).
    run : ndarray of int, shape (n,), or None
        A log of several runs: the run of each reading (0, 1, ...); each run has its own free
        run from its own first readings, and no k-step prediction crosses from one run into
        the next. None for a log of one run.

    Examples
    --------
    >>> from asami_prob.models import Polynomial, LinearModel
    >>> from asami_prob import Events
    >>> s = LinearModel(Polynomial(1, domain=(0.0, 10.0)), 5.0, np.array([5.0]))   # S(o) = o
    >>> a = LinearModel(Polynomial(1, domain=(-1.0, 1.0)), 0.0, np.array([1.0]))   # A(c) = c
    >>> t = np.arange(6.0)
    >>> ev = Events(t, np.r_[1.0, [np.nan] * 5], t + 1.0)
    >>> p = predict(Plant(s, a, None, (0.0, 10.0), (-1.0, 1.0)), ev)
    >>> np.round(p.reading, 6)
    array([1., 2., 3., 4., 5., 6.])
    """

    t: np.ndarray
    readings: np.ndarray
    state: np.ndarray
    state_std: np.ndarray
    reading: np.ndarray
    reading_low: np.ndarray
    reading_high: np.ndarray
    k: float | None
    k_state: np.ndarray | None
    k_reading: np.ndarray | None
    k_reading_low: np.ndarray | None
    k_reading_high: np.ndarray | None
    start: float
    initial_state: float
    initial_std: float
    reading_noise: float
    process_noise: float | None
    nis_mean: float | None

    n_nonfinite: int = 0
    run: np.ndarray | None = None

    @property
    def finite(self) -> bool:
        """Every prediction made (free run and k-step) is a finite number."""
        return self.n_nonfinite == 0


# ---- pieces -------------------------------------------------------------------------------------


def _events(log) -> Events:
    """The events of a Log (or anything with ``events()``), or Events as given (never its ``state``).

    :func:`asami_prob.estimators.base.as_events`, imported when called: ``import asami_prob``
    stays free of the estimators (and of scipy and filterpy).
    """
    from .estimators.base import as_events as events_of

    return events_of(log)


def invert_sensor_on_grid(sensor_model, low: float, high: float, states, near, n: int = GRID) -> np.ndarray:
    """Readings o with S(o) = w, found on a grid of ``n`` readings over [low, high].

    Between grid points S is taken linear. Where S is not monotone, the
    crossing nearest ``near`` (the current reading) is taken; where w lies
    beyond S's values on the grid, the inverse is extrapolated linearly
    from the end whose value is nearer.

    Parameters
    ----------
    sensor_model : callable
        Readings, shape (n,), to states, shape (n,).
    low, high : float
        The reading range.
    states : array_like, shape (m,)
    near : array_like, shape (m,)
        A reading near each wanted one (used where S is not monotone).

    Returns
    -------
    ndarray, shape (m,)

    Examples
    --------
    >>> invert_sensor_on_grid(lambda o: 2.0 * o, 0.0, 10.0, [4.0, 30.0], near=[0.0, 0.0])
    array([ 2., 15.])
    """
    o = np.linspace(low, high, n)
    s = np.asarray(sensor_model(o), dtype=float)
    w = np.atleast_1d(np.asarray(states, dtype=float))
    near = np.broadcast_to(np.asarray(near, dtype=float), w.shape)
    ds = np.diff(s)
    step = o[1] - o[0]
    slope_low, slope_high = ds[0] / step, ds[-1] / step

    def extrapolate(wv):
        with np.errstate(all="ignore"):  # a state far beyond S's values extrapolates to +-inf, not a warning
            use_low = np.abs(wv - s[0]) <= np.abs(wv - s[-1])
            out = np.where(use_low, o[0] + (wv - s[0]) / slope_low, o[-1] + (wv - s[-1]) / slope_high)
        return np.where(np.isfinite(out), out, np.where(use_low, o[0], o[-1]))

    if np.all(ds > 0) or np.all(ds < 0):
        order = slice(None) if ds[0] > 0 else slice(None, None, -1)
        out = np.interp(w, s[order], o[order])
        beyond = (w < s.min()) | (w > s.max())
        out[beyond] = extrapolate(w[beyond])
        return out
    out = np.empty(w.size)
    for start in range(0, w.size, 256):  # chunks keep the (chunk, n) arrays small
        part = slice(start, start + 256)
        d = s[None, :] - w[part, None]
        d0, d1 = d[:, :-1], d[:, 1:]
        cross = (d0 == 0) | (np.sign(d0) != np.sign(d1))
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(d0 == d1, 0.0, d0 / (d0 - d1))
        pos = o[None, :-1] + frac * step
        dist = np.where(cross, np.abs(pos - near[part, None]), np.inf)
        best = np.argmin(dist, axis=1)
        rows = np.arange(best.size)
        found = np.isfinite(dist[rows, best])
        chunk = pos[rows, best]
        chunk[~found] = extrapolate(w[part][~found])
        out[part] = chunk
    return out




def _std(model, x: np.ndarray) -> np.ndarray:
    """The model's posterior std at x, 0 without one (or where it is not finite)."""
    f = getattr(model, "std", None)
    if f is None:
        return np.zeros(np.shape(x))
    out = np.asarray(f(x), dtype=float)
    return np.where(np.isfinite(out), out, 0.0)


def _covariance(model):
    cov = getattr(model, "covariance", None)
    return None if cov is None else np.asarray(cov, dtype=float)


def _design(model, x: np.ndarray) -> np.ndarray:
    """[1, phi(x)], shape (len(x), 1 + p)."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    return np.column_stack([np.ones(x.size), model.basis.features(x)])


def reading_noise_estimate(t, observation, command) -> float:
    """The reading noise sigma_o of a log, model-free: from second differences under one held command.

    For three consecutive readings o_1, o_2, o_3 under one command, with the
    state smooth over them, o_1 - 2 o_2 + o_3 has variance about 6 sigma_o**2; a
    robust scale (1.4826 MAD) of these over the log, divided by sqrt(6). When
    that is 0 (readings quantised more coarsely than their noise), the
    quantisation's own sigma, step / sqrt(12), with the step the smallest
    nonzero difference between readings.

    Parameters
    ----------
    t, observation, command : array_like, shape (n,)
        The log's events (NaN = absent).

    Returns
    -------
    float
        Reading units; positive (a tiny fraction of the reading range when the
        readings never vary).
    """
    t = np.asarray(t, dtype=float)
    obs = np.asarray(observation, dtype=float)
    held = held_commands(command)
    mask = ~np.isnan(obs)
    o = obs[mask]
    segment = np.where(np.isnan(held[mask]), -np.inf, held[mask])
    # a new run of the held value starts at each command event
    change = np.cumsum(~np.isnan(np.asarray(command, dtype=float)))[mask]
    if o.size >= 3:
        same = (change[2:] == change[:-2]) & (segment[2:] == segment[:-2])
        d2 = (o[2:] - 2.0 * o[1:-1] + o[:-2])[same]
    else:
        d2 = np.zeros(0)
    sigma = second_difference_noise(d2)  # 0.0 for fewer than 3
    if sigma > 0:
        return sigma
    steps = np.abs(np.diff(np.unique(o))) if o.size > 1 else np.zeros(0)
    steps = steps[steps > 0]
    if steps.size:
        return float(steps.min()) / math.sqrt(12.0)
    return max(abs(float(o[0])) if o.size else 1.0, 1.0) * 1e-9


class _Rates:
    """The plant's rate dW/dt = A(C) [+ D(W)] and its integrals over a log's events."""

    def __init__(self, plant: Plant, t: np.ndarray, command: np.ndarray):
        self.plant = plant
        self.t = t
        held = held_commands(command)
        self.known = ~np.isnan(held)
        self.held = held
        rate = np.zeros(t.size)  # before the first command: at rest
        with np.errstate(all="ignore"):
            rate[self.known] = np.asarray(plant.action_model(held[self.known]), dtype=float)
        self.rate = rate
        self.cumulative = np.concatenate([[0.0], np.cumsum(np.diff(t) * rate[:-1])])
        cov = _covariance(plant.action_model)
        self.action_cov = cov
        if cov is not None:  # int [1, phi(C)] ds: the sensitivity of the state to A's coefficients
            g = np.zeros((t.size, cov.shape[0]))
            g[self.known] = _design(plant.action_model, held[self.known])
            self.g = g
            self.cumulative_g = np.vstack([np.zeros((1, g.shape[1])), np.cumsum(np.diff(t)[:, None] * g[:-1], axis=0)])

    def integral(self, a, b):
        """int_a^b A(C) ds (exact: the command is held between events)."""
        return np.interp(b, self.t, self.cumulative) - np.interp(a, self.t, self.cumulative)

    def integral_g(self, a, b):
        a, b = np.atleast_1d(a), np.atleast_1d(b)
        cols = [np.interp(b, self.t, c) - np.interp(a, self.t, c) for c in self.cumulative_g.T]
        return np.column_stack(cols)

    def advance(self, w, a, b):
        """The states at times b from states w at times a (arrays of one shape)."""
        drift = self.plant.drift_model
        if drift is None:
            return w + self.integral(a, b)
        steps = DRIFT_SUBSTEPS
        h_total = b - a
        for s in range(steps):  # Heun's rule, A's part exact on each substep
            lo = a + h_total * (s / steps)
            hi = a + h_total * ((s + 1) / steps)
            h = hi - lo
            da = self.integral(lo, hi)
            with np.errstate(all="ignore"):
                k1 = np.asarray(drift(np.atleast_1d(w)), dtype=float).reshape(np.shape(w))
                k2 = np.asarray(drift(np.atleast_1d(w + da + h * k1)), dtype=float).reshape(np.shape(w))
                w = w + da + 0.5 * h * (k1 + k2)
        return w


def _reading_band(plant: Plant, w, var, sigma_o, near):
    """Predicted reading and its 2-sigma band (state variance ``var`` plus the sensor's std, plus sigma_o)."""
    low, high = plant.reading_range
    w = np.asarray(w, dtype=float)
    ok = np.isfinite(w)
    reading = np.full(w.shape, np.nan)
    lo_band = np.full(w.shape, np.nan)
    hi_band = np.full(w.shape, np.nan)
    if not ok.any():
        return reading, lo_band, hi_band
    wv, near = w[ok], np.broadcast_to(near, w.shape)[ok]
    with np.errstate(all="ignore"):
        return _band_of(plant, w, ok, wv, near, var, sigma_o, reading, lo_band, hi_band)


def _band_of(plant, w, ok, wv, near, var, sigma_o, reading, lo_band, hi_band):
    low, high = plant.reading_range
    o = invert_sensor_on_grid(plant.sensor_model, low, high, wv, near)
    s_std = _std(plant.sensor_model, o)
    sd = np.sqrt(np.maximum(np.asarray(var, dtype=float)[ok], 0.0) + s_std**2)
    a = invert_sensor_on_grid(plant.sensor_model, low, high, wv - 2.0 * sd, o)
    b = invert_sensor_on_grid(plant.sensor_model, low, high, wv + 2.0 * sd, o)
    half = np.sqrt((0.5 * np.abs(b - a)) ** 2 + (2.0 * sigma_o) ** 2)
    centre = 0.5 * (a + b)
    reading[ok], lo_band[ok], hi_band[ok] = o, centre - half, centre + half
    return reading, lo_band, hi_band


def _runaway(plant: Plant, readings) -> np.ndarray:
    """Predicted readings that are not finite, or more than :data:`RUNAWAY` reading ranges beyond the learned one."""
    low, high = plant.reading_range
    width = max(high - low, 1e-300)
    with np.errstate(all="ignore"):
        return ~np.isfinite(readings) | (np.abs(readings - 0.5 * (low + high)) > RUNAWAY * width)


def _initial_state(plant: Plant, t_obs, states, n: int):
    """The state at t_obs[0] from the least-squares line in time through the first ``n`` S(o)."""
    n = min(n, t_obs.size)
    x, y = t_obs[:n] - t_obs[0], states[:n]
    if n < 3 or not np.ptp(x) > 0:
        return float(np.mean(y)), float(np.std(y) / math.sqrt(n)) if n > 1 else 0.0
    design = np.column_stack([np.ones(n), x])
    beta, *_ = np.linalg.lstsq(design, y, rcond=None)
    resid = y - design @ beta
    sigma2 = float(resid @ resid) / (n - 2)
    cov = sigma2 * np.linalg.inv(design.T @ design)
    return float(beta[0]), math.sqrt(max(float(cov[0, 0]), 0.0))


def _scalar(model):
    """A fast float -> float form of a model (its ``value_one`` where it has one)."""
    one = getattr(model, "value_one", None)
    if one is not None:
        return one
    return lambda x: float(np.asarray(model(np.array([x])), dtype=float)[0])


def _filter(plant: Plant, rates: _Rates, t_obs, z, r, q):
    """The frozen-model Kalman filter: posterior (state, variance) at each reading, NIS and innovation variance.

    Prediction: w <- w + int A ds [+ int D(w) ds, Heun], P <- P exp(2 D'(w) dt) + q dt.
    Update with the pseudo-measurement z = S(o) of w, noise variance r (per reading):
    S = P + r, K = P / S, w <- w + K (z - w), P <- (1 - K) P.
    """
    n = t_obs.size
    w_post = np.full(n, np.nan)
    p_post = np.full(n, np.nan)
    nis = np.full(n, np.nan)
    s_var = np.full(n, np.nan)
    w, p = float(z[0]), float(r[0])
    w_post[0], p_post[0] = w, p
    dts = np.diff(t_obs).tolist()
    zs, rs = z.tolist(), r.tolist()
    drift = plant.drift_model
    if drift is None:
        increments = rates.integral(t_obs[:-1], t_obs[1:]).tolist()
    else:
        steps = DRIFT_SUBSTEPS
        bounds = t_obs[:-1, None] + np.diff(t_obs)[:, None] * (np.arange(steps + 1)[None, :] / steps)
        parts = rates.integral(bounds[:, :-1], bounds[:, 1:]).tolist()
        f = _scalar(drift)
    with np.errstate(all="ignore"):
        for i in range(1, n):
            dt = dts[i - 1]
            try:
                if drift is None:
                    w = w + increments[i - 1]
                else:
                    h = dt / steps
                    for da in parts[i - 1]:
                        k1 = f(w)
                        k2 = f(w + da + h * k1)
                        w = w + da + 0.5 * h * (k1 + k2)
                    eps = 1e-6 * max(1.0, abs(w))
                    p = p * math.exp(min(2.0 * (f(w + eps) - f(w - eps)) / (2 * eps) * dt, 50.0))
            except OverflowError:
                break
            p = p + q * dt
            s = p + rs[i]
            if not (math.isfinite(w) and math.isfinite(s) and s > 0):
                break
            y = zs[i] - w
            gain = p / s
            nis[i], s_var[i] = y * y / s, s
            w = w + gain * y
            p = (1.0 - gain) * p
            w_post[i], p_post[i] = w, p
    return w_post, p_post, nis, s_var


def _free_run_with_drift(plant, rates, t_obs, first, w0, p0, cov, state, var):
    """Fill ``state`` and ``var`` from reading ``first`` on: dW/dt = A(C) + D(W), and W's variance.

    The variance is p0 times exp(2 int D'(W) ds) (the initial state's spread carried by
    the drift) plus g' Cov_A g, g the sensitivity of W to A's coefficients:
    dg/dt = D'(W) g + [1, phi(C)].
    """
    steps = DRIFT_SUBSTEPS
    f = _scalar(plant.drift_model)
    times = t_obs[first:]
    if times.size < 2:
        return
    bounds = times[:-1, None] + np.diff(times)[:, None] * (np.arange(steps + 1)[None, :] / steps)
    parts = rates.integral(bounds[:, :-1], bounds[:, 1:]).tolist()
    if cov is not None:
        g_parts = np.stack([rates.integral_g(bounds[:, j], bounds[:, j + 1]) for j in range(steps)], axis=1)
        sens = np.zeros(cov.shape[0])
    dts = np.diff(times).tolist()
    w, log_growth = float(w0), 0.0
    with np.errstate(all="ignore"):
        for i, dt in enumerate(dts):
            h = dt / steps
            try:
                for j, da in enumerate(parts[i]):
                    eps = 1e-6 * max(1.0, abs(w))
                    slope = (f(w + eps) - f(w - eps)) / (2 * eps)
                    k1 = f(w)
                    k2 = f(w + da + h * k1)
                    w = w + da + 0.5 * h * (k1 + k2)
                    log_growth += 2.0 * slope * h
                    if cov is not None:
                        sens = sens * math.exp(min(slope * h, 50.0)) + g_parts[i, j]
            except OverflowError:
                w = math.inf
            state[first + i + 1] = w
            if not math.isfinite(w):
                state[first + i + 1 :] = w if not math.isnan(w) else math.inf
                var[first + i + 1 :] = math.inf
                return
            v = p0 * math.exp(min(log_growth, 700.0))
            if cov is not None:
                v += float(sens @ cov @ sens)
            var[first + i + 1] = v


def _log_likelihood(nis, s_var):
    ok = np.isfinite(nis) & np.isfinite(s_var) & (s_var > 0)
    if not ok.any():
        return -math.inf
    return float(-0.5 * np.sum(nis[ok] + np.log(s_var[ok]))) - 0.5 * 1e6 * float(np.count_nonzero(~ok))


def split_runs(events, starts) -> list[Events]:
    """The events of each run (:func:`asami_prob.log.runs.run_slices`), each run's first event given the command
    held at its start when it has none (the command goes on, as in ``fit``)."""
    t, command, observation = (np.asarray(a, dtype=float) for a in (events.t, events.command, events.observation))
    held = held_commands(command)
    out = []
    for part in run_slices(starts, t.size):
        c = command[part].copy()
        if part.start > 0 and np.isnan(c[0]):
            c[0] = held[part.start - 1]
        out.append(Events(t[part], c, observation[part]))
    return out


def _predict_runs(models, runs, k, reading_noise, process_noise, init_readings) -> Prediction:
    """:func:`predict` run by run, one :class:`Prediction` of them all (the first run's scalars; q of the longest)."""
    counts = [int(np.count_nonzero(np.isfinite(r.observation))) for r in runs]
    if max(counts) < 2:
        raise ValueError(f"log: no run has 2 readings ({counts}); prediction needs at least 2 in a run")
    longest = int(np.argmax(counts))
    first = predict(models, runs[longest], k, reading_noise=reading_noise, process_noise=process_noise,
                    init_readings=init_readings)
    options = dict(reading_noise=first.reading_noise, process_noise=first.process_noise, init_readings=init_readings)
    parts = [first if j == longest else (predict(models, r, k, **options) if n >= 2 else None)
             for j, (r, n) in enumerate(zip(runs, counts))]
    names = ["state", "state_std", "reading", "reading_low", "reading_high"] + (
        ["k_state", "k_reading", "k_reading_low", "k_reading_high"] if k is not None else [])
    arrays = {name: [] for name in ["t", "readings"] + names}
    for r, n, part in zip(runs, counts, parts):
        seen = np.isfinite(r.observation)
        arrays["t"].append(np.asarray(r.t, dtype=float)[seen])
        arrays["readings"].append(np.asarray(r.observation, dtype=float)[seen])
        for name in names:
            arrays[name].append(np.full(n, np.nan) if part is None else getattr(part, name))
    made = [p for p in parts if p is not None]
    nis = [(p.nis_mean, c) for p, c in zip(parts, counts) if p is not None and p.nis_mean is not None]
    lead = made[0]
    return Prediction(
        **{name: np.concatenate(v) for name, v in arrays.items()}, k=k,
        **({} if k is not None else dict(k_state=None, k_reading=None, k_reading_low=None, k_reading_high=None)),
        start=lead.start, initial_state=lead.initial_state, initial_std=lead.initial_std,
        reading_noise=first.reading_noise, process_noise=first.process_noise,
        nis_mean=float(sum(m * c for m, c in nis) / sum(c for _, c in nis)) if nis else None,
        n_nonfinite=int(sum(p.n_nonfinite for p in made)),
        run=np.concatenate([np.full(n, j) for j, n in enumerate(counts)]),
    )


def predict(models, log, k: float | None = None, *, reading_noise: float | None = None,
            process_noise: float | None = None, init_readings: int = INIT_READINGS, runs=None) -> Prediction:
    """Run the learned plant on a log: free run from its commands alone, and k steps ahead.

    Parameters
    ----------
    models : fitted estimator, LearnedModels or Plant
        A fitted :class:`~asami_prob.estimators.KalmanASAMI`,
        :class:`~asami_prob.estimators.ClassicASAMI` (or any estimator with
        ``sensor_model``, ``action_model``; a ``drift_model`` if built with
        ``drift``), or what :func:`asami_prob.load_models` returns.
    log : Log or Events
        Any log of the same machine (the one fitted on, or one held out).
        Only its times, commands and readings are read.
    k : float, optional
        The k-step horizon in the log's unit of time; None: no k-step prediction.
    reading_noise : float, optional
        sigma_o in reading units; default :func:`reading_noise_estimate` of the log.
    process_noise : float, optional
        The frozen filter's q (state units squared per time unit); default: the
        value of the grid q_0 * 10**(-4..4 in half decades) that maximises the
        Gaussian likelihood of the filter's one-step innovations on this log,
        q_0 = (sigma_o S'(median reading))**2 / (median reading interval).
    init_readings : int
        The free run's initial state is the value, at the first reading, of the
        least-squares line in time through S(o) of the first ``init_readings``
        readings (from the first command on: the state before the first command is
        at rest; with fewer than 3 readings, their mean S(o)). Its standard deviation
        is the line's at that point.
    runs : array_like, optional
        A run label per event, as a log's ``segment`` column (default: the log's own). A log of
        several runs is predicted run by run (:attr:`Prediction.run`): each free run starts from
        its run's first readings, no k-step prediction crosses into the next run, the reading
        noise is the longest run's estimate and the frozen filter's q the value chosen on it.

    Returns
    -------
    Prediction

    Raises
    ------
    ValueError
        For a log with fewer than 2 readings, a k that is not positive, a
        reading_noise or process_noise that is not positive, or models not fitted.
    TypeError
        For ``models`` of another kind.

    Notes
    -----
    Free run: without a drift model the state is w_0 + int A(C) ds, exact for the
    held commands; with one, Heun's rule on :data:`DRIFT_SUBSTEPS` substeps per
    event interval. The band: var W = initial var + g' Cov_A g, g = int [1, phi(C)] ds
    (propagated through the drift's Jacobian), where the action model has a
    covariance. The k-step prediction starts from the frozen filter's posterior,
    not the estimator's own history, so that held-out logs and loaded models
    are treated alike.
    """
    plant = plant_of(models)
    events = _events(log)
    starts = run_starts_of(log, runs, len(events.t))
    if starts.size > 1:
        return _predict_runs(plant, split_runs(events, starts), k, reading_noise, process_noise, init_readings)
    if not (isinstance(init_readings, (int, np.integer)) and init_readings >= 1):
        raise ValueError(f"init_readings must be a positive integer, got {init_readings!r}")
    if k is not None:
        k = float(k)
        if not (math.isfinite(k) and k > 0):
            raise ValueError(f"k must be a positive time (the log's time unit), got {k!r}")
    t = np.asarray(events.t, dtype=float)
    command = np.asarray(events.command, dtype=float)
    observation = np.asarray(events.observation, dtype=float)
    mask = np.isfinite(observation)
    io = np.flatnonzero(mask)
    if io.size < 2:
        raise ValueError(f"log: {io.size} reading(s); prediction needs at least 2")
    t_obs, obs = t[io], observation[io]
    if reading_noise is None:
        sigma_o = reading_noise_estimate(t, np.where(mask, observation, np.nan), command)
    else:
        sigma_o = float(reading_noise)
        if not (math.isfinite(sigma_o) and sigma_o > 0):
            raise ValueError(f"reading_noise must be a positive number, got {reading_noise!r}")
    rates = _Rates(plant, t, command)
    with np.errstate(all="ignore"):
        z = np.asarray(plant.sensor_model(obs), dtype=float)
    # S'(o) for the pseudo-measurement's noise: sigma_W = |S'(o)| sigma_o (plus the sensor's own std)
    d = max(sigma_o, 1e-9 * max(1.0, float(np.max(np.abs(obs)))))
    with np.errstate(all="ignore"):
        slope = (np.asarray(plant.sensor_model(obs + d), dtype=float) - np.asarray(plant.sensor_model(obs - d), dtype=float)) / (2 * d)
    r = (slope * sigma_o) ** 2 + _std(plant.sensor_model, obs) ** 2
    r = np.where(np.isfinite(r) & (r > 0), r, np.nanmax(np.r_[r[np.isfinite(r)], 1e-300]))

    # free run
    first_command = t[~np.isnan(command)][0] if np.any(~np.isnan(command)) else t[0]
    start_index = int(np.searchsorted(t_obs, first_command, side="left"))
    start_index = min(start_index, t_obs.size - 1)
    w0, w0_std = _initial_state(plant, t_obs[start_index:], z[start_index:], init_readings)
    start = float(t_obs[start_index])
    state = np.full(t_obs.size, np.nan)
    var = np.full(t_obs.size, np.nan)
    cov = rates.action_cov
    later = t_obs[start_index:]
    with np.errstate(all="ignore"):
        if plant.drift_model is None:
            state[start_index:] = w0 + rates.integral(np.full(later.size, start), later)
            var[start_index:] = w0_std**2
            if cov is not None:
                g = rates.integral_g(np.full(later.size, start), later)
                var[start_index:] += np.einsum("ij,jk,ik->i", g, cov, g)
        else:  # sequential, reading to reading: Heun's rule, A's part exact on each substep
            state[start_index], var[start_index] = w0, w0_std**2
            _free_run_with_drift(plant, rates, t_obs, start_index, w0, w0_std**2, cov, state, var)
    near = np.full(t_obs.size, obs[start_index])
    reading, reading_low, reading_high = _reading_band(plant, state, np.nan_to_num(var, nan=0.0), sigma_o, near)
    reading[np.isnan(state)] = np.nan
    state_std = np.sqrt(np.maximum(var, 0.0))

    n_bad = int(np.count_nonzero(_runaway(plant, reading[start_index:])))

    # k steps ahead, from the frozen filter
    k_state = k_reading = k_low = k_high = None
    q_used = nis_mean = None
    if k is not None or process_noise is not None:
        if process_noise is None:
            interval = float(np.median(np.diff(t_obs))) if t_obs.size > 1 else 1.0
            interval = interval if interval > 0 else 1.0
            q0 = float(np.median(r)) / interval
            best = None
            for factor in Q_FACTORS:
                w_post, p_post, nis, s_var = _filter(plant, rates, t_obs, z, r, q0 * factor)
                score = _log_likelihood(nis, s_var)
                if best is None or score > best[0]:
                    best = (score, q0 * factor, w_post, p_post, nis)
            _, q_used, w_post, p_post, nis = best
        else:
            q_used = float(process_noise)
            if not (math.isfinite(q_used) and q_used > 0):
                raise ValueError(f"process_noise must be a positive number, got {process_noise!r}")
            w_post, p_post, nis, _ = _filter(plant, rates, t_obs, z, r, q_used)
        finite_nis = nis[np.isfinite(nis)]
        nis_mean = float(finite_nis.mean()) if finite_nis.size else None
    if k is not None:
        origin = np.searchsorted(t_obs, t_obs - k, side="right") - 1  # the last reading at least k earlier
        has = origin >= 0
        k_state = np.full(t_obs.size, np.nan)
        k_var = np.full(t_obs.size, np.nan)
        if has.any():
            o_idx = origin[has]
            with np.errstate(all="ignore"):
                w_k = rates.advance(w_post[o_idx].copy(), t_obs[o_idx], t_obs[has])
            k_state[has] = w_k
            k_var[has] = p_post[o_idx] + q_used * (t_obs[has] - t_obs[o_idx])
            if cov is not None and plant.drift_model is None:
                g = rates.integral_g(t_obs[o_idx], t_obs[has])
                k_var[has] += np.einsum("ij,jk,ik->i", g, cov, g)
        k_reading, k_low, k_high = _reading_band(plant, k_state, np.nan_to_num(k_var, nan=0.0), sigma_o,
                                                 np.where(has, obs[np.maximum(origin, 0)], obs))
        k_reading[np.isnan(k_state) & ~has] = np.nan
        n_bad += int(np.count_nonzero(has & _runaway(plant, k_reading)))
    return Prediction(
        t=t_obs, readings=obs, state=state, state_std=state_std, reading=reading,
        reading_low=reading_low, reading_high=reading_high, k=k, k_state=k_state, k_reading=k_reading,
        k_reading_low=k_low, k_reading_high=k_high, start=start, initial_state=w0, initial_std=w0_std,
        reading_noise=float(sigma_o), process_noise=q_used, nis_mean=nis_mean, n_nonfinite=n_bad,
    )
