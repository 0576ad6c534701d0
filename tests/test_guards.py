"""Guards: laws with known answers that the rest of the suite does not pin down.

Only the public API is used (constructor arguments, the streaming methods, the documented
properties and the state layout x = [W, u, a] of ``filter``), so that these tests survive a
restructuring of ``asami_prob.estimators`` and ``asami_prob.models``.

Part 1 pins single lines of the Kalman filter and of degree selection (each test names the
line it guards). Part 2 checks the consistency of the innovations (NIS) with free sensor
coefficients, on data drawn from the filter's own model. Part 3 re-derives the reading
measurement (an extended Kalman filter) in plain numpy from the equations of the
``asami_prob.estimators.kalman`` module docstring and checks that KalmanASAMI computes it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from asami_prob.estimators import ClassicASAMI, KalmanASAMI, default_references
from asami_prob.log import Log
from asami_prob.models import AutoPolynomial, Polynomial
from asami_prob.sims import Aibo

REFERENCES = (10.0, 30.0)  # readings of W = 0 and W = 1 when the reading is 10 + 20 W
SENSOR_DOMAIN = (0.0, 40.0)
COMMAND_DOMAIN = (-1.0, 1.0)


# ---- helpers ---------------------------------------------------------------------------------
def simulate(seed, duration, action, reading, q=0.0, hold=3.0, low=-0.2, high=1.2, dt=(0.04, 0.06)):
    """A hand-made log: W integrated exactly under piecewise-constant commands, plus process noise.

    dW = action(c) dt + q dB; the command is redrawn (|c| in [0.2, 1]) every ``hold`` seconds and
    turned round when W leaves [low, high]; ``reading(W, rng)`` gives the observations.
    """
    rng = np.random.default_rng(seed)
    t, w, direction = 0.0, 0.5, 1
    c = rng.uniform(0.2, 1.0)
    ts, cs, ws = [0.0], [c], [w]
    next_command = hold
    while t < duration:
        step = rng.uniform(*dt)
        w += action(c) * step + q * math.sqrt(step) * rng.standard_normal()
        t += step
        command = math.nan
        turn = (direction > 0 and w > high) or (direction < 0 and w < low)
        if t >= next_command or turn:
            if turn:
                direction = -direction
            c = command = direction * rng.uniform(0.2, 1.0)
            next_command = t + hold
        ts.append(t)
        cs.append(command)
        ws.append(w)
    ws = np.array(ws)
    return Log(t=ts, command=cs, observation=reading(ws, rng), state=ws)


def events(log):
    """(t, command, observation) per event, NaN where absent (the order fit() replays them in)."""
    return zip(log.t.tolist(), log.command.tolist(), log.observation.tolist())


def stream(est, rows):
    """Feed a started estimator (t, command, observation) rows: at each the command first, then the reading."""
    for t, c, o in rows:
        if not math.isnan(c):
            est.on_command(t, c)
        if not math.isnan(o):
            est.on_observation(t, o)
    return est


def c_last(log):
    """The command held at the end of a log."""
    given = log.command[~np.isnan(log.command)]
    return float(given[-1])


def model_row(basis, x):
    """[1, phi(x)] for one scalar input."""
    return np.r_[1.0, basis.features(np.array([float(x)]))[0]]


def pinned_by_hand(basis, references, span):
    """The pinned sensor from numpy's SVD (not the library's pin): s = s_p + N u with S(o_1) = 0, S(o_2) = D for all u.

    s_p is the pseudo-inverse of K = [[1, psi(o_1)], [1, psi(o_2)]] applied to [0, D] (the
    minimum-norm solution), N the right singular vectors of K beyond its rank.
    """
    k = np.array([model_row(basis, o) for o in references])
    return np.linalg.pinv(k) @ np.array([0.0, span]), np.linalg.svd(k)[2][2:].T


def to_models(x, p, offset, null):
    """[W, u, a] and its covariance as [W, s, a], s = s_p + N u: what every parametrisation of the pin agrees on."""
    n_u, n_s = null.shape[1], offset.size
    t = np.zeros((x.size - n_u + n_s, x.size))
    t[0, 0] = 1.0
    t[1 : 1 + n_s, 1 : 1 + n_u] = null
    t[1 + n_s :, 1 + n_u :] = np.eye(x.size - 1 - n_u)
    return t @ x + np.r_[0.0, offset, np.zeros(x.size - 1 - n_u)], t @ p @ t.T


def model_slope(basis, s, x):
    """d/dx of [1, phi(x)] . s by the five-point stencil: exact (to rounding) for polynomials of degree <= 4."""
    low, high = basis.domain
    h = 1e-3 * (high - low)
    x = np.asarray(x, dtype=float)
    points = x.reshape(-1, 1) + h * np.array([-2.0, -1.0, 1.0, 2.0])
    values = (basis.features(points.reshape(-1)) @ s[1:]).reshape(points.shape)
    return (values @ (np.array([1.0, -8.0, 8.0, -1.0]) / (12.0 * h))).reshape(x.shape)


def invert(basis, s, w, start, iterations=60):
    """o with [1, psi(o)] . s = w by Newton's method from ``start``, vectorised; NaN where it fails."""
    low, high = basis.domain
    width = high - low
    o = np.array(start, dtype=float)
    for _ in range(iterations):
        value = s[0] + basis.features(o) @ s[1:]
        slope = model_slope(basis, s, o)
        step = (value - w) / slope
        o = o - step
        if np.all(np.abs(step) <= 1e-14 * width):
            break
    bad = ~((low - 0.5 * width < o) & (o < high + 0.5 * width)) | ~(np.abs(step) <= 1e-9 * width)
    return np.where(bad, np.nan, o)


