"""The compiled core of the Kalman-fused estimator, for :class:`~asami_prob.estimators.KalmanASAMI`.

The same steps as the readable filter (symbols of :mod:`asami_prob.estimators.kalman`), on the
filter's own ``x`` (shape (dim, 1)) and ``P`` arrays, updated in place:

    predict:   W <- W + dt [1, phi(c)] . a;   P <- F P F^T + Q,   F = I but row 0 = g,
               g = [1, 0.., dt [1, phi(c)]],  Q = diag(q_W^2 dt, q_c^2 dt ..)      (O(dim^2): F is
               the identity but for one row)
    update:    u = P h, S = h . u + r, K = u / S, x <- x + K y,
               P <- (I - K h^T) P (I - K h^T)^T + r K K^T                       (Joseph form)
                  = P - K u^T - u K^T + S K K^T            (expanded: symmetric term by term)

with the two measurements of :mod:`asami_prob.estimators.measurements` (the pseudo-measurement
0 = S(obs) - W + e, and the reading obs = S^{-1}(W) + n linearised about o_hat by Newton's
inversion) and the self-tuned noise of :mod:`asami_prob.estimators.noise` (sigma_o from reading
triples, r and q_W from it, q_W matched to NIS = 1). The scalars live in the state vector ``st``,
the settings in ``par``, laid out by the index constants below; the estimator copies them back
into its readable objects (``noise_``, ``filter_``) before they are read.

The Joseph form is evaluated expanded. Against the same filter in extended precision
(``python benchmarks/kernel_precision.py``) this is as close as filterpy's dense
(I - K h^T) P (I - K h^T)^T in double everywhere measured, and closer where the covariance is
badly scaled (A0 given: an action prior of standard deviation 3000; 1.1e-5 of the sensor range
against filterpy's 5.8e-3 on one log); evaluating the Joseph products in filterpy's grouping
instead was worse (up to 5.6e-2 of the action range on a 60 s log).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .linear import CLOCK_T, CLOCK_T0, ERR_ARITHMETIC, ERR_VALUE, OK, clock, features, series

# ---- the state vector ------------------------------------------------------------------------
T0, T, HOLDING, R, Q, TUNED, FIRST_T, LAST_T, N_READINGS = CLOCK_T0, CLOCK_T, 2, 3, 4, 5, 6, 7, 8
NOISE_COUNT, NOISE_SUM, TRIPLE_LENGTH = 9, 10, 11
TRIPLE = 12  # t_0, o_0, t_1, o_1, t_2, o_2 of the last readings under one command: 12..17
SWITCH_TIME, INNOVATION, INNOVATION_VARIANCE, NEXT_SNAPSHOT, REJECTION_RUN, MATCHED = 18, 19, 20, 21, 22, 23
STATE_SIZE = 24

# ---- the parameter vector --------------------------------------------------------------------
READING_MODE, FIXED_R, FIXED_Q, READING_NOISE, SECANT, SWITCH_RATIO, GATE, ROBUST = 0, 1, 2, 3, 4, 5, 6, 7
EPS, COEFFICIENT_NOISE, LOW, HIGH, MINIMUM_TRIPLES, CLIP, SNAPSHOT_INTERVAL = 8, 9, 10, 11, 12, 13, 14
N_U = 15
# the noise constants of :mod:`asami_prob.estimators.noise`, passed in (not frozen into the cached code)
R_RATIO, Q_RATIO, ADAPT_RATE, NIS_CLIP, MAX_REJECTIONS = 16, 17, 18, 19, 20
PARAM_SIZE = 21


def new_state(r: float, q: float, tuned: bool) -> np.ndarray:
    st = np.zeros(STATE_SIZE)
    st[T0] = st[T] = st[FIRST_T] = st[LAST_T] = st[SWITCH_TIME] = math.nan
    st[R], st[Q], st[TUNED] = r, q, float(tuned)
    return st


@njit(cache=True, error_model="numpy", inline="always")
def _predict(par, st, x, p, integrand, g, v, t):
    """Propagate from the previous event to ``t`` under the held command (the clock included)."""
    status, previous = clock(st, t)
    if status != OK:
        return status
    dt = t - previous
    if dt == 0.0:
        return OK
    dim = x.shape[0]
    ia = 1 + int(par[N_U])
    g[:] = 0.0
    g[0] = 1.0
    if st[HOLDING] != 0.0:
        for j in range(integrand.size):
            g[ia + j] = dt * integrand[j]  # W += dt [1, phi(c)] . a   (exact, c held)
    w = 0.0
    for j in range(dim):
        w += g[j] * x[j, 0]
    x[0, 0] = w
    _times(p, g, v)  # v = P g
    p00 = 0.0
    for j in range(dim):
        p00 += g[j] * v[j]
    for j in range(1, dim):  # F P F^T: row and column 0 change, the rest does not
        p[0, j] = v[j]
        p[j, 0] = v[j]
    p[0, 0] = p00 + st[Q] * st[Q] * dt  # + q_W dt
    if par[COEFFICIENT_NOISE] > 0:
        qc = par[COEFFICIENT_NOISE] * par[COEFFICIENT_NOISE] * dt
        for j in range(1, dim):
            p[j, j] += qc  # + q_c dt I
    if not (math.isfinite(x[0, 0]) and math.isfinite(p[0, 0])):
        return ERR_ARITHMETIC
    return OK


@njit(cache=True, error_model="numpy", inline="always")
def _times(p, h, out):
    """out = P h."""
    for i in range(h.size):
        acc = 0.0
        for j in range(h.size):
            acc += p[i, j] * h[j]
        out[i] = acc


@njit(cache=True, error_model="numpy", inline="always")
def _quadratic(p, h):
    """h^T P h."""
    total = 0.0
    for i in range(h.size):
        acc = 0.0
        for j in range(h.size):
            acc += p[i, j] * h[j]
        total += h[i] * acc
    return total


@njit(cache=True, error_model="numpy", inline="always")
def _kalman_update(st, x, p, h, z, r, u):
    """filterpy's ``update(z, R=r, H=h)`` for one scalar measurement (Joseph form), O(dim^2)."""
    dim = x.shape[0]
    hx = 0.0
    for j in range(dim):
        hx += h[j] * x[j, 0]
    y = z - hx  # y = z - H x
    _times(p, h, u)  # u = P H^T
    hu = 0.0
    for j in range(dim):
        hu += h[j] * u[j]
    s_var = hu + r  # S = H P H^T + R
    si = 1.0 / s_var
    for i in range(dim):
        x[i, 0] += u[i] * si * y  # x <- x + K y,  K = P H^T S^-1
    for i in range(dim):  # P <- P - K u^T - u K^T + S K K^T
        ki = u[i] * si
        for j in range(dim):
            kj = u[j] * si
            p[i, j] = p[i, j] - ki * u[j] - u[i] * kj + s_var * ki * kj
    st[INNOVATION] = y
    st[INNOVATION_VARIANCE] = s_var


