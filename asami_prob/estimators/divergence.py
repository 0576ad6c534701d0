"""Detecting divergence while it happens: a persistent excess of a nonnegative statistic.

Both estimators feed one number per observation to a :class:`DivergenceDetector`:

* classic ASAMI, the normalised squared disagreement of its two estimates,
  z_k = (W_s - W_a)**2 / v_k, with v_k a running variance of W_s
  (:class:`RunningVariance`): the gauge of W drifts as the models learn, so
  the disagreement is measured against the spread of the states themselves;
* the Kalman estimator, the normalised innovation squared z_k = y_k**2 / S_k,
  chi-square with one degree of freedom (mean 1) for a consistent filter.

The detector's recurrence, with smoothing alpha, threshold c, patience p and
warm-up m (all per observation)::

    n_k = n_{k-1} + 1
    L_k = (1 - alpha) L_{k-1} + alpha z_k            # the level, L_0 = z_1
    o_k = o_{k-1} + 1   if n_k > m and L_k > c       # observations in a row over the threshold
          0             otherwise
    diverged at k  <=>  o_k = p                       # once per excursion

O(1) scalar state; :meth:`DivergenceDetector.reset` starts it again (after a
restart). The thresholds of the estimators' defaults were chosen on tuning
seeds (``benchmarks/divergence_restart.py``, which also reports them on
other seeds).
"""

from __future__ import annotations

import math

__all__ = [
    "DivergenceDetector", "RunningVariance", "DisagreementWatch", "DisagreementGate", "InnovationWatch",
    "DivergenceWarning",
    "DIVERGENCE_MODES", "CLASSIC_SETTINGS", "KALMAN_SETTINGS", "check_divergence",
]

#: The values of the estimators' ``divergence`` parameter.
DIVERGENCE_MODES = (None, "detect", "restart")


def check_divergence(mode) -> None:
    """Raise a ValueError unless ``mode`` is one of :data:`DIVERGENCE_MODES`."""
    if mode not in DIVERGENCE_MODES:
        raise ValueError(f"divergence must be None, 'detect' or 'restart', got {mode!r}")


class DivergenceDetector:
    """A persistent excess of a smoothed nonnegative statistic over a threshold (module docstring).

    Parameters
    ----------
    threshold : float
        c, the level above which the statistic is in excess.
    smoothing : float
        alpha in (0, 1], the weight of each new value in the level.
    patience : int
        p >= 1, observations in a row in excess that declare a divergence.
    warmup : int
        m >= 0, observations before any excess counts.

    Attributes
    ----------
    level : float
        L_k (NaN before the first value).
    over : int
        o_k.
    n : int
        Values seen since the start or the last reset.

    Examples
    --------
    >>> d = DivergenceDetector(threshold=2.0, smoothing=0.5, patience=3, warmup=1)
    >>> [d.update(z) for z in (1.0, 1.0, 5.0, 5.0, 5.0, 5.0, 5.0)]
    [False, False, False, False, True, False, False]
    >>> d.level > 2.0, d.over
    (True, 5)
    """

    def __init__(self, threshold: float, smoothing: float = 0.01, patience: int = 100, warmup: int = 0):
        if not (math.isfinite(threshold) and threshold > 0):
            raise ValueError(f"threshold must be positive, got {threshold!r}")
        if not 0 < smoothing <= 1:
            raise ValueError(f"smoothing must lie in (0, 1], got {smoothing!r}")
        if int(patience) != patience or patience < 1 or int(warmup) != warmup or warmup < 0:
            raise ValueError(f"patience must be a positive and warmup a nonnegative integer, got {patience!r}, {warmup!r}")
        self.threshold, self.smoothing, self.patience, self.warmup = float(threshold), float(smoothing), int(patience), int(warmup)
        self.reset()

    def reset(self) -> None:
        """Forget everything seen (n = 0, no level)."""
        self.n, self.level, self.over = 0, math.nan, 0

    def update(self, z: float) -> bool:
        """Take one value of the statistic; True on the observation where a divergence is declared."""
        z = float(z)
        if not math.isfinite(z):
            return False  # nothing to say (e.g. a zero variance)
        self.n += 1
        self.level = z if self.n == 1 else (1.0 - self.smoothing) * self.level + self.smoothing * z
        self.over = self.over + 1 if (self.n > self.warmup and self.level > self.threshold) else 0
        return self.over == self.patience


