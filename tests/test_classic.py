import math

import numpy as np
import pytest

from asami_prob import Log
from asami_prob.estimators import ClassicASAMI, Estimator, state_from_action
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo

T_START = 20.0


def weighted_fit(rows, targets, gamma):
    """Independent reference for one UPDATE'd regression: explicit weighted lstsq with an intercept."""
    rows, targets = np.asarray(rows), np.asarray(targets)
    w = np.sqrt(gamma ** np.arange(len(targets) - 1, -1, -1.0))
    design = np.column_stack([np.ones(len(targets)), rows]) * w[:, None]
    coef, *_ = np.linalg.lstsq(design, targets * w, rcond=None)
    return coef


#: The paper's three preset action models (Table 1), written here, not taken from the library.
A0_MODELS = {"identity": lambda c: c, "sign": lambda c: float(np.sign(c)), "constant": lambda c: 1.0}


def legendre(domain, degree):
    """The features of ``Polynomial(degree)`` on ``domain``, from numpy: P_1 .. P_degree of the input scaled to [-1, 1]."""
    low, high = domain

    def features(x):
        z = (2.0 * np.asarray(x, dtype=float) - (low + high)) / (high - low)
        return np.polynomial.legendre.legvander(z, degree)[:, 1:]

    return features


def reference_algorithm_1(log, sensor, action, a0, gamma, lam, t_start):
    """Algorithm 1 written out plainly: every regression re-solved from all stored points (numpy lstsq).

    ``sensor``, ``action``: feature functions of an array (:func:`legendre`). Returns W_a
    before the pull, W_s, and the final coefficient vectors.
    """
    a0 = A0_MODELS[a0]
    n_action = action(np.zeros(1)).shape[1]
    s_rows, s_targets, a_rows, a_targets = [], [], [], []
    w_a, t_prev, command, integrals = 0.0, None, None, np.zeros(n_action + 1)
    out_wa, out_ws = [], []
    t0 = log.t[0]

    def learned_velocity(c):
        if not a_rows:
            return a0(c)
        coef = weighted_fit(a_rows, a_targets, gamma)
        return coef[1] + action(np.array([c]))[0] @ coef[2:]

    for t, c, obs in zip(log.t, log.command, log.observation):
        if t_prev is not None and command is not None:
            dt = t - t_prev
            integrals = integrals + dt * np.r_[1.0, action(np.array([command]))[0]]
            switch = t0 + 2 * t_start
            w_a += a0(command) * max(0.0, min(t, switch) - t_prev)
            w_a += learned_velocity(command) * max(0.0, t - max(t_prev, switch))
        t_prev = t
        if not math.isnan(c):
            command = c
        if math.isnan(obs):
            continue
        out_wa.append(w_a)
        phi = sensor(np.array([obs]))[0]
        w_s = math.nan
        if t - t0 > t_start:
            coef = weighted_fit(s_rows, s_targets, gamma)
            w_s = coef[0] + phi @ coef[1:]
            a_rows.append(integrals.copy())
            a_targets.append(w_s)
            w_a = (1 - lam) * w_a + lam * w_s
        s_rows.append(phi)
        s_targets.append(w_a)
        out_ws.append(w_s)
    return np.array(out_wa), np.array(out_ws), weighted_fit(s_rows, s_targets, gamma), weighted_fit(a_rows, a_targets, gamma)


@pytest.fixture(scope="module")
def log():
    return Aibo().simulate(60.0, seed=101)


