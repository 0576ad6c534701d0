"""Minimal numba kernels of the estimators' algorithms: the yardstick of ``bench_estimators.py``.

The same algorithms and dimensions as the library's steps, written as one loop each with no
history, no status codes, no snapshots and no state vector (issue 29's yardstick):

* :func:`classic` -- Algorithm 1 with its two regressions as recursive weighted least squares
  (covariance form, forgetting gamma per update): O(n^2) per update, as the library's
  running-sums form plus a Cholesky solve per observation;
* :func:`kalman` -- the joint EKF over x = [W, u, a] with the pinned sensor, the Joseph-form
  update, the pseudo-measurement until the switch and then the reading measurement linearised
  about o_hat = S^{-1}(W) by Newton's method; fixed noise levels (the library tunes them).

Both take Legendre polynomial bases on given domains. They are yardsticks of cost, not of
accuracy: nothing here is tested against the library beyond running.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _legendre(x, low, high, n, out, start):
    """P_1 .. P_n of x scaled from [low, high] to [-1, 1] into out[start:]."""
    z = (2.0 * x - (low + high)) / (high - low)
    out[start] = z
    p_prev, p = 1.0, z
    for k in range(1, n):
        p_prev, p = p, ((2 * k + 1) * z * p - k * p_prev) / (k + 1)
        out[start + k] = p


@njit(cache=True)
def _rls(theta, p, phi, y, gamma, work):
    """theta, P <- one recursive least-squares update with forgetting gamma."""
    n = theta.size
    s = gamma
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += p[i, j] * phi[j]
        work[i] = acc
        s += phi[i] * acc
    e = y
    for i in range(n):
        e -= phi[i] * theta[i]
    for i in range(n):
        theta[i] += work[i] / s * e
    for i in range(n):
        for j in range(n):
            p[i, j] = (p[i, j] - work[i] * work[j] / s) / gamma


@njit(cache=True)
def classic(times, commands, observations, a0_velocities, n_s, o_low, o_high, n_a, c_low, c_high, t_start, gamma,
            lam):
    """Algorithm 1 over a log; returns the sensor and action coefficient vectors."""
    ts, ps = np.zeros(n_s + 1), np.eye(n_s + 1) * 1e6
    ta, pa = np.zeros(n_a + 2), np.eye(n_a + 2) * 1e6
    phi_s, phi_a, work = np.zeros(n_s + 1), np.zeros(n_a + 2), np.zeros(n_a + 2)
    integrand, integrals = np.zeros(n_a + 1), np.zeros(n_a + 1)
    w_a, t0, previous, holding, a0v, n_seen_s, n_seen_a = 0.0, times[0], times[0], False, 0.0, 0, 0
    for i in range(times.size):
        t = times[i]
        dt = t - previous
        if holding and dt > 0:
            switch = t0 + 2.0 * t_start
            ramp = min(t, switch) - previous
            if ramp > 0:
                w_a += a0v * ramp
            learned = t - max(previous, switch)
            if learned > 0:
                v = a0v
                if n_seen_a > 0:
                    v = 0.0
                    for j in range(n_a + 1):
                        v += integrand[j] * ta[1 + j]
                w_a += v * learned
            for j in range(n_a + 1):
                integrals[j] += dt * integrand[j]
        previous = t
        if not math.isnan(commands[i]):
            integrand[0] = 1.0
            _legendre(commands[i], c_low, c_high, n_a, integrand, 1)
            a0v = a0_velocities[i]
            holding = True
        o = observations[i]
        if math.isnan(o):
            continue
        phi_s[0] = 1.0
        _legendre(o, o_low, o_high, n_s, phi_s, 1)
        if t - t0 > t_start and n_seen_s > 0:
            w_s = 0.0
            for j in range(n_s + 1):
                w_s += phi_s[j] * ts[j]
            phi_a[0] = 1.0
            phi_a[1:] = integrals
            _rls(ta, pa, phi_a, w_s, gamma, work)
            n_seen_a += 1
            w_a = (1.0 - lam) * w_a + lam * w_s
        _rls(ts, ps, phi_s, w_a, gamma, work)
        n_seen_s += 1
    return ts, ta


@njit(cache=True)
def _joseph(x, p, h, z, r, u):
    """One scalar update in Joseph form (expanded)."""
    n = x.size
    hx = 0.0
    for j in range(n):
        hx += h[j] * x[j]
    s = r
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += p[i, j] * h[j]
        u[i] = acc
        s += h[i] * acc
    y = z - hx
    for i in range(n):
        x[i] += u[i] / s * y
    for i in range(n):
        ki = u[i] / s
        for j in range(n):
            kj = u[j] / s
            p[i, j] = p[i, j] - ki * u[j] - u[i] * kj + s * ki * kj


@njit(cache=True)
def _sensor(o, s, o_low, o_high, n_s, row):
    row[0] = 1.0
    _legendre(o, o_low, o_high, n_s, row, 1)
    total = 0.0
    for j in range(n_s + 1):
        total += row[j] * s[j]
    return total


@njit(cache=True)
def kalman(times, commands, observations, offset, null, n_s, o_low, o_high, n_a, c_low, c_high, prior_std, r, q,
           sigma_o, secant):
    """The joint EKF over a log; returns x."""
    n_u = null.shape[1]
    dim = 1 + n_u + n_a + 1
    x, p = np.zeros(dim), np.eye(dim) * prior_std**2
    g, u, h = np.zeros(dim), np.zeros(dim), np.zeros(dim)
    integrand, row, row2, s = np.zeros(n_a + 1), np.zeros(n_s + 1), np.zeros(n_s + 1), np.zeros(n_s + 1)
    previous, holding, switched = times[0], False, False
    eps, width = 1e-6 * (o_high - o_low), o_high - o_low
    for i in range(times.size):
        t = times[i]
        dt = t - previous
        previous = t
        if dt > 0:  # predict: W += dt [1, phi(c)] . a; P <- F P F^T + Q
            g[:] = 0.0
            g[0] = 1.0
            if holding:
                g[1 + n_u :] = dt * integrand
            w = 0.0
            for j in range(dim):
                w += g[j] * x[j]
            x[0] = w
            for a in range(dim):
                acc = 0.0
                for b in range(dim):
                    acc += p[a, b] * g[b]
                u[a] = acc
            p00 = 0.0
            for j in range(dim):
                p00 += g[j] * u[j]
            p[0, :] = u
            p[:, 0] = u
            p[0, 0] = p00 + q * q * dt
        if not math.isnan(commands[i]):
            integrand[0] = 1.0
            _legendre(commands[i], c_low, c_high, n_a, integrand, 1)
            holding = True
        o = observations[i]
        if math.isnan(o):
            continue
        for j in range(n_s + 1):  # s = s_p + N u
            acc = offset[j]
            for k in range(n_u):
                acc += null[j, k] * x[1 + k]
            s[j] = acc
        done = False
        o_hat = o
        for _ in range(12):  # Newton: S(o_hat) = W
            slope = (_sensor(o_hat + eps, s, o_low, o_high, n_s, row2) - _sensor(o_hat - eps, s, o_low, o_high, n_s,
                                                                                  row2)) / (2 * eps)
            step = (_sensor(o_hat, s, o_low, o_high, n_s, row2) - x[0]) / slope
            o_hat -= step
            if abs(step) < 1e-10 * width:
                done = True
                break
        if done and slope * secant > 0:
            _sensor(o_hat, s, o_low, o_high, n_s, row2)
            h[:] = 0.0
            h[0] = 1.0 / slope
            for k in range(n_u):
                acc = 0.0
                for j in range(n_s + 1):
                    acc += row2[j] * null[j, k]
                h[1 + k] = -acc / slope
            var = 0.0
            for a in range(dim):
                acc = 0.0
                for b in range(dim):
                    acc += p[a, b] * h[b]
                var += h[a] * acc
            if switched or math.sqrt(var) < sigma_o:
                switched = True
                hx = 0.0
                for j in range(dim):
                    hx += h[j] * x[j]
                _joseph(x, p, h, o - o_hat + hx, sigma_o * sigma_o, u)
                continue
        _sensor(o, s, o_low, o_high, n_s, row)  # the pseudo-measurement 0 = S(obs) - W + e
        h[:] = 0.0
        h[0] = -1.0
        z = 0.0
        for k in range(n_u):
            acc = 0.0
            for j in range(n_s + 1):
                acc += row[j] * null[j, k]
            h[1 + k] = acc
        for j in range(n_s + 1):
            z -= row[j] * offset[j]
        _joseph(x, p, h, z, r * r, u)
    return x


@njit(cache=True)
def two_argument_call(t, o):
    """The floor of a call from Python into compiled code passing the time and the reading."""
    return t + o