class RunningVariance:
    """Exponentially weighted mean and variance of a stream, O(1) state.

    With weight alpha per value (West's recurrence)::

        mean_k = mean_{k-1} + alpha (x_k - mean_{k-1})
        var_k  = (1 - alpha) (var_{k-1} + alpha (x_k - mean_{k-1})**2)

    Examples
    --------
    >>> r = RunningVariance(0.5)
    >>> for x in (0.0, 2.0, 0.0, 2.0):
    ...     r.update(x)
    >>> round(r.mean, 3), round(r.variance, 3)
    (1.25, 0.938)
    """

    def __init__(self, smoothing: float):
        if not 0 < smoothing <= 1:
            raise ValueError(f"smoothing must lie in (0, 1], got {smoothing!r}")
        self.smoothing = float(smoothing)
        self.mean, self.variance, self.n = math.nan, 0.0, 0

    def update(self, x: float) -> None:
        x = float(x)
        self.n += 1
        if self.n == 1:
            self.mean = x
            return
        a, delta = self.smoothing, x - self.mean
        self.mean += a * delta
        self.variance = (1.0 - a) * (self.variance + a * delta * delta)


class DivergenceWarning(UserWarning):
    """An estimator declared a divergence (and, with ``divergence="restart"``, restarted)."""


#: Classic ASAMI's detector settings (per observation), chosen on tuning seeds: the
#: variance of W_s (weight, values before use), then the detector's threshold, weight,
#: patience and warm-up.
CLASSIC_SETTINGS = {"variance_weight": 1.0 / 1000.0, "variance_warmup": 1000,
                    "threshold": 0.2, "smoothing": 1.0 / 400.0, "patience": 200, "warmup": 600}

#: The Kalman estimator's (per observation), set from the NIS's chi-square law and not tuned:
#: the level of a consistent filter's NIS averages 1 with a standard deviation of about
#: sqrt(2 alpha / (2 - alpha)) = 0.1 at alpha = 1/200, so 3 is far outside its band.
KALMAN_SETTINGS = {"threshold": 3.0, "smoothing": 1.0 / 200.0, "patience": 200, "warmup": 1000}


class DisagreementWatch:
    """Classic ASAMI's divergence watch: z = (W_s - W_a)**2 / v into a :class:`DivergenceDetector`.

    v is the :class:`RunningVariance` of W_s; z is fed from its ``variance_warmup``-th value on
    (before, v is not yet a spread). O(1) state. ``origin`` (the first event's time) and ``times``
    (where divergences were declared) survive :meth:`restart`.
    """

    def __init__(self, settings=None):
        self.settings = dict(CLASSIC_SETTINGS, **(settings or {}))
        self.origin, self.times = None, []
        self.restart()

    def restart(self) -> None:
        s = self.settings
        self.variance = RunningVariance(s["variance_weight"])
        self.detector = DivergenceDetector(s["threshold"], s["smoothing"], s["patience"], s["warmup"])

    def update(self, w_a: float, w_s: float) -> bool:
        """One observation's W_a (before the pull) and W_s (NaN when not computed); True where declared."""
        if math.isnan(w_s):
            return False
        v = self.variance
        v.update(w_s)
        if v.n < self.settings["variance_warmup"] or not v.variance > 0:
            return False
        return self.detector.update((w_s - w_a) ** 2 / v.variance)


#: Most readings robust classic ASAMI's gates, together, refuse in a row (as the Kalman estimator's robust gate;
#: chosen on tuning seeds among 1, 2 and no limit, ``benchmarks/robust_gate.py``).
MAX_RUN = 1


