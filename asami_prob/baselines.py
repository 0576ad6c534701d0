"""The simple models an engineer fits first, fitted directly on a log's raw readings against its commands.

Each baseline is fitted on training events and then predicts the readings of
any log two ways, as :func:`asami_prob.predict` does: a free run (simulation
from the log's commands and its first readings alone) and k time units ahead
(from the measured readings up to k earlier). They know nothing of sensor and
action models: a reading is their output, a command their input.

* :class:`Persistence`: the reading does not change. Free run: the first
  reading held; k ahead: the last reading at least k earlier.
* :class:`FOPDT`: first order plus dead time, dy/dt = -a y + b u(t - theta) + c
  (a >= 0, so that an integrating plant, a = 0, is included), fitted by
  ``scipy.optimize.least_squares`` on the free-run (output) error, for each
  dead time theta of a grid, the best kept.
* :class:`ARX`: y_i = sum_j a_j y_{i-j} + sum_j b_j u_{i-d-j+1} + c on the
  sequence of readings (u the command held at each reading), fitted by
  ``numpy.linalg.lstsq`` on the one-step equation error; free run by recursion
  on its own predictions.

All predictions are arrays with one entry per reading of the log (NaN where
none is made).
"""

from __future__ import annotations

import math

import numpy as np

from .log import held_commands
from .prediction import _events

__all__ = ["Persistence", "FOPDT", "ARX", "fit_baselines", "BASELINES"]


def _readings(events):
    t = np.asarray(events.t, dtype=float)
    obs = np.asarray(events.observation, dtype=float)
    command = np.asarray(events.command, dtype=float)
    mask = np.isfinite(obs)
    held = held_commands(command)
    first = held[np.isfinite(held)]
    fill = float(first[0]) if first.size else 0.0
    u_at = np.where(np.isfinite(held), held, fill)  # before the first command: as the first (rest)
    return t, command, u_at, t[mask], obs[mask], u_at[mask]


def _origins(t_obs, k):
    """Index of the last reading at least k earlier than each reading (-1: none)."""
    return np.searchsorted(t_obs, t_obs - k, side="right") - 1


def _initial(t_obs, obs, n: int = 5) -> float:
    """The value at the first reading of the line in time through the first n readings."""
    n = min(n, obs.size)
    if n < 3 or not np.ptp(t_obs[:n]) > 0:
        return float(np.mean(obs[:n]))
    slope, intercept = np.polyfit(t_obs[:n] - t_obs[0], obs[:n], 1)
    return float(intercept)


class Persistence:
    """The reading does not change (no parameters).

    Examples
    --------
    >>> from asami_prob import Events
    >>> ev = Events(np.arange(4.0), np.array([1.0, np.nan, np.nan, np.nan]), np.array([1.0, 2.0, 3.0, 4.0]))
    >>> free, ahead = Persistence().fit(ev).predict(ev, k=2.0)
    >>> free, ahead
    (array([1., 1., 1., 1.]), array([nan, nan,  1.,  2.]))
    """

    name = "persistence"

    def fit(self, events) -> "Persistence":
        return self

    def predict(self, log, k: float | None = None):
        _, _, _, t_obs, obs, _ = _readings(_events(log))
        free = np.full(obs.size, obs[0])
        if k is None:
            return free, None
        i = _origins(t_obs, k)
        ahead = np.where(i >= 0, obs[np.maximum(i, 0)], np.nan)
        return free, ahead


