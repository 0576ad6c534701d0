"""The physics of a generic 1-D machine, written once: the readable engine runs it, numba compiles it.

A *machine* is the plant the :class:`~asami_prob.sims.Tank` and every
:class:`~asami_prob.sims.RandomMachine` are made of::

    dW/dt = q + D(W) + wobble,   dq/dt = (A(c) - q) / tau_a        (tau_a = 0: q = A(c))
    reading = quantise(R0 + R1 f((W_s - Z0) / ZS) + noise),  dW_s/dt = (W - W_s) / tau_s

with an action curve A of one generic shape (a dead band or a creep segment, a power law, a
hard and a soft saturation, each side of the command its own), a drift D (none, linear, or a
square-root outflow as a tank's), a monotone sensor response f of one of five families and an
ADC's rounding and clipping. The sensing lag (``tau_s``) and the rate noise (``wobble``) are
the event loop's (:func:`sense_step`, :func:`noise_step`), shared by every domain.

Every function here is plain Python over floats and one float64 parameter array ``p`` (slots
named by the constants below), using :mod:`math` only (never numpy's transcendental functions,
whose SIMD versions differ from the C library's in the last bit). The readable loop
(:func:`.base.explore`) calls these functions as they are; :mod:`.compiled` compiles the very
same functions with numba (:func:`.compiled.jit_plant`) for its kernel. The logs of the two are
the same bits (``tests/test_sims_compiled.py``).
"""

from __future__ import annotations

import math

import numpy as np

from .physics import clip01  # noqa: F401  (compiled with this module's functions: compiled.PLANT_FUNCTIONS)

__all__ = [
    "MACHINE_SLOTS",
    "DRIFTS",
    "RESPONSES",
    "shape",
    "machine_velocity",
    "machine_drift",
    "machine_step",
    "response",
    "machine_mean_raw",
    "machine_read",
    "sense_step",
    "noise_step",
    "quantise",
]

#: The drift families (slot ``M_DRIFT``).
DRIFT_NONE, DRIFT_LINEAR, DRIFT_SQRT = 0, 1, 2
DRIFTS = {"none": DRIFT_NONE, "linear": DRIFT_LINEAR, "sqrt": DRIFT_SQRT}
#: The sensor-response families (slot ``M_RESPONSE``).
HYPERBOLIC, LOGARITHMIC, POWER, SATURATING, PIECEWISE = 0, 1, 2, 3, 4
RESPONSES = {"hyperbolic": HYPERBOLIC, "logarithmic": LOGARITHMIC, "power": POWER, "saturating": SATURATING,
             "piecewise": PIECEWISE}

#: The parameter array's slots, by name (one float64 array, ``len(MACHINE_SLOTS)`` long).
MACHINE_SLOTS = (
    # the action curve: u = |c| / full_command; each side (POS: c > 0, NEG: c < 0) its own
    "full_command",
    "gain_pos", "dead_pos", "saturation_pos", "exponent_pos", "creep_pos",
    "gain_neg", "dead_neg", "saturation_neg", "exponent_neg", "creep_neg",
    "soft",          # soft saturation k: shape -> tanh(k shape) / tanh(k); 0 for none
    "lag",           # tau_a, time units; 0 for none
    # the drift
    "drift",         # DRIFT_NONE, DRIFT_LINEAR or DRIFT_SQRT
    "drift_level",   # linear: the equilibrium W_eq; sqrt: the level W_0 of an empty tank
    "drift_rate",    # linear: the time constant tau; sqrt: k of D = -k sqrt(W - W_0)
    "floor",         # W is kept at or above it (-inf for none)
    "max_step",      # the largest Runge-Kutta substep of the square-root drift
    # the sensor
    "response", "z0", "zs", "f1", "f2", "f3",
    "raw0", "raw1",  # raw = raw0 + raw1 f(z)
    "noise_const", "noise_prop", "lsb", "raw_max",
)
(M_FULL, M_GAIN_POS, M_DEAD_POS, M_SAT_POS, M_EXP_POS, M_CREEP_POS, M_GAIN_NEG, M_DEAD_NEG, M_SAT_NEG, M_EXP_NEG,
 M_CREEP_NEG, M_SOFT, M_LAG, M_DRIFT, M_DRIFT_LEVEL, M_DRIFT_RATE, M_FLOOR, M_MAX_STEP, M_RESPONSE, M_Z0, M_ZS, M_F1,
 M_F2, M_F3, M_RAW0, M_RAW1, M_NOISE_CONST, M_NOISE_PROP, M_LSB, M_RAW_MAX) = range(len(MACHINE_SLOTS))