class ReferenceEKF:
    """The Kalman ASAMI filter written out from the module docstring of ``asami_prob.estimators.kalman``.

    Augmented state x = [W, u, a] with the sensor s = s_p + N u pinned at the references
    (by hand, :func:`pinned_by_hand`). Prediction over dt under the held command c: W += dt [1, phi(c)] . a,
    Q = diag(q_W**2 dt, q_c**2 dt, ...). Before the switch, every observation gives the linear
    pseudo-measurement 0 = S(obs) - W + e, e ~ N(0, r**2): H = [-1, psi(obs) N, 0], z = -psi(obs) s_p.
    The reading measurement obs = S^-1(W) + n, n ~ N(0, sigma**2), linearised about the predicted
    reading o_hat = S^-1(W_hat): H = [1 / S'(o_hat), -([1, psi(o_hat)] N) / S'(o_hat), 0 ...],
    innovation obs - o_hat. It starts at the first observation whose predicted reading std
    sqrt(H P H^T) is below switch_ratio * sigma; an innovation beyond ``gate`` sigmas, a sensor
    without an inverse near the reading or with a slope there of the opposite sign to the pinned
    secant falls back to
    the pseudo-measurement. Updates in Joseph form.
    """

    def __init__(self, sensor, action, references, measurement_noise, process_noise, reading_noise,
                 switch_ratio, gate=4.0, prior_std=10.0, span=1.0, coefficient_noise=0.0):
        self.sensor, self.action = sensor, action
        self.offset, self.null = pinned_by_hand(sensor, references, span)
        self.n_u, self.n_a = self.null.shape[1], action.n_features + 1
        self.dim = 1 + self.n_u + self.n_a
        self.x = np.zeros(self.dim)
        self.P = prior_std**2 * np.eye(self.dim)
        self.r, self.q, self.qc = measurement_noise, process_noise, coefficient_noise
        self.sigma, self.switch_ratio, self.gate = reading_noise, switch_ratio, gate
        self.secant = span / (references[1] - references[0])
        self.t = None
        self.g = None  # [1, phi(c)] of the held command
        self.switched_at = None
        self.reading_update = []
        self.fallbacks = {"no inverse": 0, "gate": 0}  # pseudo-measurements after the switch, by cause
        self.innovations = []  # (innovation, its variance) of each update

    def s(self):
        return self.offset + self.null @ self.x[1 : 1 + self.n_u]

    def posterior(self):
        """The posterior over [W, s, a] (as ``KalmanASAMI.joint_posterior``)."""
        return to_models(self.x, self.P, self.offset, self.null)

    def start_from(self, mean, cov):
        """Take a posterior over [W, s, a] (``KalmanASAMI.joint_posterior``) into this filter's [W, u, a]."""
        n_s = self.offset.size
        t = np.zeros((self.dim, mean.size))  # u = N^T (s - s_p)
        t[0, 0] = 1.0
        t[1 : 1 + self.n_u, 1 : 1 + n_s] = self.null.T
        t[1 + self.n_u :, 1 + n_s :] = np.eye(self.n_a)
        self.x = t @ (mean - np.r_[0.0, self.offset, np.zeros(self.n_a)])
        self.P = t @ cov @ t.T

    def predict(self, t):
        if self.t is None:
            self.t = t
            return
        dt, self.t = t - self.t, t
        if dt == 0.0:
            return
        f = np.eye(self.dim)
        if self.g is not None:
            f[0, 1 + self.n_u :] = dt * self.g
        q = np.diag(np.r_[self.q**2 * dt, np.full(self.dim - 1, self.qc**2 * dt)])
        self.x = f @ self.x
        self.P = f @ self.P @ f.T + q

    def command(self, t, c):
        self.predict(t)
        self.g = model_row(self.action, c)

    def update(self, h, innovation, variance):
        s = h @ self.P @ h + variance
        self.innovations.append((innovation, s))
        k = self.P @ h / s
        self.x = self.x + k * innovation
        i_kh = np.eye(self.dim) - np.outer(k, h)
        self.P = i_kh @ self.P @ i_kh.T + variance * np.outer(k, k)

    def predicted_reading(self, s, w, o):
        """S^-1(w) by Newton's method from the reading o; None if it has not converged (steps below
        1e-10 of the domain's width) within 12 steps or has left the domain widened by half its
        width on each side (the estimator's convention for "no inverse of S near the reading")."""
        low, high = self.sensor.domain
        width = high - low
        for _ in range(12):
            slope = float(model_slope(self.sensor, s, o))
            if slope == 0.0:
                return None
            step = (float(model_row(self.sensor, o) @ s) - w) / slope
            o -= step
            if not low - 0.5 * width < o < high + 0.5 * width:
                return None
            if abs(step) < 1e-10 * width:
                return o
        return None

    def reading_jacobian(self, o):
        """(o_hat, H) of the reading measurement at the current (predicted) state, or None."""
        s = self.s()
        o_hat = self.predicted_reading(s, self.x[0], o)
        if o_hat is None:
            return None
        slope = float(model_slope(self.sensor, s, o_hat))
        if slope * self.secant <= 0:
            return None
        h = np.zeros(self.dim)
        h[0] = 1.0 / slope
        h[1 : 1 + self.n_u] = -(model_row(self.sensor, o_hat) @ self.null) / slope
        return o_hat, h

    def observe(self, t, o):
        self.predict(t)
        used = False
        linearised = self.reading_jacobian(o) if self.sigma is not None else None
        if linearised is None:  # no inverse near the reading, or S' of the wrong sign there
            self.fallbacks["no inverse"] += self.switched_at is not None
        else:
            o_hat, h = linearised
            var = float(h @ self.P @ h)
            if self.switched_at is None and math.sqrt(var) < self.switch_ratio * self.sigma:
                self.switched_at = t
            if self.switched_at is not None:
                if (o - o_hat) ** 2 <= self.gate**2 * (var + self.sigma**2):
                    self.update(h, o - o_hat, self.sigma**2)
                    used = True
                else:
                    self.fallbacks["gate"] += 1
        if not used:
            psi = model_row(self.sensor, o)
            h = np.r_[-1.0, psi @ self.null, np.zeros(self.n_a)]
            self.update(h, -(psi @ self.offset) - h @ self.x, self.r**2)
        self.reading_update.append(used)

    def run(self, log):
        for t, c, o in events(log):
            if not math.isnan(c):
                self.command(t, c)
            if not math.isnan(o):
                self.observe(t, o)
        return self