@pytest.mark.parametrize("engine", ["python", "compiled"])
@pytest.mark.parametrize("a0", ["identity", "sign", "constant"])
def test_matches_a_plain_reimplementation_of_algorithm_1(log, a0, engine):
    """Both engines against the reference above (tolerances: the reference re-solves by lstsq at every step)."""
    o_domain = (float(np.nanmin(log.observation)), float(np.nanmax(log.observation)))
    c_domain = (float(np.nanmin(log.command)), float(np.nanmax(log.command)))
    sensor, action = Polynomial(3, domain=o_domain), Polynomial(4, domain=c_domain)
    est = ClassicASAMI(sensor, action, a0=a0, gamma=0.99, lam=1 / 30, t_start=T_START, engine=engine).fit(log)
    assert est._kernel == (engine == "compiled")
    ref_wa, ref_ws, ref_s, ref_a = reference_algorithm_1(log, legendre(o_domain, 3), legendre(c_domain, 4), a0, 0.99,
                                                         1 / 30, T_START)
    h = est.history
    scale = np.max(np.abs(ref_wa))
    np.testing.assert_allclose(h.state_from_action, ref_wa, rtol=0, atol=1e-7 * scale)
    np.testing.assert_array_equal(np.isnan(h.state_from_sensor), np.isnan(ref_ws))
    np.testing.assert_allclose(h.state_from_sensor, ref_ws, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(np.r_[est.sensor_model.intercept, est.sensor_model.coefficients], ref_s, rtol=1e-6, atol=1e-9 * scale)
    np.testing.assert_allclose(np.r_[est.action_model.intercept, est.action_model.coefficients], ref_a[1:], rtol=1e-6, atol=1e-9)


def test_ramp_up_phases(log):
    est = ClassicASAMI(Polynomial(3), Polynomial(4), a0="identity", t_start=T_START).fit(log)
    h = est.history
    early = h.t <= T_START
    # phase 1: no sensor estimate, W_a is exactly the integral of A_0(C) = C
    assert np.all(np.isnan(h.state_from_sensor[early])) and np.all(np.isfinite(h.state_from_sensor[~early]))
    _, w_a0 = state_from_action(log, lambda c: np.asarray(c))
    np.testing.assert_allclose(h.state_from_action[early], w_a0[early], rtol=1e-12, atol=1e-9)
    # phase 2 (t_start < t < 2 t_start): W_a still moves at A_0(C) between observations, then is pulled
    wa, ws = h.state_from_action, h.state_from_sensor
    after_pull = np.where(np.isnan(ws), wa, (1 - est.lam) * wa + est.lam * ws)
    increments = wa[1:] - after_pull[:-1]
    _, a0_path = state_from_action(log, lambda c: np.asarray(c))
    a0_steps = np.diff(a0_path)
    phase2 = (h.t[1:] > T_START) & (h.t[1:] <= 2 * T_START)
    np.testing.assert_allclose(increments[phase2], a0_steps[phase2], rtol=1e-9, atol=1e-9)
    # phase 3: it moves at the learned A_t instead, which is not A_0
    phase3 = h.t[1:] > 2 * T_START + 1
    assert np.max(np.abs(increments[phase3] - a0_steps[phase3])) > 1.0


def test_the_pull(log):
    """lam = 0: W_a never feels W_s; lam = 1: W_a is reset to W_s at each observation."""
    free = ClassicASAMI(Polynomial(3), Polynomial(4), lam=0.0, t_start=T_START).fit(log)
    t = free.history.t
    _, w_a0 = state_from_action(log, lambda c: np.asarray(c))
    early = t <= 2 * T_START
    np.testing.assert_allclose(free.history.state_from_action[early], w_a0[early], rtol=1e-12, atol=1e-9)
    tied = ClassicASAMI(Polynomial(3), Polynomial(4), lam=1.0, t_start=T_START).fit(log)
    h = tied.history
    wa, ws = h.state_from_action, h.state_from_sensor
    _, a0_path = state_from_action(log, lambda c: np.asarray(c))
    phase2 = (h.t[1:] > T_START + 0.2) & (h.t[1:] <= 2 * T_START)
    np.testing.assert_allclose((wa[1:] - ws[:-1])[phase2], np.diff(a0_path)[phase2], rtol=1e-9, atol=1e-9)


def test_forgetting(log):
    """The final sensor model is the gamma-weighted fit of the (obs, W_a after the pull) pairs."""
    for gamma in (1.0, 0.995):
        est = ClassicASAMI(Polynomial(3), Polynomial(4), gamma=gamma).fit(log)
        wa, ws = est.history.state_from_action, est.history.state_from_sensor
        targets = np.where(np.isnan(ws), wa, (1 - est.lam) * wa + est.lam * ws)
        obs = log.observation[~np.isnan(log.observation)]
        basis = est.sensor_model.basis
        coef = weighted_fit(basis.features(obs), targets, gamma)
        np.testing.assert_allclose(est.sensor_model.coefficients, coef[1:], rtol=1e-8)
    # a smaller gamma forgets faster: the model follows recent data more
    slow = ClassicASAMI(Polynomial(3), Polynomial(4), gamma=1.0).fit(log).sensor_model
    fast = ClassicASAMI(Polynomial(3), Polynomial(4), gamma=0.99).fit(log).sensor_model
    assert not np.allclose(slow.coefficients, fast.coefficients)


def test_fit_and_streaming_give_bit_identical_models(log):
    fitted = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log)
    # fit knows the log's length: t_start (stated in readings) is its min(400, n // 4)-th reading's time;
    # streaming, given that t_start, is the same path
    readings = np.flatnonzero(~np.isnan(log.observation))
    assert fitted.t_start_ == log.t[readings[min(400, readings.size // 4) - 1]] - log.t[0]
    live = ClassicASAMI(Polynomial(3), Polynomial(4), t_start=fitted.t_start_)
    live.reset(
        observation_domain=(np.nanmin(log.observation), np.nanmax(log.observation)),
        command_domain=(np.nanmin(log.command), np.nanmax(log.command)),
    )
    for t, c, o in zip(log.t, log.command, log.observation):
        if not np.isnan(c):
            live.on_command(t, c)
        if not np.isnan(o):
            live.on_observation(t, o)
    for name in ("sensor_model", "action_model"):
        a, b = getattr(fitted, name), getattr(live, name)
        assert a.intercept == b.intercept and a.coefficients.tobytes() == b.coefficients.tobytes()
    assert fitted.history.state_from_action.tobytes() == live.history.state_from_action.tobytes()
    assert isinstance(fitted, Estimator)


def test_never_reads_the_state(log):
    class EventsOnly:
        """A log with no state at all: only what a robot records."""

        def events(self):
            return log.events()

    a = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(EventsOnly())
    b = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log)
    assert a.sensor_model.coefficients.tobytes() == b.sensor_model.coefficients.tobytes()
    scrambled = Log(log.t, log.command, log.observation, state=np.zeros(len(log)))
    c = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(scrambled)
    assert c.action_model.coefficients.tobytes() == b.action_model.coefficients.tobytes()


def test_snapshots_every_interval(log):
    est = ClassicASAMI(Polynomial(3), Polynomial(4), snapshot_interval=10.0).fit(log)
    times = [s.t for s in est.history.snapshots]
    assert len(times) == 6 and times[0] == 0.0
    assert all(10 * i <= t < 10 * i + 0.07 for i, t in enumerate(times))
    assert est.history.snapshots[0].action_model is None  # nothing learned before t_start
    assert est.history.snapshots[-1].action_model is not None


def test_errors():
    with pytest.raises(ValueError, match="a0"):
        ClassicASAMI(Polynomial(3), Polynomial(4), a0="linear").fit(Aibo().simulate(5.0, 1))
    with pytest.raises(ValueError, match="lam"):
        ClassicASAMI(Polynomial(3), Polynomial(4), lam=2.0).reset((0.0, 1.0), (0.0, 1.0))
    with pytest.raises(ValueError, match="gamma"):
        ClassicASAMI(Polynomial(3), Polynomial(4), gamma=0.0).reset((0.0, 1.0), (0.0, 1.0))
    live = ClassicASAMI(Polynomial(3), Polynomial(4))
    with pytest.raises(ValueError, match="no domain"):
        live.on_command(0.0, 10.0)
    with pytest.raises(ValueError, match="not been started"):
        ClassicASAMI(Polynomial(3), Polynomial(4)).sensor_model
    live = ClassicASAMI(Polynomial(3, (0.0, 60.0)), Polynomial(4, (-300.0, 300.0)))
    live.on_command(1.0, 10.0)
    with pytest.raises(ValueError, match="backwards"):
        live.on_observation(0.5, 20.0)
    with pytest.raises(ValueError, match="finite"):
        live.on_observation(2.0, math.nan)
    with pytest.raises(ValueError, match="no sensor model"):
        live.sensor_model
    live.on_observation(2.0, 20.0)
    with pytest.raises(ValueError, match="no action model"):
        live.action_model
    assert live.sensor_model(np.array([20.0])).shape == (1,)


def test_custom_starting_model_is_used():
    log = Aibo().simulate(30.0, seed=5)
    est = ClassicASAMI(Polynomial(3), Polynomial(4), a0=lambda c: 2.0 * c, t_start=T_START).fit(log)
    _, w = state_from_action(log, lambda c: 2.0 * np.asarray(c))
    early = est.history.t <= T_START
    np.testing.assert_allclose(est.history.state_from_action[early], w[early], rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("estimator", ["classic", "kalman"])
def test_fit_refuses_a_log_whose_range_is_one_value(estimator):
    from asami_prob.estimators import KalmanASAMI

    make = {"classic": ClassicASAMI, "kalman": KalmanASAMI}[estimator]
    flat = Log([0.0, 0.1, 0.2], [50.0, np.nan, np.nan], [30.0, 30.0, 30.0])
    with pytest.raises(ValueError, match="observation basis .* has no domain"):
        make(Polynomial(3), Polynomial(4)).fit(flat)
    one_command = Log([0.0, 0.1, 0.2], [50.0, np.nan, np.nan], [30.0, 31.0, 32.0])
    # one command level fits what it can (issue 20): the command domain is padded to 50 -/+ 25
    est = make(Polynomial(3), Polynomial(4)).fit(one_command)  # no longer raises
    if estimator == "kalman":  # (classic ASAMI has no action model before t_start = 20 s)
        assert tuple(est.action_model.basis.domain) == (25.0, 75.0)
    # with domains given, the same log is accepted
    make(Polynomial(3, (0.0, 60.0)), Polynomial(4, (-300.0, 300.0))).fit(one_command)
