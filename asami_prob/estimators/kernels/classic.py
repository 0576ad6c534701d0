"""Classic ASAMI's steps (the paper's Algorithm 1), written once for both engines.

Algorithm 1 line by line (``rel`` is the time since the run's first event)::

    W_a <- 0
    for each event (time passes from the previous event to this one):       advance()
        if rel < 2 t_start:  W_a <- W_a + A_0(C) dt        # ramp-up: the preset model
        else:                W_a <- W_a + A_t(C) dt        # the learned one
        if an observation obs is made:                                      observation()
            if rel > t_start:
                W_s <- S_t(obs)                            # Eq. 1
                UPDATE A_t with (t, W_s)                   # integrated regression, Eq. 3
                W_a <- (1 - lambda) W_a + lambda W_s       # the pull
            UPDATE S_t with (obs, W_a)                     # direct regression, Eqs. 1-2

Both UPDATEs are the weighted incremental regression of Eqs. 4-5 (:func:`.linear.wls_update`,
:func:`.linear.wls_solve`) with the forgetting factor gamma. The command is piecewise
constant, so W_a and the action features V = int [1, phi(C(s))] ds integrate exactly between
events (the switch from A_0 to A_t at 2 t_start falls exactly where it is due).

The whole state is one float64 vector ``st`` (:func:`new_state`): the scalar slots named
below, then the arrays (the two regressions' running sums and solutions, the packed bases,
the integrals), found through their header slots by :func:`.jit.vec` / :func:`.jit.mat`.
Every step returns a status: ``OK`` (``DUE``: a snapshot is due), or one of the ``ERR_*``
codes of :mod:`.linear`; the estimator turns it into the error the event deserves.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import ARRAY_SLOTS, allocate, mat, step, vec, view
from .linear import (CLOCK_T, CLOCK_T0, DUE, ERR_ARITHMETIC, ERR_FEATURES, OK, clock, features, next_snapshot,
                     refuse_or_advance, replay_events, wls_solve, wls_update)

#: With ``t_start`` not given (NaN in its slot): the ramp-up's first half ends at the run's
#: ``START_READINGS``-th reading, t_start = the time of that reading since the run's start
#: (the paper's 20 s at 20 Hz; :class:`~asami_prob.estimators.ClassicASAMI`).
START_READINGS = 400

#: log 2: 2**x is computed as exp(x log 2) (compiled, 2**x becomes exp2, which rounds otherwise than Python's pow)
LN2 = math.log(2.0)

# ---- the scalar slots ------------------------------------------------------------------------
T0, T = CLOCK_T0, CLOCK_T  # the clock: first and latest event times
W_A, A0_VELOCITY, HOLDING = 2, 3, 4  # W_a; A_0(C) of the held command; 1 once a command is held
S_N, S_COUNT, S_VALID = 5, 6, 7  # sensor regression: total weight, updates, solution current
A_N, A_COUNT, A_VALID = 8, 9, 10  # action regression
VELOCITY, VELOCITY_VALID, ACTION_TIME = 11, 12, 13  # A_t(C) of the held command, cached; time integrated
LAST_SENSOR, LAST_ACTION, LAST_OBSERVATION = 14, 15, 16  # times of the last updates (NaN: none yet)
NEXT_SNAPSHOT = 17
# the settings (NaN: not given)
T_START, GAMMA, LAM, HALF_LIFE, PULL_RATE, SNAPSHOT_INTERVAL = 18, 19, 20, 21, 22, 23
# the run's first event (T0 moves to a restart's time, ORIGIN does not); the last observation's W_a and W_s
ORIGIN, W_A_BEFORE, W_S = 24, 25, 26
# ---- the arrays (ARRAY_SLOTS header slots each) ----------------------------------------------
S_BASIS, A_BASIS, S_MEAN, S_COM, S_SOL, A_MEAN, A_COM, A_SOL, INTEGRALS, INTEGRAND, SCRATCH, WORK = (
    27 + ARRAY_SLOTS * k for k in range(12))
HEADER = 27 + ARRAY_SLOTS * 12
#: The columns a step writes into a history row.
HISTORY_WIDTH = 4


def new_state(s_basis, a_basis, t_start, gamma, lam, half_life, pull_rate, snapshot_interval, keep) -> np.ndarray:
    """The state of a new run for packed bases (:func:`.linear.pack_basis`) and the settings.

    ``t_start``: None for the ramp-up stated in readings (:data:`START_READINGS`); ``half_life``,
    ``pull_rate``: None for the per-observation gamma and lambda; ``keep``:
    False for no snapshots.
    """
    n_s = int(s_basis[1]) + 1  # [psi(obs), W]
    n_c = int(a_basis[1]) + 1  # [1, phi(C)]
    k = max(n_s - 1, n_c)  # the larger solve
    shapes = ((s_basis.size,), (a_basis.size,), (n_s,), (n_s, n_s), (n_s,), (n_c + 1,), (n_c + 1, n_c + 1),
              (n_c + 1,), (n_c,), (n_c,), (n_s + n_c + 1,), (k * (k + 1),))
    st = allocate(HEADER, (S_BASIS, A_BASIS, S_MEAN, S_COM, S_SOL, A_MEAN, A_COM, A_SOL, INTEGRALS, INTEGRAND,
                           SCRATCH, WORK), shapes)
    st[T0] = st[T] = st[A0_VELOCITY] = st[ORIGIN] = math.nan
    st[LAST_SENSOR] = st[LAST_ACTION] = st[LAST_OBSERVATION] = math.nan
    st[NEXT_SNAPSHOT] = 0.0 if keep else math.inf
    st[GAMMA], st[LAM], st[SNAPSHOT_INTERVAL] = gamma, lam, snapshot_interval
    st[T_START] = math.nan if t_start is None else t_start  # None: set at the START_READINGS-th reading
    st[HALF_LIFE] = math.nan if half_life is None else half_life
    st[PULL_RATE] = math.nan if pull_rate is None else pull_rate
    view(st, S_BASIS)[:] = s_basis
    view(st, A_BASIS)[:] = a_basis
    return st


@step(inline=True)
def _solve_into(st, which, out):
    """Eq. 4 for the sensor (``which`` = 0) or the action regression into ``out`` = [alpha, beta]; False without data."""
    count, mean, com = (S_COUNT, S_MEAN, S_COM) if which == 0 else (A_COUNT, A_MEAN, A_COM)
    if st[count] == 0.0:
        return False
    wls_solve(vec(st, mean), mat(st, com), out.size - 1, out, vec(st, WORK))
    return True


@step
def solve(st, which, out):
    """Eq. 4 for the sensor (``which`` = 0) or the action regression into ``out`` = [alpha, beta]; False without data."""
    return _solve_into(st, which, out)


@step(inline=True)
def _solution(st, which):
    """The regression's cached solution (solved once per update)."""
    valid, mean, com, sol = (S_VALID, S_MEAN, S_COM, S_SOL) if which == 0 else (A_VALID, A_MEAN, A_COM, A_SOL)
    out = vec(st, sol)
    if st[valid] == 0.0:
        wls_solve(vec(st, mean), mat(st, com), out.size - 1, out, vec(st, WORK))
        st[valid] = 1.0
    return out