# ---- Part 1: single lines ----------------------------------------------------------------------
def test_prediction_adds_exactly_the_process_noise_of_the_interval():
    """Guards Q = coefficient_noise**2 dt on every coefficient and process_noise**2 dt on W.

    After reset the prior is diagonal; a prediction over dt = 2 s under the command c then gives
    exactly P' = F P F^T + Q with F = I except F[0, a] = dt [1, phi(c)].
    """
    qc, qw, dt, c = 0.3, 0.05, 2.0, 0.5
    est = KalmanASAMI(Polynomial(3, SENSOR_DOMAIN), Polynomial(4, COMMAND_DOMAIN), coefficient_noise=qc,
                      process_noise=qw, references=REFERENCES)
    est.reset()
    est.on_command(0.0, c)  # the first event fixes the clock: no prediction yet
    p0 = est.filter.P.copy()
    est.on_command(dt, -c)  # predicts over [0, dt] under c, then holds -c
    p1 = est.filter.P
    n = p0.shape[0]
    np.testing.assert_allclose(p1[1:, 1:] - p0[1:, 1:], qc**2 * dt * np.eye(n - 1), rtol=1e-12, atol=1e-12)
    n_a = est.action_model.basis.n_features + 1
    g = model_row(est.action_model.basis, c)
    p_aa = p0[n - n_a :, n - n_a :]
    assert p1[0, 0] == pytest.approx(p0[0, 0] + dt * dt * g @ p_aa @ g + qw**2 * dt, rel=1e-12)
    np.testing.assert_allclose(p1[0, n - n_a :], dt * p_aa @ g, rtol=1e-12)


