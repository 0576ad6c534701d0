"""The estimators' options as small objects passed to the constructor (the keywords build them too).

* :class:`Forgetting` -- how old data fade in classic ASAMI's regressions: per observation (the
  paper's gamma) or per second (a half-life); ``gamma=`` / ``half_life=`` are its shorthands.
* :class:`Noise` -- the Kalman estimator's noise levels, each fixed or tuned from the log
  (:mod:`asami_prob.estimators.noise`); ``measurement_noise=``, ``process_noise=``,
  ``reading_noise=`` are its shorthands.
* :class:`Lag` -- first-order lags of the Kalman estimator's plant: of the rate behind the command
  (actuation) and of the sensed state behind the state (sensing), each off, of a known time
  constant, or learned.

An option given both ways (the object and one of its shorthands) is refused at ``reset`` /
``fit``, naming both, as are two shorthands that contradict each other.

Examples
--------
>>> from asami_prob.estimators import ClassicASAMI
>>> from asami_prob.models import Polynomial
>>> ClassicASAMI(Polynomial(3), Polynomial(4), forgetting=Forgetting(half_life=34.6)).forgetting
Forgetting(gamma=None, half_life=34.6)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from typing import Callable

import numpy as np

from ..models.bases import Basis
from .checks import number

__all__ = ["Forgetting", "Noise", "Lag", "LEARN", "PAPER_GAMMA", "starting_action_model", "action_prior"]

#: The paper's per-observation forgetting factor (Table 1).
PAPER_GAMMA = 0.999


class _Option:
    """What the options share: their fields as parameters (for ``get_params(deep=True)`` and nested ``set_params``)."""

    def get_params(self, deep: bool = True) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def set_params(self, **params):
        """A copy with the given fields changed (the options are frozen)."""
        return replace(self, **params)


@dataclass(frozen=True)
class Forgetting(_Option):
    """How old data fade: a weight gamma per observation, or a half-life in seconds.

    Parameters
    ----------
    gamma : float or None
        Each update multiplies the earlier points' weights by gamma, in (0, 1] (the paper's
        form; its value 0.999 when neither is given).
    half_life : float or None
        A point's weight halves every ``half_life`` seconds, whatever the frame rate: each
        update discounts by 2**(-dt / half_life), dt the time since that regression's previous
        update. The paper's gamma = 0.999 at 20 Hz is a half-life of 34.6 s.

    Raises
    ------
    ValueError
        For both given, or a value out of range; TypeError for a value that is not a number.

    Examples
    --------
    >>> Forgetting().per_observation, Forgetting(half_life=30.0).half_life
    (0.999, 30.0)
    """

    gamma: float | None = None
    half_life: float | None = None

    def __post_init__(self):
        if self.gamma is not None and self.half_life is not None:
            raise ValueError(f"give gamma (per observation) or half_life (seconds), not both: gamma={self.gamma!r}, "
                             f"half_life={self.half_life!r}")
        number("gamma", self.gamma, "lie in (0, 1]", lambda g: 0.0 < g <= 1.0, none=True)
        number("half_life", self.half_life, "be a positive number of seconds", lambda v: math.isfinite(v) and v > 0,
               none=True)

    @property
    def per_observation(self) -> float:
        """gamma (the paper's 0.999 when not given); with a half-life, what degree selection's noise estimate uses."""
        return PAPER_GAMMA if self.gamma is None else float(self.gamma)

    @classmethod
    def resolve(cls, forgetting, gamma, half_life) -> "Forgetting":
        """The option from the ``forgetting`` object or its shorthands ``gamma`` and ``half_life`` (not both ways)."""
        if forgetting is not None:
            if not isinstance(forgetting, Forgetting):
                raise TypeError(f"forgetting must be a Forgetting, got {forgetting!r} ({type(forgetting).__name__})")
            if gamma is not None or half_life is not None:
                raise ValueError(f"give forgetting= or its shorthands gamma= / half_life=, not both: "
                                 f"forgetting={forgetting!r}, gamma={gamma!r}, half_life={half_life!r}")
            return forgetting
        return cls(gamma, half_life)


@dataclass(frozen=True)
class Noise(_Option):
    """The Kalman estimator's noise levels; None: tuned from the log as it runs (:mod:`~asami_prob.estimators.noise`).

    Parameters
    ----------
    measurement : float or None
        Standard deviation of the pseudo-measurement S(obs) - W (units of the span D), > 0.
    process : float or None
        Random-walk standard deviation of W per sqrt(second) (units of D), >= 0.
    reading : float or None
        Standard deviation of a reading (the reading's units), > 0.

    Examples
    --------
    >>> Noise.fixed(0.2, 0.01)
    Noise(measurement=0.2, process=0.01, reading=None)
    >>> Noise().self_tuned
    True
    """

    measurement: float | None = None
    process: float | None = None
    reading: float | None = None

    def __post_init__(self):
        number("measurement_noise", self.measurement, "be positive and finite", lambda v: math.isfinite(v) and v > 0,
               none=True)
        number("process_noise", self.process, "be nonnegative and finite", lambda v: math.isfinite(v) and v >= 0,
               none=True)
        number("reading_noise", self.reading, "be positive", lambda v: math.isfinite(v) and v > 0, none=True)

    @classmethod
    def fixed(cls, measurement: float, process: float, reading: float | None = None) -> "Noise":
        """r and q_W as given (and sigma_o, if given): the filter's noise is not tuned."""
        return cls(measurement, process, reading)

    @property
    def self_tuned(self) -> bool:
        """Whether every level is tuned from the log."""
        return self.measurement is None and self.process is None and self.reading is None

    @classmethod
    def resolve(cls, noise, measurement_noise, process_noise, reading_noise) -> "Noise":
        """The option from the ``noise`` object or its shorthands (not both ways)."""
        if noise is not None:
            if not isinstance(noise, Noise):
                raise TypeError(f"noise must be a Noise, got {noise!r} ({type(noise).__name__})")
            given = {k: v for k, v in (("measurement_noise", measurement_noise), ("process_noise", process_noise),
                                       ("reading_noise", reading_noise)) if v is not None}
            if given:
                raise ValueError(f"give noise= or its shorthands, not both: noise={noise!r}, "
                                 + ", ".join(f"{k}={v!r}" for k, v in given.items()))
            return noise
        return cls(measurement_noise, process_noise, reading_noise)


#: The value of a :class:`Lag` field whose time constant the filter learns.
LEARN = "learn"


def _check_tau(name: str, value):
    if value is None or (isinstance(value, str) and value == LEARN):
        return
    if isinstance(value, str):
        raise ValueError(f"{name} must be None, a time constant in seconds or {LEARN!r}, got {value!r}")
    number(name, value, f"be None, a positive number of seconds or {LEARN!r}",
           lambda v: math.isfinite(v) and v > 0)


@dataclass(frozen=True)
class Lag(_Option):
    """First-order lags of the plant, as extra states of the Kalman estimator's filter.

    Actuation lag: the rate r follows the action model with time constant tau_a, and the state
    integrates the rate; sensing lag: the sensor reads a lagged state L with time constant tau_s,

        dr/dt = (A(c) - r) / tau_a,   dW/dt = r,   dL/dt = (W - L) / tau_s,   reading = S^{-1}(L) + n

    (without an actuation lag dW/dt = A(c); without a sensing lag the sensor reads W). Each is
    None (no lag), a known time constant in seconds (fixed), or ``"learn"``: log(tau) is a
    state of the filter with the prior log(tau) ~ N(log(prior_tau), prior_log_std**2).
    The prior's median: by default two reading intervals (the median interval of the log under
    ``fit``; 1 s streaming): a lag shorter than the sampling is invisible, and on tuning seeds 1-3
    (the throttle's 0.25 s lags at 20 Hz, the temperature block's 8 s at 1 Hz) a prior median of
    1 s or 0.1 s whatever the log got stuck on a wrong local solution on some of them.
    A learned tau is held between 0.1 of the mean reading interval and 10 times the time elapsed
    (the range in which the log can tell it at all; without it one extended update on tuning machines
    5014, 5020, 5032 moved log tau by thousands and exp overflowed): a tau at either end of that range
    says the log did not determine it.

    Parameters
    ----------
    actuation, sensing : None, float or "learn"
        tau_a and tau_s, seconds.
    prior_tau : float or None
        Prior median of a learned time constant, seconds (None: two reading intervals, above).
    prior_log_std : float
        Prior standard deviation of a learned log(tau) (default 1.5: a factor e^1.5 = 4.5 a
        standard deviation).
    log_tau_noise : float
        Random walk of a learned log(tau), per sqrt(second) (default 0.01). Without it (0) the
        extended filter's variance of log tau collapses on the early linearisations, made while the
        models are still unknown, and tau stays near its prior: on the temperature block tau_a was
        learned as 7.3, 4.7, 2.2 s for 8 s with 0, and 8.4, 8.4, 6.6 s with 0.01 (tuning seeds 1-3;
        0.003, 0.006, 0.01, 0.03 and 0.1 tried on the throttle's and the temperature block's lags,
        0.03 and more let tau run away).

    Raises
    ------
    ValueError
        For a value out of range; TypeError for one that is not a number.

    Examples
    --------
    >>> Lag(actuation="learn").learned, Lag(sensing=8.0).active, Lag().active
    (('actuation',), True, False)
    """

    actuation: float | str | None = None
    sensing: float | str | None = None
    prior_tau: float | None = None
    prior_log_std: float = 1.5
    log_tau_noise: float = 0.01

    def __post_init__(self):
        _check_tau("actuation", self.actuation)
        _check_tau("sensing", self.sensing)
        number("prior_tau", self.prior_tau, "be a positive number of seconds or None",
               lambda v: math.isfinite(v) and v > 0, none=True)
        number("prior_log_std", self.prior_log_std, "be positive and finite", lambda v: math.isfinite(v) and v > 0)
        number("log_tau_noise", self.log_tau_noise, "be nonnegative and finite", lambda v: math.isfinite(v) and v >= 0)

    @property
    def active(self) -> bool:
        """Whether there is any lag."""
        return self.actuation is not None or self.sensing is not None

    @property
    def learned(self) -> tuple[str, ...]:
        """The lags whose time constant is learned (``"actuation"``, ``"sensing"``)."""
        return tuple(name for name in ("actuation", "sensing") if getattr(self, name) == LEARN)


def _identity(c: float) -> float:
    return c


def _sign(c: float) -> float:
    return float(np.sign(c))


def _constant(c: float) -> float:
    return 1.0


_A0 = {"identity": _identity, "sign": _sign, "constant": _constant}


def starting_action_model(a0) -> Callable[[float], float]:
    """The preset action model A_0 from its name or a callable.

    ``"identity"``: A_0(c) = c; ``"sign"``: A_0(c) = sgn(c); ``"constant"``:
    A_0(c) = 1 (the paper's three, Table 1); or any callable of one command.
    """
    if callable(a0):
        return lambda c: float(a0(c))
    try:
        return _A0[a0]
    except (KeyError, TypeError):
        raise ValueError(f"a0 must be one of {sorted(_A0)} or a callable, got {a0!r}") from None


def action_prior(a0, action: Basis, prior_std: float) -> tuple[np.ndarray, float]:
    """Prior mean and standard deviation of the action coefficients a.

    Without ``a0``: zero mean, ``prior_std``. With it: the least-squares fit of
    A0 on 4 (1 + p) + 1 evenly spaced commands over the action domain, and a
    standard deviation of at least 10 times A0's largest value there, so the
    prior stays broad.
    """
    n_a = action.n_features + 1
    if a0 is None:
        return np.zeros(n_a), prior_std
    a0 = starting_action_model(a0)
    grid = np.linspace(*action.domain, 4 * n_a + 1)
    target = np.array([a0(c) for c in grid])
    design = np.column_stack([np.ones(grid.size), action.features(grid)])
    mean = np.linalg.lstsq(design, target, rcond=None)[0]
    return mean, max(prior_std, 10.0 * float(np.max(np.abs(target))))