@step
def _velocity(st):
    """A_t(C) of the held command (solved once per change), A_0(C) while nothing is learned."""
    if st[A_COUNT] == 0.0:
        return st[A0_VELOCITY]
    if st[VELOCITY_VALID] == 0.0:
        a = _solution(st, 1)
        integrand = vec(st, INTEGRAND)
        v = 0.0
        for j in range(integrand.size):  # [1, phi(C)] . a
            v += integrand[j] * a[1 + j]
        st[VELOCITY] = v
        st[VELOCITY_VALID] = 1.0
    return st[VELOCITY]


@step
def advance(st, t):
    """Let time run from the previous event to ``t``: integrate W_a and the action features."""
    status, previous = clock(st, t)
    if status != OK:
        return status
    if math.isnan(st[ORIGIN]):
        st[ORIGIN] = st[T0]
    dt = t - previous
    if dt == 0.0 or st[HOLDING] == 0.0:
        return OK  # before the first command nothing is known to move the state
    switch = math.inf if math.isnan(st[T_START]) else st[T0] + 2.0 * st[T_START]  # NaN: not reached yet
    ramp = min(t, switch) - previous
    if ramp > 0:
        st[W_A] += st[A0_VELOCITY] * ramp  # W_a <- W_a + A_0(C) dt
    learned = t - max(previous, switch)
    if learned > 0:
        st[W_A] += _velocity(st) * learned  # W_a <- W_a + A_t(C) dt
    integrals, integrand = vec(st, INTEGRALS), vec(st, INTEGRAND)
    for j in range(integrals.size):
        integrals[j] += dt * integrand[j]  # V <- V + dt [1, phi(C)]: int [1, phi(C(s))] ds, exact for constant C
    st[ACTION_TIME] += dt
    if not math.isfinite(st[W_A]):
        return ERR_ARITHMETIC
    return OK


@step
def command(st, t, c, a0_velocity):
    """The command ``c`` issued at ``t`` (``a0_velocity`` = A_0(c)), held until the next."""
    status = refuse_or_advance(c, st, t, advance)
    if status != OK:
        return status
    integrand = vec(st, INTEGRAND)
    integrand[0] = 1.0
    features(vec(st, A_BASIS), c, integrand, 1)  # [1, phi(C)]
    st[HOLDING] = 1.0
    st[VELOCITY_VALID] = 0.0
    st[A0_VELOCITY] = a0_velocity
    return OK


@step(inline=True)
def _discount(st, which, rel):
    """gamma of this update: the per-observation gamma, or 2**(-dt / half_life) since that regression's last."""
    if math.isnan(st[HALF_LIFE]):
        return st[GAMMA]
    previous = st[which]
    st[which] = rel
    if math.isnan(previous):
        return 1.0
    return math.exp(-LN2 * (rel - previous) / st[HALF_LIFE])  # 2**(-dt / half_life), as exp: one libm call both ways