class DisagreementGate:
    """Robust classic ASAMI's gate: refuse a reading whose |W_s - W_a| exceeds k times a running scale.

    The scale is an exponentially weighted mean of the disagreement a = |W_s - W_a| (weight
    ``smoothing`` per value), each value clipped at k times the scale once the gate is on, so
    that outliers hardly move it and a lasting change re-enters (the scale then grows by a
    factor 1 + smoothing (k - 1) per refused reading)::

        refuse_k = allowed_k and rel_k >= warmup and a_k > k s_{k-1}
        s_k = (1 - smoothing) s_{k-1} + smoothing min(a_k, k s_{k-1})     (unclipped before the warm-up)

    ``allowed`` is the caller's: robust classic ASAMI allows a refusal only when fewer than
    ``MAX_RUN`` readings were refused just before, by this gate or the reading gate, so that a run
    whose W_a has moved away from W_s (a transient the models do not yet follow) is never locked
    out of its readings (``benchmarks/robust_gate.py``).

    Examples
    --------
    >>> gate = DisagreementGate(warmup=1.0, k=4.0, smoothing=0.5)
    >>> [gate.refuses(rel, a) for rel, a in ((0.0, 1.0), (2.0, 1.0), (3.0, 10.0), (4.0, 1.0))]
    [False, False, True, False]
    """

    def __init__(self, warmup: float, k: float = 4.0, smoothing: float = 0.01):
        self.warmup, self.k, self.smoothing = float(warmup), float(k), float(smoothing)
        self.scale = math.nan

    def refuses(self, rel: float, disagreement: float, allowed: bool = True) -> bool:
        a = abs(float(disagreement))
        if math.isnan(self.scale):
            self.scale = a
            return False
        on = rel >= self.warmup
        limit = self.k * self.scale
        refuse = allowed and on and a > limit
        self.scale += self.smoothing * ((min(a, limit) if on else a) - self.scale)
        return refuse


class ReadingGate:
    """Robust classic ASAMI's model-free gate: refuse a reading far from the line through the last two.

    The state moves continuously, so a reading is predicted by extrapolating the last two accepted
    readings (o_1 at t_1, o_2 at t_2) to its time t, with no model at all; the residual

        r = o - (o_2 + (o_2 - o_1) (t - t_2) / (t_2 - t_1))

    is refused when it exceeds ``k`` times a running scale of |r| (an exponentially weighted mean,
    weight ``smoothing``, each value clipped at k scales once the gate is on), after ``warmup``
    readings, where the caller ``allowed`` it (robust classic ASAMI: never two refusals in a row,
    with the disagreement gate's counted too). Being free of the models, it works from the
    first readings on, before S_t exists and while A_0 still drives W_a, when the disagreement gate
    (:class:`DisagreementGate`) cannot. A refused reading is not used as a point of the line.
    ``k`` = 3 was chosen among 3, 4, 5 and 6 on tuning seeds 5000-5059
    (``python benchmarks/reading_gate.py``).

    Examples
    --------
    >>> gate = ReadingGate(warmup=3, k=4.0, smoothing=0.5)
    >>> [gate.refuses(t, o) for t, o in enumerate([0.0, 1.0, 2.1, 2.9, 4.0, 15.0, 6.0])]
    [False, False, False, False, False, True, False]
    """

    def __init__(self, warmup: int = 20, k: float = 3.0, smoothing: float = 0.01):
        self.warmup, self.k, self.smoothing = int(warmup), float(k), float(smoothing)
        self.points: list[tuple[float, float]] = []
        self.scale = math.nan
        self.count = 0

    def refuses(self, t: float, observation: float, allowed: bool = True) -> bool:
        if len(self.points) < 2 or not self.points[1][0] > self.points[0][0]:
            self._accept(t, observation)
            return False
        (t1, o1), (t2, o2) = self.points
        a = abs(observation - (o2 + (o2 - o1) * (t - t2) / (t2 - t1)))
        self.count += 1
        if math.isnan(self.scale):
            self.scale = a
            self._accept(t, observation)
            return False
        on = self.count > self.warmup
        limit = self.k * self.scale
        refuse = allowed and on and a > limit
        self.scale += self.smoothing * ((min(a, limit) if on else a) - self.scale)
        if not refuse:
            self._accept(t, observation)
        return refuse

    def _accept(self, t: float, observation: float) -> None:
        if self.points and t == self.points[-1][0]:
            self.points[-1] = (t, observation)
        else:
            self.points = (self.points + [(t, observation)])[-2:]


class InnovationWatch:
    """The Kalman estimator's divergence watch: the NIS into a :class:`DivergenceDetector` (:data:`KALMAN_SETTINGS`).

    ``origin`` and ``times`` as in :class:`DisagreementWatch`.
    """

    def __init__(self, settings=None):
        s = dict(KALMAN_SETTINGS, **(settings or {}))
        self.detector = DivergenceDetector(s["threshold"], s["smoothing"], s["patience"], s["warmup"])
        self.origin, self.times = None, []
