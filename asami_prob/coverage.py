"""How often a learned model's bands cover the true model, in the reported model's gauge.

A judging module, beside :mod:`asami_prob.evaluation`: it reads the ground truth and is called by
benchmarks and tests only (no estimator imports it).

The gauge
---------
A learned model is in its estimator's own units, fixed only up to an affine map of the state. A
band is a statement about the reported model in *its* gauge, so the truth is mapped into that
gauge before it is compared, by a map that does not look at the learned model:

* ``gauge="pinned"`` (the Kalman estimator's): the filter pins S(o_1) = 0 and S(o_2) = D at its
  two reference readings (``references_``, ``span``), so the true sensor model in that gauge is
  W_g(o) = D (W(o) - W(o_1)) / (W(o_2) - W(o_1)), W(o) the true state at reading o (the truth's
  measured pairs; W(o_1), W(o_2) from the domain's mean reading inverted on a dense grid of states
  where the domain is given, as the benchmark and the tests do, and that mean reading is strictly
  monotone; else interpolated between the truth's pairs by a monotone cubic. The Aibo's mean
  reading standing still, which its truth is, is a staircase of integer pixel rows: W(o) is
  not one number there, and the cubic through its 13 pairs differs from the staircase's
  transitions by up to 64 mm (of 2400) at a reference; its sensor coverage carries that), and the true
  action model is v_g(c) = v(c) D / (W(o_2) - W(o_1)). This is the true model as the reported
  model means it: the bands, which are the posterior's in the pinned parametrisation, carry the
  uncertainty of everything but the two pinned values.
* ``gauge="affine"`` (for an estimator without a pinned gauge, classic ASAMI): the least-squares
  affine map of :func:`~asami_prob.evaluation.sensor_error` (W = a + b S), the truth mapped by its
  inverse and the action by k = 1 / b. The map is fitted to the learned sensor model, which
  absorbs part of its error: coverage in this gauge is an upper bound of what a band states.

Where the truth's rate also depends on the state (``truth.drift_states``), A's level is shared with
the drift and not identifiable (see :mod:`asami_prob.evaluation`): the truth's action curve is then
shifted by the median difference m = median(A(c) - v_g(c)) over the commands, and only its shape
is compared. The median, not the mean: the truth's commands reach past those a run used (the
tank's 0-25 %), where the learned curve extrapolates far off and a mean would carry that error
into the level at every command (on the tank's tuning seeds 5000-5029 the mean put the 95 %
action bands at 51 % at the end of the run, the median at 95 %: ``benchmarks/band_diagnosis.py --drift-level``).

A point is covered at level p when |model(x) - truth_g(x)| <= z_p std(x), z_p the two-sided
normal quantile (0.674 for 50 %, 1.960 for 95 %).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.stats import norm

from .evaluation import sensor_error
from .models.gaussian import PinnedDiscrepancy
from .sims.base import GroundTruth

__all__ = ["LEVELS", "BandCoverage", "ReadingInverse", "reading_inverse", "truth_in_gauge", "band_coverage", "band_parts", "z_value"]

#: The nominal levels the benchmark and the tests count.
LEVELS = (0.5, 0.95)


def z_value(level: float) -> float:
    """The two-sided normal quantile of a central band of probability ``level`` (1.96 for 0.95)."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    return float(norm.ppf(0.5 + 0.5 * level))


@dataclass(frozen=True)
class BandCoverage:
    """Covered points of one pair of models at each level.

    Attributes
    ----------
    levels : tuple of float
    sensor, action : tuple of int
        How many evaluation points the band of that level covers, per level.
    n_sensor, n_action : int
        The evaluation points (``truth.states``, ``truth.commands``).
    sensor_z, action_z : ndarray, shapes (n_sensor,), (n_action,)
        (model - truth) / std at every point (the standardised errors).
    """

    levels: tuple
    sensor: tuple
    action: tuple
    n_sensor: int
    n_action: int
    sensor_z: np.ndarray
    action_z: np.ndarray

    def fraction(self, which: str, level: float) -> float:
        """Covered fraction of the ``which`` ("sensor" or "action") model's points at ``level``."""
        i = self.levels.index(level)
        return getattr(self, which)[i] / (self.n_sensor if which == "sensor" else self.n_action)