def sensor_change_log(seed, n1=1500, n2=1500, dt=0.05, speed=0.5, noise1=1.0, noise2=0.1, kappa=0.3):
    """Dead-reckonable motion and a sensor that changes curvature and noise at point n1.

    W zigzags in [0, 1] at |dW/dt| = speed = the command (so A0 = identity is the exact action
    model). Up to n1 the reading is 10 + 20 W + N(0, noise1**2) (W linear in the reading); after
    it 10 + 20 u + N(0, noise2**2) with W = u + kappa (u**2 - u) (W quadratic in the reading).
    """
    rng = np.random.default_rng(seed)
    n = n1 + n2
    w, c = np.empty(n), np.full(n, np.nan)
    position, direction = 0.0, 1.0
    c[0] = speed
    for k in range(n):
        w[k] = position
        if not -1e-9 <= position + direction * speed * dt <= 1.0 + 1e-9:
            direction = -direction
            c[k] = direction * speed
        position += direction * speed * dt
    late = np.arange(n) >= n1
    u = np.where(late, (-(1 - kappa) + np.sqrt((1 - kappa) ** 2 + 4 * kappa * w)) / (2 * kappa), w)
    o = 10.0 + 20.0 * u + np.where(late, noise2, noise1) * rng.standard_normal(n)
    return Log(t=dt * np.arange(n), command=c, observation=o, state=w)


@pytest.mark.parametrize("seed", [0, 1])
def test_degree_selection_forgets_the_pure_error_of_old_data(seed):
    """Guards the discount of the pure-error bins (they forget with the learner's gamma).

    ClassicASAMI with t_start beyond the run never pulls W_a and never learns A: its sensor
    regression is then the plain discounted regression of the exact dead-reckoned state on the
    reading (A0 = identity is the true action model), and its degree selection sees exactly that.
    The first 75 s are linear and noisy (W scatter 1/20 = 0.05: variance 2.5e-3), the last 75 s
    quadratic and quiet (misfit of a straight line to kappa u**2 on [0, 1]: kappa**2 / 180 = 5e-4
    against a noise variance of about (0.1 / 20)**2 = 2.5e-5, a ratio near 20 against the
    threshold 1.5). With gamma = 0.995 the old points weigh 0.995**1500 = 5e-4 of their first
    weight at the end, so the degree must go to 2 (and stay: W is exactly quadratic in u). Bins
    that never forget keep the old variance 2.5e-3 for the pure error, and a ratio 5e-4 / 1.3e-3
    below 1.5: no raise. In the linear part the ratio is 1 with a relative std of about
    sqrt(2 / 400) (Kish effective size (1 + gamma) / (1 - gamma) = 400), 7 sigma below 1.5.
    """
    log = sensor_change_log(seed)
    est = ClassicASAMI(AutoPolynomial(max_degree=5, domain=SENSOR_DOMAIN), Polynomial(1, COMMAND_DOMAIN),
                       a0="identity", gamma=0.995, t_start=1e6).fit(log)
    np.testing.assert_allclose(est.history.state_from_action, log.state, atol=1e-12)  # W_a is the truth
    changes = est.degree_changes["sensor"]
    assert [d for _, d in changes] == [2]
    assert 75.0 < changes[0][0] < 150.0
    assert est.sensor_model.basis.degree == 2


def test_a_degree_change_gives_new_coefficients_the_broad_prior():
    """Guards the prior N(0, prior_std**2) of a coefficient added when the action degree goes up.

    An action degree change happens at a command (it closes a velocity segment), after a
    prediction that leaves the action block of P unchanged (static coefficients). Right after it
    the kept block is what it was, and the new highest coefficient has mean 0, variance
    prior_std**2 and no covariance with the rest.
    """
    prior_std = 10.0
    log = simulate(1, 45.0, lambda c: 0.1 + 0.3 * c + 0.8 * c * abs(c),
                   lambda w, rng: 10 + 20 * w + 0.4 * rng.standard_normal(w.size), q=0.002, low=-0.4, high=1.4)
    est = KalmanASAMI(Polynomial(1, SENSOR_DOMAIN), AutoPolynomial(max_degree=4, domain=COMMAND_DOMAIN),
                      measurement_noise=0.02, process_noise=0.002, references=REFERENCES, measurement="state",
                      prior_std=prior_std)
    est.reset()
    checked = 0
    for t, c, o in events(log):
        if not math.isnan(c):
            before = est.action_model
            n_changes = len(est.degree_changes["action"])
            est.on_command(t, c)
            if len(est.degree_changes["action"]) > n_changes:
                after = est.action_model
                k = before.covariance.shape[0]
                assert after.covariance.shape == (k + 1, k + 1)
                np.testing.assert_allclose(after.covariance[:k, :k], before.covariance, rtol=1e-12, atol=0.0)
                assert after.covariance[k, k] == pytest.approx(prior_std**2, rel=1e-12)
                np.testing.assert_array_equal(after.covariance[k, :k], 0.0)
                assert after.coefficients[-1] == 0.0
                np.testing.assert_allclose(after.coefficients[:-1], before.coefficients, rtol=1e-12)
                checked += 1
        if not math.isnan(o):
            est.on_observation(t, o)
    assert checked >= 1


