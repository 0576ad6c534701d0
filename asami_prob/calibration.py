"""Calibration without the truth: are the bands as wide as the errors they claim?

Three checks that need no ground truth, only readings:

* the filter's normalised innovation squared over the whole run (:func:`nis_summary`): the mean of
  y**2 / S is 1 for a consistent filter;
* the coverage of readings by their predicted bands (:func:`reading_coverage`): the one-step
  innovations of the run itself (``history``), or the free-run or k-step predictions of a log held
  out (:func:`asami_prob.predict`), whose bands are approximately 95 % (state +- 2 std, see
  :class:`~asami_prob.prediction.Prediction`: nominal 0.9545);
* the probability integral transform (:func:`pit_values`, :func:`pit_histogram`): each reading's
  place in its predictive distribution, uniform on [0, 1] for calibrated predictions (a U shape:
  bands too narrow; a hump: too wide; a slope: biased). A prediction's band is not symmetric in
  reading units (the sensor model is inverted), so the predictive law is taken as a split normal,
  its two half-widths from the two ends of the band.

:func:`miscalibrated` turns them into the diagnosis's ``miscalibrated`` warning. Its limits are
the issue's targets (issue 24: NIS 0.8-1.25 over the whole run; a 95 % band covering 90-98 %),
not tuned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import norm

__all__ = ["NISSummary", "nis_summary", "reading_coverage", "pit_values", "pit_histogram", "miscalibrated",
           "NIS_LIMITS", "COVERAGE_LIMITS", "PREDICTION_LEVEL"]

#: Whole-run mean NIS outside these limits: the filter's bands are not its errors' (issue 24).
NIS_LIMITS = (0.8, 1.25)
#: A 95 % band covering a fraction outside these limits is miscalibrated (issue 24).
COVERAGE_LIMITS = (0.90, 0.98)
#: The nominal level of :func:`asami_prob.predict`'s bands (+- 2 standard deviations).
PREDICTION_LEVEL = float(2.0 * norm.cdf(2.0) - 1.0)


@dataclass(frozen=True)
class NISSummary:
    """The normalised innovation squared y**2 / S of a run.

    Attributes
    ----------
    mean, median : float
        Over the whole run (every finite innovation). The median of a chi-square(1) is 0.455.
    first_half, second_half : float
        The means over each half of the run's innovations.
    coverage_95 : float
        The fraction of innovations inside their 95 % band, |y| <= 1.96 sqrt(S).
    n : int
    """

    mean: float
    median: float
    first_half: float
    second_half: float
    coverage_95: float
    n: int


def nis_summary(history) -> NISSummary | None:
    """The NIS of a run's ``history`` (one with ``innovation`` and ``innovation_variance``), or None.

    Examples
    --------
    >>> from asami_prob.estimators import KalmanASAMI
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Aibo
    >>> k = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(Aibo().simulate(120.0, seed=1))
    >>> s = nis_summary(k.history)
    >>> s.n > 1000, 0.0 < s.coverage_95 <= 1.0
    (True, True)
    """
    if "innovation" not in history.columns or len(history.t) == 0:
        return None
    nis = np.asarray(history.normalised_innovation_squared(), dtype=float)
    nis = nis[np.isfinite(nis)]
    if nis.size == 0:
        return None
    half = nis.size // 2
    return NISSummary(
        mean=float(nis.mean()), median=float(np.median(nis)),
        first_half=float(nis[:half].mean()) if half else math.nan, second_half=float(nis[half:].mean()),
        coverage_95=float(np.mean(nis <= 1.959963984540054**2)), n=int(nis.size),
    )


def _band(prediction, which: str):
    if which == "free":
        return prediction.reading, prediction.reading_low, prediction.reading_high
    if which == "k":
        if prediction.k_reading is None:
            raise ValueError("the prediction has no k-step part: predict(..., k=...)")
        return prediction.k_reading, prediction.k_reading_low, prediction.k_reading_high
    raise ValueError(f"which must be 'free' or 'k', got {which!r}")


def reading_coverage(prediction, which: str = "k") -> tuple[float, int]:
    """(fraction of readings inside their band, number of readings with a band) of a :class:`Prediction`.

    ``which``: ``"k"`` (the k-step predictions) or ``"free"`` (the free run). The band's nominal
    level is :data:`PREDICTION_LEVEL` (0.9545).
    """
    mean, low, high = _band(prediction, which)
    y = np.asarray(prediction.readings, dtype=float)
    ok = np.isfinite(mean) & np.isfinite(low) & np.isfinite(high) & np.isfinite(y)
    lo, hi = np.minimum(low, high)[ok], np.maximum(low, high)[ok]
    n = int(ok.sum())
    return (float(np.mean((y[ok] >= lo) & (y[ok] <= hi))) if n else math.nan), n


def pit_values(prediction, which: str = "k") -> np.ndarray:
    """The probability integral transform of each reading with a band, in (0, 1), shape (m,).

    The predictive law: a split normal at the predicted reading, with standard deviation half
    the distance to the band's end on each side (the band is +- 2 standard deviations).

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> p = SimpleNamespace(readings=np.array([0.0, 2.0]), k_reading=np.zeros(2), k_reading_low=-2 * np.ones(2),
    ...                     k_reading_high=2 * np.ones(2))
    >>> pit_values(p).round(3)
    array([0.5  , 0.977])
    """
    mean, low, high = _band(prediction, which)
    y = np.asarray(prediction.readings, dtype=float)
    ok = np.isfinite(mean) & np.isfinite(low) & np.isfinite(high) & np.isfinite(y)
    mu, y = mean[ok], y[ok]
    lo, hi = np.minimum(low, high)[ok], np.maximum(low, high)[ok]
    above = y >= mu
    sd = np.where(above, (hi - mu) / 2.0, (mu - lo) / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(sd > 0, (y - mu) / sd, np.where(y == mu, 0.0, np.sign(y - mu) * np.inf))
    return norm.cdf(z)


def pit_histogram(pit, bins: int = 10) -> tuple[np.ndarray, float]:
    """(counts per bin of [0, 1], shape (bins,); the chi-square statistic of uniformity, bins - 1 degrees).

    Readings close in time are correlated, so the statistic is a description, not a test.
    """
    pit = np.asarray(pit, dtype=float)
    counts, _ = np.histogram(pit, bins=bins, range=(0.0, 1.0))
    expected = pit.size / bins
    chi2 = float(np.sum((counts - expected) ** 2) / expected) if pit.size else math.nan
    return counts, chi2


def miscalibrated(history=None, prediction=None, which: str = "k") -> list[tuple[str, str]]:
    """The ``miscalibrated`` warning, as (code, sentence) pairs (empty when calibrated or unknown).

    From a run's ``history`` (the filter's innovations): the whole-run mean NIS outside
    :data:`NIS_LIMITS`, or the innovations' 95 % band covering a fraction outside
    :data:`COVERAGE_LIMITS`. From a ``prediction`` of a held-out log: its band's coverage of the
    readings outside the same limits.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> p = SimpleNamespace(readings=np.arange(100.0), k_reading=np.arange(100.0) + 3, k_reading_low=np.arange(100.0),
    ...                     k_reading_high=np.arange(100.0) + 6)
    >>> [code for code, _ in miscalibrated(prediction=p)]
    ['miscalibrated']
    """
    out = []
    summary = None if history is None else nis_summary(history)
    if summary is not None:
        low, high = NIS_LIMITS
        c_low, c_high = COVERAGE_LIMITS
        if not (low <= summary.mean <= high) or not (c_low <= summary.coverage_95 <= c_high):
            out.append(("miscalibrated", (
                f"the filter's innovations do not match their predicted spread: mean NIS {summary.mean:.2f} over the "
                f"whole run (calibrated: {low:g}-{high:g}), its 95 % band covering {100 * summary.coverage_95:.0f} % of "
                f"them; the bands of the models and of the state are {'too narrow' if summary.mean > 1 else 'too wide'}"
                f". Next: keep KalmanASAMI's default bands='discrepancy' (not 'coefficients') for the models' bands; the "
                f"state's band is the filter's own: see docs/uncertainty.md")))
    if prediction is not None:
        fraction, n = reading_coverage(prediction, which)
        c_low, c_high = COVERAGE_LIMITS
        if n and not (c_low <= fraction <= c_high):
            out.append(("miscalibrated", (
                f"the predicted readings' ~95 % bands cover {100 * fraction:.0f} % of {n} readings (calibrated: "
                f"{100 * c_low:.0f}-{100 * c_high:.0f} %): they are {'too narrow' if fraction < c_low else 'too wide'}. "
                f"Next: do not plan on these bands; see docs/uncertainty.md")))
    return out
