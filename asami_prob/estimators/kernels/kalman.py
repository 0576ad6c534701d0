"""The joint Kalman filter's steps, for :class:`~asami_prob.estimators.KalmanASAMI` (both engines).

The joint filter's steps (symbols of :mod:`asami_prob.estimators.kalman`), written once for both engines,
on x and P held in the state vector, updated in place:

    predict:   W <- W + dt [1, phi(c)] . a;   P <- F P F^T + Q,   F = I but row 0 = g,
               g = [1, 0.., dt [1, phi(c)]],  Q = diag(q_W^2 dt, q_c^2 dt ..)      (O(dim^2): F is
               the identity but for one row)
    update:    u = P h, S = h . u + r, K = u / S, x <- x + K y,
               P <- (I - K h^T) P (I - K h^T)^T + r K K^T                       (Joseph form)
                  = P - K u^T - u K^T + S K K^T            (expanded, grouped: symmetric to the bit)

with the two measurements of :mod:`asami_prob.estimators.measurements` (the pseudo-measurement
0 = S(obs) - W + e, and the reading obs = S^{-1}(W) + n linearised about o_hat by Newton's
inversion) and the self-tuned noise of :mod:`asami_prob.estimators.noise` (sigma_o from reading
triples, r and q_W from it, q_W matched to NIS = 1). The whole state is one float64 vector ``st``
(:func:`new_state`): the scalar slots and settings named below, then the arrays (x, P, the
packed bases, the pinned sensor's offset s_p and null space N, work vectors), found through
their header slots by :func:`.jit.vec` / :func:`.jit.mat`. The estimator reads x, P and the
noise levels from it directly (``filter_``, ``noise_`` are views).

The Joseph form is evaluated expanded. Against the same filter in extended precision
(``python benchmarks/kernel_precision.py``) this is as close as filterpy's dense
(I - K h^T) P (I - K h^T)^T in double everywhere measured, and closer where the covariance is
badly scaled (A0 given: an action prior of standard deviation 3000; 1.1e-5 of the sensor range
against filterpy's 5.8e-3 on one log); evaluating the Joseph products in filterpy's grouping
instead was worse (up to 5.6e-2 of the action range on a 60 s log).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from .jit import ARRAY_SLOTS, allocate, mat, step, vec, view
from .linear import CLOCK_T, CLOCK_T0, DUE, ERR_ARITHMETIC, ERR_VALUE, OK, clock, features, next_snapshot, series

# ---- the scalar slots ------------------------------------------------------------------------
T0, T, HOLDING, R, Q, TUNED, FIRST_T, LAST_T, N_READINGS = CLOCK_T0, CLOCK_T, 2, 3, 4, 5, 6, 7, 8
NOISE_COUNT, NOISE_SUM, TRIPLE_LENGTH = 9, 10, 11
TRIPLE = 12  # t_0, o_0, t_1, o_1, t_2, o_2 of the last readings under one command: 12..17
SWITCH_TIME, INNOVATION, INNOVATION_VARIANCE, NEXT_SNAPSHOT, REJECTION_RUN, MATCHED = 18, 19, 20, 21, 22, 23
# the settings (NaN: not given)
READING_MODE, FIXED_R, FIXED_Q, READING_NOISE, SECANT, SWITCH_RATIO, GATE, ROBUST = 24, 25, 26, 27, 28, 29, 30, 31
EPS, COEFFICIENT_NOISE, LOW, HIGH, MINIMUM_TRIPLES, CLIP, SNAPSHOT_INTERVAL = 32, 33, 34, 35, 36, 37, 38
# the noise constants of :mod:`asami_prob.estimators.noise`, passed in (not frozen into the cached code)
R_RATIO, Q_RATIO, ADAPT_RATE, NIS_CLIP, MAX_REJECTIONS = 39, 40, 41, 42, 43
# ---- the arrays (ARRAY_SLOTS header slots each) ----------------------------------------------
X, P, S_BASIS, A_BASIS, OFFSET, NULL, INTEGRAND, G, V, H, ROW, ROW2, S = (44 + ARRAY_SLOTS * k for k in range(13))
HEADER = 44 + ARRAY_SLOTS * 13
#: The columns a step writes into a history row.
HISTORY_WIDTH = 9
#: The settings :func:`new_state` takes, by name (the slots above).
SETTINGS = ("READING_MODE", "FIXED_R", "FIXED_Q", "READING_NOISE", "SECANT", "SWITCH_RATIO", "GATE", "ROBUST", "EPS",
            "COEFFICIENT_NOISE", "LOW", "HIGH", "MINIMUM_TRIPLES", "CLIP", "SNAPSHOT_INTERVAL", "R_RATIO", "Q_RATIO",
            "ADAPT_RATE", "NIS_CLIP", "MAX_REJECTIONS")


def new_state(x, p, s_basis, a_basis, offset, null, r, q, tuned, keep, **settings) -> np.ndarray:
    """The state of a new run: the prior (x, P), the packed bases, the pinned sensor (s_p, N), the noise levels.

    ``settings``: one value (None: not given) per name of :data:`SETTINGS`; ``keep``: False for no snapshots.
    """
    dim, n_s, n_a = x.size, offset.size, int(a_basis[1]) + 1
    shapes = ((dim,), (dim, dim), (s_basis.size,), (a_basis.size,), (n_s,), null.shape, (n_a,), (dim,), (dim,),
              (dim,), (n_s,), (n_s,), (n_s,))
    st = allocate(HEADER, (X, P, S_BASIS, A_BASIS, OFFSET, NULL, INTEGRAND, G, V, H, ROW, ROW2, S), shapes)
    st[T0] = st[T] = st[FIRST_T] = st[LAST_T] = st[SWITCH_TIME] = math.nan
    st[R], st[Q], st[TUNED] = r, q, float(tuned)
    st[NEXT_SNAPSHOT] = 0.0 if keep else math.inf
    for name in SETTINGS:
        value = settings[name]
        st[globals()[name]] = math.nan if value is None else float(value)
    view(st, X)[:] = x
    view(st, P)[:] = p
    view(st, S_BASIS)[:] = s_basis
    view(st, A_BASIS)[:] = a_basis
    view(st, OFFSET)[:] = offset
    view(st, NULL)[:] = null
    return st


#: The state's arrays as one argument (built once per call from Python, once per replay).
Views = namedtuple("Views", "x p g v h row row2 s integrand offset null s_basis a_basis")


@step(inline=True)
def views(st):
    """The arrays of the state vector, as :data:`Views` (no copy)."""
    return Views(vec(st, X), mat(st, P), vec(st, G), vec(st, V), vec(st, H), vec(st, ROW), vec(st, ROW2), vec(st, S),
                 vec(st, INTEGRAND), vec(st, OFFSET), mat(st, NULL), vec(st, S_BASIS), vec(st, A_BASIS))


@step(inline=True)
def _times(p, h, out):
    """out = P h."""
    for i in range(h.size):
        acc = 0.0
        for j in range(h.size):
            acc += p[i, j] * h[j]
        out[i] = acc


@step(inline=True)
def _dot(a, b):
    """a . b, in order."""
    total = 0.0
    for j in range(a.size):
        total += a[j] * b[j]
    return total


@step(inline=True)
def _quadratic(p, h):
    """h^T P h."""
    total = 0.0
    for i in range(h.size):
        acc = 0.0
        for j in range(h.size):
            acc += p[i, j] * h[j]
        total += h[i] * acc
    return total


@step(inline=True)
def _predict(st, a, t):
    """Propagate from the previous event to ``t`` under the held command (the clock included); ``a``: the views."""
    status, previous = clock(st, t)
    if status != OK:
        return status
    dt = t - previous
    if dt == 0.0:
        return OK
    x, p, g, v, integrand = a.x, a.p, a.g, a.v, a.integrand
    dim = x.size
    ia = 1 + a.null.shape[1]
    g[:] = 0.0
    g[0] = 1.0
    if st[HOLDING] != 0.0:
        for j in range(integrand.size):
            g[ia + j] = dt * integrand[j]  # W += dt [1, phi(c)] . a   (exact, c held)
    x[0] = _dot(g, x)
    _times(p, g, v)  # v = P g
    p00 = _dot(g, v)
    for j in range(1, dim):  # F P F^T: row and column 0 change, the rest does not
        p[0, j] = v[j]
        p[j, 0] = v[j]
    p[0, 0] = p00 + st[Q] * st[Q] * dt  # + q_W dt
    if st[COEFFICIENT_NOISE] > 0:
        qc = st[COEFFICIENT_NOISE] * st[COEFFICIENT_NOISE] * dt
        for j in range(1, dim):
            p[j, j] += qc  # + q_c dt I
    if not (math.isfinite(x[0]) and math.isfinite(p[0, 0])):
        return ERR_ARITHMETIC
    return OK


@step(inline=True)
def _kalman_update(st, x, p, h, z, r, u):
    """One scalar measurement z = h . x + noise(r) (Joseph form), O(dim^2)."""
    dim = x.size
    y = z - _dot(h, x)  # y = z - H x
    _times(p, h, u)  # u = P H^T
    s_var = _dot(h, u) + r  # S = H P H^T + R
    si = 1.0 / s_var
    for i in range(dim):
        x[i] += u[i] * si * y  # x <- x + K y,  K = P H^T S^-1
    for i in range(dim):  # Joseph form: P <- (I - K h^T) P (I - K h^T)^T + r K K^T = P - K u^T - u K^T + S K K^T,
        ki = u[i] * si  # grouped so that P' is symmetric to the bit when P is: (i, j) and (j, i) add the same numbers
        for j in range(dim):
            kj = u[j] * si
            p[i, j] = p[i, j] - (ki * u[j] + u[i] * kj) + s_var * (ki * kj)
    st[INNOVATION] = y
    st[INNOVATION_VARIANCE] = s_var


@step(inline=True)
def _sensor_slope(s_basis, s, o, eps):
    """S'(o) by a central difference."""
    return (series(s_basis, s, o + eps) - series(s_basis, s, o - eps)) / (2.0 * eps)


