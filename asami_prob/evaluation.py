"""Evaluation of learned models against the ground truth, as in Section 5.3 of the paper.

The learned models are in the robot's own units, so each is compared after
the best map into true units:

* action error: RMSE over the measured commands between the true state
  velocity v and k * A(c), with k the least-squares scale factor; for a
  domain whose rate also depends on the state (the truth has drift rates,
  dW/dt = A(c) + D(W)), between v and k * A(c) + m: only A + D is observed,
  so A's level is shared with D and is not identifiable, and an offset m is
  fitted with the scale;
* sensor error: RMSE over the measured states between the true state W and
  a + b * S(obs), with a, b the least-squares affine map;
* scale consistency: | |k| / |b| - 1 |, 0 when the two models share one unit
  (the learned velocity is the learned distance per second, so k = b).

A trial *succeeds* when every figure is finite, the sensor error is at most
10 % of the measured state range, the action error at most 10 % of the
measured velocity range, k and b have the same sign and the scale
consistency is at most 0.5. Otherwise it *diverged*: the models learned
carry no usable information (the paper's A0 = 1 failures). On the Aibo the
thresholds are 240 mm and 61.5 mm/s, about 3 and 2 times the paper's mean
errors. They were fixed before any trial was run and are not tuned.

Floors are the best errors a basis can reach, computed the same way: the
least-squares fit of the basis (plus a constant) to the true points.

The *oracle* is what the log itself allows: the same bases fitted by least
squares to the same log with the true state known (:func:`oracle_fit`): the
sensor model regresses the true state on the readings' features, the action
model the true state's increments on the integrated features (Eq. 3, the
paper's action regression, with a drift basis's integral beside it where the
learned model has one). Its errors, computed as above, are the denominators of
the *oracle ratios* :func:`evaluate` returns when given the oracle: 1 when the
data, not the estimator, limit the fit, on every domain alike (a floor ratio
also counts the noise and the exploration against the estimator).

Only this module, and the experiments that call it, read the ground truth.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .models.bases import Basis, Polynomial, resolve_domain
from .models.regressions import LinearModel, integrated_features
from .sims.base import Domain, GroundTruth

__all__ = [
    "Evaluation",
    "SuccessCriteria",
    "Floors",
    "action_error",
    "sensor_error",
    "scale_consistency",
    "evaluate",
    "floors",
    "calibration_figures",
    "drift_time_constant",
    "action_map",
    "Oracle",
    "oracle_fit",
]


def _rmse(residual: np.ndarray) -> float:
    return float(np.sqrt(np.mean(residual * residual)))


def action_error(action_model, truth: GroundTruth) -> tuple[float, float]:
    """RMSE of the optimally scaled action model, and the scale k.

    Parameters
    ----------
    action_model : callable
        Commands (array) to learned state velocities (array).
    truth : GroundTruth

    Returns
    -------
    error : float
        min_k RMSE(v - k A(c)) over ``truth.commands`` (min_{k,m} RMSE(v - k
        A(c) - m) where the truth has a drift); inf for a model that is not
        finite there or is identically zero.
    k : float
        The minimising scale, sum(v A) / sum(A A).
    """
    learned = np.asarray(action_model(truth.commands), dtype=float)
    v = truth.velocities
    norm = float(learned @ learned)
    if not np.isfinite(learned).all() or norm == 0.0:
        return math.inf, math.nan
    if truth.drift_states is not None:  # A's level is shared with D: fit k A + m
        if np.ptp(learned) == 0.0:
            return math.inf, math.nan
        design = np.column_stack([learned, np.ones_like(learned)])
        (k, m), *_ = np.linalg.lstsq(design, v, rcond=None)
        return _rmse(v - design @ np.array([k, m])), float(k)
    k = float(learned @ v) / norm
    return _rmse(v - k * learned), k


def action_map(action_model, truth: GroundTruth) -> tuple[float, float]:
    """(k, m): the map k A(c) + m of the action error (m = 0 unless the truth has a drift)."""
    learned = np.asarray(action_model(truth.commands), dtype=float)
    _, k = action_error(action_model, truth)
    if truth.drift_states is None or not math.isfinite(k):
        return k, 0.0
    return k, float(np.mean(truth.velocities - k * learned))


def sensor_error(sensor_model, truth: GroundTruth) -> tuple[float, float, float]:
    """RMSE of the optimally mapped sensor model, and the map a + b S.

    Returns
    -------
    error, a, b : float
        min_{a,b} RMSE(W - a - b S(obs)) over the measured states; inf error
        (and NaN a, b) for a model that is not finite there or is constant.
    """
    learned = np.asarray(sensor_model(truth.observations), dtype=float)
    if not np.isfinite(learned).all() or np.ptp(learned) == 0.0:
        return math.inf, math.nan, math.nan
    design = np.column_stack([np.ones_like(learned), learned])
    (a, b), *_ = np.linalg.lstsq(design, truth.states, rcond=None)
    return _rmse(truth.states - design @ np.array([a, b])), float(a), float(b)


def scale_consistency(k: float, b: float) -> float:
    """| |k| / |b| - 1 |, the paper's test that both models share one scale."""
    if not (math.isfinite(k) and math.isfinite(b)) or b == 0.0:
        return math.inf
    return abs(abs(k) / abs(b) - 1.0)


