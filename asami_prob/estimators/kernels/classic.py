"""The compiled core of classic ASAMI (Algorithm 1), for :class:`~asami_prob.estimators.ClassicASAMI`.

The same steps as ``ClassicASAMI.on_command`` / ``on_observation`` (see that module's docstring for
Algorithm 1 line by line), on the running sums of the two regressions held in arrays:

    advance:      W_a <- W_a + A_0(C) dt   (rel < 2 t_start)   or   W_a + A_t(C) dt
                  V   <- V + dt [1, phi(C)]                         (Eq. 3's integrated features)
    observation:  W_s <- S_t(obs); UPDATE A_t with (V, W_s); W_a <- (1 - lambda) W_a + lambda W_s
                  UPDATE S_t with (psi(obs), W_a)                   (Eqs. 4-5)

The state vector ``st`` (float64) and the parameter vector ``par`` are laid out by the index
constants below; the regressions' sums are the arrays of the estimator's own
``WeightedLeastSquares`` objects, so the readable objects see every update (their scalars are
copied back by the estimator before a model is read). :func:`replay` runs a whole log in compiled
code, which is what ``fit`` and ``fit_many`` use.

Every function returns a status: ``OK``, or one of the ``ERR_*`` codes of :mod:`.linear`; the estimator then replays the
log through its readable path to raise the error that names the event.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .linear import CLOCK_T, CLOCK_T0, ERR_ARITHMETIC, ERR_VALUE, OK, clock, features, wls_solve, wls_update

# ---- the state vector ------------------------------------------------------------------------
T0, T, W_A, A0_VELOCITY, HOLDING = CLOCK_T0, CLOCK_T, 2, 3, 4
S_N, S_COUNT, S_VALID = 5, 6, 7  # sensor learner: total weight, updates, solution cached
A_N, A_COUNT, A_VALID = 8, 9, 10  # action learner
VELOCITY, VELOCITY_VALID, ACTION_TIME = 11, 12, 13
LAST_SENSOR, LAST_ACTION, LAST_OBSERVATION = 14, 15, 16  # NaN: none yet
NEXT_SNAPSHOT = 17
STATE_SIZE = 18

# ---- the parameter vector --------------------------------------------------------------------
T_START, GAMMA, LAM, HALF_LIFE, PULL_RATE, SNAPSHOT_INTERVAL = 0, 1, 2, 3, 4, 5  # NaN: not given
PARAM_SIZE = 6



def new_state() -> np.ndarray:
    st = np.zeros(STATE_SIZE)
    st[T0] = st[T] = math.nan
    st[A0_VELOCITY] = math.nan
    st[LAST_SENSOR] = st[LAST_ACTION] = st[LAST_OBSERVATION] = math.nan
    return st


@njit(cache=True, error_model="numpy", inline="always")
def _velocity(st, a_mean, a_com, a_sol, integrand):
    """A_t(C) of the held command (solved once per change), A_0(C) while nothing is learned."""
    if st[A_COUNT] == 0.0:
        return st[A0_VELOCITY]
    if st[VELOCITY_VALID] == 0.0:
        if st[A_VALID] == 0.0:
            wls_solve(a_mean, a_com, integrand.size, a_sol)
            st[A_VALID] = 1.0
        v = 0.0
        for j in range(integrand.size):  # [1, phi(C)] . a
            v += integrand[j] * a_sol[1 + j]
        st[VELOCITY] = v
        st[VELOCITY_VALID] = 1.0
    return st[VELOCITY]


@njit(cache=True, error_model="numpy", inline="always")
def advance(par, st, a_mean, a_com, a_sol, integrals, integrand, t):
    """Let time run from the previous event to ``t``: integrate W_a and the action features."""
    status, previous = clock(st, t)
    if status != OK:
        return status
    dt = t - previous
    if dt == 0.0 or st[HOLDING] == 0.0:
        return OK  # before the first command nothing is known to move the state
    switch = st[T0] + 2.0 * par[T_START]
    ramp = min(t, switch) - previous
    if ramp > 0:
        st[W_A] += st[A0_VELOCITY] * ramp  # W_a <- W_a + A_0(C) dt
    learned = t - max(previous, switch)
    if learned > 0:
        st[W_A] += _velocity(st, a_mean, a_com, a_sol, integrand) * learned  # W_a <- W_a + A_t(C) dt
    for j in range(integrals.size):
        integrals[j] += dt * integrand[j]  # int [1, phi(C(s))] ds, exact for constant C
    st[ACTION_TIME] += dt
    if not math.isfinite(st[W_A]):
        return ERR_ARITHMETIC
    return OK


@njit(cache=True, error_model="numpy", inline="always")
def command(par, st, a_basis, a_mean, a_com, a_sol, integrals, integrand, t, c, a0_velocity):
    """The command ``c`` issued at ``t`` (``a0_velocity`` = A_0(c)), held until the next."""
    if not math.isfinite(c):
        return ERR_VALUE
    status = advance(par, st, a_mean, a_com, a_sol, integrals, integrand, t)
    if status != OK:
        return status
    integrand[0] = 1.0
    features(a_basis, c, integrand, 1)  # [1, phi(C)]
    st[HOLDING] = 1.0
    st[VELOCITY_VALID] = 0.0
    st[A0_VELOCITY] = a0_velocity
    return OK


@njit(cache=True, error_model="numpy", inline="always")
def _discount(par, st, which, rel):
    """gamma of this update: the per-observation gamma, or 2**(-dt / half_life)."""
    if math.isnan(par[HALF_LIFE]):
        return par[GAMMA]
    previous = st[which]
    st[which] = rel
    if math.isnan(previous):
        return 1.0
    return 2.0 ** (-(rel - previous) / par[HALF_LIFE])


@njit(cache=True, error_model="numpy", inline="always")
def observation(
    par, st, s_basis, s_mean, s_com, s_sol, a_mean, a_com, a_sol, integrals, integrand, scratch, t, obs,
    history, row,
):
    """One pass of Algorithm 1's observation branch; the core history columns into ``history[row]``."""
    if not math.isfinite(obs):
        return ERR_VALUE
    status = advance(par, st, a_mean, a_com, a_sol, integrals, integrand, t)
    if status != OK:
        return status
    rel = t - st[T0]
    n_s = s_mean.size - 1
    w_a_before = st[W_A]
    w_s = math.nan
    features(s_basis, obs, scratch)  # psi(obs)
    if rel > par[T_START] and st[S_COUNT] > 0.0:
        if st[S_VALID] == 0.0:
            wls_solve(s_mean, s_com, n_s, s_sol)
            st[S_VALID] = 1.0
        w_s = s_sol[0]
        for j in range(n_s):
            w_s += s_sol[1 + j] * scratch[j]  # W_s <- S_t(obs), Eq. 1
        if math.isnan(par[PULL_RATE]):
            lam = par[LAM]
        else:
            previous = st[LAST_OBSERVATION]
            dt = 0.0 if math.isnan(previous) else rel - previous
            lam = -math.expm1(-par[PULL_RATE] * dt)
        w_a = (1.0 - lam) * st[W_A] + lam * w_s  # the pull
        z = scratch[n_s:]
        m = integrals.size
        for j in range(m):
            z[j] = integrals[j]
        z[m] = w_s
        gamma = _discount(par, st, LAST_ACTION, rel)
        if not wls_update(a_mean, a_com, st[A_N:], z[: m + 1], 1.0, gamma):  # UPDATE A_t with (V, W_s), Eq. 3
            return ERR_ARITHMETIC
        st[A_VALID] = 0.0
        st[VELOCITY_VALID] = 0.0
        st[W_A] = w_a
    scratch[n_s] = st[W_A]
    gamma = _discount(par, st, LAST_SENSOR, rel)
    if not wls_update(s_mean, s_com, st[S_N:], scratch[: n_s + 1], 1.0, gamma):  # UPDATE S_t, Eqs. 1-2
        return ERR_ARITHMETIC
    st[LAST_OBSERVATION] = rel
    if row >= 0:
        history[row, 0] = rel
        history[row, 1] = w_a_before
        history[row, 2] = w_s
        history[row, 3] = st[W_A]
    if not (math.isfinite(st[W_A]) and math.isfinite(s_com[n_s, n_s])):
        return ERR_ARITHMETIC
    return OK