@step(inline=True)
def invert(st, s_basis, s, w, start):
    """o with S(o) = w by Newton's method from ``start``; NaN if none (no root near the domain)."""
    low, high = st[LOW], st[HIGH]
    width = high - low
    eps = st[EPS]
    o = start
    for _ in range(12):
        slope = _sensor_slope(s_basis, s, o, eps)
        if slope == 0.0:
            return math.nan
        step_ = (series(s_basis, s, o) - w) / slope  # Newton: o <- o - (S(o) - w) / S'(o)
        o -= step_
        if not (low - 0.5 * width < o < high + 0.5 * width):
            return math.nan
        if abs(step_) < 1e-10 * width:
            return o
    return math.nan


@step(inline=True)
def reading_std(st):
    """sigma_o: given, or the running estimate from reading triples (NaN before it exists)."""
    if not math.isnan(st[READING_NOISE]):
        return st[READING_NOISE]
    if st[NOISE_COUNT] >= st[MINIMUM_TRIPLES]:
        return math.sqrt(st[NOISE_SUM] / st[NOISE_COUNT])
    return math.nan


@step(inline=True)
def _observe_noise(st, t, o):
    """A reading into the triples (sigma_o), then r and q_W from sigma_o once it is known (noise.tuned_levels)."""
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
            if not math.isnan(st[CLIP]) and st[NOISE_COUNT] >= st[MINIMUM_TRIPLES]:
                term = min(term, st[CLIP] * st[CLIP] * st[NOISE_SUM] / st[NOISE_COUNT])
            st[NOISE_SUM] += term
            st[NOISE_COUNT] += 1.0
    if math.isnan(st[FIRST_T]):
        st[FIRST_T] = t
    st[LAST_T] = t
    st[N_READINGS] += 1.0
    if st[TUNED] != 0.0 and not (st[ROBUST] != 0.0 and st[MATCHED] == 0.0):  # robust: retuned until matching
        return
    sigma = reading_std(st)
    if not sigma > 0 or st[N_READINGS] < 2 or st[LAST_T] <= st[FIRST_T]:
        return
    sigma_w = sigma * abs(st[SECANT])  # sigma_o in state units
    if math.isnan(st[FIXED_R]):
        st[R] = st[R_RATIO] * sigma_w  # r = R_RATIO sigma_W
    if math.isnan(st[FIXED_Q]):
        interval = (st[LAST_T] - st[FIRST_T]) / (st[N_READINGS] - 1.0)
        st[Q] = st[Q_RATIO] * sigma_w / math.sqrt(interval)  # q_W = Q_RATIO sigma_W / sqrt(mean interval)
    st[TUNED] = 1.0