@njit(cache=True, error_model="numpy", inline="always")
def _sensor_row(s_basis, o, row):
    """row = [1, psi(o)]."""
    row[0] = 1.0
    features(s_basis, o, row, 1)


@njit(cache=True, error_model="numpy", inline="always")
def _sensor_slope(s_basis, s, o, eps):
    """S'(o) by a central difference (``measurements.sensor_slope``)."""
    return (series(s_basis, s, o + eps) - series(s_basis, s, o - eps)) / (2.0 * eps)


@njit(cache=True, error_model="numpy", inline="always")
def _invert(par, s_basis, s, w, start):
    """o with S(o) = w by Newton's method from ``start`` (``measurements.invert_sensor``); NaN if none."""
    low, high = par[LOW], par[HIGH]
    width = high - low
    eps = par[EPS]
    o = start
    for _ in range(12):
        slope = _sensor_slope(s_basis, s, o, eps)
        if slope == 0.0:
            return math.nan
        step = (series(s_basis, s, o) - w) / slope
        o -= step
        if not (low - 0.5 * width < o < high + 0.5 * width):
            return math.nan
        if abs(step) < 1e-10 * width:
            return o
    return math.nan


@njit(cache=True, error_model="numpy", inline="always")
def _reading_std(par, st):
    """sigma_o: given, or the running estimate from reading triples (NaN before it exists)."""
    if not math.isnan(par[READING_NOISE]):
        return par[READING_NOISE]
    if st[NOISE_COUNT] >= par[MINIMUM_TRIPLES]:
        return math.sqrt(st[NOISE_SUM] / st[NOISE_COUNT])
    return math.nan