def test_a0_seeds_the_action_prior_mean_and_widens_its_std():
    """Guards the a0 seed: the prior action model is the least-squares fit of A0 over the command domain.

    Both A0s below lie in the span of Polynomial(4), so the fit is exact; the prior std is
    max(prior_std, 10 max |A0|) on every action coefficient.
    """
    commands = np.linspace(-300.0, 300.0, 13)
    quadratic = lambda c: 50.0 + 1e-3 * c * c  # noqa: E731
    for a0, expected, peak in [("identity", commands, 300.0), (quadratic, quadratic(commands), 140.0)]:
        est = KalmanASAMI(Polynomial(3, SENSOR_DOMAIN), Polynomial(4, (-300.0, 300.0)), a0=a0)
        est.reset()
        np.testing.assert_allclose(est.action_model(commands), expected, rtol=1e-10, atol=1e-9 * peak)
        np.testing.assert_allclose(est.action_model.covariance, (10.0 * peak) ** 2 * np.eye(5), rtol=1e-12)


def reading_noise_log(seed, sigma, duration=100.0, hold=1.0):
    """Readings 10 + 20 W + N(0, sigma**2) of a W that moves at constant speed under each command.

    The command alternates between +0.8 and -0.8 every ``hold`` seconds and A(c) = 2 c exactly
    (no process noise), so within a run of one command three readings lie on a straight line up
    to the noise, while a triple across a change of command sees the velocity jump by 3.2 / s.
    """
    rng = np.random.default_rng(seed)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.04, 0.06, int(duration / 0.05))])
    c_held = np.where(np.floor(t / hold) % 2 == 0, 0.8, -0.8)
    change = np.r_[True, c_held[1:] != c_held[:-1]]
    w = 0.1 + np.r_[0.0, np.cumsum(2.0 * c_held[:-1] * np.diff(t))]
    o = 10.0 + 20.0 * w + sigma * rng.standard_normal(t.size)
    return Log(t=t, command=np.where(change, c_held, np.nan), observation=o, state=w), int(change.sum())


def test_reading_noise_estimate_is_unbiased_across_velocity_jumps():
    """Guards: no reading-noise triple spans a command change.

    The filter's noise estimate is visible in the last reading update's innovation variance,
    S = H P_pred H^T + sigma_hat**2; H P_pred H^T is recomputed here from the public filter state
    before that reading (ReferenceEKF.predict and reading_jacobian). The mean of e**2 / c over n
    triples has a relative std of sqrt(2 (1 + 2 (2/3)**2 + 2 (1/6)**2) / n) = 1.97 / sqrt(n)
    (consecutive triples share readings); 4 sqrt(6 / n) bounds 4 of it. A triple across a change
    instead sees a kink of 64 readings / s: e = 64 dt / 2 = 1.6 against sigma = 0.3, which adds
    about 1.6**2 / 1.5 / 19 = 0.09 = sigma**2 per run of 20 readings: sigma_hat**2 doubles.
    """
    sigma = 0.3
    log, n_runs = reading_noise_log(5, sigma)
    r, q = 0.02, 1e-3
    est = KalmanASAMI(Polynomial(1, SENSOR_DOMAIN), Polynomial(1, COMMAND_DOMAIN), measurement_noise=r,
                      process_noise=q, references=REFERENCES)
    est.reset()
    *rows, (t, c, o) = events(log)
    stream(est, rows)  # all but the last event, a reading without a new command
    assert math.isnan(c)
    ref = ReferenceEKF(est.sensor_model.basis, est.action_model.basis, REFERENCES, r, q, None, 1.0)
    ref.start_from(*est.joint_posterior())  # the posterior after the previous event
    ref.t, ref.g = float(log.t[-2]), model_row(est.action_model.basis, c_last(log))
    ref.predict(t)
    _, h = ref.reading_jacobian(o)
    predicted_var = h @ ref.P @ h
    est.on_observation(t, o)
    assert est.history.reading_update[-1]
    sigma_hat_sq = est.history.innovation_variance[-1] - predicted_var
    n_triples = log.observation.size - 2 * n_runs
    assert predicted_var < 0.1 * sigma**2
    assert abs(sigma_hat_sq / sigma**2 - 1.0) < 4.0 * math.sqrt(6.0 / n_triples)