@step(inline=True)
def _pseudo(st, a):
    """0 = S(obs) - W + e, i.e. -psi . s_p = [-1, psi . N] . [W, u] + e; True when the robust gate refused it."""
    x, p, row, h, u, offset, null = a.x, a.p, a.row, a.h, a.v, a.offset, a.null
    h[:] = 0.0
    h[0] = -1.0  # -W
    for k in range(null.shape[1]):  # + psi . N u
        s = 0.0
        for j in range(row.size):
            s += row[j] * null[j, k]
        h[1 + k] = s
    z = -_dot(row, offset)  # = -psi . s_p
    r = st[R]
    if st[ROBUST] != 0.0 and st[REJECTION_RUN] < st[MAX_REJECTIONS]:  # the gate, unless lifted
        y = z - _dot(h, x)
        variance = _quadratic(p, h) + r * r
        if y * y > st[GATE] * st[GATE] * variance:
            st[INNOVATION] = y
            st[INNOVATION_VARIANCE] = variance
            return True
    _kalman_update(st, x, p, h, z, r * r, u)
    return False


@step(inline=True)
def _reading(st, a, t, obs, enforce):
    """The reading update obs = S^{-1}(W) + n, linearised about o_hat: 1 made, 0 not applicable, 2 gated."""
    sigma = reading_std(st)
    if not sigma > 0:
        return 0
    x, p, s, h, u, s_basis = a.x, a.p, a.s, a.h, a.v, a.s_basis
    o_hat = invert(st, s_basis, s, x[0], obs)  # o_hat = S^{-1}(W_hat)
    if math.isnan(o_hat):
        return 0
    slope = _sensor_slope(s_basis, s, o_hat, st[EPS])
    if slope * st[SECANT] <= 0:  # not monotonic like the pinned secant
        return 0
    row2, null = a.row2, a.null
    row2[0] = 1.0
    features(s_basis, o_hat, row2, 1)  # row2 = [1, psi(o_hat)]
    h[:] = 0.0
    h[0] = 1.0 / slope  # d o_hat / dW
    for k in range(null.shape[1]):
        acc = 0.0
        for j in range(row2.size):
            acc += row2[j] * null[j, k]
        h[1 + k] = -acc / slope  # d o_hat / du = -[1, psi(o_hat)] N / S'(o_hat)
    predicted_var = _quadratic(p, h)  # h P h^T
    if math.isnan(st[SWITCH_TIME]):
        if math.sqrt(predicted_var) >= st[SWITCH_RATIO] * sigma:
            return 0  # the linearisation point is not yet better known than a reading tells
        st[SWITCH_TIME] = t
    innovation = obs - o_hat
    if enforce and innovation * innovation > st[GATE] * st[GATE] * (predicted_var + sigma * sigma):
        st[INNOVATION] = innovation
        st[INNOVATION_VARIANCE] = predicted_var + sigma * sigma
        return 2
    _kalman_update(st, x, p, h, innovation + _dot(h, x), sigma * sigma, u)  # y = the nonlinear innovation
    return 1


