"""Model discrepancy for the Kalman estimator's bands: the misfit of the bases, estimated from the run.

The filter's posterior is that of the coefficients *given that the bases can represent the true
models*. They cannot (a cubic is not an NTC thermistor): as the run grows the coefficients' band
shrinks as 1 / sqrt(n) while the misfit stays, and the bands cover the truth at a fraction of
their level (``benchmarks/band_coverage.py``). :class:`Discrepancy` adds the misfit as an
independent term of the predictive variance (Kennedy and O'Hagan's model discrepancy, here with a
constant variance per model):

    std(x)**2 = g(x)^T P g(x) + delta(x)**2 + d(x)**2,

delta(x) a constant delta for the action model and, for the sensor model, delta shaped to vanish
at the pinned references (the gauge, below).

delta is estimated from the same log, without the truth, by an embedded richer fit (as an
embedded Runge-Kutta pair estimates its step's error by the difference with a higher order): the
estimator is refitted on the same events with each basis given ``extra_degree`` more degrees (an
RBF basis ``extra_centers`` more centres), in the same pinned gauge (the same references and
span), and

    delta_S**2 = mean over the log's readings o_k of (S_rich(o_k) - S(o_k))**2,
    delta_A**2 = mean over the observations of (A_rich(c_k) - A(c_k))**2, c_k the command held,

so the misfit is weighted where the run went, and (``local=True``) the local term
d(x) = S_rich(x) - S(x) (A_rich(x) - A(x)), which is large where the basis bends away from the
data, at the ends of the range above all: the errors of a too-simple basis are not spread evenly
(the standardised errors have heavy tails at the ends, ``benchmarks/band_coverage.py``). For
``Polynomial`` bases d is itself a linear model on the richer basis (the Legendre bases on one
domain are nested); for RBF bases only delta is added. The richer fit's own noise enters both
(the estimate is conservative early in a run). The reported means are untouched (bit for bit): only
``std`` changes; ``coefficient_std`` gives the coefficients' part alone.

The gauge
---------
A band is a statement about the reported model *in its gauge*: the Kalman estimator's sensor model
is only defined up to an affine map of the state, and the pinned gauge fixes that map by
*definition*, S(o_1) = 0 and S(o_2) = D at the two reference readings (``references_``,
``span``). The model it reports is therefore exact there, whatever the truth, and its band must be
zero there: what the band at o carries is the uncertainty of S(o) *relative to the references*
(the truth in this gauge, :func:`asami_prob.coverage.truth_in_gauge`, is mapped through the same
two readings). The coefficients' part already is (their covariance lives on the pinned
subspace), and so is the local term (S_rich and S share the references, so d vanishes at them).
The constant delta_S would not be, so the sensor's is a
:class:`~asami_prob.models.gaussian.PinnedDiscrepancy`: delta_S times the standard deviation of a
Brownian bridge in o tied to zero at o_1 and o_2 (past a reference, the free walk from it),
normalised so that its variance averaged over the log's readings is still delta_S**2, the
embedded fit's measurement. Chosen over subtracting the misfit's interpolation through the
references (which the difference d already is) and over a polynomial factor vanishing at them
(quadratic growth past the references, and a free scale): the bridge is the simplest
continuous random function that is zero at two points and has no length scale to tune.
The action model has no pinned value (its gauge is the same scale D): its delta_A is a constant.
With ``gauge="prior"`` nothing is pinned and delta_S stays a constant.

When it is computed
-------------------
Not by ``fit``: ``fit`` stores what the estimate needs (:meth:`Discrepancy.prepare`, a
:class:`PendingEstimate`: the events it replayed, the richer fit's params, the fit's means) and
the models carry a :class:`~asami_prob.models.gaussian.LazyDiscrepancy` view of it. The embedded
richer fit runs on the first band asked for (``std`` or ``discrepancy`` of either model, or
``KalmanASAMI.bands_estimate_``), once for both models, and is kept; the means (``model(x)``,
``coefficients``, ``coefficient_std``, the units' map, ``save_models``, which writes no
discrepancy) never run it, so a fit whose bands nobody reads costs what ``bands="coefficients"``
costs (``benchmarks/bands_cost.py``). The estimate is that of the fit (a snapshot): a model taken
before the estimator streams on (``on_command``/``on_observation``) or is refitted gives, when
its band is first asked for, the numbers ``fit`` would have given at once, bit for bit. Until
then the estimator and its models hold the fit's events (pickles included).

The options (``extra_degree``, ``local``) were chosen on the tuning seeds of
``benchmarks/band_coverage.py`` (5000-5029) and are to be reported on 6000 and up (issue 24).
``KalmanASAMI``'s default is ``bands="discrepancy"`` (this term, computed on the first band asked
for); ``bands="coefficients"`` gives the coefficients' posterior alone (what the filter's state says).
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np

from ..log import held_commands
from ..log.runs import labels_from_starts
from ..models.bases import RBF, Polynomial
from ..models.gaussian import LazyDiscrepancy, PinnedDiscrepancy
from ..models.regressions import LinearModel

__all__ = ["Discrepancy", "PendingEstimate", "NO_ESTIMATE", "BANDS", "resolve_bands"]


@dataclass(frozen=True)
class Discrepancy:
    """Add the bases' misfit, estimated by an embedded richer fit, to the Kalman estimator's bands.

    Parameters
    ----------
    extra_degree : int
        Degrees the richer fit adds to a ``Polynomial`` basis (3: chosen on the tuning seeds over 1
        and 2, which leave the 95 % bands further below their level, docs/uncertainty.md).
    extra_centers : int
        Centres the richer fit adds to an ``RBF`` basis (twice extra_degree; not measured).
    local : bool
        Add the local term d(x) (``Polynomial`` bases).
    nis_scale : bool
        Also multiply the coefficients' covariance by the run's mean normalised innovation squared
        where it is above 1 (the filter's own overconfidence, measured by its innovations).

    Examples
    --------
    >>> from asami_prob.estimators import KalmanASAMI
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Temperature
    >>> log = Temperature().simulate(900.0, seed=5)
    >>> k = KalmanASAMI(Polynomial(3), Polynomial(4), bands=Discrepancy()).fit(log)
    >>> k.sensor_model.discrepancy > 0, bool(k.sensor_model.std([20.0]) > k.sensor_model.coefficient_std([20.0]))
    (True, True)
    """

    extra_degree: int = 3
    extra_centers: int = 6
    local: bool = True
    nis_scale: bool = False

    def __post_init__(self):
        for name in ("extra_degree", "extra_centers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")

    def richer(self, basis):
        """The richer basis of the embedded fit (same domain), or None for a basis it does not know."""
        if type(basis) is Polynomial:
            return Polynomial(basis.degree + self.extra_degree, basis.domain)
        if type(basis) is RBF:
            return RBF(basis.n_centers + self.extra_centers, basis.domain)
        return None

    def estimate(self, estimator, events) -> tuple:
        """(delta_S, delta_A, covariance scale, d_S, d_A) of a Kalman estimator just fitted on ``events``.

        In the filter's own units; delta_S a :class:`~asami_prob.models.gaussian.PinnedDiscrepancy`
        in the pinned gauge (zero at the references, see the module docstring); d_S, d_A are LinearModels (or None). (0, 0, scale, None, None)
        for bases without a richer version (degree selection). Computed now: ``prepare(...).value``.
        """
        return self.prepare(estimator, events).value

    def prepare(self, estimator, events) -> "PendingEstimate":
        """What :meth:`estimate` needs of a Kalman estimator just fitted on ``events``, kept for later.

        The embedded richer fit runs only when the result is first read
        (:attr:`PendingEstimate.value`); the covariance scale (cheap) is computed now. The estimator
        may stream on or be refitted meanwhile: the estimate is that of this fit.
        """
        layout = estimator._layout
        scale = 1.0
        history = estimator.history
        if self.nis_scale and "innovation" in history.columns and len(history.t):
            nis = history.normalised_innovation_squared()
            scale = max(1.0, float(np.mean(nis[np.isfinite(nis)])))
        sensor, action = self.richer(layout.sensor), self.richer(layout.action)
        if sensor is None or action is None:  # nothing to fit later
            return PendingEstimate.known((0.0, 0.0, scale, None, None))
        means = estimator._frozen_means()  # a callable: the means of now, built when needed
        params = {**_params(estimator), "sensor": sensor, "action": action,
                  "references": estimator.references_, "bands": None, "record_history": False,
                  "units": None, "divergence": None}
        pending = PendingEstimate(self, type(estimator), params, events, means, scale,
                                  getattr(estimator, "gauge", "pinned") == "pinned")
        pending._runs = labels_from_starts(getattr(estimator, "runs_", [0]), len(events.t))  # several runs: the same
        return pending

    def _compute(self, pending) -> tuple:
        """The estimate of a :class:`PendingEstimate` (the embedded richer fit)."""
        estimator_type, params, events = pending._estimator_type, pending._params, pending._events
        rich = estimator_type(**params)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the richer fit's own warnings (undetermined coefficients) are not the user's
            rich.fit(events, runs=getattr(pending, "_runs", None))
        observation = events.observation[np.isfinite(events.observation)]
        held = held_commands(events.command)[np.isfinite(events.observation)]  # the command at each reading
        held = held[np.isfinite(held)]  # readings before any command: none
        sensor, action = pending._means()
        pairs = ((rich._sensor_model_raw(), sensor), (rich._action_model_raw(), action))
        d_s = pairs[0][0](observation) - pairs[0][1](observation)
        d_a = pairs[1][0](held) - pairs[1][1](held)
        local = [_difference(*pair) if self.local else None for pair in pairs]
        delta_s = float(np.sqrt(np.mean(d_s * d_s)))
        references = params["references"]
        if pending._pinned:  # the term vanishes at the pinned references
            mean_shape = float(np.mean(PinnedDiscrepancy.shape(observation, references)))
            delta_s = PinnedDiscrepancy(delta_s, references, mean_shape) if mean_shape > 0 else 0.0
        return delta_s, float(np.sqrt(np.mean(d_a * d_a))), pending.scale, local[0], local[1]


class PendingEstimate:
    """A :class:`Discrepancy` estimate of one fit, computed on the first read of :attr:`value`, then kept.

    ``KalmanASAMI.fit`` stores one (:meth:`Discrepancy.prepare`: the events it replayed, the
    richer fit's params, the fit's means) instead of running the embedded richer fit; its models'
    discrepancies are :class:`~asami_prob.models.gaussian.LazyDiscrepancy` views of it
    (:meth:`side`), so the means cost nothing extra and the first band asked of either model
    (``std``, ``discrepancy``, or ``KalmanASAMI.bands_estimate_``) runs the fit once for both. It
    is the estimate *of that fit*: a model taken before the estimator streams on or is refitted
    keeps it (a snapshot), and computing it later gives the numbers ``fit`` would have given
    then, bit for bit. Once computed it drops the events. It pickles (unresolved: with the events).

    Attributes
    ----------
    scale : float
        The coefficients' covariance scale (``nis_scale``; 1.0 otherwise), known at once.
    """

    def __init__(self, bands, estimator_type, params, events, means, scale, pinned):
        self._bands, self._estimator_type, self._params = bands, estimator_type, params
        self._events, self._means, self._pinned = events, means, pinned
        self.scale = float(scale)
        self._value = None

    @classmethod
    def known(cls, value) -> "PendingEstimate":
        """One whose value is already known (no richer fit to run)."""
        pending = cls(None, None, None, None, None, value[2], False)
        pending._value = tuple(value)
        return pending

    @property
    def computed(self) -> bool:
        """Whether the estimate has been computed (or was known)."""
        return self._value is not None

    @property
    def value(self) -> tuple:
        """(delta_S, delta_A, covariance scale, d_S, d_A), computed on first read (see :meth:`Discrepancy.estimate`)."""
        if self._value is None:
            self._value = self._bands._compute(self)
            self._events = self._params = self._means = None  # not needed any more
        return self._value

    def side(self, which: str) -> tuple:
        """(discrepancy, local_discrepancy) of the ``"sensor"`` or the ``"action"`` model."""
        delta_s, delta_a, _, d_s, d_a = self.value
        return (delta_s, d_s) if which == "sensor" else (delta_a, d_a)

    def lazy(self, which: str):
        """A :class:`~asami_prob.models.gaussian.LazyDiscrepancy` of one side (or the numbers, once computed)."""
        if self.computed:
            return self.side(which)
        return LazyDiscrepancy(functools.partial(self.side, which)), None


#: The estimate of a fit without the discrepancy (``bands="coefficients"``, a streaming run): no term, scale 1.
NO_ESTIMATE = PendingEstimate.known((0.0, 0.0, 1.0, None, None))


@functools.lru_cache(maxsize=None)
def _param_names(estimator_type) -> tuple:
    return tuple(estimator_type._param_names())  # inspect.signature: slow, the same for every fit


def _params(estimator) -> dict:
    """``estimator.get_params(deep=False)``, without inspecting the signature again at every fit."""
    return {name: getattr(estimator, name) for name in _param_names(type(estimator))}


def mean_models(layout, x) -> tuple:
    """(S, A) as LinearModels from a Kalman filter's reported mean ``x`` on its ``layout`` (the means of its models)."""
    s = layout.sensor_coefficients(x[layout.iu])
    a = x[layout.ia]
    return LinearModel(layout.sensor, s[0], s[1:]), LinearModel(layout.action, a[0], a[1:])


def _difference(rich, model):
    """rich - model as a LinearModel on the richer basis (nested Legendre bases on one domain), else None."""
    if not (type(rich.basis) is Polynomial and type(model.basis) is Polynomial
            and tuple(rich.basis.domain) == tuple(model.basis.domain)):
        return None
    coefficients = np.array(rich.coefficients, dtype=float)
    coefficients[: model.basis.degree] -= model.coefficients
    return LinearModel(rich.basis, rich.intercept - model.intercept, coefficients)


#: Named settings of the bands (``benchmarks/band_coverage.py --bands``): "none", the coefficients' posterior alone.
BANDS = {
    "none": None,
    "discrepancy": Discrepancy(),
    "constant": Discrepancy(local=False),
    "discrepancy2": Discrepancy(extra_degree=2, extra_centers=4),
    "discrepancy+nis": Discrepancy(nis_scale=True),
}


def resolve_bands(bands):
    """A :class:`Discrepancy` or None, from ``bands``: None or ``"coefficients"`` (the coefficients'
    posterior alone), ``"discrepancy"`` (``Discrepancy()``, KalmanASAMI's default), or a Discrepancy."""
    if bands is None or isinstance(bands, Discrepancy):
        return bands
    if isinstance(bands, str) and bands in ("coefficients", "discrepancy"):
        return None if bands == "coefficients" else Discrepancy()
    raise TypeError(f"bands must be None, 'coefficients', 'discrepancy' or a Discrepancy, got {bands!r}")