def test_reading_measurement_starts_only_once_the_prediction_beats_the_reading():
    """Guards the switch condition: the first reading update had sqrt(H P H^T) < switch_ratio * sigma.

    Its innovation variance is H P H^T + sigma**2 (reading_noise given), so H P H^T is read off it.
    The observations before it used the pseudo-measurement.
    """
    sigma, ratio = 0.3, 0.5
    log, _ = reading_noise_log(6, sigma, duration=30.0)
    est = KalmanASAMI(Polynomial(1, SENSOR_DOMAIN), Polynomial(1, COMMAND_DOMAIN), measurement_noise=0.02,
                      process_noise=1e-3, references=REFERENCES, reading_noise=sigma, switch_ratio=ratio).fit(log)
    used = est.history.reading_update
    assert used.any()
    first = int(np.argmax(used))
    assert first > 0 and est.switch_time_ == pytest.approx(est.history.t[first])
    predicted_var = est.history.innovation_variance[first] - sigma**2
    assert 0.0 <= predicted_var < (ratio * sigma) ** 2


def test_default_references_are_the_quartiles_of_the_observation_domain():
    """Guards the default pin S(25 %) = 0, S(75 %) = span."""
    assert default_references((10.0, 50.0)) == (20.0, 40.0)
    est = KalmanASAMI(Polynomial(3), Polynomial(4), span=2.0)
    est.reset(observation_domain=(10.0, 50.0), command_domain=(-1.0, 1.0))
    assert est.references_ == (20.0, 40.0)
    np.testing.assert_allclose(est.sensor_model(np.array([20.0, 40.0])), [0.0, 2.0], atol=1e-12)
    log = Aibo().simulate(10.0, seed=2)
    fitted = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    # under fit(log): the quartiles of the robust range, the 1 % and 99 % quantiles of the readings
    low, high = np.quantile(log.observation[~np.isnan(log.observation)], [0.01, 0.99])
    assert fitted.references_ == pytest.approx((0.75 * low + 0.25 * high, 0.25 * low + 0.75 * high), rel=1e-12)


# ---- Part 2: NIS with free sensor coefficients -------------------------------------------------
CUBIC_SENSOR = Polynomial(3, SENSOR_DOMAIN)
CUBIC_ACTION = Polynomial(3, COMMAND_DOMAIN)
PROCESS_NOISE = 0.002
PRIOR_STD = 10.0  # KalmanASAMI's default


def true_models():
    """A true cubic sensor with S(10) = 0, S(30) = 1, increasing on [0, 40], and a true cubic action model.

    Both lie in the span of the filter's bases (Polynomial(3)), so their coefficients are exact.
    """
    o = np.linspace(*SENSOR_DOMAIN, 41)
    sensor = (o - 10) / 20 + 0.15 * (o - 10) * (o - 30) / 400 + 0.1 * (o - 10) * (o - 20) * (o - 30) / 8000
    s = np.linalg.lstsq(np.column_stack([np.ones(o.size), CUBIC_SENSOR.features(o)]), sensor, rcond=None)[0]
    c = np.linspace(*COMMAND_DOMAIN, 21)
    action = 0.1 + 0.4 * c + 0.1 * c**2 - 0.05 * c**3
    a = np.linalg.lstsq(np.column_stack([np.ones(c.size), CUBIC_ACTION.features(c)]), action, rcond=None)[0]
    np.testing.assert_allclose([model_row(CUBIC_SENSOR, o) @ s for o in REFERENCES], [0.0, 1.0], atol=1e-12)
    assert np.min(model_slope(CUBIC_SENSOR, s, o)) > 0.04  # invertible on the whole domain
    return s, a


def sensor_and_action(est):
    """(s, its covariance, a, its covariance) from the estimator's joint posterior over [W, s, a]."""
    mean, cov = est.joint_posterior()
    n_s = est.sensor_model.basis.n_features + 1
    return mean[1 : 1 + n_s], cov[1 : 1 + n_s, 1 : 1 + n_s], mean[1 + n_s :], cov[1 + n_s :, 1 + n_s :]


def action_function(a):
    return lambda c: float(model_row(CUBIC_ACTION, c) @ a)