def parameters(**values) -> np.ndarray:
    """A parameter array from slot names (every slot must be given).

    Examples
    --------
    >>> p = parameters(**{name: 0.0 for name in MACHINE_SLOTS})
    >>> p.shape == (len(MACHINE_SLOTS),)
    True
    """
    missing = set(MACHINE_SLOTS) - set(values)
    unknown = set(values) - set(MACHINE_SLOTS)
    if missing or unknown:
        raise ValueError(f"machine parameters: missing {sorted(missing)}, unknown {sorted(unknown)}")
    return np.array([float(values[name]) for name in MACHINE_SLOTS])


# ---- the action curve ---------------------------------------------------------------------

def shape(u, dead, saturation, exponent, creep, soft):
    """The action curve's shape in [0, 1] at u = |c| / full_command (one side of the command).

    shape(u) = creep min(u, d) + (1 - creep d) clip((u - d) / (s - d), 0, 1) ** e: a dead band
    of d (``creep = 0``) or a creep segment of slope ``creep`` up to d, then a power law that
    saturates at u = s; with ``soft`` = k > 0 the result passes through tanh(k x) / tanh(k).
    Non-decreasing, 0 at u = 0, 1 for u >= s, when 0 <= d < s, e > 0 and 0 <= creep d < 1.
    """
    fast = clip01((u - dead) / (saturation - dead)) ** exponent
    x = creep * min(u, dead) + (1.0 - creep * dead) * fast
    if soft > 0.0:
        x = math.tanh(soft * x) / math.tanh(soft)
    return x


def machine_velocity(command, p):
    """A(c): the rate the actuator is driven towards at the command ``command`` (state units per time unit)."""
    u = abs(command) / p[M_FULL]
    if command > 0.0:
        return p[M_GAIN_POS] * shape(u, p[M_DEAD_POS], p[M_SAT_POS], p[M_EXP_POS], p[M_CREEP_POS], p[M_SOFT])
    if command < 0.0:
        return -p[M_GAIN_NEG] * shape(u, p[M_DEAD_NEG], p[M_SAT_NEG], p[M_EXP_NEG], p[M_CREEP_NEG], p[M_SOFT])
    return 0.0


# ---- the drift and the motion -------------------------------------------------------------
def machine_drift(state, p):
    """D(W): 0, -(W - W_eq) / tau, or -k sqrt(max(W - W_0, 0))."""
    kind = p[M_DRIFT]
    if kind == DRIFT_LINEAR:
        return -(state - p[M_DRIFT_LEVEL]) / p[M_DRIFT_RATE]
    if kind == DRIFT_SQRT:
        return -p[M_DRIFT_RATE] * math.sqrt(max(state - p[M_DRIFT_LEVEL], 0.0))
    return 0.0


def _rate(s, w, push, gap, lag, p):
    """dW/dt at time ``s`` into an interval: the held push, the lagged part gap exp(-s / lag), the drift."""
    lagged = gap * math.exp(-s / lag) if lag > 0.0 else 0.0
    return push + lagged + machine_drift(w, p)


def machine_step(state, lagged, target, wobble, dt, p):
    """The motion over ``dt``: (W, q) at the end, the noise ``wobble`` held.

    No drift: exact. Linear drift: exact (the linear system of W - W_eq and q in closed form).
    Square-root drift: the classical fourth-order Runge-Kutta method in equal substeps of at
    most ``max_step``, the lagged rate known in closed form, W kept at or above ``floor`` after
    each substep. The result is kept at or above ``floor`` in every case.
    """
    lag = p[M_LAG]
    decay = math.exp(-dt / lag) if lag > 0.0 else 0.0
    gap = lagged - target  # q(s) = target + gap exp(-s / lag)
    push = target + wobble
    kind = p[M_DRIFT]
    if kind == DRIFT_LINEAR:
        tau = p[M_DRIFT_RATE]
        x = state - p[M_DRIFT_LEVEL]
        loss = math.exp(-dt / tau)
        if lag == 0.0:
            lagged_part = 0.0
        elif lag == tau:
            lagged_part = dt * loss  # the resonant case
        else:
            # int_0^dt exp(-(dt - s) / tau) exp(-s / lag) ds
            lagged_part = (decay - loss) / (1.0 / tau - 1.0 / lag)
        state = p[M_DRIFT_LEVEL] + x * loss + push * tau * (1.0 - loss) + gap * lagged_part
    elif kind == DRIFT_SQRT:
        floor = p[M_FLOOR]
        n = max(1, math.ceil(dt / p[M_MAX_STEP]))
        h = dt / n
        s = 0.0
        w = state
        for _ in range(n):
            k1 = _rate(s, w, push, gap, lag, p)
            k2 = _rate(s + 0.5 * h, w + 0.5 * h * k1, push, gap, lag, p)
            k3 = _rate(s + 0.5 * h, w + 0.5 * h * k2, push, gap, lag, p)
            k4 = _rate(s + h, w + h * k3, push, gap, lag, p)
            w = max(w + h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0, floor)
            s += h
        state = w
    else:
        state = state + push * dt + gap * lag * (1.0 - decay)
    return max(state, p[M_FLOOR]), target + gap * decay


