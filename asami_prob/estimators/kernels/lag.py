"""The closed form of a first-order lagged plant over one interval, for :mod:`.kalman`'s lag states (both engines).

With the command, and so the rate target A, held over an interval dt, the lagged plant

    dr/dt = (A - r) / tau_a,   dW/dt = r,   dL/dt = (W - L) / tau_s

is linear with constant coefficients and its transition is exact (:func:`_lag_coefficients`);
:func:`.kalman._predict_lag` builds the filter's prediction from it (the rows of W, r and L, the
Jacobian columns of a learned log tau by a central difference of step :data:`LOG_TAU_STEP`).
"""

from __future__ import annotations

import math

from .jit import step

__all__ = ["LOG_TAU_STEP"]

#: The step of log tau in the central difference of the lag's Jacobian column (relative error ~1e-10).
LOG_TAU_STEP = 1e-5


@step(inline=True)
def _lag_coefficients(dt, ta, ts, out):
    """The exact transition of the lagged plant over ``dt`` under a held rate target A, as 8 coefficients.

    With tau_a = ``ta`` and tau_s = ``ts`` (0: that lag absent), e_a = e^{-dt/tau_a}, e_s = e^{-dt/tau_s}:

        W' = W + out[0] r + out[1] A                  out[0] = tau_a (1 - e_a), out[1] = dt - out[0]
        r' =     out[2] r + out[3] A                  out[2] = e_a,             out[3] = 1 - e_a
        L' = out[4] W + out[5] L + out[6] r + out[7] A,   out[4] = 1 - e_s, out[5] = e_s,
             out[6] = tau_a (1 - e_s) - tau_a^2 E,   out[7] = dt - tau_s (1 - e_s) - out[6],
             E = (e_a - e_s) / (tau_a - tau_s)  (= e_s dt expm1(z) / (z tau_a tau_s), z = dt (tau_a - tau_s) /
             (tau_a tau_s), where |z| < 1: no cancellation, and the resonant tau_a = tau_s is its limit)

    (the solution of dr/dt = (A - r) / tau_a, dW/dt = r, dL/dt = (W - L) / tau_s; without an
    actuation lag W' = W + A dt: out[0] = 0, out[1] = dt, out[6] = 0).
    """
    if ta > 0.0:
        one_minus = -math.expm1(-dt / ta)  # 1 - e_a
        out[0] = ta * one_minus
        out[1] = dt - out[0]
        out[2] = 1.0 - one_minus
        out[3] = one_minus
    else:
        out[0], out[1], out[2], out[3] = 0.0, dt, 0.0, 1.0
    if ts > 0.0:
        one_minus_s = -math.expm1(-dt / ts)  # 1 - e_s
        es = 1.0 - one_minus_s
        out[4] = one_minus_s
        out[5] = es
        gc = 0.0
        if ta > 0.0:
            z = dt * (ta - ts) / (ta * ts)
            if abs(z) < 1.0:
                e = es * dt / (ta * ts) * (math.expm1(z) / z if z != 0.0 else 1.0)
            else:
                e = (out[2] - es) / (ta - ts)
            gc = ta * one_minus_s - ta * ta * e
        out[6] = gc
        out[7] = dt - ts * one_minus_s - gc
    else:
        out[4], out[5], out[6], out[7] = 0.0, 0.0, 0.0, 0.0
