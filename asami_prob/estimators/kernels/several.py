"""The joint Kalman filter of several sensors of one state: the steps (issue 27).

The augmented state is x = [W, u_1, .., u_K, a]: the state, each sensor's free coefficients
(s_k = s_p,k + N_k u_k), the action coefficients. The gauge is fixed once, by the first sensor:
it is pinned at two reference readings as in :mod:`.kalman` (s_1 = s_p + N u_1); every other
sensor is free (s_k = u_k, offset 0, N_k = I), its scale and level learned against the shared W.

Each sensor k has a state vector of :mod:`.kalman`'s layout (``new_state``) holding what is its
own: its packed basis, its offset and its null space embedded in the joint u (N_k placed at
u_k's columns, zeros elsewhere), its reading noise sigma_o,k (triples of its own readings), its
pseudo-measurement noise r_k, its switch to the reading measurement, its gate. The first
sensor's vector also holds the shared part: the clock, x and P, the held command's integrand,
the process noise q_W. A reading of sensor k is then exactly :mod:`.kalman`'s: the prediction
(:func:`.kalman._predict` on the first vector), then :func:`.kalman.measure` with the views of
sensor k's vector whose x, P (and work vectors of the joint size) are the first vector's. No
step is copied; these functions only route.

A free sensor's noise in state units needs its slope, which is learned: its r_k stays at the
fallback (``noise.FALLBACK_R``) and its reading measurement off until its secant slope over its
reading domain is known to 10 % (posterior standard deviation over |slope|; a level set a
priori, not tuned); from then on, before each of its readings, its secant is the current one
and r_k = ``R_RATIO`` sigma_o,k |secant| (:mod:`..noise`'s rule for the pinned sensor). q_W is
tuned and matched (NIS) by the first sensor's readings only: the free sensors' NIS would
measure their own still-uncertain slope as much as q_W.
"""

from __future__ import annotations

import math

from .jit import mat, step, vec
from .kalman import (A_BASIS, G, H, HIGH, INTEGRAND, LAG_C, LAG_G, LAG_V, LOW, NEXT_SNAPSHOT, NULL, OFFSET, OK, DUE, P, R, R_RATIO, ROW,
                     ROW2, S, S_BASIS, SECANT, T0, TRIPLE_LENGTH, V, X, Views, _command, _predict, _quadratic,
                     _sensor_coefficients, measure, reading_std, views)
from .linear import ERR_VALUE, features, series

__all__ = ["joint_views", "command", "observation", "predict", "free_secant", "STEPS", "DETERMINED"]

#: A free sensor's secant counts as known once its posterior standard deviation is below this fraction of it.
DETERMINED = 0.1


@step(inline=True)
def joint_views(first, st):
    """Sensor ``st``'s views with the shared x, P, work vectors, integrand and lag work arrays of the ``first`` sensor's vector."""
    return Views(vec(first, X), mat(first, P), vec(first, G), vec(first, V), vec(st, H), vec(st, ROW), vec(st, ROW2),
                 vec(st, S), vec(first, INTEGRAND), vec(st, OFFSET), mat(st, NULL), vec(st, S_BASIS),
                 vec(first, A_BASIS), mat(first, LAG_G), mat(first, LAG_V), mat(first, LAG_C))


@step
def command(states, t, c):
    """A command at ``t``: predicted and held on the first vector; no reading triple across it for any sensor."""
    first = states[0]
    status = _command(first, views(first), t, c)
    for k in range(1, len(states)):
        states[k][TRIPLE_LENGTH] = 0.0
    return status


@step
def free_secant(st, a):
    """A free sensor's secant slope over its domain and its posterior standard deviation (state units per reading)."""
    p, s, row, row2, null, s_basis = a.p, a.s, a.row, a.row2, a.null, a.s_basis
    _sensor_coefficients(a)  # s = s_p + N u
    low, high = st[LOW], st[HIGH]
    slope = (series(s_basis, s, high) - series(s_basis, s, low)) / (high - low)
    row[0] = 1.0
    features(s_basis, high, row, 1)
    row2[0] = 1.0
    features(s_basis, low, row2, 1)
    h = a.h  # d slope / du = ([1, psi(high)] - [1, psi(low)]) N / (high - low), at u's slots
    h[:] = 0.0
    for k in range(null.shape[1]):
        acc = 0.0
        for j in range(row.size):
            acc += (row[j] - row2[j]) * null[j, k]
        h[1 + k] = acc / (high - low)
    return slope, math.sqrt(max(_quadratic(p, h), 0.0))


@step
def observation(states, k, history, hrow, t, obs):
    """A reading of sensor ``k`` at ``t``: the shared prediction, then :func:`.kalman.measure` on sensor k's views."""
    if not math.isfinite(obs):
        return ERR_VALUE
    first, st = states[0], states[k]
    status = _predict(first, views(first), t)
    if status != OK:
        return status
    a = joint_views(first, st)
    if k > 0:  # a free sensor: its secant and r_k once its slope is known (the module docstring)
        slope, slope_std = free_secant(st, a)
        sigma = reading_std(st)
        if slope != 0.0 and slope_std < DETERMINED * abs(slope) and sigma > 0:
            st[SECANT] = slope
            st[R] = st[R_RATIO] * sigma * abs(slope)
    rel = t - first[T0]
    status = measure(st, a, history, hrow, rel, obs)
    if status != OK and status != DUE:
        return status
    return DUE if rel >= first[NEXT_SNAPSHOT] else OK


@step
def predict(states, t):
    """The shared prediction to ``t`` under the held command, no measurement (the state between readings)."""
    first = states[0]
    return _predict(first, views(first), t)


#: The steps the estimator calls.
STEPS = ("command", "observation", "predict")