@njit(cache=True, error_model="numpy", inline="always")
def _observe_noise(par, st, t, o):
    """``NoiseSettings.observe``: a reading into the triples, then r and q_W once sigma_o is known."""
    n = int(st[TRIPLE_LENGTH])
    if n == 3:  # keep the last three
        for j in range(4):
            st[TRIPLE + j] = st[TRIPLE + 2 + j]
        n = 2
    st[TRIPLE + 2 * n] = t
    st[TRIPLE + 2 * n + 1] = o
    n += 1
    st[TRIPLE_LENGTH] = n
    if n == 3:
        t0, o0, t1, o1, t2, o2 = st[TRIPLE], st[TRIPLE + 1], st[TRIPLE + 2], st[TRIPLE + 3], st[TRIPLE + 4], st[TRIPLE + 5]
        if t2 > t0:
            alpha, beta = (t2 - t1) / (t2 - t0), (t1 - t0) / (t2 - t0)
            e = o1 - (alpha * o0 + beta * o2)  # free of a state moving at constant speed
            term = e * e / (1.0 + alpha * alpha + beta * beta)
            if not math.isnan(par[CLIP]) and st[NOISE_COUNT] >= par[MINIMUM_TRIPLES]:
                term = min(term, par[CLIP] ** 2 * st[NOISE_SUM] / st[NOISE_COUNT])
            st[NOISE_SUM] += term
            st[NOISE_COUNT] += 1.0
    if math.isnan(st[FIRST_T]):
        st[FIRST_T] = t
    st[LAST_T] = t
    st[N_READINGS] += 1.0
    if st[TUNED] != 0.0 and not (par[ROBUST] != 0.0 and st[MATCHED] == 0.0):  # robust: retuned until matching
        return
    sigma = _reading_std(par, st)
    if not sigma > 0 or st[N_READINGS] < 2 or st[LAST_T] <= st[FIRST_T]:
        return
    sigma_w = sigma * abs(par[SECANT])  # sigma_o in state units
    if math.isnan(par[FIXED_R]):
        st[R] = par[R_RATIO] * sigma_w
    if math.isnan(par[FIXED_Q]):
        interval = (st[LAST_T] - st[FIRST_T]) / (st[N_READINGS] - 1.0)
        st[Q] = par[Q_RATIO] * sigma_w / math.sqrt(interval)
    st[TUNED] = 1.0


@njit(cache=True, error_model="numpy", inline="always")
def _pseudo(par, st, x, p, offset, null, row, h, u):
    """0 = S(obs) - W + e (``PseudoMeasurement.update``); returns True when the robust gate refused it."""
    dim = x.shape[0]
    n_u = null.shape[1]
    h[:] = 0.0
    h[0] = -1.0  # -W
    for k in range(n_u):  # + psi . N u
        s = 0.0
        for j in range(row.size):
            s += row[j] * null[j, k]
        h[1 + k] = s
    z = 0.0
    for j in range(row.size):
        z -= row[j] * offset[j]  # = -psi . s_p
    r = st[R]
    if par[ROBUST] != 0.0 and st[REJECTION_RUN] < par[MAX_REJECTIONS]:  # the gate, unless lifted
        y = z
        for j in range(dim):
            y -= h[j] * x[j, 0]
        variance = _quadratic(p, h) + r * r
        if y * y > par[GATE] ** 2 * variance:
            st[INNOVATION] = y
            st[INNOVATION_VARIANCE] = variance
            return True
    _kalman_update(st, x, p, h, z, r * r, u)
    return False


@njit(cache=True, error_model="numpy", inline="always")
def _reading(par, st, x, p, s_basis, s, null, t, obs, h, u, row2, enforce):
    """The reading update (``ReadingMeasurement._reading_update``): 1 made, 0 not applicable, 2 gated."""
    sigma = _reading_std(par, st)
    if not sigma > 0:
        return 0
    dim = x.shape[0]
    o_hat = _invert(par, s_basis, s, x[0, 0], obs)  # o_hat = S^{-1}(W_hat)
    if math.isnan(o_hat):
        return 0
    slope = _sensor_slope(s_basis, s, o_hat, par[EPS])
    if slope * par[SECANT] <= 0:  # not monotonic like the pinned secant
        return 0
    _sensor_row(s_basis, o_hat, row2)  # row2 = [1, psi(o_hat)]
    n_u = null.shape[1]
    h[:] = 0.0
    h[0] = 1.0 / slope  # d o_hat / dW
    for k in range(n_u):
        acc = 0.0
        for j in range(row2.size):
            acc += row2[j] * null[j, k]
        h[1 + k] = -acc / slope  # d o_hat / du
    predicted_var = _quadratic(p, h)  # h P h^T
    if math.isnan(st[SWITCH_TIME]):
        if math.sqrt(predicted_var) >= par[SWITCH_RATIO] * sigma:
            return 0  # the linearisation point is not yet better known than a reading tells
        st[SWITCH_TIME] = t
    innovation = obs - o_hat
    if enforce and innovation * innovation > par[GATE] ** 2 * (predicted_var + sigma * sigma):
        st[INNOVATION] = innovation
        st[INNOVATION_VARIANCE] = predicted_var + sigma * sigma
        return 2
    hx = 0.0
    for j in range(dim):
        hx += h[j] * x[j, 0]
    _kalman_update(st, x, p, h, innovation + hx, sigma * sigma, u)  # y = the nonlinear innovation
    return 1