@dataclass(frozen=True)
class SuccessCriteria:
    """Thresholds for calling a trial a success (see the module docstring).

    Parameters
    ----------
    sensor_fraction : float
        Largest sensor error, as a fraction of the measured state range.
    action_fraction : float
        Largest action error, as a fraction of the measured velocity range.
    max_scale_inconsistency : float
        Largest | |k|/|b| - 1 |.

    Examples
    --------
    >>> from asami_prob.sims import Aibo
    >>> truth = Aibo().ground_truth()
    >>> strict = SuccessCriteria(sensor_fraction=0.01)
    >>> round(strict.sensor_fraction * truth.state_range, 1)   # mm
    24.0
    """

    sensor_fraction: float = 0.1
    action_fraction: float = 0.1
    max_scale_inconsistency: float = 0.5


@dataclass(frozen=True)
class Evaluation:
    """The figures of one pair of learned models.

    Attributes
    ----------
    sensor_error : float
        State units (mm on the Aibo).
    action_error : float
        State units per second.
    action_scale : float
        k.
    sensor_offset, sensor_scale : float
        a and b.
    scale_consistency : float
        | |k|/|b| - 1 |.
    success : bool
    reason : str
        Why the trial diverged ('' on success).
    sensor_oracle_error, action_oracle_error : float
        The oracle's errors (:func:`oracle_fit`), computed as the learned models' are; NaN when
        :func:`evaluate` was given no oracle.
    sensor_oracle_ratio, action_oracle_ratio : float
        The learned model's error over the oracle's (NaN without an oracle; inf for a learned
        model that is not finite or an oracle error of 0 under a positive learned error).
    """

    sensor_error: float
    action_error: float
    action_scale: float
    sensor_offset: float
    sensor_scale: float
    scale_consistency: float
    success: bool
    reason: str = ""
    sensor_oracle_error: float = math.nan
    action_oracle_error: float = math.nan
    sensor_oracle_ratio: float = math.nan
    action_oracle_ratio: float = math.nan

    def to_dict(self) -> dict:
        return asdict(self)


def evaluate(
    sensor_model, action_model, truth: GroundTruth, criteria: SuccessCriteria = SuccessCriteria(), oracle=None
) -> Evaluation:
    """Evaluate a learned sensor and action model against the ground truth.

    Parameters
    ----------
    sensor_model, action_model : callable
        The learned models, in the estimator's own units.
    truth : GroundTruth
    criteria : SuccessCriteria
    oracle : Oracle, optional
        The same bases fitted with the true state known (:func:`oracle_fit`): the oracle
        errors and ratios are filled in; without it they are NaN.

    Examples
    --------
    >>> from asami_prob.sims import Aibo
    >>> truth = Aibo().ground_truth()
    >>> perfect = evaluate(lambda o: np.interp(o, truth.observations[::-1], truth.states[::-1]),
    ...                    lambda c: np.interp(c, truth.commands, truth.velocities), truth)
    >>> perfect.success, round(perfect.action_error, 9), round(perfect.scale_consistency, 9)
    (True, 0.0, 0.0)
    """
    s_err, a, b = sensor_error(sensor_model, truth)
    a_err, k = action_error(action_model, truth)
    consistency = scale_consistency(k, b)
    reasons = []
    if not (math.isfinite(s_err) and math.isfinite(a_err)):
        reasons.append("a model is not finite or is constant at the measurement points")
    else:
        if s_err > criteria.sensor_fraction * truth.state_range:
            reasons.append(f"sensor error {s_err:.4g} above {criteria.sensor_fraction:g} of the state range")
        if a_err > criteria.action_fraction * truth.velocity_range:
            reasons.append(
                f"action error {a_err:.4g} above {criteria.action_fraction:g} of the velocity range"
            )
        if k * b <= 0:
            reasons.append("the action and sensor scales have opposite signs")
        if consistency > criteria.max_scale_inconsistency:
            reasons.append(f"scale consistency {consistency:.3g} above {criteria.max_scale_inconsistency:g}")
    oracle_figures = {}
    if oracle is not None:
        s_oracle, _, _ = sensor_error(oracle.sensor_model, truth)
        a_oracle, _ = action_error(oracle.action_model, truth)
        oracle_figures = dict(
            sensor_oracle_error=s_oracle,
            action_oracle_error=a_oracle,
            sensor_oracle_ratio=_ratio(s_err, s_oracle),
            action_oracle_ratio=_ratio(a_err, a_oracle),
        )
    return Evaluation(
        sensor_error=s_err,
        action_error=a_err,
        action_scale=k,
        sensor_offset=a,
        sensor_scale=b,
        scale_consistency=consistency,
        success=not reasons,
        reason="; ".join(reasons),
        **oracle_figures,
    )