class FOPDT:
    """First order plus dead time: dy/dt = -a y + b u(t - theta) + c, a >= 0.

    Parameters
    ----------
    max_dead_time : float, optional
        The largest theta tried (time units); default 5 % of the training log's duration.
    n_dead_times : int
        Dead times tried, evenly from 0 to ``max_dead_time``.

    Attributes
    ----------
    a_, b_, c_, theta_ : float
        The fitted parameters (a in 1 / time unit; time constant 1 / a).

    Examples
    --------
    >>> from asami_prob import Events
    >>> t = np.arange(200.0)
    >>> u = np.where(t < 100, 1.0, 0.0)
    >>> y = np.empty(200); y[0] = 0.0
    >>> for i in range(1, 200): y[i] = y[i-1] + 0.1 * (2.0 * u[i-1] - y[i-1])   # a = 0.1 (Euler), b = 0.2
    >>> m = FOPDT(n_dead_times=1).fit(Events(t, u, y))
    >>> round(m.b_ / m.a_, 1)     # the static gain
    2.0
    """

    name = "FOPDT"

    def __init__(self, max_dead_time: float | None = None, n_dead_times: int = 11):
        self.max_dead_time = max_dead_time
        self.n_dead_times = n_dead_times

    @staticmethod
    def _simulate(params, theta, t_obs, u_func, y0, scale):
        a, b, c = params
        a = abs(a)
        dt = np.diff(t_obs)
        u = u_func(0.5 * (t_obs[:-1] + t_obs[1:]) - theta)
        decay = np.exp(-a * dt)
        gain = np.where(a * dt > 1e-12, -np.expm1(-a * dt) / max(a, 1e-300), dt)
        y = np.empty(t_obs.size)
        y[0] = y0
        drive = (b * u + c) * gain
        yv = y0
        dl, dr = decay.tolist(), drive.tolist()
        for i in range(dt.size):
            yv = yv * dl[i] + dr[i]
            y[i + 1] = yv
        return y

    def _u_func(self, t, u_at):
        def u_func(times):
            idx = np.searchsorted(t, times, side="right") - 1
            return np.where(idx >= 0, u_at[np.maximum(idx, 0)], u_at[0]) / self._u_scale

        return u_func

    def fit(self, events) -> "FOPDT":
        from scipy.optimize import least_squares

        t, _, u_at, t_obs, obs, _ = _readings(_events(events))
        if obs.size < 4:
            raise ValueError(f"FOPDT: {obs.size} training readings; at least 4 needed")
        self._u_scale = max(float(np.max(np.abs(u_at))), 1e-12)
        y_scale = max(float(np.std(obs)), 1e-12)
        duration = float(t_obs[-1] - t_obs[0])
        max_theta = 0.05 * duration if self.max_dead_time is None else float(self.max_dead_time)
        thetas = np.linspace(0.0, max_theta, max(1, int(self.n_dead_times)))
        u_func = self._u_func(t, u_at)
        rate = 1.0 / max(duration, 1e-12)
        best = None
        for theta in thetas:
            def residual(p):
                y = self._simulate(p[:3], theta, t_obs, u_func, p[3], y_scale)
                return (y - obs) / y_scale

            x0 = np.array([rate * 10, rate * y_scale, 0.0, obs[0]])
            try:
                sol = least_squares(residual, x0, x_scale=np.array([rate * 10, rate * y_scale, rate * y_scale, y_scale]),
                                    max_nfev=200)
            except (ValueError, FloatingPointError):
                continue
            cost = float(np.sum(sol.fun**2))
            if math.isfinite(cost) and (best is None or cost < best[0]):
                best = (cost, theta, sol.x)
        if best is None:
            raise ValueError("FOPDT: no fit converged")
        _, self.theta_, x = best
        self.a_, self.b_, self.c_ = abs(float(x[0])), float(x[1]) / self._u_scale, float(x[2])
        self._params = x[:3]
        return self

    def predict(self, log, k: float | None = None):
        t, _, u_at, t_obs, obs, _ = _readings(_events(log))
        u_func = self._u_func(t, u_at)
        with np.errstate(all="ignore"):
            free = self._simulate(self._params, self.theta_, t_obs, u_func, _initial(t_obs, obs), 1.0)
        if k is None:
            return free, None
        i = _origins(t_obs, k)
        ahead = np.full(obs.size, np.nan)
        has = np.flatnonzero(i >= 0)
        if has.size:  # from the measured reading at the origin, the model run to each target
            a, b, c = abs(self._params[0]), self._params[1], self._params[2]
            y = obs[i[has]].copy()
            lo, hi = t_obs[i[has]], t_obs[has]
            steps = int(np.max(has - i[has]))
            current = lo.copy()
            for s in range(1, steps + 1):  # advance each along the readings in between
                nxt_idx = np.minimum(i[has] + s, has)
                nxt = t_obs[nxt_idx]
                dt = nxt - current
                u = u_func(0.5 * (current + nxt) - self.theta_)
                decay = np.exp(-a * dt)
                gain = np.where(a * dt > 1e-12, -np.expm1(-a * dt) / max(a, 1e-300), dt)
                with np.errstate(all="ignore"):
                    y = y * decay + (b * u + c) * gain
                current = nxt
            ahead[has] = y
        return free, ahead


