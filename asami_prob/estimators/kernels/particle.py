"""The Rao-Blackwellised particle filter's steps, for :class:`~asami_prob.estimators.ParticleASAMI` (both engines).

The model and its exact conditional structure are in :mod:`asami_prob.estimators.particle`; here,
the steps over one float64 state vector ``st`` (:func:`new_state`). Its first 44 scalar slots are
laid out as the Kalman filter's (:mod:`.kalman`), so that the noise tuning from reading triples
(:func:`.kalman._observe_noise`, sigma_o -> r and q_W) is the same function, not a copy. Then
this filter's own slots and arrays:

* per particle i: its state W_i, its normalised weight w_i, the means of its action
  coefficients a_i (n_a) and of its free sensor coefficients u_i (n_u), and the covariance of
  u_i (n_u x n_u, per particle: the robust and quantised likelihoods make it differ);
* shared by all particles: the covariance of a (the action posterior's covariance depends on
  the commands and the times alone, never on W: one matrix serves all particles), the
  integrated features G = sum dt [1, phi(c)] and the time DT since the last reading;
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
                     READING_NOISE, ROBUST, SECANT, SNAPSHOT_INTERVAL, TRIPLE_LENGTH, TUNED, HOLDING, _observe_noise)
from .linear import CLOCK_T, CLOCK_T0, DUE, ERR_ARITHMETIC, ERR_VALUE, OK, clock, features, next_snapshot

# ---- this filter's scalar slots (after the Kalman layout's 44) --------------------------------
T0, T = CLOCK_T0, CLOCK_T
DT, W0VAR, N_PARTICLES, THRESHOLD, RESAMPLES, ESS = 44, 45, 46, 47, 48, 49
OUTLIER_FRACTION, OUTLIER_DENSITY, DOF, QUANTUM, N_UNIFORMS = 50, 51, 52, 53, 54
INNOVATION, INNOVATION_VARIANCE = 55, 56
# ---- the arrays (ARRAY_SLOTS header slots each) ----------------------------------------------
(W, WT, MA, MU, PU, PA, G, INTEGRAND, OFFSET, NULL, S_BASIS, A_BASIS, ROW, H, PG, KA, PH, WPRED, SHAT, DIFF, VAR,
 IDX, W2, MA2, MU2, PU2, RN, RU, RG) = (57 + ARRAY_SLOTS * k for k in range(29))
HEADER = 57 + ARRAY_SLOTS * 29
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


def new_state(n, a_mean, a_cov, w0_var, u_cov, s_basis, a_basis, offset, null, r, q, tuned, keep,
              **settings) -> np.ndarray:
    """The state of a new run: N identical particles at the prior, the packed bases, the pinned sensor.

    Parameters
    ----------
    n : int
        Particles.
    a_mean : ndarray, shape (n_a,)
    a_cov : ndarray, shape (n_a, n_a)
        Prior of the action coefficients (shared covariance).
    w0_var : float
        Prior variance of W at the first event (its mean is 0).
    u_cov : ndarray, shape (n_u, n_u)
        Prior covariance of u (mean 0: the pinned minimum-norm sensor model).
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
        One value (None: not given) per name of :data:`SETTINGS`.
    """
    n_a, n_s, n_u = a_mean.size, offset.size, null.shape[1]
    n_rand_u = int(settings.pop("N_UNIFORMS"))
    shapes = ((n,), (n,), (n, n_a), (n, n_u), (n, n_u * n_u), (n_a, n_a), (n_a,), (n_a,), (n_s,), null.shape,
              (s_basis.size,), (a_basis.size,), (n_s,), (n_u,), (n_a,), (n_a,), (n_u,), (n,), (n,), (n,), (n,),
              (n,), (n,), (n, n_a), (n, n_u), (n, n_u * n_u), (n,), (n_rand_u,), (n,))
    slots = (W, WT, MA, MU, PU, PA, G, INTEGRAND, OFFSET, NULL, S_BASIS, A_BASIS, ROW, H, PG, KA, PH, WPRED, SHAT,
             DIFF, VAR, IDX, W2, MA2, MU2, PU2, RN, RU, RG)
    st = allocate(HEADER, slots, shapes)
    st[T0] = st[T] = math.nan
    for slot in (6, 7, 18):  # the Kalman layout's FIRST_T, LAST_T, SWITCH_TIME
        st[slot] = math.nan
    st[R], st[Q], st[TUNED] = r, q, float(tuned)
    st[NEXT_SNAPSHOT] = 0.0 if keep else math.inf
    st[W0VAR], st[N_PARTICLES], st[N_UNIFORMS] = w0_var, n, n_rand_u
    st[ESS] = n
    namespace = globals()
    from . import kalman as _kalman

    for name in SETTINGS:
        value = settings[name]
        slot = namespace[name] if name in namespace else getattr(_kalman, name)
        st[slot] = math.nan if value is None else float(value)
    view(st, WT)[:] = 1.0 / n
    view(st, MA)[:] = a_mean
    view(st, PA)[:] = a_cov
    view(st, PU)[:] = u_cov.reshape(-1)
    view(st, OFFSET)[:] = offset
    view(st, NULL)[:] = null
    view(st, S_BASIS)[:] = s_basis
    view(st, A_BASIS)[:] = a_basis
    return st


@step(inline=True)
def _advance(st, t):
    """Move the clock to ``t``; the held command's integrated features into G (G += dt [1, phi(c)]), dt into DT."""
    status, previous = clock(st, t)
    if status != OK:
        return status
    dt = t - previous
    if dt > 0.0:
        st[DT] += dt
        if st[HOLDING] != 0.0:
            g, integrand = vec(st, G), vec(st, INTEGRAND)
            for j in range(g.size):
                g[j] += dt * integrand[j]
    return OK