# ---- the sensor -----------------------------------------------------------------------------
def response(z, p):
    """f(z), the sensor's shape at the normalised state z = (W - z0) / zs, increasing in z.

    hyperbolic -1 / (z + f1) (f1 > 0); logarithmic log(z + f1); power (z + f1) ** f2 (f2 > 0);
    saturating -exp(-z / f1); piecewise z + (f2 - 1) f3 softplus((z - f1) / f3), two slopes
    1 and f2 > 0 joined smoothly over a width f3 about z = f1. Outside their domain
    (z + f1 <= 0) the first three give -inf.
    """
    kind = p[M_RESPONSE]
    f1 = p[M_F1]
    if kind == HYPERBOLIC:
        return -1.0 / (z + f1) if z + f1 > 0.0 else -math.inf
    if kind == LOGARITHMIC:
        return math.log(z + f1) if z + f1 > 0.0 else -math.inf
    if kind == POWER:
        return (z + f1) ** p[M_F2] if z + f1 > 0.0 else -math.inf
    if kind == SATURATING:
        return -math.exp(-z / f1)
    x = (z - f1) / p[M_F3]
    softplus = x if x > 30.0 else math.log1p(math.exp(x))
    return z + (p[M_F2] - 1.0) * p[M_F3] * softplus


def machine_mean_raw(state, p):
    """The noise-free, unrounded raw reading at the (sensed) state: raw0 + raw1 f((W - z0) / zs)."""
    return p[M_RAW0] + p[M_RAW1] * response((state - p[M_Z0]) / p[M_ZS], p)


def quantise(x, lsb, top):
    """lsb floor(x / lsb + 1/2), clipped to [0, top]; a whole number of LSBs, never -0.0 (NaN stays NaN)."""
    if x != x:
        return x
    k = np.floor(x / lsb + 0.5)
    if not k > 0.0:
        return 0.0
    value = k * lsb
    return top if value > top else value


def machine_read(state, rng, p):
    """One raw reading at the (sensed) state: the mean plus noise (constant and proportional), quantised.

    The noise's standard deviation is noise_const + noise_prop |mean - raw0|: one standard normal
    draw per reading. Beyond the response's domain (an infinite mean) the reading is pinned at
    the ADC's rail, without noise.
    """
    mean = machine_mean_raw(state, p)
    e = rng.standard_normal()
    if math.isinf(mean):
        return quantise(mean, p[M_LSB], p[M_RAW_MAX])
    sigma = p[M_NOISE_CONST] + p[M_NOISE_PROP] * abs(mean - p[M_RAW0])
    return quantise(mean + sigma * e, p[M_LSB], p[M_RAW_MAX])


def sense_step(sensed, start, end, dt, tau):
    """The sensing lag over ``dt``: dW_s/dt = (W - W_s) / tau, W moving linearly from ``start`` to ``end``.

    Exact for that input: with r = (end - start) / dt,
    W_s(dt) = end - r tau + (W_s(0) - start + r tau) exp(-dt / tau). The state is taken
    linear between two events (a first-order hold), which the events' spacing, far below any lag
    worth modelling, makes a fine approximation of the state's own motion.
    """
    if dt <= 0.0:
        return sensed
    r = (end - start) / dt
    return end - r * tau + (sensed - start + r * tau) * math.exp(-dt / tau)


def noise_step(wobble, dt, noise_std, noise_time, e):
    """The rate noise after ``dt``: an Ornstein-Uhlenbeck process of ``noise_std`` and correlation time ``noise_time``.

    Exact for the process: wobble rho + noise_std sqrt(1 - rho^2) e, rho = exp(-dt / noise_time),
    ``e`` a standard normal draw; ``noise_time = 0`` is white noise (rho = 0).
    """
    rho = math.exp(-dt / noise_time) if noise_time > 0 else 0.0
    return wobble * rho + noise_std * math.sqrt(1.0 - rho * rho) * e
