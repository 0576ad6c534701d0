"""The Rao-Blackwellised particle filter's steps, for :class:`~asami_prob.estimators.ParticleASAMI` (both engines).

The model and its exact conditional structure are in :mod:`asami_prob.estimators.particle`; here,
the steps over one float64 state vector ``st`` (:func:`new_state`). Its first 44 scalar slots are
laid out as the Kalman filter's (:mod:`.kalman`), so that the noise tuning from reading triples
(:func:`.kalman._observe_noise`, sigma_o -> r and q_W) is the same function, not a copy. Then
this filter's own slots and arrays:

* per particle i: its noise path's current value omega_i, its normalised weight w_i, the mean m_i of
  theta = [W_0, u, a] given its path, and (with a robust or quantised likelihood) its covariance P_i;
* shared by all particles: P (with the Gaussian likelihood: every P_i is the same), the integrated
  features Gamma = sum dt [1, phi(c)] since the first event and the time DT since the last reading;
* the random numbers of the next observation (``RN``: N standard normals, ``RU``: uniforms,
  ``RG``: N gamma variates), written by the estimator from its numpy Generators before each
  step, so that both engines consume the same numbers and no step draws any.

A step returns a status code of :mod:`.linear` (``OK``, ``DUE``, ``ERR_*``).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import ARRAY_SLOTS, allocate, mat, step, vec, view
from .kalman import (FIXED_Q, FIXED_R, HIGH, LOW, MINIMUM_TRIPLES, CLIP, NEXT_SNAPSHOT, Q, Q_RATIO, R, R_RATIO,
                     READING_NOISE, ROBUST, SECANT, SNAPSHOT_INTERVAL, TRIPLE_LENGTH, TUNED, HOLDING, _observe_noise,
                     reading_std)
from .linear import (CLOCK_T, CLOCK_T0, DUE, ERR_ARITHMETIC, OK, clock, features, next_snapshot, refuse_or_advance,
                     replay_events)

# ---- this filter's scalar slots (after the Kalman layout's 44) --------------------------------
T0, T = CLOCK_T0, CLOCK_T
DT, SHARED, N_PARTICLES, THRESHOLD, RESAMPLES, ESS = 44, 45, 46, 47, 48, 49
OUTLIER_FRACTION, OUTLIER_DENSITY, DOF, QUANTUM, N_UNIFORMS = 50, 51, 52, 53, 54
INNOVATION, INNOVATION_VARIANCE = 55, 56
# ---- the arrays (ARRAY_SLOTS header slots each) ----------------------------------------------
(OMEGA, WT, M, PP, GAMMA, INTEGRAND, OFFSET, NULL, S_BASIS, A_BASIS, ROW, PHI, PPHI, NU, CV, LL, IDX, OMEGA2, M2,
 PP2, RN, RU, RG, XS, WP, PPHIN, POUT, DH) = (57 + ARRAY_SLOTS * k for k in range(28))
HEADER = 57 + ARRAY_SLOTS * 28
#: The columns a step writes into a history row: t, state_from_action, state_from_sensor, state, state_std,
#: innovation, innovation_variance, ess, resampled.
HISTORY_WIDTH = 9
#: The settings :func:`new_state` takes, by name (the slots above and the Kalman layout's).
SETTINGS = ("FIXED_R", "FIXED_Q", "READING_NOISE", "SECANT", "ROBUST", "LOW", "HIGH", "MINIMUM_TRIPLES", "CLIP",
            "SNAPSHOT_INTERVAL", "R_RATIO", "Q_RATIO", "THRESHOLD", "OUTLIER_FRACTION", "OUTLIER_DENSITY", "DOF",
            "QUANTUM")
_LOG_2PI = math.log(2.0 * math.pi)


def uniforms_per_observation(n: int, quantised: bool, outliers: bool) -> int:
    """Uniforms an observation consumes: one for the systematic resampling, N for each of the options that draw."""
    return 1 + n * (int(quantised) + int(outliers))


def new_state(n, mean, cov, shared, s_basis, a_basis, offset, null, r, q, tuned, keep, **settings) -> np.ndarray:
    """The state of a new run: N identical particles at the prior (omega = 0, theta ~ N(mean, cov)).

    Parameters
    ----------
    n : int
        Particles.
    mean : ndarray, shape (dim,)
    cov : ndarray, shape (dim, dim)
        Prior of theta = [W_0, u, a].
    shared : bool
        True when every particle's covariance stays the same (a Gaussian likelihood at the reading itself):
        one covariance is kept for all.
    s_basis, a_basis : ndarray
        Packed bases (:func:`.linear.pack_basis`).
    offset : ndarray, shape (n_s,)
    null : ndarray, shape (n_s, n_u)
        The pinned sensor: s = offset + null @ u.
    r, q, tuned : float, float, bool
        The noise levels to start with and whether they are final.
    keep : bool
        False: no snapshots.
    settings
        One value (None: not given) per name of :data:`SETTINGS`, and ``N_UNIFORMS``.
    """
    dim, n_s, n_a = mean.size, offset.size, int(a_basis[1]) + 1
    n_p = 1 if shared else n
    n_rand_u = int(settings.pop("N_UNIFORMS"))
    shapes = ((n,), (n,), (n, dim), (n_p, dim * dim), (n_a,), (n_a,), (n_s,), null.shape, (s_basis.size,),
              (a_basis.size,), (n_s,), (dim,), (dim,), (n,), (n,), (n,), (n,), (n,), (n, dim), (n_p, dim * dim),
              (n,), (n_rand_u,), (n,), (dim * (dim + 2),), (n,), (1 if shared else n, dim), (n,), (null.shape[1],))
    slots = (OMEGA, WT, M, PP, GAMMA, INTEGRAND, OFFSET, NULL, S_BASIS, A_BASIS, ROW, PHI, PPHI, NU, CV, LL, IDX,
             OMEGA2, M2, PP2, RN, RU, RG, XS, WP, PPHIN, POUT, DH)
    st = allocate(HEADER, slots, shapes)
    st[T0] = st[T] = math.nan
    for slot in (6, 7, 18):  # the Kalman layout's FIRST_T, LAST_T, SWITCH_TIME
        st[slot] = math.nan
    st[R], st[Q], st[TUNED] = r, q, float(tuned)
    st[NEXT_SNAPSHOT] = 0.0 if keep else math.inf
    st[SHARED], st[N_PARTICLES], st[N_UNIFORMS], st[ESS] = float(shared), n, n_rand_u, n
    from . import kalman as _kalman

    namespace = globals()
    for name in SETTINGS:
        value = settings[name]
        slot = namespace[name] if name in namespace else getattr(_kalman, name)
        st[slot] = math.nan if value is None else float(value)
    view(st, WT)[:] = 1.0 / n
    view(st, M)[:] = mean
    view(st, PP)[:] = cov.reshape(-1)
    view(st, OFFSET)[:] = offset
    view(st, NULL)[:] = null
    view(st, S_BASIS)[:] = s_basis
    view(st, A_BASIS)[:] = a_basis
    return st


@step(inline=True)
def _flat(st, slot):
    """The whole array at ``slot`` as one vector (a matrix's rows one after the other; a view)."""
    start, rows, cols = int(st[slot]), int(st[slot + 1]), int(st[slot + 2])
    return st[start : start + rows * max(cols, 1)]


@step(inline=True)
def _advance(st, t):
    """Move the clock to ``t``; the held command's integrated features into Gamma (Gamma += dt [1, phi(c)]), dt into DT."""
    status, previous = clock(st, t)
    if status != OK:
        return status
    dt = t - previous
    if dt > 0.0:
        st[DT] += dt
        if st[HOLDING] != 0.0:
            gamma, integrand = vec(st, GAMMA), vec(st, INTEGRAND)
            for j in range(gamma.size):
                gamma[j] += dt * integrand[j]
    return OK


@step
def command(st, t, c):
    """A command ``c`` at ``t``: the increments up to ``t`` accumulated, then [1, phi(c)] held."""
    status = refuse_or_advance(c, st, t, _advance)
    if status != OK:
        return status
    st[TRIPLE_LENGTH] = 0.0  # no reading triple across a command change (as the Kalman filter)
    integrand = vec(st, INTEGRAND)
    integrand[0] = 1.0
    features(vec(st, A_BASIS), c, integrand, 1)
    st[HOLDING] = 1.0
    return OK


@step
def systematic(weights, u, out):
    """Systematic resampling: ``out[k]`` = the particle at position (k + u) / N of the weights' cumulative sum.

    Particle i is copied floor(N w_i) or ceil(N w_i) times, N w_i times on average over u ~ U(0, 1).

    Parameters
    ----------
    weights : ndarray, shape (N,)
        Normalised (they sum to 1).
    u : float
        One uniform in [0, 1).
    out : ndarray, shape (N,)
        The indices chosen (as floats), in increasing order.
    """
    n = weights.size
    i = 0
    cumulative = weights[0]
    for k in range(n):
        position = (k + u) / n
        while position > cumulative and i < n - 1:
            i += 1
            cumulative += weights[i]
        out[k] = i


@step(inline=True)
def _resample(st, u):
    """Copy the particles chosen by :func:`systematic` (omega_i, m_i and, when not shared, P_i); weights to 1/N."""
    omega, wt, m, pp = vec(st, OMEGA), vec(st, WT), mat(st, M), mat(st, PP)
    idx, omega2, m2, pp2 = vec(st, IDX), vec(st, OMEGA2), mat(st, M2), mat(st, PP2)
    systematic(wt, u, idx)
    n = omega.size
    shared = st[SHARED] != 0.0
    for k in range(n):
        i = int(idx[k])
        omega2[k] = omega[i]
        m2[k, :] = m[i, :]
        if not shared:
            pp2[k, :] = pp[i, :]
    omega[:] = omega2
    m[:, :] = m2
    if not shared:
        pp[:, :] = pp2
    wt[:] = 1.0 / n
    st[RESAMPLES] += 1.0


@step(inline=True)
def _regressor(st, o, phi):
    """phi = [1, -h, Gamma] at the reading ``o`` (h = [1, psi(o)] N); returns [1, psi(o)] . s_p."""
    row, offset, null, gamma = vec(st, ROW), vec(st, OFFSET), mat(st, NULL), vec(st, GAMMA)
    n_s, n_u = row.size, null.shape[1]
    row[0] = 1.0
    features(vec(st, S_BASIS), o, row, 1)
    sp = 0.0
    for j in range(n_s):
        sp += row[j] * offset[j]
    phi[0] = 1.0
    for k in range(n_u):
        acc = 0.0
        for j in range(n_s):
            acc += row[j] * null[j, k]
        phi[1 + k] = -acc
    for j in range(gamma.size):
        phi[1 + n_u + j] = gamma[j]
    return sp


@step(inline=True)
def _slope_terms(st, o, dh):
    """d/do of the pinned sensor's parts at ``o``: returns [0, psi'(o)] . s_p and fills dh = [0, psi'(o)] N (central differences)."""
    row, offset, null, s_basis = vec(st, ROW), vec(st, OFFSET), mat(st, NULL), vec(st, S_BASIS)
    n_s, n_u = row.size, null.shape[1]
    eps = 1e-6 * (st[HIGH] - st[LOW])
    dsp = 0.0
    for k in range(n_u):
        dh[k] = 0.0
    for sign in (1.0, -1.0):
        row[0] = 1.0
        features(s_basis, o + sign * eps, row, 1)
        for j in range(n_s):
            dsp += sign * row[j] * offset[j] / (2.0 * eps)
        for k in range(n_u):
            acc = 0.0
            for j in range(n_s):
                acc += row[j] * null[j, k]
            dh[k] += sign * acc / (2.0 * eps)
    return dsp


@step(inline=True)
def _times(p, base, phi, out):
    """out = P phi, P the dim x dim matrix stored row by row in ``p[base : base + dim * dim]``; returns phi . P phi."""
    dim = phi.size
    total = 0.0
    for a in range(dim):
        acc = 0.0
        for b in range(dim):
            acc += p[base + a * dim + b] * phi[b]
        out[a] = acc
        total += phi[a] * acc
    return total


@step(inline=True)
def _downdate(p, base, pphi, c):
    """P <- P - (P phi)(P phi)^T / c (the Kalman covariance update; symmetric to the bit)."""
    dim = pphi.size
    for a in range(dim):
        for b in range(dim):
            p[base + a * dim + b] -= pphi[a] * pphi[b] / c


@step
def observation(st, history, hrow, t, obs):
    """A reading at ``t``: every particle's weight, its draw of the state noise and its Kalman update; the history row.

    The random numbers of this observation are in ``RN``, ``RU``, ``RG`` (see the module docstring).
    """
    status = refuse_or_advance(obs, st, t, _advance)
    if status != OK:
        return status
    rel = t - st[T0]
    _observe_noise(st, rel, obs)
    omega, wt, m, pp = vec(st, OMEGA), vec(st, WT), mat(st, M), _flat(st, PP)
    phi, pphi, pphi_n = vec(st, PHI), vec(st, PPHI), mat(st, PPHIN)
    nu, cv, ll, wp = vec(st, NU), vec(st, CV), vec(st, LL), vec(st, WP)
    rn, ru, rg = vec(st, RN), vec(st, RU), vec(st, RG)
    gamma = vec(st, GAMMA)
    n, dim, n_a = omega.size, phi.size, gamma.size
    n_u = dim - 1 - n_a
    ia = 1 + n_u
    r2 = st[R] * st[R]
    v_w = st[Q] * st[Q] * st[DT]  # the new increment of the state noise: w_k ~ N(0, q_W^2 DT)
    quantum = st[QUANTUM]
    quantised = quantum > 0.0
    eps = st[OUTLIER_FRACTION]
    outliers = eps > 0.0
    log_out = math.log(eps * st[OUTLIER_DENSITY]) if outliers else 0.0
    log_keep = math.log(1.0 - eps) if outliers else 0.0
    dof = st[DOF]
    heavy = dof > 0.0
    shared = st[SHARED] != 0.0
    p_out, dh = vec(st, POUT), vec(st, DH)
    sigma_o = reading_std(st) if outliers else math.nan
    sharp = outliers and sigma_o > 0.0  # the outlier indicator judged on the reading's own noise (below)
    dsp = _slope_terms(st, obs, dh) if sharp else 0.0
    sp = 0.0
    c = 0.0
    if not quantised:  # phi at the reading, shared by every particle
        sp = _regressor(st, obs, phi)
        if shared:
            c = _times(pp, 0, phi, pphi) + r2  # phi^T P phi + r^2, and P phi: the same for all
    v = v_w + c
    log_norm = -0.5 * (math.log(v) + _LOG_2PI) if shared else 0.0
    # pass 1: each particle's innovation d_i = S_i(o) - W_pred,i, its variance and log predictive likelihood
    best = -math.inf
    sum_a, sum_s, sum_d, sum_dd, sum_v = 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(n):
        if quantised:  # the reading o* within [obs - q/2, obs + q/2], drawn uniformly
            sp = _regressor(st, obs + quantum * (ru[1 + i] - 0.5), phi)
        mphi = 0.0
        for j in range(dim):
            mphi += phi[j] * m[i, j]  # phi . m_i = W_0 - h . u + Gamma . a
        hu = 0.0
        for k in range(1, ia):
            hu -= phi[k] * m[i, k]  # h . m_u,i
        s_hat = sp + hu  # S_i(o) = [1, psi(o)] . s_p + h . m_u,i
        w_pred = mphi + hu + omega[i]  # W_pred,i = m_W0,i + Gamma . m_a,i + omega_i
        d = s_hat - w_pred  # = sp - omega_i - phi . m_i
        if not shared:  # this particle's own P_i phi (its o*, its lambda)
            row = pphi_n[i]
            c = _times(pp, i * dim * dim, phi, row)
            c += r2 / (rg[i] / (0.5 * dof)) if heavy else r2  # Student-t: e ~ N(0, r^2 / lambda), lambda ~ Gamma
            v = v_w + c
            log_norm = -0.5 * (math.log(v) + _LOG_2PI)
            cv[i] = c
        loglik = log_norm - 0.5 * d * d / v
        if outliers:  # (1 - eps) N(d; 0, v) + eps * density of a gross reading
            log_in = log_keep + loglik
            top = max(log_in, log_out)
            loglik = top + math.log(math.exp(log_in - top) + math.exp(log_out - top))
            if sharp:  # the indicator's probability with the reading's noise: r^2 -> (S_i'(o) sigma_o)^2
                slope = dsp
                for k in range(n_u):
                    slope += dh[k] * m[i, 1 + k]
                r2_i = r2 / (rg[i] / (0.5 * dof)) if heavy else r2
                v_sharp = v - r2_i + slope * slope * sigma_o * sigma_o
                log_in = log_keep - 0.5 * (math.log(v_sharp) + _LOG_2PI + d * d / v_sharp)
                top = max(log_in, log_out)
                p_out[i] = math.exp(log_out - top) / (math.exp(log_in - top) + math.exp(log_out - top))
            else:
                p_out[i] = math.exp(log_out - loglik)
        nu[i], ll[i], wp[i] = d, loglik, w_pred
        if loglik > best:
            best = loglik
        wi = wt[i]
        sum_a += wi * w_pred
        sum_s += wi * s_hat
        sum_d += wi * d
        sum_dd += wi * d * d
        sum_v += wi * v
    if not math.isfinite(best):
        return ERR_ARITHMETIC
    # pass 2: the weights; the draw of w_k from its posterior; the Kalman update of theta_i given it
    total = 0.0
    for i in range(n):
        wt[i] *= math.exp(ll[i] - best)
        total += wt[i]
    tpp = 0.0
    if shared:
        tpp = pphi[0]
        for j in range(n_a):
            tpp += gamma[j] * pphi[ia + j]  # t . P phi, t = [1, 0 .., Gamma]: W_k's share of the update
    gain = v_w / v
    spread = math.sqrt(gain * c)
    sum_w, sum_ww, sum_w2 = 0.0, 0.0, 0.0
    for i in range(n):
        d = nu[i]
        if not shared:
            c = cv[i]
            v = v_w + c
            gain = v_w / v
            spread = math.sqrt(gain * c)
            row = pphi_n[i]
            tpp = row[0]
            for j in range(n_a):
                tpp += gamma[j] * row[ia + j]
        else:
            row = pphi
        inlier = True  # the component of the mixture likelihood, drawn from its posterior probability
        if outliers:
            inlier = ru[1 + (n if quantised else 0) + i] >= p_out[i]
        if inlier:  # w_k | the reading: N(0, v_w) times the innovation d = w_k + N(0, c)
            w_k = gain * d + spread * rn[i]
            y = (d - w_k) / c  # theta | w_k: the pseudo-measurement's innovation over its variance
            for j in range(dim):
                m[i, j] += row[j] * y  # m_i <- m_i + P phi (d - w_k) / c
            if not shared:
                _downdate(pp, i * dim * dim, row, c)
            mean_w = wp[i] + w_k + tpp * y  # W_k,i = omega_i + t . m_i, both updated
        else:  # a gross reading: w_k from its prior, theta untouched
            w_k = math.sqrt(v_w) * rn[i]
            mean_w = wp[i] + w_k
        omega[i] += w_k
        wt[i] /= total
        sum_w += wt[i] * mean_w
        sum_ww += wt[i] * mean_w * mean_w
        sum_w2 += wt[i] * wt[i]
    if shared:
        _downdate(pp, 0, pphi, c)
    st[DT] = 0.0
    ess = 1.0 / sum_w2
    st[ESS] = ess
    st[INNOVATION] = sum_d
    st[INNOVATION_VARIANCE] = sum_v + max(sum_dd - sum_d * sum_d, 0.0)
    resampled = ess < st[THRESHOLD] * n
    if hrow >= 0:
        var_w = _state_variance(st, phi)  # the conditional variance of W_k (shared, or the weighted mean)
        out = history[hrow]
        out[0], out[1], out[2], out[3] = rel, sum_a, sum_s, sum_w
        out[4] = math.sqrt(max(sum_ww - sum_w * sum_w, 0.0) + max(var_w, 0.0))
        out[5], out[6] = st[INNOVATION], st[INNOVATION_VARIANCE]
        out[7] = ess
        out[8] = 1.0 if resampled else 0.0
    if resampled:
        _resample(st, ru[0])
    if not (math.isfinite(sum_w) and math.isfinite(ess)):
        return ERR_ARITHMETIC
    return DUE if rel >= st[NEXT_SNAPSHOT] else OK


@step(inline=True)
def _state_variance(st, tw):
    """sum_i w_i t^T P_i t with t = [1, 0 .., Gamma]: the variance of W_k = W_0 + Gamma . a given each particle's noise path."""
    wt, pp, gamma = vec(st, WT), _flat(st, PP), vec(st, GAMMA)
    dim = tw.size
    n_a = gamma.size
    for j in range(dim):
        tw[j] = 0.0
    tw[0] = 1.0
    for j in range(n_a):
        tw[dim - n_a + j] = gamma[j]
    n_p = pp.size // (dim * dim)
    total = 0.0
    for i in range(n_p):
        q = 0.0
        for a in range(dim):
            acc = 0.0
            for b in range(dim):
                acc += pp[i * dim * dim + a * dim + b] * tw[b]
            q += tw[a] * acc
        total += q if n_p == 1 else wt[i] * q
    return total


@step
def moments(st, out):
    """The moment-matched Gaussian of the particle mixture over x = [W, u, a]: [mean (dim), P (dim * dim)] into ``out``.

    Particle i: x_i = T theta_i + [omega_i, 0 ..], T = I but row 0 = [1, 0 .., Gamma] (W = W_0 + Gamma . a + omega),
    so its mean is T m_i + [omega_i, 0 ..] and its covariance T P_i T^T; the mixture's
    mean = sum_i w_i mean_i,  P = sum_i w_i (T P_i T^T + (mean_i - mean)(mean_i - mean)^T).
    """
    omega, wt, m, pp, gamma = vec(st, OMEGA), vec(st, WT), mat(st, M), _flat(st, PP), vec(st, GAMMA)
    n, dim, n_a = omega.size, m.shape[1], gamma.size
    ia = dim - n_a
    mean = out[:dim]
    cov = out[dim : dim + dim * dim].reshape((dim, dim))
    work = vec(st, XS)
    x = work[:dim]
    tp = work[dim : dim + dim * dim].reshape((dim, dim))  # T P_i T^T
    mean[:] = 0.0
    cov[:, :] = 0.0
    n_p = pp.size // (dim * dim)
    for i in range(n):
        w_i = omega[i] + m[i, 0]
        for j in range(n_a):
            w_i += gamma[j] * m[i, ia + j]
        mean[0] += wt[i] * w_i
        for j in range(1, dim):
            mean[j] += wt[i] * m[i, j]
    for i in range(n):
        if i < n_p:  # T P_i T^T: row and column 0 of P_i replaced by t^T P_i (t = row 0 of T)
            base = i * dim * dim
            for a in range(dim):
                for b in range(dim):
                    tp[a, b] = pp[base + a * dim + b]
            for b in range(dim):
                acc = pp[base + b]
                for j in range(n_a):
                    acc += gamma[j] * pp[base + (ia + j) * dim + b]
                x[b] = acc  # (t^T P_i)_b
            t0 = x[0]
            for j in range(n_a):
                t0 += gamma[j] * x[ia + j]  # t^T P_i t
            for b in range(1, dim):
                tp[0, b] = x[b]
                tp[b, 0] = x[b]
            tp[0, 0] = t0
        weight = wt[i] if n_p > 1 else 1.0
        if i < n_p:
            for a in range(dim):
                for b in range(dim):
                    cov[a, b] += weight * tp[a, b]
        w_i = omega[i] + m[i, 0]
        for j in range(n_a):
            w_i += gamma[j] * m[i, ia + j]
        x[0] = w_i - mean[0]
        for j in range(1, dim):
            x[j] = m[i, j] - mean[j]
        for a in range(dim):
            for b in range(dim):
                cov[a, b] += wt[i] * (x[a] * x[b])


@step
def snapshot(st, out):
    """[rel, mean (dim), P (dim * dim)] of :func:`moments` into ``out``; the next snapshot scheduled."""
    rel = st[T] - st[T0]
    out[0] = rel
    moments(st, out[1:])
    st[NEXT_SNAPSHOT] = next_snapshot(rel, st[SNAPSHOT_INTERVAL])


@step(inline=True)
def _replayed_command(st, randoms, i, t, c):
    return command(st, t, c)


@step(inline=True)
def _replayed_observation(st, randoms, k, history, hrow, t, obs):
    """The k-th observation's random numbers into the state (rows k of ``randoms``), then its step."""
    normals, uniforms, gammas = randoms
    vec(st, RN)[:] = normals[k]
    vec(st, RU)[:] = uniforms[k]
    if st[DOF] > 0.0:
        vec(st, RG)[:] = gammas[k]
    return observation(st, history, hrow, t, obs)


@step
def replay(st, times, commands, observations, normals, uniforms, gammas, history, snapshots):
    """Feed events; row k of ``normals``, ``uniforms``, ``gammas`` holds the random numbers of the k-th observation.

    Returns (status, event index, snapshots written) (rows as :func:`snapshot`); the loop is
    :func:`.linear.replay_events`.
    """
    return replay_events(st, times, commands, observations, history, snapshots, (normals, uniforms, gammas),
                         _replayed_command, _replayed_observation, snapshot)


#: The steps an estimator calls (:func:`asami_prob.estimators.kernels.steps_for`).
STEPS = ("command", "observation", "replay", "snapshot", "moments", "systematic")