@step
def command(st, t, c):
    """A command ``c`` at ``t``: the increments up to ``t`` accumulated, then [1, phi(c)] held."""
    if not math.isfinite(c):
        return ERR_VALUE
    status = _advance(st, t)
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
    """Copy the particles chosen by :func:`systematic` (W, a_i, u_i and its covariance); weights to 1/N."""
    w, wt, ma, mu, pu = vec(st, W), vec(st, WT), mat(st, MA), mat(st, MU), mat(st, PU)
    idx, w2, ma2, mu2, pu2 = vec(st, IDX), vec(st, W2), mat(st, MA2), mat(st, MU2), mat(st, PU2)
    systematic(wt, u, idx)
    n = w.size
    for k in range(n):
        i = int(idx[k])
        w2[k] = w[i]
        ma2[k, :] = ma[i, :]
        mu2[k, :] = mu[i, :]
        pu2[k, :] = pu[i, :]
    w[:] = w2
    ma[:, :] = ma2
    mu[:, :] = mu2
    pu[:, :] = pu2
    wt[:] = 1.0 / n
    st[RESAMPLES] += 1.0


@step
def observation(st, history, hrow, t, obs):
    """A reading at ``t``: every particle's proposal, weight and conditional updates; resampling; the history row.

    The random numbers of this observation are in ``RN``, ``RU``, ``RG`` (see the module docstring).
    """
    if not math.isfinite(obs):
        return ERR_VALUE
    status = _advance(st, t)
    if status != OK:
        return status
    rel = t - st[T0]
    _observe_noise(st, rel, obs)
    w, wt, ma, mu, pu, pa = vec(st, W), vec(st, WT), mat(st, MA), mat(st, MU), mat(st, PU), mat(st, PA)
    g, offset, null, s_basis = vec(st, G), vec(st, OFFSET), mat(st, NULL), vec(st, S_BASIS)
    row, h, pg, ka, ph = vec(st, ROW), vec(st, H), vec(st, PG), vec(st, KA), vec(st, PH)
    wpred, shat, diff, var = vec(st, WPRED), vec(st, SHAT), vec(st, DIFF), vec(st, VAR)
    rn, ru, rg = vec(st, RN), vec(st, RU), vec(st, RG)
    n, n_a, n_s, n_u = w.size, g.size, row.size, h.size
    r2 = st[R] * st[R]
    # the action side, shared: the increment W_k - W_{k-1} = G . a + w, w ~ N(0, q_W^2 DT) (+ the prior of W_0
    # at the first reading), so every particle's predictive variance of W_k and its action gain are the same
    for j in range(n_a):
        acc = 0.0
        for k in range(n_a):
            acc += pa[j, k] * g[k]
        pg[j] = acc  # P_a G
    v_p = st[Q] * st[Q] * st[DT] + st[W0VAR]
    for j in range(n_a):
        v_p += g[j] * pg[j]  # G^T P_a G + q_W^2 DT (+ var W_0)
    for j in range(n_a):
        ka[j] = pg[j] / v_p if v_p > 0.0 else 0.0  # K_a = P_a G / v_p
    quantum = st[QUANTUM]
    quantised = quantum > 0.0
    eps = st[OUTLIER_FRACTION]
    outliers = eps > 0.0
    dof = st[DOF]
    heavy = dof > 0.0
    if not quantised:  # the reading's features, shared: row = [1, psi(obs)], h = row N, S_p = row . s_p
        row[0] = 1.0
        features(s_basis, obs, row, 1)
        sp_shared = 0.0
        for j in range(n_s):
            sp_shared += row[j] * offset[j]
        for k in range(n_u):
            acc = 0.0
            for j in range(n_s):
                acc += row[j] * null[j, k]
            h[k] = acc
    # pass 1: each particle's prediction and log predictive likelihood (the largest kept, for the scale)
    logliks = vec(st, W2)
    best = -math.inf
    sum_a, sum_s, sum_d, sum_dd, sum_v = 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(n):
        wp = w[i]
        for j in range(n_a):
            wp += g[j] * ma[i, j]  # W_pred = W_{k-1} + G . a_i
        if quantised:  # the reading o* within [obs - q/2, obs + q/2], drawn uniformly
            o = obs + quantum * (ru[1 + i] - 0.5)
            row[0] = 1.0
            features(s_basis, o, row, 1)
            sp = 0.0
            for j in range(n_s):
                sp += row[j] * offset[j]
            for k in range(n_u):
                acc = 0.0
                for j in range(n_s):
                    acc += row[j] * null[j, k]
                h[k] = acc
        else:
            sp = sp_shared
        s_hat = sp
        hph = 0.0
        for k in range(n_u):
            s_hat += h[k] * mu[i, k]  # S_i(o) = row . s_p + h . u_i
            acc = 0.0
            for m in range(n_u):
                acc += pu[i, k * n_u + m] * h[m]
            hph += h[k] * acc  # h^T P_u,i h
        noise = r2 / (rg[i] / (0.5 * dof)) if heavy else r2  # Student-t: e ~ N(0, r^2 / lambda), lambda ~ Gamma
        v_s = hph + noise
        d = s_hat - wp
        v = v_p + v_s
        loglik = -0.5 * (d * d / v + math.log(v) + _LOG_2PI)
        if outliers:  # (1 - eps) N(d; 0, v) + eps * density of a gross reading
            log_in = math.log(1.0 - eps) + loglik
            log_out = math.log(eps * st[OUTLIER_DENSITY])
            top = max(log_in, log_out)
            loglik = top + math.log(math.exp(log_in - top) + math.exp(log_out - top))
        wpred[i], shat[i], diff[i], var[i] = wp, s_hat, d, v_s
        if loglik > best:
            best = loglik
        wi = wt[i]
        sum_a += wi * wp
        sum_s += wi * s_hat
        sum_d += wi * d
        sum_dd += wi * d * d
        sum_v += wi * v
        logliks[i] = loglik  # kept for pass 2 (W2 is the resampling's scratch, free until then)
    if not math.isfinite(best):
        return ERR_ARITHMETIC
    # pass 2: the weights, the proposal draw of W_k, the exact conditional updates of u_i and a_i
    total = 0.0
    for i in range(n):
        wt[i] *= math.exp(logliks[i] - best)
        total += wt[i]
    sum_w, sum_ww, sum_w2 = 0.0, 0.0, 0.0
    for i in range(n):
        wp, s_hat, d, v_s = wpred[i], shat[i], diff[i], var[i]
        v = v_p + v_s
        inlier = True  # the component of the mixture likelihood, drawn from its posterior probability
        if outliers:
            p_out = math.exp(math.log(eps * st[OUTLIER_DENSITY]) - logliks[i]) if math.isfinite(logliks[i]) else 1.0
            inlier = ru[1 + (n if quantised else 0) + i] >= p_out
        if inlier:  # W_k | the reading: the product of N(W_pred, v_p) and N(S_i(o), v_s)
            gain = v_p / v
            w_new = wp + gain * d + math.sqrt(gain * v_s) * rn[i]
        else:  # a gross reading: W_k from its prediction alone
            w_new = wp + math.sqrt(v_p) * rn[i]
        if inlier:  # u_i | W_k: the pseudo-measurement W_k = S(o) + e, linear in u (Kalman, covariance form)
            if quantised:
                o = obs + quantum * (ru[1 + i] - 0.5)
                row[0] = 1.0
                features(s_basis, o, row, 1)
                for k in range(n_u):
                    acc = 0.0
                    for j in range(n_s):
                        acc += row[j] * null[j, k]
                    h[k] = acc
            noise = r2 / (rg[i] / (0.5 * dof)) if heavy else r2
            hph = 0.0
            for k in range(n_u):
                acc = 0.0
                for m in range(n_u):
                    acc += pu[i, k * n_u + m] * h[m]
                ph[k] = acc  # P_u,i h
                hph += h[k] * acc
            s_var = hph + noise
            y = w_new - s_hat
            for k in range(n_u):
                mu[i, k] += ph[k] * (y / s_var)
            for k in range(n_u):  # P_u <- P_u - (P_u h)(P_u h)^T / S   (symmetric to the bit)
                for m in range(n_u):
                    pu[i, k * n_u + m] -= ph[k] * ph[m] / s_var
        increment = w_new - wp  # a_i | W_k: the increment's innovation, with the shared gain K_a
        for j in range(n_a):
            ma[i, j] += ka[j] * increment
        w[i] = w_new
        wt[i] /= total
        sum_w += wt[i] * w_new
        sum_ww += wt[i] * w_new * w_new
        sum_w2 += wt[i] * wt[i]
    if v_p > 0.0:  # the shared action covariance: P_a <- P_a - (P_a G)(P_a G)^T / v_p
        for j in range(n_a):
            for k in range(n_a):
                pa[j, k] -= pg[j] * pg[k] / v_p
    for j in range(n_a):
        g[j] = 0.0
    st[DT] = 0.0
    st[W0VAR] = 0.0
    ess = 1.0 / sum_w2
    st[ESS] = ess
    st[INNOVATION] = sum_d
    st[INNOVATION_VARIANCE] = sum_v + max(sum_dd - sum_d * sum_d, 0.0)
    resampled = ess < st[THRESHOLD] * n
    if hrow >= 0:
        out = history[hrow]
        out[0], out[1], out[2], out[3] = rel, sum_a, sum_s, sum_w
        out[4] = math.sqrt(max(sum_ww - sum_w * sum_w, 0.0))
        out[5], out[6] = st[INNOVATION], st[INNOVATION_VARIANCE]
        out[7] = ess
        out[8] = 1.0 if resampled else 0.0
    if resampled:
        _resample(st, ru[0])
    if not (math.isfinite(sum_w) and math.isfinite(ess)):
        return ERR_ARITHMETIC
    return DUE if rel >= st[NEXT_SNAPSHOT] else OK


