"""Planning with learned models (Section 3.1), checked against simulations whose truth answers the questions."""

from __future__ import annotations

import math

import pytest

from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.models import Polynomial
from asami_prob.planning import (
    PlanningError,
    command_for_steady_state,
    command_to_reach,
    operating_point,
    steady_state,
    state_from_reading,
    time_to_reach,
    velocity_from_command,
)
from asami_prob.sims import Aibo


@pytest.fixture(scope="module")
def aibo_fit():
    domain = Aibo()
    units = tuple((float(domain.mean_reading(d)), d) for d in (1400.0, 3400.0))
    est = KalmanASAMI(Polynomial(3), Polynomial(4), units=units).fit(domain.simulate(150.0, seed=62))
    return domain, est


def test_the_state_of_a_reading(aibo_fit):
    """Within 150 mm of the truth (the fit's sensor error on this seed is 70 mm RMS, test_units)."""
    domain, est = aibo_fit
    for d in (1600.0, 2400.0, 3200.0):
        assert state_from_reading(est, float(domain.mean_reading(d))) == pytest.approx(d, abs=150.0)


def test_the_time_and_the_command_for_a_move(aibo_fit):
    """From 3000 mm to 2000 mm at command 200: the truth takes 1000 / v(200) s (the lag adds 0.15 s).

    Bounds: 15 % on the time (the action error at c = 200 is about 20 mm/s of 230, 9 %, and the
    sensor error at both ends adds), 25 command units on the command (the action curve's slope
    there is about 1.3 mm/s per unit: 15 % of 230 mm/s is 27 units)."""
    domain, est = aibo_fit
    o_far, o_near = (float(domain.mean_reading(d)) for d in (3000.0, 2000.0))
    truth = 1000.0 / abs(float(domain.walking_speed(200.0)))
    assert time_to_reach(est, 200.0, o_far, o_near) == pytest.approx(truth, rel=0.15)
    assert command_to_reach(est, o_far, o_near, truth) == pytest.approx(200.0, abs=25.0)
    back = command_to_reach(est, o_near, o_far, truth)  # walking back: a negative command
    assert back < 0


def test_questions_outside_the_learned_range_are_refused(aibo_fit):
    _, est = aibo_fit
    low, high = est.sensor_model.basis.domain
    with pytest.raises(PlanningError, match=f"reading 200 is outside the range the models were learned on, {low:g} to {high:g}"):
        state_from_reading(est, 200.0)
    with pytest.raises(PlanningError, match="command 900 is outside"):
        velocity_from_command(est, 900.0)
    with pytest.raises(PlanningError, match="never brings"):
        time_to_reach(est, -250.0, 25.0, 40.0)  # walking backwards does not make the beacon bigger
    with pytest.raises(PlanningError, match="no command in the learned range"):
        command_to_reach(est, 25.0, 40.0, 0.01)  # far too fast for any command
    with pytest.raises(PlanningError, match="duration must be a positive number of seconds"):
        command_to_reach(est, 25.0, 40.0, -1.0)


@pytest.fixture(scope="module")
def newton_fit():
    """The synthetic plant of tests/test_drift.py (dW/dt = RATE c - (W - 20) / 120, readings 3 W), fitted with drift."""
    from test_drift import newton_plant_log

    units = ((60.0, 20.0), (66.0, 22.0))  # readings are exactly 3 W: two known temperatures
    return KalmanASAMI(Polynomial(1), Polynomial(1), drift=Polynomial(1), measurement="state", units=units).fit(
        newton_plant_log(11)
    )


