"""The Kalman estimator's noise settings: fixed as given, or tuned from the log itself.

Three noise levels enter the filter: the reading noise sigma_o (reading units),
the pseudo-measurement noise r of S(obs) - W and the process noise q_W of W (both
in units of D, the state span between the references; q_W per square root of the
log's time unit). Each may be given, or left to the data:

* sigma_o: from triples of consecutive readings under one command
  (:class:`~asami_prob.estimators.measurements.ReadingNoise`): model-free.
* r: ``R_RATIO`` times sigma_o mapped into state units by the pinned secant,
  sigma_W = sigma_o |D / (o_2 - o_1)|. r is the pseudo-measurement's noise,
  used before the reading measurement takes over; it is wider than sigma_W
  because S(obs) is then a poor, errors-in-variables measurement of W.
* q_W: first ``Q_RATIO`` sigma_W / sqrt(mean reading interval) (a state that
  wanders by sigma_W every few readings), then matched to the innovations:
  after each reading update, log q_W moves by ``ADAPT_RATE`` (min(NIS, 9) - 1),
  so that the normalised innovation squared averages about 1, as it does in a
  consistent filter. sigma_o is estimated apart, so q_W is identified by it.
  Measured alternatives that did no better on the tuning seeds
  (``benchmarks/tune_noise.py``): matching on the pseudo-measurement updates
  too (worse action models), a dead band 0.8-1.25 around NIS = 1 (no change).

With ``robust=True`` (the Kalman estimator's option) sigma_o is the clipped estimate, and r and q_W
follow it at every reading until the matching starts, instead of being set once from its first
value: gross outliers inflate the first estimate, and q_W set from it kept the predicted reading
too uncertain for the reading measurement ever to start (measured on tuning seeds 5000-5019, 5 %
outliers: the throttle 12 -> 18 of 20 successes, ``benchmarks/robust_gate.py``).

Before sigma_o can be estimated (``ReadingNoise.minimum`` triples), r and q_W
are ``FALLBACK_R`` and ``FALLBACK_Q``: the prior dominates those first readings.
Every tuned quantity is equivariant under a change of the time unit (sigma_o and r
are time-free; q_W scales with 1/sqrt(unit) through the mean interval), so a log
whose times are multiplied by 60 gives the same filter up to the fallback's
first readings; see the README for the measured invariance.
"""

from __future__ import annotations

import math

from .measurements import ReadingNoise

__all__ = ["NoiseSettings", "tuned_levels", "R_RATIO", "Q_RATIO", "ADAPT_RATE"]

#: r / sigma_W for the pseudo-measurement (chosen on tuning seeds, ``benchmarks/tune_noise.py``).
R_RATIO = 8.0
#: q_W sqrt(mean interval) / sigma_W at the start of the matching (same).
Q_RATIO = 0.1
#: Step of log q_W per reading update, towards NIS = 1 (same).
ADAPT_RATE = 0.01
#: Largest NIS counted by the matching (a gross outlier must not blow q_W up).
NIS_CLIP = 9.0
#: The robust gate refuses at most this many readings in a row; the next is used whatever its
#: innovation (chosen on tuning seeds, ``benchmarks/robust_gate.py``): a filter whose prediction has
#: drifted away from the readings would otherwise refuse every reading from then on.
MAX_REJECTIONS = 1
#: Before sigma_o is known: the defaults chosen on the Aibo at 20 Hz (units of D, D per sqrt(s)).
FALLBACK_R, FALLBACK_Q = 0.2, 0.01


def tuned_levels(sigma: float, secant: float, interval: float) -> tuple[float, float]:
    """(r, q_W) from the reading noise sigma_o: ``R_RATIO`` sigma_W and ``Q_RATIO`` sigma_W / sqrt(interval).

    sigma_W = sigma_o |secant| is the reading noise in state units, ``interval`` the mean time
    between readings (the module docstring). The self-tuned filter's start and the batch
    estimator's noise both come from here.
    """
    sigma_w = sigma * abs(secant)  # sigma_o in state units
    return R_RATIO * sigma_w, Q_RATIO * sigma_w / math.sqrt(interval)


class NoiseSettings:
    """The noise levels in use, fixed or tuned as readings arrive; see the module docstring.

    Parameters
    ----------
    measurement_noise, process_noise, reading_noise : float or None
        Fixed values (None: tuned).
    secant : float
        D / (o_2 - o_1), the pinned sensor model's secant slope.

    Attributes
    ----------
    r, q : float
        The pseudo-measurement noise and the process noise now in use.
    readings : ReadingNoise
    """

    def __init__(self, measurement_noise, process_noise, reading_noise, secant: float, robust: bool = False):
        self.fixed_r = measurement_noise is not None
        self.fixed_q = process_noise is not None
        self.r = measurement_noise if self.fixed_r else FALLBACK_R
        self.q = process_noise if self.fixed_q else FALLBACK_Q
        self.reading_noise = reading_noise
        self.secant = abs(secant)
        self.readings = ReadingNoise(clip=3.0 if robust else None)
        self.tuned = self.fixed_r and self.fixed_q
        self.rejection_run = 0  # readings the robust gate refused in a row
        self.retune = robust  # robust: r and q_W follow the (clipped) sigma_o until the matching starts
        self.matched = False
        self._first_t = None
        self._last_t = None
        self._n = 0

    def gate_open(self) -> bool:
        """Whether the robust gate may refuse this reading (fewer than ``MAX_REJECTIONS`` refused in a row)."""
        return self.rejection_run < MAX_REJECTIONS

    def after_reading(self, rejected: bool) -> None:
        """Count the robust gate's refusals in a row."""
        self.rejection_run = self.rejection_run + 1 if rejected else 0

    def new_command(self) -> None:
        self.readings.break_run()  # a new command may change the velocity: no triple across it

    def reading_std(self) -> float:
        """sigma_o: given, or the running estimate (NaN before it exists)."""
        return self.reading_noise if self.reading_noise is not None else self.readings.std()

    def observe(self, t: float, observation: float) -> None:
        """A reading at ``t``: update sigma_o, and set r and q_W once it is known."""
        self.readings.add(t, observation)
        if self._first_t is None:
            self._first_t = t
        self._last_t = t
        self._n += 1
        if self.tuned and not (self.retune and not self.matched):
            return
        sigma = self.reading_std()
        if not sigma > 0 or self._n < 2 or self._last_t <= self._first_t:
            return
        r, q = tuned_levels(sigma, self.secant, (self._last_t - self._first_t) / (self._n - 1))
        if not self.fixed_r:
            self.r = r
        if not self.fixed_q:
            self.q = q
        self.tuned = True

    def match(self, nis: float, reading_update: bool) -> None:
        """After a reading update: move q_W towards an NIS of 1 (tuned q_W only)."""
        if self.fixed_q or not reading_update or not self.tuned or not math.isfinite(nis):
            return
        self.matched = True
        self.q *= math.exp(ADAPT_RATE * (min(nis, NIS_CLIP) - 1.0))