def test_innovations_are_consistent_with_free_sensor_coefficients():
    """measurement="state", a cubic sensor (two free coefficients u): NIS ~ chi-square(1), mean 1 within 4 sqrt(2 / n).

    The data follow the pseudo-measurement model as closely as data can: W is integrated exactly
    with the filter's process noise, the true sensor meets the pinned references, and each reading
    solves S(obs) = W + e, e ~ N(0, r**2) with r = measurement_noise, so S(obs) - W = e exactly.
    Not quite the filter's linear-Gaussian model, though: the regressors psi(obs) depend on e
    (errors in variables). The innovations do not show it (measured mean NIS 0.994 over
    n = 11414, 4 sigma = 0.053), but the sensor posterior does: the free coefficients end about
    12 % short of the truth (some 14 posterior sigmas), so that is checked loosely here (the
    reading measurement below removes the bias and is checked tightly).
    """
    r = 0.04
    s_true, a_true = true_models()
    nis = []
    for seed in range(3):
        log = simulate(seed, 200.0, action_function(a_true),
                       lambda w, rng: invert(CUBIC_SENSOR, s_true, w + r * rng.standard_normal(w.size), 10 + 20 * w),
                       q=PROCESS_NOISE)
        assert not np.isnan(log.observation).any()
        est = KalmanASAMI(CUBIC_SENSOR, CUBIC_ACTION, measurement_noise=r, process_noise=PROCESS_NOISE,
                          references=REFERENCES, measurement="state").fit(log)
        nis.append(est.history.normalised_innovation_squared()[200:])  # after the prior has washed out
        s, p_ss, a, p_aa = sensor_and_action(est)  # s - s_p: the free part, N u (|N u| = |u|, N orthonormal)
        s_p = pinned_by_hand(CUBIC_SENSOR, REFERENCES, 1.0)[0]
        u, u_true = s - s_p, s_true - s_p
        u_std, a_std = math.sqrt(np.linalg.eigvalsh(p_ss)[-1]), math.sqrt(np.linalg.eigvalsh(p_aa)[-1])
        # both free parts were learned: far from the prior (mean 0, std 10), posterior std shrunk
        assert u_std < 1e-3 * PRIOR_STD and a_std < 1e-2 * PRIOR_STD
        # (measured: |u| = 0.64 against a largest posterior std of 0.0065, |a| = 0.40 against 0.0014)
        assert np.linalg.norm(u) > 50 * u_std and np.linalg.norm(a) > 20 * a_std
        # towards the truth, up to the errors-in-variables bias (measured 12 %, its noise about 1 %)
        assert np.linalg.norm(u - u_true) < 0.25 * np.linalg.norm(u_true)
        assert np.linalg.norm(a - a_true) < 0.1 * np.linalg.norm(a_true)
    nis = np.concatenate(nis)
    assert abs(nis.mean() - 1.0) < 4 * math.sqrt(2.0 / nis.size)