@dataclass(frozen=True)
class ReadingInverse:
    """W(o), the state at a mean reading o, from a domain's mean reading tabulated on a dense grid of states.

    ``readings`` ascending, ``states`` the grid's states in the same order; ``monotone`` False for a
    mean reading that is not strictly monotone (the Aibo's staircase): then W(o) is not one number
    and :func:`truth_in_gauge` interpolates the truth's pairs instead.
    """

    readings: np.ndarray
    states: np.ndarray
    monotone: bool

    def __call__(self, o):
        return np.interp(o, self.readings, self.states)


def reading_inverse(domain, truth: GroundTruth, points: int = 200001) -> ReadingInverse:
    """The domain's mean reading on ``points`` states from a fifth of the truth's range below it to a fifth above."""
    w = np.sort(np.asarray(truth.states, dtype=float))
    pad = 0.2 * (w[-1] - w[0]) if w[-1] != w[0] else 1.0
    dense = np.linspace(w[0] - abs(pad), w[-1] + abs(pad), points)
    readings = np.asarray(domain.mean_reading(dense), dtype=float)
    monotone = bool(np.all(np.diff(readings) > 0) or np.all(np.diff(readings) < 0))
    ascending = np.argsort(readings)
    return ReadingInverse(readings[ascending], dense[ascending], monotone)


def truth_in_gauge(truth: GroundTruth, gauge: str = "pinned", references=None, span: float = 1.0,
                   sensor_model=None, action_model=None, domain=None,
                   inverse: "ReadingInverse | None" = None) -> tuple[np.ndarray, np.ndarray]:
    """The true sensor values at ``truth.observations`` and rates at ``truth.commands`` in the model's gauge.

    Parameters
    ----------
    truth : GroundTruth
    gauge : {"pinned", "affine"}
        See the module docstring.
    references : (float, float)
        The pinned reference readings o_1, o_2 (``"pinned"``).
    span : float
        D, the state difference between them (``"pinned"``).
    sensor_model : callable
        The learned sensor model (``"affine"``: the map is fitted to it).
    action_model : callable
        The learned action model (where the truth has a drift: the level m is taken from it).
    domain : Domain, optional
        The simulated domain (its ``mean_reading``): the true states at the references exactly.
    inverse : ReadingInverse, optional
        :func:`reading_inverse` of the domain and truth, computed once (it is the costly part:
        a trial's three fits share it); takes the place of ``domain``.

    Returns
    -------
    sensor : ndarray, shape (q,)
    action : ndarray, shape (m,)
    """
    if gauge == "pinned":
        if references is None:
            raise ValueError("gauge='pinned' needs the references")
        order = np.argsort(truth.observations)
        o, w = truth.observations[order], truth.states[order]
        o1, o2 = (float(r) for r in references)
        if inverse is None and domain is not None:
            inverse = reading_inverse(domain, truth)
        if inverse is not None and inverse.monotone:
            if not (inverse.readings[0] <= min(o1, o2) and max(o1, o2) <= inverse.readings[-1]):
                raise ValueError(f"the references {references} are outside the domain's readings")
            w1, w2 = inverse([o1, o2])
        else:
            margin = 0.1 * (o[-1] - o[0])  # the monotone cubic extrapolates a little past the measured readings
            if not (o[0] - margin <= min(o1, o2) and max(o1, o2) <= o[-1] + margin):
                raise ValueError(f"the references {references} are outside the truth's readings [{o[0]}, {o[-1]}]")
            w1, w2 = PchipInterpolator(o, w)([o1, o2])
        scale = span / (w2 - w1)  # state units -> units of D
        sensor = (truth.states - w1) * scale
        action = truth.velocities * scale
    elif gauge == "affine":
        _, a, b = sensor_error(sensor_model, truth)  # W = a + b S
        sensor = (truth.states - a) / b
        action = truth.velocities / b
    else:
        raise ValueError(f"gauge must be 'pinned' or 'affine', got {gauge!r}")
    if truth.drift_states is not None:  # A's level is shared with the drift: compare the shape
        if action_model is None:
            raise ValueError("a truth with a drift needs the action model (its level is not identifiable)")
        action = action + float(np.median(np.asarray(action_model(truth.commands)) - action))
    return sensor, action