@step
def moments(st, out):
    """The moment-matched Gaussian of the particle mixture over x = [W, u, a]: [mean (dim), P (dim * dim)] into ``out``.

    mean = sum_i w_i x_i;  P = sum_i w_i (blockdiag(0, P_u,i, P_a) + (x_i - mean)(x_i - mean)^T).
    """
    w, wt, ma, mu, pu, pa = vec(st, W), vec(st, WT), mat(st, MA), mat(st, MU), mat(st, PU), mat(st, PA)
    n, n_a, n_u = w.size, pa.shape[0], mu.shape[1]
    dim = 1 + n_u + n_a
    mean = out[:dim]
    cov = out[dim : dim + dim * dim].reshape((dim, dim))
    x = np.empty(dim)
    mean[:] = 0.0
    cov[:, :] = 0.0
    for i in range(n):
        mean[0] += wt[i] * w[i]
        for k in range(n_u):
            mean[1 + k] += wt[i] * mu[i, k]
        for j in range(n_a):
            mean[1 + n_u + j] += wt[i] * ma[i, j]
    for i in range(n):
        x[0] = w[i] - mean[0]
        for k in range(n_u):
            x[1 + k] = mu[i, k] - mean[1 + k]
        for j in range(n_a):
            x[1 + n_u + j] = ma[i, j] - mean[1 + n_u + j]
        for a in range(dim):
            for b in range(dim):
                cov[a, b] += wt[i] * (x[a] * x[b])
        for k in range(n_u):
            for m in range(n_u):
                cov[1 + k, 1 + m] += wt[i] * pu[i, k * n_u + m]
    for j in range(n_a):
        for k in range(n_a):
            cov[1 + n_u + j, 1 + n_u + k] += pa[j, k]