@step
def _pull(st, rel):
    """lambda at this observation: the per-observation value, or 1 - exp(-pull_rate dt)."""
    if math.isnan(st[PULL_RATE]):
        return st[LAM]
    previous = st[LAST_OBSERVATION]
    dt = 0.0 if math.isnan(previous) else rel - previous
    return -math.expm1(-st[PULL_RATE] * dt)


@step
def observation(st, history, row, t, obs):
    """One pass of Algorithm 1's observation branch; (rel, W_a before, W_s, W_a) into ``history[row]`` (row >= 0)."""
    status = refuse_or_advance(obs, st, t, advance)
    if status != OK:
        return status
    rel = t - st[T0]
    scratch = vec(st, SCRATCH)
    n_s = vec(st, S_MEAN).size - 1
    w_a_before = st[W_A]
    w_s = math.nan
    features(vec(st, S_BASIS), obs, scratch, 0)  # psi(obs)
    if rel > st[T_START] and st[S_COUNT] > 0.0:
        s = _solution(st, 0)
        w_s = s[0]
        for j in range(n_s):
            w_s += s[1 + j] * scratch[j]  # W_s <- S_t(obs), Eq. 1
        lam = _pull(st, rel)
        w_a = (1.0 - lam) * st[W_A] + lam * w_s  # W_a <- (1 - lambda) W_a + lambda W_s
        integrals = vec(st, INTEGRALS)
        m = integrals.size
        z = scratch[n_s : n_s + m + 1]
        for j in range(m):  # elementwise: a slice assignment compiles numba's shape-error message (2 s)
            z[j] = integrals[j]
        z[m] = w_s
        gamma = _discount(st, LAST_ACTION, rel)
        if not wls_update(vec(st, A_MEAN), mat(st, A_COM), st[A_N : A_N + 3], z, 1.0, gamma):  # UPDATE A_t, Eq. 3
            return ERR_FEATURES
        st[VELOCITY_VALID] = 0.0
        st[W_A] = w_a
    scratch[n_s] = st[W_A]
    gamma = _discount(st, LAST_SENSOR, rel)
    s_com = mat(st, S_COM)
    if not wls_update(vec(st, S_MEAN), s_com, st[S_N : S_N + 3], scratch[: n_s + 1], 1.0, gamma):  # UPDATE S_t
        return ERR_FEATURES
    if math.isnan(st[T_START]) and st[S_COUNT] >= START_READINGS:  # t_start stated in readings: reached
        st[T_START] = rel
    st[LAST_OBSERVATION] = rel
    st[W_A_BEFORE], st[W_S] = w_a_before, w_s
    since = t - st[ORIGIN]  # the history's time: from the run's first event, through restarts
    if row >= 0:
        out = history[row]
        out[0], out[1], out[2], out[3] = since, w_a_before, w_s, st[W_A]
    if not (math.isfinite(st[W_A]) and math.isfinite(s_com[n_s, n_s])):
        return ERR_ARITHMETIC
    return DUE if since >= st[NEXT_SNAPSHOT] else OK


@step
def snapshot(st, out):
    """[rel, sensor solution, action solution] into ``out`` (NaN where a model has no data yet); the next one scheduled."""
    rel = st[T] - st[ORIGIN]
    out[:] = math.nan
    out[0] = rel
    n_s1 = vec(st, S_SOL).size
    _solve_into(st, 0, out[1 : 1 + n_s1])
    _solve_into(st, 1, out[1 + n_s1 :])
    st[NEXT_SNAPSHOT] = next_snapshot(rel, st[SNAPSHOT_INTERVAL])


def restart(st: np.ndarray, fresh: np.ndarray) -> None:
    """Start again from the starting model at the latest event (``fresh``: a new state, overwritten in place).

    The clock's origin and the snapshot schedule go on; the held command stays held; the ramp-up
    with A_0 runs again from this time (T0), the regressions are empty and W_a = 0.
    """
    t = st[T]
    for slot in (ORIGIN, NEXT_SNAPSHOT, HOLDING, A0_VELOCITY):
        fresh[slot] = st[slot]
    fresh[T0] = fresh[T] = t
    view(fresh, INTEGRAND)[:] = view(st, INTEGRAND)
    st[:] = fresh


@step(inline=True)
def _replayed_command(st, a0_velocities, i, t, c):
    return command(st, t, c, a0_velocities[i])


@step(inline=True)
def _replayed_observation(st, a0_velocities, k, history, row, t, obs):
    return observation(st, history, row, t, obs)


@step
def replay(st, times, commands, observations, a0_velocities, history, snapshots):
    """Feed a whole log (command first, then reading, at each event); returns (status, event, snapshots).

    ``a0_velocities``: A_0(C) of each event's command; ``history`` has a row per observation (or
    none: shape (0, 4)); ``snapshots`` a row per snapshot (:func:`snapshot`), or none. The loop is
    :func:`.linear.replay_events`.
    """
    return replay_events(st, times, commands, observations, history, snapshots, a0_velocities,
                         _replayed_command, _replayed_observation, snapshot)


#: The steps an estimator calls (:func:`asami_prob.estimators.kernels.steps_for`).
STEPS = ("command", "observation", "replay", "snapshot", "solve")