def _ratio(learned: float, oracle: float) -> float:
    """learned / oracle: inf for a learned error that is not finite, NaN for an oracle that is not."""
    if not math.isfinite(oracle):
        return math.nan
    if not math.isfinite(learned):
        return math.inf
    if oracle == 0.0:
        return 1.0 if learned == 0.0 else math.inf
    return learned / oracle


@dataclass(frozen=True)
class Oracle:
    """The same bases fitted by least squares to a log with the true state known (:func:`oracle_fit`).

    Attributes
    ----------
    sensor_model : LinearModel
        Observation -> true state.
    action_model : LinearModel
        Command -> true rate A(c) (true state units per time unit of the log).
    drift_model : LinearModel or None
        State -> D(W), fitted beside the action model where a drift basis was given (without a
        constant: A's constant stands for it).
    n_sensor_rows, n_action_rows : int
        The rows of the two regressions.

    Examples
    --------
    >>> from asami_prob.sims import Tank
    >>> oracle = oracle_fit(Tank().simulate(600.0, seed=2), Polynomial(3), Polynomial(2), drift_basis=Polynomial(1))
    >>> oracle.n_sensor_rows > 500, oracle.drift_model is not None
    (True, True)
    """

    sensor_model: LinearModel
    action_model: LinearModel
    drift_model: LinearModel | None
    n_sensor_rows: int
    n_action_rows: int


def oracle_fit(log, sensor_basis: Basis, action_basis: Basis, drift_basis: Basis | None = None) -> Oracle:
    """Fit the bases by least squares to ``log`` with its true state: what the data allow.

    Sensor: the true state W at each reading regressed on [1, phi(o)] (Section 3.2's direct
    regression, the state known). Action: the true state's increment between consecutive events
    (Delta t > 0), W(t_{k+1}) - W(t_k), regressed on the increments of the integrated features
    [t, int phi(C)] of Eq. 3 (the command held between events); with ``drift_basis`` also on
    int psi(W) dt, the trapezoid of psi over the true states at the two events.

    Parameters
    ----------
    log : Log
        With ``state`` (a simulated log).
    sensor_basis, action_basis, drift_basis : Basis
        The learned model's bases (``estimator.sensor_model.basis`` and so on); a basis
        without a domain takes the log's range of its input, as the estimators' ``fit`` does
        (observations, commands, true states).

    Returns
    -------
    Oracle

    Raises
    ------
    ValueError
        For a log without a state, or too few rows for a basis.

    Examples
    --------
    >>> from asami_prob.sims import Aibo
    >>> truth, log = Aibo().ground_truth(), Aibo().simulate(60.0, seed=1)
    >>> oracle = oracle_fit(log, Polynomial(3), Polynomial(4))
    >>> e = evaluate(oracle.sensor_model, oracle.action_model, truth, oracle=oracle)
    >>> e.sensor_oracle_ratio, e.action_oracle_ratio
    (1.0, 1.0)
    """
    if not getattr(log, "has_state", False):
        raise ValueError("oracle_fit needs a log with the true state (a simulated log)")
    t, command, observation, state = log.t, log.command, log.observation, log.state
    # sensor: W on [1, phi(o)] at the readings
    seen = np.isfinite(observation)
    sensor_basis = resolve_domain(sensor_basis, observation[seen], "observation")
    design = np.column_stack([np.ones(int(seen.sum())), sensor_basis.features(observation[seen])])
    _enough(design, "sensor")
    coef, *_ = np.linalg.lstsq(design, state[seen], rcond=None)
    sensor_model = LinearModel(sensor_basis, coef[0], coef[1:])
    # action: increments of W on increments of [t, int phi(C)] (and int psi(W) dt)
    action_basis = resolve_domain(action_basis, command, "command")
    first = int(np.flatnonzero(np.isfinite(command))[0])
    t, command, state = t[first:], command[first:], state[first:]
    features = integrated_features(action_basis, t, command, t)
    step = np.diff(t) > 0
    blocks = [np.diff(features, axis=0)[step]]
    if drift_basis is not None:
        drift_basis = resolve_domain(drift_basis, state, "state")
        psi = drift_basis.features(state)
        blocks.append((0.5 * (psi[1:] + psi[:-1]) * np.diff(t)[:, None])[step])
    design = np.hstack(blocks)
    _enough(design, "action")
    coef, *_ = np.linalg.lstsq(design, np.diff(state)[step], rcond=None)
    p = action_basis.n_features + 1
    action_model = LinearModel(action_basis, coef[0], coef[1:p])
    drift_model = None if drift_basis is None else LinearModel(drift_basis, 0.0, coef[p:])
    return Oracle(sensor_model, action_model, drift_model, int(seen.sum()), design.shape[0])