@njit(cache=True, error_model="numpy", inline="always")
def command(par, st, x, p, a_basis, integrand, g, v, t, c):
    """A command ``c`` at ``t``: predict to ``t``, then hold [1, phi(c)]."""
    if not math.isfinite(c):
        return ERR_VALUE
    status = _predict(par, st, x, p, integrand, g, v, t)
    if status != OK:
        return status
    st[TRIPLE_LENGTH] = 0.0  # no reading triple across a command change
    integrand[0] = 1.0
    features(a_basis, c, integrand, 1)
    st[HOLDING] = 1.0
    return OK


@njit(cache=True, error_model="numpy", inline="always")
def observation(par, st, x, p, s_basis, offset, null, integrand, g, v, h, row, row2, s, t, obs, history, hrow):
    """A reading at ``t``: predict, the measurement update, the noise tuning; the history row."""
    if not math.isfinite(obs):
        return ERR_VALUE
    status = _predict(par, st, x, p, integrand, g, v, t)
    if status != OK:
        return status
    rel = t - st[T0]
    w_pred = x[0, 0]
    n_u = null.shape[1]
    for j in range(s.size):  # s = s_p + N u
        acc = offset[j]
        for k in range(n_u):
            acc += null[j, k] * x[1 + k, 0]
        s[j] = acc
    _sensor_row(s_basis, obs, row)  # row = [1, psi(obs)]
    s_pred = 0.0
    for j in range(s.size):
        s_pred += row[j] * s[j]  # S(obs) before the update
    _observe_noise(par, st, rel, obs)
    used = False
    rejected = False
    done = 0
    if par[READING_MODE] != 0.0:
        enforce = par[ROBUST] == 0.0 or st[REJECTION_RUN] < par[MAX_REJECTIONS]
        done = _reading(par, st, x, p, s_basis, s, null, rel, obs, h, v, row2, enforce)
    if done == 1:
        used = True
    elif done == 2 and par[ROBUST] != 0.0:
        rejected = True  # robust: a gated reading is not used at all
    else:
        rejected = _pseudo(par, st, x, p, offset, null, row, h, v)
    innovation, variance = st[INNOVATION], st[INNOVATION_VARIANCE]
    st[REJECTION_RUN] = st[REJECTION_RUN] + 1.0 if rejected else 0.0
    if hrow >= 0:
        out = history[hrow]
        out[0] = rel
        out[1] = w_pred
        out[2] = s_pred
        out[3] = x[0, 0]
        out[4] = math.sqrt(max(p[0, 0], 0.0))
        out[5] = innovation
        out[6] = variance
        out[7] = 1.0 if used else 0.0
        out[8] = 1.0 if rejected else 0.0
    if not rejected and math.isnan(par[FIXED_Q]) and used and st[TUNED] != 0.0:
        nis = innovation * innovation / variance
        if math.isfinite(nis):  # q_W towards NIS = 1
            st[MATCHED] = 1.0
            st[Q] *= math.exp(par[ADAPT_RATE] * (min(nis, par[NIS_CLIP]) - 1.0))
    if not (math.isfinite(x[0, 0]) and math.isfinite(p[0, 0]) and math.isfinite(st[Q])):
        return ERR_ARITHMETIC
    return OK


@njit(cache=True, error_model="numpy")
def replay(
    par, st, x, p, s_basis, a_basis, offset, null, integrand, g, v, h, row, row2, s,
    times, commands, observations, history, snapshots,
):
    """Feed a whole log; returns (status, event index, snapshots written).

    ``snapshots`` rows hold [rel, x (dim), P (dim * dim)].
    """
    dim = x.shape[0]
    keep = history.shape[0] > 0
    hrow = 0
    n_snap = 0
    for i in range(times.size):
        t = times[i]
        c = commands[i]
        if not math.isnan(c):
            status = command(par, st, x, p, a_basis, integrand, g, v, t, c)
            if status != OK:
                return status, i, n_snap
        o = observations[i]
        if not math.isnan(o):
            status = observation(
                par, st, x, p, s_basis, offset, null, integrand, g, v, h, row, row2, s, t, o, history,
                hrow if keep else -1,
            )
            if status != OK:
                return status, i, n_snap
            hrow += 1
            rel = t - st[T0]
            if snapshots.shape[0] > 0 and rel >= st[NEXT_SNAPSHOT]:
                snap = snapshots[n_snap]
                snap[0] = rel
                for a in range(dim):
                    snap[1 + a] = x[a, 0]
                    for b in range(dim):
                        snap[1 + dim + a * dim + b] = p[a, b]
                n_snap += 1
                interval = par[SNAPSHOT_INTERVAL]
                st[NEXT_SNAPSHOT] = interval * (math.floor(rel / interval) + 1.0)
                if st[NEXT_SNAPSHOT] <= rel:
                    st[NEXT_SNAPSHOT] += interval
    return OK, times.size, n_snap