@step
def command(st, t, c):
    """A command ``c`` at ``t``: predict to ``t``, then hold [1, phi(c)]."""
    return _command(st, views(st), t, c)


@step(inline=True)
def _command(st, a, t, c):
    if not math.isfinite(c):
        return ERR_VALUE
    status = _predict(st, a, t)
    if status != OK:
        return status
    st[TRIPLE_LENGTH] = 0.0  # no reading triple across a command change
    a.integrand[0] = 1.0
    features(a.a_basis, c, a.integrand, 1)
    st[HOLDING] = 1.0
    return OK


@step
def observation(st, history, hrow, t, obs):
    """A reading at ``t``: predict, the measurement update, the noise tuning; the history row (hrow >= 0)."""
    return _observation(st, views(st), history, hrow, t, obs)


@step
def _observation(st, a, history, hrow, t, obs):
    if not math.isfinite(obs):
        return ERR_VALUE
    status = _predict(st, a, t)
    if status != OK:
        return status
    return measure(st, a, history, hrow, t - st[T0], obs)


@step
def measure(st, a, history, hrow, rel, obs):
    """A reading ``rel`` s into the run, after the prediction: the measurement update and the noise tuning.

    ``a``: the views; their x and P may be another state's (:mod:`.several`, a filter of several sensors).
    """
    x, p, s, row, offset, null = a.x, a.p, a.s, a.row, a.offset, a.null
    w_pred = x[0]
    for j in range(s.size):  # s = s_p + N u
        acc = offset[j]
        for k in range(null.shape[1]):
            acc += null[j, k] * x[1 + k]
        s[j] = acc
    row[0] = 1.0
    features(a.s_basis, obs, row, 1)  # row = [1, psi(obs)]
    s_pred = _dot(row, s)  # S(obs) before the update
    _observe_noise(st, rel, obs)
    used = False
    rejected = False
    done = 0
    if st[READING_MODE] != 0.0:
        enforce = st[ROBUST] == 0.0 or st[REJECTION_RUN] < st[MAX_REJECTIONS]
        done = _reading(st, a, rel, obs, enforce)
    if done == 1:
        used = True
    elif done == 2 and st[ROBUST] != 0.0:
        rejected = True  # robust: a gated reading is not used at all
    else:
        rejected = _pseudo(st, a)
    innovation, variance = st[INNOVATION], st[INNOVATION_VARIANCE]
    st[REJECTION_RUN] = st[REJECTION_RUN] + 1.0 if rejected else 0.0
    if hrow >= 0:
        out = history[hrow]
        out[0], out[1], out[2], out[3] = rel, w_pred, s_pred, x[0]
        out[4] = math.sqrt(max(p[0, 0], 0.0))
        out[5], out[6] = innovation, variance
        out[7] = 1.0 if used else 0.0
        out[8] = 1.0 if rejected else 0.0
    if not rejected and math.isnan(st[FIXED_Q]) and used and st[TUNED] != 0.0:
        nis = innovation * innovation / variance
        if math.isfinite(nis):  # q_W towards NIS = 1: log q_W += ADAPT_RATE (min(NIS, NIS_CLIP) - 1)
            st[MATCHED] = 1.0
            st[Q] *= math.exp(st[ADAPT_RATE] * (min(nis, st[NIS_CLIP]) - 1.0))
    if not (math.isfinite(x[0]) and math.isfinite(p[0, 0]) and math.isfinite(st[Q])):
        return ERR_ARITHMETIC
    return DUE if rel >= st[NEXT_SNAPSHOT] else OK


