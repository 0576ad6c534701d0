import math

import numpy as np
import pytest

from asami_prob.evaluation import (
    SuccessCriteria,
    action_error,
    evaluate,
    floors,
    scale_consistency,
    sensor_error,
)
from asami_prob.models import RBF, Polynomial
from asami_prob.sims import Aibo

TRUTH = Aibo().ground_truth()


def true_sensor(o):
    return np.interp(o, TRUTH.observations[::-1], TRUTH.states[::-1])


def true_action(c):
    return np.interp(c, TRUTH.commands, TRUTH.velocities)


@pytest.mark.parametrize("a, b", [(0.0, 1.0), (500.0, -0.01), (-3.0, 250.0)])
def test_errors_are_invariant_to_the_gauge(a, b):
    """Models learned in other units (S' = (S - a) / b, A' = A / b) score as the truth does."""
    s_err, a_fit, b_fit = sensor_error(lambda o: (true_sensor(o) - a) / b, TRUTH)
    a_err, k = action_error(lambda c: true_action(c) / b, TRUTH)
    assert s_err == pytest.approx(0.0, abs=1e-9) and a_err == pytest.approx(0.0, abs=1e-9)
    assert b_fit == pytest.approx(b) and k == pytest.approx(b)
    assert scale_consistency(k, b_fit) == pytest.approx(0.0, abs=1e-12)
    assert evaluate(lambda o: (true_sensor(o) - a) / b, lambda c: true_action(c) / b, TRUTH).success


def test_action_error_matches_a_direct_computation():
    learned = lambda c: np.asarray(c, dtype=float)
    err, k = action_error(learned, TRUTH)
    ks = np.linspace(k - 0.05, k + 0.05, 2001)
    brute = np.sqrt(np.mean((TRUTH.velocities[None] - ks[:, None] * TRUTH.commands[None]) ** 2, axis=1))
    assert err == pytest.approx(brute.min(), rel=1e-6)


def test_on_a_drift_domain_the_action_model_s_level_is_not_charged():
    """Where the rate is dW/dt = A(c) + D(W), a constant moved from D to A changes no rate, so no
    log can fix A's level: the action error is min over k and m of RMSE(v - k A(c) - m). The true
    A plus a constant is then exact; where the rate is A(c) alone the same model is off by it."""
    from dataclasses import replace

    from asami_prob.sims.base import GroundTruth

    commands = np.linspace(-1.0, 1.0, 21)
    velocities = 2.0 * commands + 0.5 * commands**3
    truth = GroundTruth(commands=commands, velocities=velocities, states=[0.0, 1.0], observations=[0.0, 1.0],
                        drift_states=[0.0, 1.0], drift_rates=[0.3, -0.2])
    shifted = lambda c: 2.0 * np.asarray(c) + 0.5 * np.asarray(c) ** 3 + 0.7  # noqa: E731
    error, k = action_error(shifted, truth)
    assert error == pytest.approx(0.0, abs=1e-12) and k == pytest.approx(1.0)
    no_drift = replace(truth, drift_states=None, drift_rates=None)
    assert action_error(shifted, no_drift)[0] > 0.5  # the level is the truth's there: 0.63 (k = 0.80 takes a little of the 0.7)


def test_divergence_is_detected():
    # opposite signs: the action model says the state moves the other way
    e = evaluate(true_sensor, lambda c: -true_action(c), TRUTH)
    assert not e.success and "opposite signs" in e.reason
    # a constant sensor model carries no information
    e = evaluate(lambda o: np.zeros_like(o), true_action, TRUTH)
    assert not e.success and math.isinf(e.sensor_error)
    # a non-finite model
    e = evaluate(true_sensor, lambda c: np.full_like(c, np.nan), TRUTH)
    assert not e.success and math.isinf(e.action_error)
    # a scale mismatch: k = b / 1.9 passes (| |k|/|b| - 1 | = 0.47), b / 2.1 does not
    e = evaluate(true_sensor, lambda c: 1.9 * true_action(c), TRUTH)
    assert e.scale_consistency == pytest.approx(1 - 1 / 1.9) and e.success
    e = evaluate(true_sensor, lambda c: 2.1 * true_action(c), TRUTH)
    assert not e.success and "scale consistency" in e.reason
    # thresholds come from the criteria
    noisy = lambda o: true_sensor(o) + 100 * np.sin(o)
    assert evaluate(noisy, true_action, TRUTH).success
    assert not evaluate(noisy, true_action, TRUTH, SuccessCriteria(sensor_fraction=0.01)).success


@pytest.mark.parametrize("sensor, action", [(Polynomial(3), Polynomial(4)), (RBF(6), RBF(9))], ids=str)
def test_floors_are_the_least_squares_fits(sensor, action):
    f = floors(sensor, action, TRUTH)
    for basis, x, y, floor in ((sensor, TRUTH.observations, TRUTH.states, f.sensor), (action, TRUTH.commands, TRUTH.velocities, f.action)):
        basis = basis.with_domain((x.min(), x.max()))
        design = np.column_stack([np.ones_like(x), basis.features(x)])
        rmse = np.sqrt(np.mean((y - design @ np.linalg.lstsq(design, y, rcond=None)[0]) ** 2))
        assert floor == pytest.approx(rmse, rel=1e-9)
    # a learned model of the basis can reach the floor but never beat it
    assert sensor_error(true_sensor, TRUTH)[0] < f.sensor


