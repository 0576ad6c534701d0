"""The joint Kalman filter's steps, for :class:`~asami_prob.estimators.KalmanASAMI` (both engines).

The joint filter's steps (symbols of :mod:`asami_prob.estimators.kalman`), written once for both engines,
on x and P held in the state vector, updated in place:

    predict:   W <- W + dt [1, phi(c)] . a;   P <- F P F^T + Q,   F = I but row 0 = g,
               g = [1, 0.., dt [1, phi(c)]],  Q = diag(q_W^2 dt, q_c^2 dt ..)      (O(dim^2): F is
               the identity but for one row)
    update:    u = P h, S = h . u + r, K = u / S, x <- x + K y,
               P <- (I - K h^T) P (I - K h^T)^T + r K K^T                       (Joseph form)
                  = P - K u^T - u K^T + S K K^T            (expanded, grouped: symmetric to the bit)

with lags (:class:`~asami_prob.estimators.options.Lag`; the slots of r, L, log tau_a, log tau_s
after the coefficients, :class:`~asami_prob.estimators.layout.StateLayout`) the prediction is
:func:`_predict_lag` instead: the exact transition of

    dr/dt = (A(c) - r) / tau_a,   dW/dt = r (A(c) without the actuation lag),   dL/dt = (W - L) / tau_s

over dt with c held (:func:`_lag_coefficients`: r' = A + (r - A) e^{-dt/tau_a}, and so on), linear in
[W, r, L, a] and extended in log tau (its Jacobian column by a central difference); the measurements
below read L instead of W where there is a sensing lag (the slot ``MEASURED``). Without lags every
step is the lag-free one, operation for operation; a lag-free filter runs the ``*_free`` steps
(:data:`VARIANTS`), compiled without the lag code (half the first fit's compile time).

The two measurements are those of :mod:`asami_prob.estimators.measurements` (the pseudo-measurement
0 = S(obs) - W + e, and the reading obs = S^{-1}(W) + n linearised about o_hat by Newton's
inversion), with the self-tuned noise of :mod:`asami_prob.estimators.noise` (sigma_o from reading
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
from .lag import LOG_TAU_STEP, _lag_coefficients
from .linear import (CLOCK_T, CLOCK_T0, DUE, ERR_ARITHMETIC, ERR_VALUE, OK, clock, features, next_snapshot, replay_events,
                     series)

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
# the lags (:func:`_predict_lag`): the slot the sensor reads (0: W; L with a sensing lag), the slots of
# r, L, log tau_a, log tau_s in x (-1: absent), the fixed time constants (NaN: learned or absent)
MEASURED, LAG_R, LAG_L, LAG_TA, LAG_TS, TAU_A, TAU_S = 44, 45, 46, 47, 48, 49, 50
LOG_TAU_NOISE = 51  # the random walk of a learned log tau, per sqrt(second)
# ---- the arrays (ARRAY_SLOTS header slots each) ----------------------------------------------
X, P, S_BASIS, A_BASIS, OFFSET, NULL, INTEGRAND, G, V, H, ROW, ROW2, S, LAG_G, LAG_V, LAG_C = (
    52 + ARRAY_SLOTS * k for k in range(16))
HEADER = 52 + ARRAY_SLOTS * 16
#: The range a learned tau is held to (:func:`_bound_log_taus`), from the log so far: at least this fraction
#: of the mean reading interval (a lag decays by e^-10 = 4.5e-5 between readings: invisible to the next one,
#: and so in the transition no lag) and at most this multiple of the time elapsed (the rate moves by
#: 1 - e^-0.1 = 10 % of its step over the whole log: a free rate, the fit a double integrator).
TAU_SHORTEST, TAU_LONGEST = 0.1, 10.0
#: The columns a step writes into a history row.
HISTORY_WIDTH = 9
#: The settings :func:`new_state` takes, by name (the slots above).
SETTINGS = ("READING_MODE", "FIXED_R", "FIXED_Q", "READING_NOISE", "SECANT", "SWITCH_RATIO", "GATE", "ROBUST", "EPS",
            "COEFFICIENT_NOISE", "LOW", "HIGH", "MINIMUM_TRIPLES", "CLIP", "SNAPSHOT_INTERVAL", "R_RATIO", "Q_RATIO",
            "ADAPT_RATE", "NIS_CLIP", "MAX_REJECTIONS")


def new_state(x, p, s_basis, a_basis, offset, null, r, q, tuned, keep, lag_slots=(0, None, None, None, None),
              taus=(None, None), log_tau_noise=0.0, **settings) -> np.ndarray:
    """The state of a new run: the prior (x, P), the packed bases, the pinned sensor (s_p, N), the noise levels.

    ``settings``: one value (None: not given) per name of :data:`SETTINGS`; ``keep``: False for no snapshots;
    ``lag_slots``: the slot the sensor reads and those of r, L, log tau_a, log tau_s (None: absent);
    ``taus``: the fixed tau_a, tau_s in seconds (None: learned or absent).
    """
    dim, n_s, n_a = x.size, offset.size, int(a_basis[1]) + 1
    shapes = ((dim,), (dim, dim), (s_basis.size,), (a_basis.size,), (n_s,), null.shape, (n_a,), (dim,), (dim,),
              (dim,), (n_s,), (n_s,), (n_s,), (3, dim), (dim, 3), (3, 8))
    st = allocate(HEADER, (X, P, S_BASIS, A_BASIS, OFFSET, NULL, INTEGRAND, G, V, H, ROW, ROW2, S, LAG_G, LAG_V,
                           LAG_C), shapes)
    for slot, index in zip((MEASURED, LAG_R, LAG_L, LAG_TA, LAG_TS), lag_slots):
        st[slot] = -1.0 if index is None else float(index)
    for slot, tau in zip((TAU_A, TAU_S), taus):
        st[slot] = math.nan if tau is None else float(tau)
    st[LOG_TAU_NOISE] = float(log_tau_noise)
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
Views = namedtuple("Views", "x p g v h row row2 s integrand offset null s_basis a_basis lag_g lag_v lag_c")


@step(inline=True)
def views(st):
    """The arrays of the state vector, as :data:`Views` (no copy)."""
    return Views(vec(st, X), mat(st, P), vec(st, G), vec(st, V), vec(st, H), vec(st, ROW), vec(st, ROW2), vec(st, S),
                 vec(st, INTEGRAND), vec(st, OFFSET), mat(st, NULL), vec(st, S_BASIS), vec(st, A_BASIS),
                 mat(st, LAG_G), mat(st, LAG_V), mat(st, LAG_C))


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
def _sensor_coefficients(a):
    """The pinned sensor's coefficients s = s_p + N u into ``a.s`` (u: x's slots after W); ``a``: the views."""
    s, offset, null, x = a.s, a.offset, a.null, a.x
    for j in range(s.size):
        acc = offset[j]
        for k in range(null.shape[1]):
            acc += null[j, k] * x[1 + k]
        s[j] = acc


@step(inline=True)
def _predict_with(st, a, t, transition):
    """Propagate from the previous event to ``t`` under the held command (the clock included); ``a``: the views.

    ``transition(st, a, dt)`` is the prediction over dt: :func:`_transition` (no lag),
    :func:`_predict_lag`, or :func:`_transition_any` (either, by the state's lag slots). A step is
    compiled for the one it is given, so a lag-free filter compiles no lag code (the ``*_free`` steps).
    """
    status, previous = clock(st, t)
    if status != OK:
        return status
    dt = t - previous
    if dt == 0.0:
        return OK
    return transition(st, a, dt)


@step(inline=True)
def _predict(st, a, t):
    """:func:`_predict_with` for any structure (with or without lags: :func:`_transition_any`)."""
    return _predict_with(st, a, t, _transition_any)


@step(inline=True)
def _transition_any(st, a, dt):
    """The prediction over ``dt``: :func:`_predict_lag` where the state has lag slots, else :func:`_transition`."""
    if st[LAG_R] >= 0.0 or st[LAG_L] >= 0.0:
        return _predict_lag(st, a, dt)
    return _transition(st, a, dt)


@step(inline=True)
def _transition(st, a, dt):
    """The lag-free prediction over ``dt`` > 0 (the module docstring's predict), O(dim^2)."""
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


@step
def _predict_lag(st, a, dt):
    """The prediction with lag states: the exact transition of :func:`_lag_coefficients`, O(dim^2).

    Compiled once, not inlined into the command's and the reading's step (inlined in both it cost a
    first fit with lags about 8 s more of compile).

    The rows of W, r and L change (G, up to 3 rows); the Jacobian's columns of log tau by a central
    difference of the coefficients (step :data:`LOG_TAU_STEP`; the transition is linear in the rest):
    P <- G-rows of F P F^T, + Q, with Q = q_W^2 dt on W and q_c^2 dt on the coefficients and log taus
    (the lag states r and L take no noise of their own).
    """
    x, p, integrand, lg, lv, lc = a.x, a.p, a.integrand, a.lag_g, a.lag_v, a.lag_c
    dim = x.size
    ia = 1 + a.null.shape[1]
    ir, il, ita, its = int(st[LAG_R]), int(st[LAG_L]), int(st[LAG_TA]), int(st[LAG_TS])
    ta = 0.0 if ir < 0 else (st[TAU_A] if ita < 0 else math.exp(x[ita]))
    ts = 0.0 if il < 0 else (st[TAU_S] if its < 0 else math.exp(x[its]))
    holding = st[HOLDING] != 0.0
    target = 0.0  # A(c) = [1, phi(c)] . a (0 before the first command)
    if holding:
        for j in range(integrand.size):
            target += integrand[j] * x[ia + j]
    w = x[0]
    r = x[ir] if ir >= 0 else 0.0
    lw = x[il] if il >= 0 else 0.0
    c = lc[0]
    _lag_coefficients(dt, ta, ts, c)
    rows = (0, ir, il)
    lg[:, :] = 0.0
    lg[0, 0] = 1.0  # W' = W + c0 r + c1 A
    if ir >= 0:
        lg[0, ir] = c[0]
        lg[1, ir] = c[2]  # r' = c2 r + c3 A
    if il >= 0:
        lg[2, 0] = c[4]  # L' = c4 W + c5 L + c6 r + c7 A
        lg[2, il] = c[5]
        if ir >= 0:
            lg[2, ir] = c[6]
    if holding:
        for j in range(integrand.size):
            lg[0, ia + j] = c[1] * integrand[j]
            if ir >= 0:
                lg[1, ia + j] = c[3] * integrand[j]
            if il >= 0:
                lg[2, ia + j] = c[7] * integrand[j]
    h = LOG_TAU_STEP
    if ita >= 0:  # d/d log tau_a
        up, down = lc[1], lc[2]
        _lag_coefficients(dt, ta * math.exp(h), ts, up)
        _lag_coefficients(dt, ta * math.exp(-h), ts, down)
        lg[0, ita] = ((up[0] - down[0]) * r + (up[1] - down[1]) * target) / (2.0 * h)
        lg[1, ita] = ((up[2] - down[2]) * r + (up[3] - down[3]) * target) / (2.0 * h)
        if il >= 0:
            lg[2, ita] = ((up[6] - down[6]) * r + (up[7] - down[7]) * target) / (2.0 * h)
    if its >= 0:  # d/d log tau_s
        up, down = lc[1], lc[2]
        _lag_coefficients(dt, ta, ts * math.exp(h), up)
        _lag_coefficients(dt, ta, ts * math.exp(-h), down)
        lg[2, its] = ((up[4] - down[4]) * w + (up[5] - down[5]) * lw + (up[6] - down[6]) * r
                      + (up[7] - down[7]) * target) / (2.0 * h)
    # the means, exactly (from the old values)
    x[0] = w + c[0] * r + c[1] * target
    if ir >= 0:
        x[ir] = c[2] * r + c[3] * target
    if il >= 0:
        x[il] = c[4] * w + c[5] * lw + c[6] * r + c[7] * target
    # F P F^T with F = I but the rows of W, r, L: V = P G^T, then those rows and columns
    for k in range(3):
        if rows[k] < 0:
            continue
        for i in range(dim):
            acc = 0.0
            for j in range(dim):
                acc += p[i, j] * lg[k, j]
            lv[i, k] = acc
    for k in range(3):
        if rows[k] < 0:
            continue
        for j in range(dim):
            p[rows[k], j] = lv[j, k]
            p[j, rows[k]] = lv[j, k]
    for k in range(3):
        if rows[k] < 0:
            continue
        for m in range(k, 3):
            if rows[m] < 0:
                continue
            acc = 0.0
            for j in range(dim):
                acc += lg[k, j] * lv[j, m]  # g_k . P g_m
            p[rows[k], rows[m]] = acc
            p[rows[m], rows[k]] = acc
    p[0, 0] += st[Q] * st[Q] * dt  # + q_W dt
    if st[COEFFICIENT_NOISE] > 0:
        qc = st[COEFFICIENT_NOISE] * st[COEFFICIENT_NOISE] * dt
        for j in range(1, dim):
            if j != ir and j != il:
                p[j, j] += qc  # + q_c dt on the coefficients (and log taus)
    if st[LOG_TAU_NOISE] > 0:
        qt = st[LOG_TAU_NOISE] * st[LOG_TAU_NOISE] * dt
        for j in (ita, its):
            if j >= 0:
                p[j, j] += qt  # + q_tau dt on a learned log tau
    if not (math.isfinite(x[0]) and math.isfinite(p[0, 0])):
        return ERR_ARITHMETIC
    return OK


@step(inline=True)
def _bound_log_taus(st, x, rel):
    """A learned log tau projected onto [log(TAU_SHORTEST mean interval), log(TAU_LONGEST rel)] (the mean only).

    The extended update of log tau is linearised at its mean; where the readings hardly tell tau (a
    near-singular P: quantised readings, a self-tuned noise near 0) one update can move it by thousands
    (tuning machines 5014, 5020, 5032: log tau to -4154 or +6108, then exp overflows). The estimate
    projection of a constrained Kalman filter (Simon and Chia 2002): the mean is clipped to the range in
    which tau is identifiable from this log at all, P is left as it is (still symmetric PSD; the clip
    moves the mean, not the spread). ``rel``: the time since the first event; a bound not yet known
    (fewer than two readings, rel = 0) is not applied.
    """
    low = -math.inf
    if st[N_READINGS] >= 2.0 and st[LAST_T] > st[FIRST_T]:
        low = math.log(TAU_SHORTEST * (st[LAST_T] - st[FIRST_T]) / (st[N_READINGS] - 1.0))
    high = math.log(TAU_LONGEST * rel) if rel > 0.0 else math.inf
    for slot in (LAG_TA, LAG_TS):
        j = int(st[slot])
        if j >= 0 and high > low:
            if x[j] > high:
                x[j] = high
            elif x[j] < low:
                x[j] = low


@step
def _kalman_update(st, x, p, h, z, r, u):
    """One scalar measurement z = h . x + noise(r) (Joseph form), O(dim^2).

    Compiled once, not inlined into its two callers (the pseudo-measurement and the reading): inlined
    twice it cost the first fit about 2 s more of compile, and the call is one per reading.
    """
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


@step
def invert(st, s_basis, s, w, start):
    """o with S(o) = w by Newton's method from ``start``; NaN if none (no root near the domain).

    Compiled on its own (one call per reading), beside :func:`measure` rather than inside it.
    """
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
def triple_term(t0, o0, t1, o1, t2, o2):
    """A reading triple's normalised squared residual e^2 / (1 + alpha^2 + beta^2) (``t2 > t0``).

    e = o_1 - (alpha o_0 + beta o_2), alpha = (t_2 - t_1) / (t_2 - t_0), beta = (t_1 - t_0) / (t_2 - t_0):
    free of a state moving at constant speed, of variance sigma_o^2 (1 + alpha^2 + beta^2) for independent
    noise. The one source of both the kernels' tuning (:func:`_observe_noise`) and
    :class:`~asami_prob.estimators.measurements.ReadingNoise` (through :func:`.jit.readable`).
    """
    alpha, beta = (t2 - t1) / (t2 - t0), (t1 - t0) / (t2 - t0)
    e = (o1 - o0) - beta * (o2 - o0)  # = o1 - (alpha o0 + beta o2), free of a constant speed; 0 on equal readings
    return e * e / (1.0 + alpha * alpha + beta * beta)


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
            term = triple_term(t0, o0, t1, o1, t2, o2)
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
    h[int(st[MEASURED])] = -1.0  # -W (-L with a sensing lag)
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
    im = int(st[MEASURED])  # W, or L with a sensing lag
    o_hat = invert(st, s_basis, s, x[im], obs)  # o_hat = S^{-1}(W_hat)
    if math.isnan(o_hat):
        return 0
    slope = _sensor_slope(s_basis, s, o_hat, st[EPS])
    if slope * st[SECANT] <= 0:  # not monotonic like the pinned secant
        return 0
    row2, null = a.row2, a.null
    row2[0] = 1.0
    features(s_basis, o_hat, row2, 1)  # row2 = [1, psi(o_hat)]
    h[:] = 0.0
    h[im] = 1.0 / slope  # d o_hat / dW
    for k in range(null.shape[1]):
        acc = 0.0
        for j in range(row2.size):
            acc += row2[j] * null[j, k]
        h[1 + k] = -acc / slope  # d o_hat / du = -[1, psi(o_hat)] N / S'(o_hat)
    predicted_var = _quadratic(p, h)  # h P h^T
    if math.isnan(st[SWITCH_TIME]):
        if not predicted_var >= 0.0 or math.sqrt(predicted_var) >= st[SWITCH_RATIO] * sigma:  # P not PSD: wait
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


@step
def command_free(st, t, c):
    """:func:`command` of a lag-free filter (no lag code compiled)."""
    return _command_free(st, views(st), t, c)


@step
def _command(st, a, t, c):
    """:func:`command` on the views ``a`` (compiled once, not inlined: the replay, ``command`` and :mod:`.several` call it)."""
    return _command_with(st, a, t, c, _transition_any)


@step
def _command_free(st, a, t, c):
    """:func:`_command` of a lag-free filter."""
    return _command_with(st, a, t, c, _transition)


@step(inline=True)
def _command_with(st, a, t, c, transition):
    if not math.isfinite(c):
        return ERR_VALUE
    status = _predict_with(st, a, t, transition)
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
def observation_free(st, history, hrow, t, obs):
    """:func:`observation` of a lag-free filter (no lag code compiled)."""
    return _observation_free(st, views(st), history, hrow, t, obs)


@step
def _observation(st, a, history, hrow, t, obs):
    return _observation_with(st, a, history, hrow, t, obs, _transition_any)


@step
def _observation_free(st, a, history, hrow, t, obs):
    return _observation_with(st, a, history, hrow, t, obs, _transition)


@step(inline=True)
def _observation_with(st, a, history, hrow, t, obs, transition):
    if not math.isfinite(obs):
        return ERR_VALUE
    status = _predict_with(st, a, t, transition)
    if status != OK:
        return status
    return measure(st, a, history, hrow, t - st[T0], obs)


@step
def measure(st, a, history, hrow, rel, obs):
    """A reading ``rel`` s into the run, after the prediction: the measurement update and the noise tuning.

    ``a``: the views; their x and P may be another state's (:mod:`.several`, a filter of several sensors).
    """
    x, p, s, row = a.x, a.p, a.s, a.row
    w_pred = x[int(st[MEASURED])]  # the predicted state the sensor reads (W; L with a sensing lag)
    _sensor_coefficients(a)  # s = s_p + N u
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
    if st[LAG_TA] >= 0.0 or st[LAG_TS] >= 0.0:
        _bound_log_taus(st, x, rel)  # a learned tau in the range this log can tell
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
    for i in range(dim):  # elementwise: a slice assignment compiles numba's shape-error message (2.5 s)
        out[1 + i] = x[i]
    for a in range(dim):
        for b in range(dim):
            out[1 + dim + a * dim + b] = p[a, b]
    st[NEXT_SNAPSHOT] = next_snapshot(rel, st[SNAPSHOT_INTERVAL])


def restart(st: np.ndarray, fresh: np.ndarray) -> None:
    """Start the filter again from its prior (``fresh``, a new state; noise estimates included), in place.

    The clock, the snapshot schedule and the held command go on.
    """
    for slot in (T0, T, NEXT_SNAPSHOT, HOLDING):
        fresh[slot] = st[slot]
    view(fresh, INTEGRAND)[:] = view(st, INTEGRAND)
    st[:] = fresh


@step(inline=True)
def _replayed_command(st, a, i, t, c):
    return _command(st, a, t, c)


@step(inline=True)
def _replayed_observation(st, a, k, history, hrow, t, obs):
    return _observation(st, a, history, hrow, t, obs)


@step(inline=True)
def _replayed_command_free(st, a, i, t, c):
    return _command_free(st, a, t, c)


@step(inline=True)
def _replayed_observation_free(st, a, k, history, hrow, t, obs):
    return _observation_free(st, a, history, hrow, t, obs)


@step
def replay(st, times, commands, observations, history, snapshots):
    """Feed a whole log; returns (status, event index, snapshots written) (rows as :func:`snapshot`).

    The loop is :func:`.linear.replay_events`, on the views built once.
    """
    return replay_events(st, times, commands, observations, history, snapshots, views(st),
                         _replayed_command, _replayed_observation, snapshot)


@step
def replay_free(st, times, commands, observations, history, snapshots):
    """:func:`replay` of a lag-free filter (no lag code compiled)."""
    return replay_events(st, times, commands, observations, history, snapshots, views(st),
                         _replayed_command_free, _replayed_observation_free, snapshot)


#: The steps an estimator calls (:func:`asami_prob.estimators.kernels.steps_for`).
STEPS = ("command", "observation", "replay", "snapshot")
#: The steps of a lag-free filter, by the names of :data:`STEPS` (``steps_for(module, engine, "lag-free")``).
VARIANTS = {"lag-free": {"command": "command_free", "observation": "observation_free", "replay": "replay_free"}}
