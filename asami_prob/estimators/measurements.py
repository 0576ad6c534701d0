"""How one reading updates the Kalman estimator: the measurement models, as strategies.

Each strategy implements the small :class:`Measurement` interface; the filter
(:class:`~asami_prob.estimators.KalmanASAMI`) calls ``update`` at each reading,
after the prediction, and reads ``rejected`` after it.

* :class:`PseudoMeasurement` (``measurement="state"``): the reading gives
  0 = S(obs) - W + e, e ~ N(0, r), linear in the augmented state; the filter is
  then the exact recursive solution of one weighted least-squares problem.
* :class:`ReadingMeasurement` (``measurement="reading"``): the reading itself,
  obs = S^{-1}(W) + n, n ~ N(0, sigma_o**2), linearised about the predicted
  reading (an extended Kalman update), once the filter predicts the reading
  more precisely than a reading tells; the pseudo-measurement before that and
  wherever the reading update does not apply.

Within the strategies, symbols follow the module docstring of
:mod:`asami_prob.estimators.kalman`.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from ..models.regressions import constant_and_features
from .kernels.jit import readable
from .kernels.kalman import triple_term
from .layout import StateLayout

__all__ = ["Measurement", "PseudoMeasurement", "ReadingMeasurement", "ReadingNoise", "invert_sensor"]


class Measurement(Protocol):
    """One reading's update of the filter.

    Attributes
    ----------
    rejected : (float, float) or None
        After an update: the innovation and its variance of a reading the
        strategy refused (the robust gate), else None.

    Methods
    -------
    update(kf, layout, t, observation, row, s) -> bool
        Update ``kf`` (a filterpy ``KalmanFilter`` over x = [W, u, a] laid out
        as ``layout``) with the reading ``observation`` taken at ``t`` seconds
        since the run began; ``row`` is [1, psi(observation)] and ``s`` the
        predicted sensor coefficients. Returns True when the reading itself
        was the measurement, False for the pseudo-measurement.
    """

    rejected: tuple | None

    def update(self, kf, layout: StateLayout, t: float, observation: float, row, s) -> bool: ...


class PseudoMeasurement:
    """The linear pseudo-measurement 0 = S(obs) - W + e, e ~ N(0, r**2), r = ``noise.r`` now.

    With s = s_p + N u it reads -[1, psi(obs)] . s_p = [1, psi(obs)] N u - W + e.
    ``noise`` is the estimator's :class:`~asami_prob.estimators.noise.NoiseSettings`. With a
    ``gate`` (the robust option), an update whose innovation exceeds ``gate`` standard deviations
    is not made; ``rejected`` then holds its innovation and variance.
    """

    def __init__(self, noise, gate: float | None = None):
        self.noise = noise
        self.gate = gate
        self.rejected = None  # (innovation, its variance) of a reading the gate refused, else None

    def update(self, kf, layout: StateLayout, t: float, observation: float, row, s) -> bool:
        h = np.zeros((1, kf.dim_x))
        h[0, 0] = -1.0  # -W
        h[0, layout.iu] = row @ layout.null  # + psi . N u
        z = np.array([[-(row @ layout.offset)]])  # = -psi . s_p
        r = self.noise.r
        self.rejected = None
        if self.gate is not None and self.noise.gate_open():  # robust: beyond `gate` sigmas, not used
            y = float(z[0, 0] - h[0] @ kf.x[:, 0])
            variance = float(h[0] @ kf.P @ h[0]) + r * r
            if y * y > self.gate**2 * variance:
                self.rejected = (y, variance)
                return False
        kf.update(z, R=np.array([[r * r]]), H=h)
        return False


#: The residual of a reading triple, the kernels' step run uncompiled (one source for both).
_triple_term = readable(triple_term)


class ReadingNoise:
    """Running estimate of the reading noise from triples of consecutive readings under one command.

    For readings (t_0, o_0), (t_1, o_1), (t_2, o_2) the residual of o_1 from the
    straight line through the other two, e = o_1 - (alpha o_0 + beta o_2) with
    alpha = (t_2 - t_1) / (t_2 - t_0), beta = (t_1 - t_0) / (t_2 - t_0), is free of
    any state moving at constant speed and has variance sigma**2 (1 + alpha**2 +
    beta**2) for independent noise of variance sigma**2. The estimate is the mean
    of e**2 / (1 + alpha**2 + beta**2) (it includes quantisation). Triples never
    span a command change (:meth:`break_run`). Fewer than ``minimum`` triples
    give no estimate (NaN).

    Examples
    --------
    >>> noise = ReadingNoise(minimum=1)
    >>> for t, o in [(0.0, 1.0), (1.0, 3.0), (2.0, 3.0)]:
    ...     noise.add(t, o)
    >>> round(noise.std(), 6)   # e = 3 - 2 = 1, over 1 + 1/4 + 1/4
    0.816497
    """

    def __init__(self, minimum: int = 20, clip: float | None = None):
        self.minimum = minimum
        self.clip = clip  # robust: each normalised e**2 counted as at most clip**2 times the running estimate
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
                term = _triple_term(t0, o0, t1, o1, t2, o2)  # e**2 / (1 + alpha**2 + beta**2), the kernels' step
                if self.clip is not None and self.count >= self.minimum:
                    term = min(term, self.clip**2 * self._sum / self.count)
                self._sum += term
                self.count += 1

    def std(self) -> float:
        return math.sqrt(self._sum / self.count) if self.count >= self.minimum else math.nan


def sensor_slope(sensor, s: np.ndarray, o: float, eps: float) -> float:
    """S'(o) by a central difference with step ``eps`` (exact for quadratics; for a cubic the error is
    S'''(o) eps**2 / 6, about 1e-12 of the domain's scale at eps = 1e-6 of its width; rounding, ~1e-10, dominates)."""
    return float((constant_and_features(sensor, o + eps) - constant_and_features(sensor, o - eps)) @ s) / (2.0 * eps)


def invert_sensor(sensor, s: np.ndarray, w: float, start: float, eps: float):
    """o with S(o) = w by Newton's method from ``start``; None if it fails or leaves the domain.

    At most 12 steps: where Newton oscillates (it can, near an inflection), None is returned even if
    a root exists, and the caller falls back to the pseudo-measurement for that reading.

    Parameters
    ----------
    sensor : Basis
        The sensor basis; S(o) = [1, psi(o)] . s.
    s : ndarray, shape (1 + p,)
    w : float
        The state to invert.
    start : float
        First guess (the reading).
    eps : float
        Step of the central difference for S'.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> basis = Polynomial(1, domain=(0.0, 10.0))   # psi(o) = (o - 5) / 5
    >>> o = invert_sensor(basis, np.array([1.0, 3.0]), 2.5, start=5.0, eps=1e-5)
    >>> round(o, 9)   # 1 + 3 (o - 5) / 5 = 2.5
    7.5
    """
    low, high = sensor.domain
    width = high - low
    o = start
    for _ in range(12):
        slope = sensor_slope(sensor, s, o, eps)
        if slope == 0.0:
            return None
        step = (float(constant_and_features(sensor, o) @ s) - w) / slope
        o -= step
        if not (low - 0.5 * width < o < high + 0.5 * width):
            return None
        if abs(step) < 1e-10 * width:
            return o
    return None


class ReadingMeasurement:
    """The reading itself as the measurement, obs = S^{-1}(W) + n, n ~ N(0, sigma_o**2), linearised.

    By the implicit function theorem on S(o(W, s); s) = W, the predicted
    reading o_hat = S^{-1}(W_hat) moves by dW / S'(o_hat) with W and by
    -[1, psi(o_hat)] ds / S'(o_hat) with the sensor coefficients. The features
    are evaluated at o_hat, not at the noisy reading, which is what removes
    the errors-in-variables bias of the pseudo-measurement. The
    pseudo-measurement (``fallback``) is used instead where the reading update
    does not apply: no reading-noise estimate yet, no inverse of S near the
    reading, S not monotonic there like the pinned secant, a prediction still
    less certain than ``switch_ratio`` readings (before the switch), or an
    innovation beyond ``gate`` standard deviations.

    Parameters
    ----------
    fallback : PseudoMeasurement
        Its ``noise`` (:class:`~asami_prob.estimators.noise.NoiseSettings`)
        gives sigma_o: fixed, or estimated by :class:`ReadingNoise`.
    switch_ratio, gate : float
        See :class:`~asami_prob.estimators.KalmanASAMI`.
    secant : float
        D / (o_2 - o_1), whose sign S' must share.
    eps : float
        Central-difference step for S', in reading units.

    Attributes
    ----------
    switch_time : float or None
        When the first reading update was made (seconds since the run began).
    """

    def __init__(
        self, fallback: PseudoMeasurement, switch_ratio: float, gate: float, secant: float, eps: float,
        reject_gated: bool = False,
    ):
        self.fallback = fallback
        self.switch_ratio = switch_ratio
        self.gate = gate
        self.secant = secant
        self.eps = eps
        self.reject_gated = reject_gated
        self.switch_time = None
        self.rejected = None

    def update(self, kf, layout: StateLayout, t: float, observation: float, row, s) -> bool:
        self.rejected = None
        enforce = not self.reject_gated or self.fallback.noise.gate_open()  # robust: the gate may be lifted
        done = self._reading_update(kf, layout, t, observation, s, enforce)
        if done is True:
            return True
        if done is not False and self.reject_gated:  # robust: a gated reading is not used at all
            self.rejected = done
            return False
        used = self.fallback.update(kf, layout, t, observation, row, s)
        self.rejected = self.fallback.rejected
        return used

    def _reading_update(self, kf, layout: StateLayout, t: float, observation: float, s, enforce: bool = True):
        """True when the reading was the measurement; False where it does not apply; (innovation,
        variance) when the gate refused it (only where ``enforce``)."""
        sigma = self.fallback.noise.reading_std()
        if not sigma > 0:
            return False
        sensor = layout.sensor
        o_hat = invert_sensor(sensor, s, float(kf.x[0, 0]), observation, self.eps)  # o_hat = S^{-1}(W_hat)
        if o_hat is None:
            return False
        slope = sensor_slope(sensor, s, o_hat, self.eps)
        if slope * self.secant <= 0:  # not monotonic like the pinned secant: no unique inverse
            return False
        row = constant_and_features(sensor, o_hat)
        h = np.zeros((1, kf.dim_x))
        h[0, 0] = 1.0 / slope  # d o_hat / dW
        h[0, layout.iu] = -(row @ layout.null) / slope  # d o_hat / du
        predicted_var = float(h[0] @ kf.P @ h[0])
        if self.switch_time is None:
            if not predicted_var >= 0.0 or math.sqrt(predicted_var) >= self.switch_ratio * sigma:  # P not PSD: wait
                return False  # the linearisation point is not yet better known than a reading tells
            self.switch_time = t
        innovation = observation - o_hat
        if enforce and innovation * innovation > self.gate**2 * (predicted_var + sigma * sigma):
            return (innovation, predicted_var + sigma * sigma)  # gated: (innovation, its variance)
        # filterpy computes y = z - H x: pass z = y + H x so that y is the nonlinear innovation
        z = np.array([[innovation + float(h[0] @ kf.x[:, 0])]])
        kf.update(z, R=np.array([[sigma * sigma]]), H=h)
        return True