# ---- the oracle: the same bases fitted with the true state known ---------------------------
def _independent_oracle(log, sensor_degree, action_degree, drift_degree=None):
    """The oracle's two fits written out with monomials (the span of the Legendre bases plus a constant)
    and numpy's lstsq: the sensor on the readings, the increments on the held commands' integrals."""
    seen = np.isfinite(log.observation)
    o, w = log.observation[seen], log.state[seen]
    scale_o = np.max(np.abs(o))
    sensor_coef, *_ = np.linalg.lstsq(np.vander(o / scale_o, sensor_degree + 1), w, rcond=None)
    held, rows, targets = math.nan, [], []
    scale_c = np.nanmax(np.abs(log.command))
    scale_w = np.max(np.abs(log.state))
    for i in range(log.t.size - 1):
        if np.isfinite(log.command[i]):
            held = log.command[i]
        dt = log.t[i + 1] - log.t[i]
        if math.isnan(held) or dt <= 0:
            continue
        row = [dt * (held / scale_c) ** j for j in range(action_degree + 1)]
        if drift_degree is not None:
            row += [dt * 0.5 * ((log.state[i] / scale_w) ** j + (log.state[i + 1] / scale_w) ** j)
                    for j in range(1, drift_degree + 1)]
        rows.append(row)
        targets.append(log.state[i + 1] - log.state[i])
    action_coef, *_ = np.linalg.lstsq(np.array(rows), np.array(targets), rcond=None)
    a = action_coef[: action_degree + 1]
    return (lambda x: np.polyval(sensor_coef, np.asarray(x) / scale_o),
            lambda c: sum(a[j] * (np.asarray(c, dtype=float) / scale_c) ** j for j in range(action_degree + 1)))


@pytest.mark.parametrize("domain_name, duration", [("aibo", 60.0), ("temperature", 900.0), ("tank", 1800.0)])
def test_oracle_matches_an_independent_least_squares(domain_name, duration):
    from asami_prob.evaluation import oracle_fit
    from asami_prob.sims import get_domain

    domain = get_domain(domain_name)
    log, truth = domain.simulate(duration, 3), domain.ground_truth()
    drift = Polynomial(1) if domain_name == "tank" else None
    oracle = oracle_fit(log, Polynomial(3), Polynomial(4), drift)
    sensor, action = _independent_oracle(log, 3, 4, 1 if drift is not None else None)
    np.testing.assert_allclose(oracle.sensor_model(truth.observations), sensor(truth.observations), rtol=1e-7,
                               atol=1e-7 * truth.state_range)
    got, want = oracle.action_model(truth.commands), action(truth.commands)
    if drift is not None:  # A's level is shared with D's (Legendre P_1 has a constant part, a monomial none)
        got, want = np.diff(got), np.diff(want)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6 * truth.velocity_range)
    assert oracle.n_sensor_rows == int(np.isfinite(log.observation).sum())
    assert (oracle.drift_model is not None) == (drift is not None)


def test_oracle_ratios_in_evaluate():
    from asami_prob.evaluation import oracle_fit

    log = Aibo().simulate(60.0, 2)
    oracle = oracle_fit(log, Polynomial(3), Polynomial(4))
    plain = evaluate(true_sensor, true_action, TRUTH)
    assert math.isnan(plain.sensor_oracle_ratio) and math.isnan(plain.action_oracle_error)
    e = evaluate(true_sensor, true_action, TRUTH, oracle=oracle)
    s_oracle, _, _ = sensor_error(oracle.sensor_model, TRUTH)
    a_oracle, _ = action_error(oracle.action_model, TRUTH)
    assert e.sensor_oracle_error == s_oracle > 0 and e.action_oracle_error == a_oracle > 0
    assert e.sensor_oracle_ratio == pytest.approx(e.sensor_error / s_oracle, abs=0) and e.sensor_oracle_ratio < 1e-6
    # the existing fields are those of the evaluation without an oracle
    for name in ("sensor_error", "action_error", "action_scale", "sensor_offset", "sensor_scale",
                 "scale_consistency", "success", "reason"):
        assert getattr(e, name) == getattr(plain, name)
    # a learned model no better than the basis's oracle: a ratio near or above 1
    cubic = evaluate(oracle.sensor_model, lambda c: 2.0 * oracle.action_model(c), TRUTH, oracle=oracle)
    assert cubic.sensor_oracle_ratio == 1.0 and cubic.action_oracle_ratio == pytest.approx(1.0, rel=1e-12)
    diverged = evaluate(lambda o: np.full_like(o, np.nan), true_action, TRUTH, oracle=oracle)
    assert diverged.sensor_oracle_ratio == math.inf


def test_oracle_errors():
    from asami_prob import Log
    from asami_prob.evaluation import oracle_fit

    log = Aibo().simulate(5.0, 0)
    with pytest.raises(ValueError, match="true state"):
        oracle_fit(Log(t=log.t, command=log.command, observation=log.observation), Polynomial(3), Polynomial(4))
    with pytest.raises(ValueError, match="rows"):
        oracle_fit(Log(t=log.t[:3], command=log.command[:3], observation=log.observation[:3], state=log.state[:3]),
                   Polynomial(3), Polynomial(4))