def _enough(design: np.ndarray, what: str) -> None:
    if design.shape[0] < design.shape[1]:
        raise ValueError(f"the {what} oracle needs at least {design.shape[1]} rows, the log gives {design.shape[0]}")


@dataclass(frozen=True)
class Floors:
    """Best-possible errors of a pair of bases at the measurement points."""

    sensor: float
    action: float


def drift_time_constant(drift_model, states) -> float:
    """-1 / (mean slope of D over ``states``): the time constant of a drift, in seconds.

    The slope of D is gauge-free (its unit is 1/s), so this applies to a
    learned drift model in the estimator's units with ``states`` its own
    range, and to the truth in true units alike. Exact for a linear D.
    """
    low, high = float(np.min(states)), float(np.max(states))
    rise = float(np.asarray(drift_model(np.array([high])))[0] - np.asarray(drift_model(np.array([low])))[0])
    return -(high - low) / rise if rise != 0.0 else math.inf


def _basis_floor(basis: Basis, inputs: np.ndarray, targets: np.ndarray, what: str) -> float:
    basis = resolve_domain(basis, inputs, what)
    design = np.column_stack([np.ones(inputs.size), basis.features(inputs)])
    coef, *_ = np.linalg.lstsq(design, targets, rcond=None)
    return _rmse(targets - design @ coef)  # the constant column: the offset m of a drift domain too


def floors(sensor_basis: Basis, action_basis: Basis, truth: GroundTruth) -> Floors:
    """The floors of a sensor basis and an action basis.

    A basis without a domain gets the range of the measurement points.

    Examples
    --------
    >>> from asami_prob.sims import Aibo
    >>> f = floors(Polynomial(3), Polynomial(4), Aibo().ground_truth())
    >>> round(f.sensor, 1), round(f.action, 1)
    (48.8, 17.2)
    """
    return Floors(
        sensor=_basis_floor(sensor_basis, truth.observations, truth.states, "observation"),
        action=_basis_floor(action_basis, truth.commands, truth.velocities, "command"),
    )


#: The paper's hand-measured figures (Section 5.3).
PAPER_CALIBRATION = {"action_quartic_floor": 17.2, "action_identity_scaled": 43.0, "sensor_cubic_floor": 48.8}


def calibration_figures(domain: Domain) -> dict[str, float]:
    """The three figures the paper reports for its measured models, for a simulated domain.

    Returns
    -------
    dict
        ``action_quartic_floor`` (best quartic action model),
        ``action_identity_scaled`` (A0(c) = c after the optimal scale) and
        ``sensor_cubic_floor`` (best cubic sensor model), in the domain's units.
    """
    truth = domain.ground_truth()
    f = floors(Polynomial(3), Polynomial(4), truth)
    identity, _ = action_error(lambda c: np.asarray(c, dtype=float), truth)
    return {
        "action_quartic_floor": f.action,
        "action_identity_scaled": identity,
        "sensor_cubic_floor": f.sensor,
    }