@njit(cache=True, error_model="numpy")
def replay(
    par, st, s_basis, s_mean, s_com, s_sol, a_basis, a_mean, a_com, a_sol, integrals, integrand, scratch,
    times, commands, observations, a0_velocities, history, snapshots,
):
    """Feed a whole log (command first, then reading, at each event); returns (status, event, snapshots).

    ``history`` has a row per observation (or none: shape (0, 4)); ``snapshots`` rows hold
    [rel, sensor solution (1 + p_s), action solution (1 + p_a)], NaN where a model has no data yet.
    """
    n_s1 = s_mean.size
    n_a1 = integrals.size + 1
    row = 0
    keep = history.shape[0] > 0
    n_snap = 0
    for i in range(times.size):
        t = times[i]
        c = commands[i]
        if not math.isnan(c):
            status = command(par, st, a_basis, a_mean, a_com, a_sol, integrals, integrand, t, c, a0_velocities[i])
            if status != OK:
                return status, i, n_snap
        o = observations[i]
        if not math.isnan(o):
            status = observation(
                par, st, s_basis, s_mean, s_com, s_sol, a_mean, a_com, a_sol, integrals, integrand, scratch,
                t, o, history, row if keep else -1,
            )
            if status != OK:
                return status, i, n_snap
            row += 1
            rel = t - st[T0]
            if snapshots.shape[0] > 0 and rel >= st[NEXT_SNAPSHOT]:
                snap = snapshots[n_snap]
                snap[:] = math.nan
                snap[0] = rel
                if st[S_COUNT] > 0.0:
                    wls_solve(s_mean, s_com, n_s1 - 1, snap[1 : 1 + n_s1])
                if st[A_COUNT] > 0.0:
                    wls_solve(a_mean, a_com, n_a1 - 1, snap[1 + n_s1 : 1 + n_s1 + n_a1])
                n_snap += 1
                interval = par[SNAPSHOT_INTERVAL]
                st[NEXT_SNAPSHOT] = interval * (math.floor(rel / interval) + 1.0)
                if st[NEXT_SNAPSHOT] <= rel:  # rounding at an exact multiple
                    st[NEXT_SNAPSHOT] += interval
    return OK, times.size, n_snap