@step
def snapshot(st, out):
    """[rel, mean (dim), P (dim * dim)] of :func:`moments` into ``out``; the next snapshot scheduled."""
    rel = st[T] - st[T0]
    out[0] = rel
    moments(st, out[1:])
    st[NEXT_SNAPSHOT] = next_snapshot(rel, st[SNAPSHOT_INTERVAL])


@step
def replay(st, times, commands, observations, normals, uniforms, gammas, history, snapshots):
    """Feed events; row k of ``normals``, ``uniforms``, ``gammas`` holds the random numbers of the k-th observation.

    Returns (status, event index, snapshots written) (rows as :func:`snapshot`).
    """
    keep = history.shape[0] > 0
    hrow = 0
    n_snap = 0
    rn, ru, rg = vec(st, RN), vec(st, RU), vec(st, RG)
    heavy = st[DOF] > 0.0
    for i in range(times.size):
        c = commands[i]
        if not math.isnan(c):
            status = command(st, times[i], c)
            if status != OK:
                return status, i, n_snap
        o = observations[i]
        if not math.isnan(o):
            rn[:] = normals[hrow]
            ru[:] = uniforms[hrow]
            if heavy:
                rg[:] = gammas[hrow]
            status = observation(st, history, hrow if keep else -1, times[i], o)
            if status == DUE and snapshots.shape[0] > 0:
                snapshot(st, snapshots[n_snap])
                n_snap += 1
            elif status != OK and status != DUE:
                return status, i, n_snap
            hrow += 1
    return OK, times.size, n_snap


#: The steps an estimator calls (:func:`asami_prob.estimators.kernels.steps_for`).
STEPS = ("command", "observation", "replay", "snapshot", "moments", "systematic")