@step
def snapshot(st, out):
    """[rel, x (dim), P (dim * dim)] into ``out``; the next snapshot scheduled."""
    rel = st[T] - st[T0]
    x, p = vec(st, X), mat(st, P)
    dim = x.size
    out[0] = rel
    out[1 : 1 + dim] = x
    for a in range(dim):
        out[1 + dim + a * dim : 1 + dim + (a + 1) * dim] = p[a]
    st[NEXT_SNAPSHOT] = next_snapshot(rel, st[SNAPSHOT_INTERVAL])


def restart(st: np.ndarray, fresh: np.ndarray) -> None:
    """Start the filter again from its prior (``fresh``, a new state; noise estimates included), in place.

    The clock, the snapshot schedule and the held command go on.
    """
    for slot in (T0, T, NEXT_SNAPSHOT, HOLDING):
        fresh[slot] = st[slot]
    view(fresh, INTEGRAND)[:] = view(st, INTEGRAND)
    st[:] = fresh


@step
def replay(st, times, commands, observations, history, snapshots):
    """Feed a whole log; returns (status, event index, snapshots written) (rows as :func:`snapshot`)."""
    keep = history.shape[0] > 0
    hrow = 0
    n_snap = 0
    a = views(st)
    for i in range(times.size):
        c = commands[i]
        if not math.isnan(c):
            status = _command(st, a, times[i], c)
            if status != OK:
                return status, i, n_snap
        o = observations[i]
        if not math.isnan(o):
            status = _observation(st, a, history, hrow if keep else -1, times[i], o)
            if status == DUE and snapshots.shape[0] > 0:
                snapshot(st, snapshots[n_snap])
                n_snap += 1
            elif status != OK and status != DUE:
                return status, i, n_snap
            hrow += 1
    return OK, times.size, n_snap


#: The steps an estimator calls (:func:`asami_prob.estimators.kernels.steps_for`).
STEPS = ("command", "observation", "replay", "snapshot")