def test_with_a_drift_model_the_time_follows_newton_cooling(newton_fit):
    """Truth for a held c: W approaches W_eq = 20 + 120 RATE c, t = 120 ln((W_0 - W_eq) / (W_1 - W_eq)).

    Bound 3 %: the time constant is recovered to 0.05 % and the rate to about 1 % there."""
    from test_drift import RATE, TAU

    est = newton_fit
    c, w0, w1 = 0.8, 17.5, 21.0  # within the log's states, 16.8-21.6
    w_eq = 20.0 + TAU * RATE * c
    truth = TAU * math.log((w0 - w_eq) / (w1 - w_eq))
    assert time_to_reach(est, c, 3 * w0, 3 * w1) == pytest.approx(truth, rel=0.03)
    assert command_to_reach(est, 3 * w0, 3 * w1, truth) == pytest.approx(c, abs=0.03)
    assert velocity_from_command(est, c, state=w0) == pytest.approx(RATE * c - (w0 - 20.0) / TAU, rel=0.03)
    with pytest.raises(PlanningError, match="give state="):
        velocity_from_command(est, c)
    with pytest.raises(PlanningError, match="never brings"):  # beyond the equilibrium it cannot go
        time_to_reach(est, 0.1, 3 * 18.0, 3 * 21.0)  # W_eq = 20.6


def test_the_operating_point_of_newton_cooling(newton_fit):
    """W* = 20 + TAU RATE c, tau = TAU, gain = TAU RATE, reading 3 W*, from the drift fit.

    Bounds as above: the time constant to 1 % (recovered to 0.05 %), the rate to about 1 %, so
    W* - 20 and the gain to 3 %; W* itself within 0.1 (its offset from 20 is at most 2.4 here)."""
    from test_drift import AMBIENT, RATE, TAU

    for c in (-0.4, -0.1, 0.2):  # W* = 17.6, 19.4, 21.2: within the log's states, 16.8-21.6
        p = operating_point(newton_fit, c)
        w_eq = AMBIENT + TAU * RATE * c
        assert p.command == c
        assert p.state == pytest.approx(w_eq, abs=0.1) and steady_state(newton_fit, c) == p.state
        assert p.time_constant == pytest.approx(TAU, rel=0.01)
        assert p.gain == pytest.approx(TAU * RATE, rel=0.03)
        assert float(newton_fit.sensor_model(p.reading)) == pytest.approx(p.state, abs=1e-6)
        assert command_for_steady_state(newton_fit, p.reading) == pytest.approx(c, abs=1e-6)


def test_operating_point_errors(newton_fit, aibo_fit):
    _, no_drift = aibo_fit
    with pytest.raises(PlanningError, match="no drift model"):
        operating_point(no_drift, 100.0)
    with pytest.raises(PlanningError, match="no drift model"):
        command_for_steady_state(no_drift, 30.0)
    low, high = newton_fit.action_model.basis.domain
    with pytest.raises(PlanningError, match="outside the range"):
        operating_point(newton_fit, high + 1.0)
    with pytest.raises(PlanningError, match="no stable steady state"):  # W* beyond the learned states
        operating_point(newton_fit, high)
    with pytest.raises(PlanningError, match="outside the range"):
        command_for_steady_state(newton_fit, 1e6)


def test_operating_point_refuses_an_unstable_plant():
    """D'(W) > 0 (a runaway): the root exists but is not a steady state."""
    from asami_prob.models import LinearModel

    class Runaway:
        sensor_model = LinearModel(Polynomial(1, (0.0, 100.0)), 50.0, [50.0])
        action_model = LinearModel(Polynomial(1, (0.0, 2.0)), 2.0, [2.0])
        drift_model = LinearModel(Polynomial(1, (0.0, 100.0)), 3.0, [5.0])  # D(W) = (W - 20) / 10

    with pytest.raises(PlanningError, match="unstable one"):
        operating_point(Runaway, 0.5)  # root at W = 0: -> 20 - 10 = 10


def test_any_object_with_the_models_will_do(aibo_fit):
    """A classic fit, and a plain namespace of models, answer the same way."""
    _, est = aibo_fit

    class Models:
        sensor_model = est.sensor_model
        action_model = est.action_model

    assert state_from_reading(Models, 30.0) == state_from_reading(est, 30.0)
    classic = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(Aibo().simulate(60.0, seed=3))
    assert math.isfinite(velocity_from_command(classic, 150.0))
