"""Compiled pieces shared by the kernels: basis features and the weighted least squares of Eqs. 1-5.

Each function here is the compiled twin of a method of :mod:`asami_prob.models`, written with
the same operations in the same order, so that a kernel and the readable estimator agree to
rounding (tested in ``tests/test_kernels.py``):

* :func:`features` is ``Polynomial.features_one`` (Bonnet's recursion on the scaled input) or
  ``RBF.features_one``, for a basis packed by :func:`pack_basis`;
* :func:`wls_update` is ``WeightedLeastSquares.update`` (West's weighted recurrence, Eq. 5 in
  centred form), :func:`wls_solve` its ``solution`` (Eq. 4 by Cholesky, the minimum-norm
  least-squares solution where the normal matrix is singular).

A basis is packed into one float array ``[kind, n_features, low, high, width, centres...]``
(kind 0: :class:`~asami_prob.models.Polynomial`, 1: :class:`~asami_prob.models.RBF`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import objmode

from ...models.bases import RBF, Polynomial
from .jit import step

__all__ = ["pack_basis", "supports_basis", "clock", "features", "series", "wls_update", "wls_solve", "next_snapshot",
           "replay_events", "refuse_or_advance", "RCOND"]

#: As in :mod:`asami_prob.models.least_squares`: a squared Cholesky pivot below RCOND times the
#: largest diagonal entry of the normal matrix counts as singular.
RCOND = 1e-12

POLYNOMIAL, RADIAL = 0.0, 1.0

#: The kernels' status codes (``kernels.raise_status`` turns one into the readable code's error);
#: ``DUE``: the event went well and a snapshot of the models is due; ``ERR_FEATURES``: a regression's
#: features or target are not finite (a reading that overflows the basis).
OK, ERR_TIME, ERR_BACKWARDS, ERR_VALUE, ERR_ARITHMETIC, DUE, ERR_FEATURES = 0, 1, 2, 3, 4, 5, 6

#: The event clock's slots, first in every kernel's state vector: the run's first and latest event times.
CLOCK_T0, CLOCK_T = 0, 1


def supports_basis(basis) -> bool:
    """Whether the kernels can evaluate this basis (a plain Polynomial or RBF with a domain)."""
    return type(basis) in (Polynomial, RBF) and basis.domain is not None


def pack_basis(basis) -> np.ndarray:
    """The basis as the float array the kernels read: ``[kind, n, low, high, width, centres...]``."""
    low, high = basis.domain
    if type(basis) is Polynomial:
        return np.array([POLYNOMIAL, basis.degree, low, high, 0.0])
    if type(basis) is RBF:
        return np.concatenate(([RADIAL, basis.n_centers, low, high, basis.resolved_width], basis.centers))
    raise TypeError(f"no kernel for the basis {type(basis).__name__}")


@step
def next_snapshot(rel, interval):
    """The time of the snapshot after one taken at ``rel``: the next multiple of ``interval`` (one per interval reached)."""
    following = interval * (math.floor(rel / interval) + 1.0)
    if following <= rel:  # rounding at an exact multiple
        following += interval
    return following


@step(inline=True)
def replay_events(st, times, commands, observations, history, snapshots, context, on_command, on_observation, snapshot):
    """Every kernel's ``replay`` loop: at each event its command, then its reading; returns (status, event, snapshots).

    ``on_command(st, context, i, t, c)`` and ``on_observation(st, context, k, history, row, t, o)`` are a
    module's steps for event ``i`` (``k``: the observation's index; ``row``: its history row, or -1 when
    ``history`` has no rows), ``context`` what they take besides the state. ``snapshot(st, out)`` writes a
    row of ``snapshots`` when an observation's status is ``DUE`` (none when ``snapshots`` has no rows).
    The loop stops at the first status other than OK (or DUE), returning it with the event's index.
    """
    keep = history.shape[0] > 0
    k = 0
    n_snap = 0
    for i in range(times.size):
        c = commands[i]
        if not math.isnan(c):
            status = on_command(st, context, i, times[i], c)
            if status != OK:
                return status, i, n_snap
        o = observations[i]
        if not math.isnan(o):
            status = on_observation(st, context, k, history, k if keep else -1, times[i], o)
            if status == DUE and snapshots.shape[0] > 0:
                snapshot(st, snapshots[n_snap])
                n_snap += 1
            elif status != OK and status != DUE:
                return status, i, n_snap
            k += 1
    return OK, times.size, n_snap


@step(inline=True)
def clock(st, t):
    """Move the event clock to ``t`` (``StreamingEstimator._clock``): (status, previous event time).

    Status ``OK``, ``ERR_TIME`` for a non-finite time, ``ERR_BACKWARDS`` for a time before the
    previous event (the clock then stays). The first event fixes the time origin and returns itself as the previous time.
    """
    if not math.isfinite(t):
        return ERR_TIME, 0.0
    if math.isnan(st[CLOCK_T]):
        st[CLOCK_T0] = st[CLOCK_T] = t
        return OK, t
    previous = st[CLOCK_T]
    if t < previous:
        return ERR_BACKWARDS, 0.0
    st[CLOCK_T] = t
    return OK, previous


@step(inline=True)
def refuse_or_advance(value, st, t, advance):
    """An event's first step: ``ERR_VALUE`` for a non-finite command or reading (the clock stays), else
    ``advance(st, t)`` (a module's clock and what moves with it: :func:`clock` and the prediction)."""
    if not math.isfinite(value):
        return ERR_VALUE
    return advance(st, t)


@step(inline=True)
def features(basis, x, out, start):
    """phi_1(x) .. phi_n(x) into ``out[start : start + n]`` (``Polynomial.features_one`` / ``RBF.features_one``)."""
    n = int(basis[1])
    if basis[0] == POLYNOMIAL:
        low, high = basis[2], basis[3]
        z = (2.0 * x - (low + high)) / (high - low)  # the domain onto [-1, 1]
        out[start] = z
        p_prev, p = 1.0, z
        for k in range(1, n):  # (k+1) P_{k+1} = (2k+1) z P_k - k P_{k-1}
            p_prev, p = p, ((2 * k + 1) * z * p - k * p_prev) / (k + 1)
            out[start + k] = p
    else:
        width = basis[4]
        for j in range(n):
            u = (x - basis[5 + j]) / width
            out[start + j] = math.exp(-0.5 * u * u)  # exp(-(x - c_j)**2 / (2 width**2))


@step(inline=True)
def series(basis, coefficients, x):
    """c_0 + sum_j c_j phi_j(x): a model's value at one input, the features never stored."""
    n = int(basis[1])
    total = coefficients[0]
    if basis[0] == POLYNOMIAL:
        low, high = basis[2], basis[3]
        z = (2.0 * x - (low + high)) / (high - low)
        total += coefficients[1] * z
        p_prev, p = 1.0, z
        for k in range(1, n):
            p_prev, p = p, ((2 * k + 1) * z * p - k * p_prev) / (k + 1)
            total += coefficients[1 + k] * p
    else:
        width = basis[4]
        for j in range(n):
            u = (x - basis[5 + j]) / width
            total += coefficients[1 + j] * math.exp(-0.5 * u * u)
    return total


@step
def wls_update(mean, comoment, scalars, features_and_target, weight, gamma):
    """One point into the running sums (``WeightedLeastSquares.update``), in place.

    ``scalars`` holds [N (total weight), n_updates, solution valid]; ``features_and_target`` is
    z = [v, y] and is overwritten (with z - mean). Returns False for a non-finite point.
    """
    delta = features_and_target
    total = 0.0
    for j in range(delta.size):
        total += delta[j]
    if not math.isfinite(total):
        return False
    # N_{n+1} = gamma N_n + w
    scalars[0] = total = gamma * scalars[0] + weight
    m = delta.size
    for j in range(m):
        delta[j] -= mean[j]  # z - mean_n
    f = weight / total
    for j in range(m):
        mean[j] += f * delta[j]
    # C_{n+1} = gamma C_n + w (1 - w/N_{n+1}) delta delta^T   (West 1979)
    scale = weight * (1.0 - f)
    for i in range(m):
        di = delta[i]
        for j in range(m):
            comoment[i, j] = comoment[i, j] * gamma + di * (scale * delta[j])
    scalars[1] += 1.0
    scalars[2] = 0.0
    return True


def minimum_norm(comoment, k):
    """The minimum-norm least-squares beta of comoment[:k, :k] beta = comoment[:k, -1] (numpy's ``lstsq``)."""
    a = np.ascontiguousarray(comoment[:k, :k])
    b = np.ascontiguousarray(comoment[:k, comoment.shape[0] - 1])
    return np.linalg.lstsq(a, b, rcond=RCOND)[0]


@step
def _minimum_norm(comoment, k):
    """:func:`minimum_norm` from compiled code: numpy's ``lstsq`` interpreted (numba's compiles for 5 s, for a rare case)."""
    with objmode(beta="float64[:]"):
        beta = minimum_norm(comoment, k)
    return beta


@step
def wls_solve(mean, comoment, k, solution, work):
    """Eq. 4 on the first ``k`` features into ``solution`` = [alpha, beta_1 .. beta_k].

    beta = (M^T D M)^-1 M^T D Y by Cholesky; where a squared pivot is below ``RCOND`` of the
    largest diagonal entry (fewer distinct points than unknowns), the minimum-norm least-squares
    beta; alpha = ybar - vbar . beta. ``work``: room for k * (k + 1) floats (no allocation here).
    """
    m = comoment.shape[0]
    largest = -np.inf
    for i in range(k):
        if comoment[i, i] > largest:
            largest = comoment[i, i]
    # Cholesky, upper: A = U^T U (as LAPACK's dposv), A = M^T D M = comoment[:k, :k], b = M^T D Y = comoment[:k, -1]
    u = work[: k * k].reshape((k, k))
    y = work[k * k : k * k + k]
    ok = True
    smallest = np.inf
    for j in range(k):
        s = comoment[j, j]
        for p in range(j):
            s -= u[p, j] * u[p, j]
        if not s > 0.0:
            ok = False
            break
        u[j, j] = math.sqrt(s)
        if u[j, j] < smallest:
            smallest = u[j, j]
        for i in range(j + 1, k):
            s = comoment[j, i]
            for p in range(j):
                s -= u[p, j] * u[p, i]
            u[j, i] = s / u[j, j]
    if ok and smallest * smallest > RCOND * largest:
        for i in range(k):  # U^T y = b
            s = comoment[i, m - 1]
            for p in range(i):
                s -= u[p, i] * y[p]
            y[i] = s / u[i, i]
        for i in range(k - 1, -1, -1):  # U beta = y
            s = y[i]
            for p in range(i + 1, k):
                s -= u[i, p] * solution[1 + p]
            solution[1 + i] = s / u[i, i]
    else:
        beta = _minimum_norm(comoment, k)  # singular, or nearly
        for i in range(k):
            solution[1 + i] = beta[i]
    alpha = mean[m - 1]
    for i in range(k):
        alpha -= mean[i] * solution[1 + i]
    solution[0] = alpha