def band_coverage(sensor_model, action_model, truth: GroundTruth, levels=LEVELS, **gauge) -> BandCoverage:
    """Count the truth's points inside the models' bands (``std(x)``) at each level.

    ``gauge`` is passed to :func:`truth_in_gauge` (``gauge=``, ``references=``, ``span=``).

    Examples
    --------
    >>> from asami_prob.models import Polynomial, GaussianLinearModel
    >>> truth = GroundTruth(commands=[-1.0, 1.0], velocities=[-2.0, 2.0], states=[0.0, 1.0, 2.0],
    ...                     observations=[0.0, 1.0, 2.0])
    >>> s = GaussianLinearModel(Polynomial(1, domain=(0.0, 2.0)), 1.0, np.array([1.0]), covariance=0.01 * np.eye(2))
    >>> a = GaussianLinearModel(Polynomial(1, domain=(-1.0, 1.0)), 0.0, np.array([2.1]), covariance=0.01 * np.eye(2))
    >>> c = band_coverage(s, a, truth, references=(0.0, 2.0), span=2.0)
    >>> c.sensor, c.action   # the sensor exact; the action 0.1 off with std 0.14: inside 95 %, not 50 %
    ((3, 3), (0, 2))
    """
    true_s, true_a = truth_in_gauge(truth, sensor_model=sensor_model, action_model=action_model, **gauge)
    with np.errstate(divide="ignore", invalid="ignore"):  # a zero band: 0 / 0 where exact, +-inf where not
        zs = (np.asarray(sensor_model(truth.observations)) - true_s) / sensor_model.std(truth.observations)
        za = (np.asarray(action_model(truth.commands)) - true_a) / action_model.std(truth.commands)
    zs = np.where(np.isnan(zs), 0.0, zs)  # 0 / 0 at a pinned reference: exact there
    za = np.where(np.isnan(za), 0.0, za)
    covered = [(int(np.sum(np.abs(zs) <= z_value(p))), int(np.sum(np.abs(za) <= z_value(p)))) for p in levels]
    return BandCoverage(tuple(levels), tuple(c[0] for c in covered), tuple(c[1] for c in covered),
                        zs.size, za.size, zs, za)


def _parts(model, x, truth_values) -> dict:
    x = np.asarray(x, dtype=float)
    discrepancy = getattr(model, "discrepancy", 0.0)
    if isinstance(discrepancy, PinnedDiscrepancy):
        delta = discrepancy.std(x)
    else:
        delta = np.full(x.shape, float(discrepancy))
    local = getattr(model, "local_discrepancy", None)
    return {"x": x, "error": np.asarray(model(x), dtype=float) - truth_values,
            "coefficients": np.asarray(model.coefficient_std(x), dtype=float),
            "discrepancy": np.asarray(delta, dtype=float),
            "local": np.zeros(x.shape) if local is None else np.abs(np.asarray(local(x), dtype=float))}


def band_parts(sensor_model, action_model, truth: GroundTruth, **gauge) -> dict:
    """Each evaluation point's error against the truth in the gauge and the parts of its band.

    ``{"sensor": parts, "action": parts}``, parts a dict of arrays over ``truth.observations``
    (``truth.commands``): ``x`` (those inputs), ``error`` (model - truth in the gauge), ``coefficients``
    (``coefficient_std``), ``discrepancy`` (the term delta(x), zero where there is none) and
    ``local`` (|d(x)|), so that ``std(x) = sqrt(coefficients**2 + discrepancy**2 + local**2)``.
    The models need ``coefficient_std`` (a :class:`~asami_prob.models.GaussianLinearModel`).
    ``gauge`` as for :func:`truth_in_gauge`.

    Examples
    --------
    >>> from asami_prob.models import Polynomial, GaussianLinearModel
    >>> truth = GroundTruth(commands=[-1.0, 1.0], velocities=[-2.0, 2.0], states=[0.0, 1.0, 2.0],
    ...                     observations=[0.0, 1.0, 2.0])
    >>> s = GaussianLinearModel(Polynomial(1, domain=(0.0, 2.0)), 1.0, np.array([1.0]), covariance=0.01 * np.eye(2))
    >>> a = GaussianLinearModel(Polynomial(1, domain=(-1.0, 1.0)), 0.0, np.array([2.1]), covariance=0.01 * np.eye(2),
    ...                         discrepancy=0.3)
    >>> p = band_parts(s, a, truth, references=(0.0, 2.0), span=2.0)
    >>> p["action"]["error"].round(2), p["action"]["discrepancy"], p["sensor"]["local"]
    (array([-0.1,  0.1]), array([0.3, 0.3]), array([0., 0., 0.]))
    """
    true_s, true_a = truth_in_gauge(truth, sensor_model=sensor_model, action_model=action_model, **gauge)
    return {"sensor": _parts(sensor_model, truth.observations, true_s),
            "action": _parts(action_model, truth.commands, true_a)}