class ARX:
    """An ARX model on the sequence of readings, fitted by least squares.

    y_i = sum_{j=1..na} a_j y_{i-j} + sum_{j=1..nb} b_j u_{i-delay-j+1} + c,
    with u_i the command held at reading i (the readings taken as evenly spaced).

    Parameters
    ----------
    na, nb : int
        Orders of the output and input terms.
    delay : int
        Input delay in readings.

    Examples
    --------
    >>> from asami_prob import Events
    >>> rng = np.random.default_rng(0)
    >>> u = rng.uniform(-1, 1, 300); y = np.zeros(300)
    >>> for i in range(2, 300): y[i] = 1.5 * y[i-1] - 0.6 * y[i-2] + 0.3 * u[i-1]
    >>> m = ARX(na=2, nb=1, delay=1).fit(Events(np.arange(300.0), u, y))
    >>> np.round(m.coefficients_[:3], 6)
    array([ 1.5, -0.6,  0.3])
    """

    name = "ARX"

    def __init__(self, na: int = 2, nb: int = 2, delay: int = 1):
        self.na, self.nb, self.delay = int(na), int(nb), int(delay)

    @property
    def _lag(self) -> int:
        return max(self.na, self.delay + self.nb - 1)

    def _row(self, y, u, i):
        return np.r_[[y[i - j] for j in range(1, self.na + 1)],
                     [u[i - self.delay - j + 1] for j in range(1, self.nb + 1)], 1.0]

    def fit(self, events) -> "ARX":
        _, _, _, t_obs, obs, u = _readings(_events(events))
        lag = self._lag
        if obs.size < lag + self.na + self.nb + 2:
            raise ValueError(f"ARX: {obs.size} training readings are too few for na={self.na}, nb={self.nb}")
        rows = np.array([self._row(obs, u, i) for i in range(lag, obs.size)])
        self.coefficients_, *_ = np.linalg.lstsq(rows, obs[lag:], rcond=None)
        return self

    def _run(self, y, u, start, stop, measured):
        """Recursion from reading ``start`` to ``stop`` (exclusive), readings before ``start`` as given."""
        c = self.coefficients_.tolist()
        na, nb, d = self.na, self.nb, self.delay
        y = list(y)
        for i in range(start, stop):
            v = c[-1]
            for j in range(1, na + 1):
                v += c[j - 1] * y[i - j]
            for j in range(1, nb + 1):
                v += c[na + j - 1] * u[i - d - j + 1]
            y[i] = v
        return y

    def predict(self, log, k: float | None = None):
        _, _, _, t_obs, obs, u = _readings(_events(log))
        lag = self._lag
        u = u.tolist()
        free = np.full(obs.size, np.nan)
        if obs.size > lag:
            seed = list(obs[:lag]) + [0.0] * (obs.size - lag)
            with np.errstate(all="ignore"):
                try:
                    free[:] = self._run(seed, u, lag, obs.size, None)
                except OverflowError:
                    free[lag:] = np.inf
        else:
            free[:] = obs
        if k is None:
            return free, None
        origin = _origins(t_obs, k)
        ahead = np.full(obs.size, np.nan)
        y_meas = obs.tolist()
        for jdx in range(obs.size):
            i = origin[jdx]
            if i < lag - 1:
                continue
            y = y_meas[: i + 1] + [0.0] * (jdx - i)
            try:
                ahead[jdx] = self._run(y, u, i + 1, jdx + 1, None)[jdx]
            except OverflowError:
                ahead[jdx] = np.inf
        return free, ahead


#: The baselines :func:`fit_baselines` fits, by name.
BASELINES = ("persistence", "FOPDT", "ARX")


def fit_baselines(events, names=BASELINES) -> list:
    """The baselines fitted on ``events`` (a :class:`~asami_prob.Log` or Events); one that cannot be fitted is left out.

    Returns
    -------
    list of (name, fitted baseline or None, error message or None)
    """
    makers = {"persistence": Persistence, "FOPDT": FOPDT, "ARX": ARX}
    out = []
    for name in names:
        try:
            out.append((name, makers[name]().fit(events), None))
        except (ValueError, np.linalg.LinAlgError) as exc:
            out.append((name, None, str(exc)))
    return out