def test_reading_innovations_are_consistent_with_free_sensor_coefficients():
    """measurement="reading": readings S^-1(W) + N(0, sigma**2), sigma = reading_noise; NIS of the reading updates.

    Band: the mean NIS lies within 4 sqrt(2 / n) of E[chi2_1 | chi2_1 < gate**2] (= 0.9989: the
    gate drops innovations beyond 4 sigma) plus the linearisation excess. The update is
    linearised about o_hat; the neglected second-order term of the innovation is about
    (1/2) |S''/S'| v with v the predicted reading variance, which adds at most
    (|S''/S'| v)**2 / S to the mean NIS (computed below: about 1e-8; the predicted reading std
    ends near 0.1 against sigma = 0.5). The first 40 s are left out: before the switch (10-20 s)
    the pseudo-measurement's errors-in-variables bias and its noise model (r = 0.03 for a
    reading noise of 0.025-0.04 in state units) leave a posterior that is slightly off, and the
    NIS of the first reading updates runs high (measured 1.1-1.9 over 20-40 s) until the readings
    correct it. With the bias gone, the posterior also covers the true models (chi-square tests
    with 2 and 4 degrees of freedom at the 1e-4 level).
    """
    sigma, gate = 0.5, 4.0
    s_true, a_true = true_models()
    o = np.linspace(*SENSOR_DOMAIN, 401)
    d1 = model_slope(CUBIC_SENSOR, s_true, o)
    d2 = np.gradient(d1, o)
    kappa = float(np.max(np.abs(d2 / d1)))  # |S''/S'| on the domain, per reading unit
    nis, excess = [], []
    for seed in range(3):
        log = simulate(seed, 200.0, action_function(a_true),
                       lambda w, rng: invert(CUBIC_SENSOR, s_true, w, 10 + 20 * w) + sigma * rng.standard_normal(w.size),
                       q=PROCESS_NOISE)
        est = KalmanASAMI(CUBIC_SENSOR, CUBIC_ACTION, measurement_noise=0.03, process_noise=PROCESS_NOISE,
                          references=REFERENCES, reading_noise=sigma, gate=gate).fit(log)
        h = est.history
        late = h.reading_update & (h.t >= 40.0)
        # switched, and nearly every later reading used (the gate drops 6e-5 of consistent innovations)
        assert est.switch_time_ < 30.0 and late.sum() > 0.99 * (h.t >= 40.0).sum()
        nis.append(h.normalised_innovation_squared()[late])
        v = h.innovation_variance[late] - sigma**2
        excess.append((kappa * v) ** 2 / h.innovation_variance[late])
        s, p_ss, a, p_aa = sensor_and_action(est)
        ds, da = s - s_true, a - a_true  # ds lies in the pin's null space, where p_ss has rank 2
        assert ds @ np.linalg.pinv(p_ss, rcond=1e-12, hermitian=True) @ ds < chi2.ppf(1 - 1e-4, 2)
        assert da @ np.linalg.solve(p_aa, da) < chi2.ppf(1 - 1e-4, 4)
        assert math.sqrt(np.linalg.eigvalsh(p_ss)[-1]) < 1e-3 * PRIOR_STD
    nis, excess = np.concatenate(nis), float(np.concatenate(excess).mean())
    centre = chi2.cdf(gate**2, 3) / chi2.cdf(gate**2, 1)  # E[X 1{X < g}] = P(chi2_3 < g) for X ~ chi2_1
    assert excess < 1e-3
    assert abs(nis.mean() - centre) < 4 * math.sqrt(2.0 / nis.size) + excess


# ---- Part 3: the reading measurement against a plain numpy EKF ----------------------------------
def test_reading_measurement_is_the_extended_kalman_filter_of_the_module_docstring():
    """KalmanASAMI with measurement="reading" equals ReferenceEKF on a 20 s Aibo log, to 1e-8 relative.

    Same pin (references given), same prior (zero mean, prior_std**2 I), reading_noise given and
    switch_ratio 5, so that the switch comes early (1.4 s) and the run has both
    pseudo-measurement updates (before the switch, and after it where the reading cannot be
    inverted or the gate rejects it) and reading updates. Details that the docstring leaves open
    and the reference takes from the estimator: Newton's method for o_hat starts at the reading
    and gives up after 12 steps (a 60-step Newton finds roots the estimator does not, and the
    runs part). What is left is rounding: the estimator's S' is a central difference with a step
    of 1e-6 of the domain (relative rounding error about 1e-10), the reference's a five-point
    stencil; the early, broad posterior amplifies the difference (measured 4e-11 on x and 2e-10
    on P here; 2e-7 with switch_ratio 20, where the first reading update comes at 0.05 s).
    """
    log = Aibo().simulate(20.0, seed=3)
    domain = (float(np.nanmin(log.observation)), float(np.nanmax(log.observation)))
    sensor, action = Polynomial(3, domain), Polynomial(4, (-300.0, 300.0))
    references = (0.75 * domain[0] + 0.25 * domain[1], 0.25 * domain[0] + 0.75 * domain[1])  # given to both
    settings = dict(measurement_noise=0.2, process_noise=0.01, reading_noise=1.0, switch_ratio=5.0)
    est = KalmanASAMI(sensor, action, references=references, **settings).fit(log)
    ref = ReferenceEKF(sensor, action, references, **settings).run(log)
    assert est.switch_time_ == pytest.approx(ref.switched_at - log.t[0], abs=1e-12)
    np.testing.assert_array_equal(est.history.reading_update, ref.reading_update)
    used = est.history.reading_update
    assert not used[0] and used.mean() > 0.5 and ref.fallbacks["no inverse"] > 0 and ref.fallbacks["gate"] > 0
    innovation, variance = np.array(ref.innovations).T
    # every innovation, in units of its std (measured 8e-9 at worst, early), and its variance
    assert np.max(np.abs(est.history.innovation - innovation) / np.sqrt(variance)) < 1e-7
    np.testing.assert_allclose(est.history.innovation_variance, variance, rtol=1e-8)
    (x, p), (ref_x, ref_p) = est.joint_posterior(), ref.posterior()
    assert np.linalg.norm(x - ref_x) < 1e-8 * np.linalg.norm(ref_x)
    assert np.linalg.norm(p - ref_p) < 1e-8 * np.linalg.norm(ref_p)
