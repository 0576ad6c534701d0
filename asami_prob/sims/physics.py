"""The physics of the Aibo, the heater block and the cart, written once: the readable engine runs it, numba compiles it.

Each function is the scalar step a domain's simulation takes (its action curve, its motion over
an interval, one reading), in plain Python over floats, in the form numba compiles: the domain
classes (:mod:`.aibo`, :mod:`.temperature`, :mod:`.throttle`) call these functions in the
readable loop (:func:`.base.explore`) and for their true models, and :mod:`.compiled` compiles
the very same functions for its kernel (:func:`.compiled.jit_functions`). So the compiled and the
readable logs are the same bits by construction, and ``tests/test_sims_compiled.py`` checks it.

Two numpy functions have no twin here: numpy's ``np.exp`` and ``np.tanh`` differ in the last bit
from the C library's on CPUs where numpy uses its own SIMD code, and the domains have always
used numpy's (the thermistor's exponential, the motor's torque curve). Those values are taken as
arguments (``exp_x``, ``tanh_ku``): the readable engine passes numpy's, the kernel its ledger's
(see :mod:`.compiled`). Everything else is :mod:`math` (the C library, as numba's) and IEEE
arithmetic.

The constants of the domains' hardware live here too, once.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "ZERO_CELSIUS_K", "ADC_FULL_SCALE", "ADC_MAX", "TIMER_MAX_TICKS",
    "clip01", "sign", "round_clip", "max0",
    "aibo_velocity", "aibo_step", "aibo_edges", "aibo_read",
    "peltier_current", "peltier_heat", "temperature_velocity", "thermistor_exponent", "divider_counts",
    "temperature_read", "newton_step", "temperature_step",
    "pedal", "throttle_velocity", "throttle_step", "drag_rate", "drag_step", "throttle_read",
    "FUNCTIONS",
]

ZERO_CELSIUS_K = 273.15
#: The heater block's 12-bit ADC, read ratiometrically: full scale 4096 counts, readings 0..4095.
ADC_FULL_SCALE = 4096.0
ADC_MAX = 4095.0
#: The cart's 16-bit timer: periods of 65535 ticks and longer read 65535.
TIMER_MAX_TICKS = 65535.0


# ---- numpy's scalar semantics -------------------------------------------------------------
def clip01(x):
    """``np.clip(x, 0.0, 1.0)`` of a scalar: NaN stays NaN, -0.0 stays -0.0."""
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


def sign(x):
    """``np.sign(x)`` of a scalar: -1, +1, or +0.0 for either zero (NaN stays NaN)."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x


def round_clip(x, top):
    """floor(x) as a whole float in [0, top], never -0.0, for a finite x (``np.floor``: a float of any size)."""
    k = np.floor(x)
    if not k > 0.0:
        return 0.0
    return top if k > top else k


def max0(v):
    """Python's ``max(v, 0.0)``: v unless 0.0 is larger (so -0.0 and NaN stay)."""
    return 0.0 if 0.0 > v else v


# ---- Aibo -------------------------------------------------------------------------------------
def aibo_velocity(command, full_command, forward, backward, creep, dead_zone, saturation, exponent, creep_slope,
                  creep_knee, creep_exponent):
    """dW/dt = -v(c), mm/s, for one command: the walking speed's curve (:class:`~asami_prob.sims.Aibo`)."""
    u = abs(command) / full_command
    if creep:
        # a straight creep up to the knee, then the fast part
        knee = creep_slope * creep_knee  # v / speed at the knee
        fast = clip01((u - creep_knee) / (saturation - creep_knee))
        fast = knee + (1.0 - knee) * fast**creep_exponent
        shape = creep_slope * u if u <= creep_knee else fast
    else:
        # v = speed clip((u - dead_zone) / (saturation - dead_zone), 0, 1) ** exponent
        shape = clip01((u - dead_zone) / (saturation - dead_zone)) ** exponent
    speed = forward if command >= 0 else backward
    return -(speed * shape)


def aibo_step(distance, speed, target, wobble, dt, lag):
    """The exact first-order lag of the speed towards the target over ``dt``, the noise held."""
    decay = math.exp(-dt / lag) if lag > 0 else 0.0
    distance += target * dt + (speed - target) * lag * (1.0 - decay) + wobble * dt
    return distance, target + (speed - target) * decay


def aibo_edges(distance, beacon_top, beacon_bottom, focal_length, row_offset):
    """The continuous image rows of the beacon's top and bottom edges: the pinhole projection."""
    top = row_offset + focal_length * beacon_top / distance
    bottom = row_offset + focal_length * beacon_bottom / distance
    return top, bottom


def aibo_read(distance, rng, beacon_top, beacon_bottom, focal_length, row_offset, noise):
    """One reading: each edge noisy and rounded to the pixel grid, then differenced (NaN if not finite)."""
    top, bottom = aibo_edges(distance, beacon_top, beacon_bottom, focal_length, row_offset)
    e_top = rng.standard_normal()  # two draws in order, as rng.standard_normal(2)
    e_bottom = rng.standard_normal()
    y_top = top + noise * e_top + 0.5
    y_bottom = bottom + noise * e_bottom + 0.5
    if not (math.isfinite(y_top) and math.isfinite(y_bottom)):
        return math.nan
    # the exact difference of two whole floats; + 0.0 makes -0.0 a 0
    return (np.floor(y_top) - np.floor(y_bottom)) + 0.0


# ---- Temperature ------------------------------------------------------------------------------
def peltier_current(command, full_command, full_current, dead_band):
    """I = I_full sgn(c) clip((|c| / c_full - d) / (1 - d), 0, 1), A: the driver's current."""
    u = clip01((abs(command) / full_command - dead_band) / (1.0 - dead_band))
    return sign(command) * full_current * u


def peltier_heat(current, alpha, resistance, reference):
    """Q = alpha T_ref I + R I^2 / 2, W into the block: the Peltier heat plus half the Joule heat."""
    t_ref = reference + ZERO_CELSIUS_K
    return alpha * t_ref * current + 0.5 * resistance * current * current


def temperature_velocity(command, full_command, full_current, dead_band, alpha, resistance, reference, capacity):
    """A(c) = Q(I(c)) / C, °C/s, for one command."""
    i = peltier_current(command, full_command, full_current, dead_band)
    return peltier_heat(i, alpha, resistance, reference) / capacity


def thermistor_exponent(temperature, beta):
    """x = B (1 / T - 1 / T25), T in kelvin: R(T) = R25 exp(x), the Beta equation (arrays too)."""
    t = temperature + ZERO_CELSIUS_K
    return beta * (1.0 / t - 1.0 / (25.0 + ZERO_CELSIUS_K))


def divider_counts(exp_x, r25, divider):
    """The divider's unrounded, noise-free counts, 4096 R_f / (R_f + R25 exp(x)), given exp(x) (arrays too)."""
    r = r25 * exp_x  # ntc_resistance
    return ADC_FULL_SCALE * divider / (divider + r)


def temperature_read(exp_x, rng, r25, divider, noise):
    """One reading given numpy's exp(x) (:func:`thermistor_exponent`): counts plus noise, rounded, clipped."""
    counts = divider_counts(exp_x, r25, divider) + noise * rng.standard_normal()
    if not math.isfinite(counts + 0.5):
        return math.nan
    return round_clip(counts + 0.5, ADC_MAX)


def newton_step(x, rate, target, wobble, dt, lag, cooling):
    """Exact solution over ``dt`` of x' = q + wobble - x / cooling, q' = (target - q) / lag.

    ``x`` is the temperature above ambient and ``q`` the lagged heating rate; ``wobble`` is held
    over the interval. ``cooling = inf`` is the command-only block, ``lag = 0`` an instant heat
    flow. Returns (x, q) at the end of the interval.
    """
    decay = math.exp(-dt / lag) if lag > 0 else 0.0
    gap = rate - target  # q(s) = target + gap exp(-s / lag)
    if math.isinf(cooling):
        return x + (target + wobble) * dt + gap * lag * (1.0 - decay), target + gap * decay
    loss = math.exp(-dt / cooling)
    kappa = (1.0 / cooling - 1.0 / lag) if lag > 0 else -math.inf
    if lag == 0:
        lagged = 0.0
    elif kappa == 0.0:
        lagged = dt * loss  # lag == cooling: the resonant case
    else:
        # int_0^dt exp(-(dt - s) / cooling) exp(-s / lag) ds
        lagged = (decay - loss) / kappa
    x_new = x * loss + (target + wobble) * cooling * (1.0 - loss) + gap * lagged
    return x_new, target + gap * decay


def temperature_step(temperature, rate, target, wobble, dt, lag, cooling, ambient):
    """The block's motion over ``dt``: :func:`newton_step` on the temperature above ambient (cooling = inf: none)."""
    x, rate = newton_step(temperature - ambient, rate, target, wobble, dt, lag, cooling)
    return x + ambient, rate


# ---- Throttle ---------------------------------------------------------------------------------
def pedal(command, dead_band):
    """u: the pedal's travel past the dead band, in [0, 1]."""
    return clip01((abs(command) - dead_band) / (1.0 - dead_band))


def throttle_velocity(command, u, tanh_ku, tanh_k, drive, brake, brake_exponent):
    """A(c), m/s^2, given the pedal u and numpy's tanh(k u): the motor for c >= 0, the brake below."""
    if command >= 0:
        return drive * tanh_ku / tanh_k  # motor: T G / (r m) tanh(k u) / tanh(k)
    return -brake * u**brake_exponent  # brake: progressive, u ** 1.5


def throttle_step(speed, accel, target, wobble, dt, lag, drag_on, rolling, drag, max_step):
    """Speed and lagged acceleration after ``dt`` s with the noise held at ``wobble``.

    Command only: exact. With drag: :func:`drag_step`. The speed is kept at or above 0.
    """
    decay = math.exp(-dt / lag) if lag > 0 else 0.0
    gap = accel - target  # a(s) = target + gap exp(-s / lag)
    if drag_on:
        speed = drag_step(speed, target + wobble, gap, lag, dt, rolling, drag, max_step)
    else:
        speed += (target + wobble) * dt + gap * lag * (1.0 - decay)
    return max0(speed), target + gap * decay


def drag_rate(s, w, push, gap, lag, rolling, drag):
    """v' at time ``s`` into the interval and speed ``w``: push, the lagged part, minus resistance when moving."""
    lagged = gap * math.exp(-s / lag) if lag > 0 else 0.0
    resist = rolling + drag * w * w if w > 0 else 0.0
    return push + lagged - resist


def drag_step(v, push, gap, lag, dt, rolling, drag, max_step):
    """RK4 over ``dt`` of v' = push + gap exp(-s / lag) - (rolling + drag v^2) [v > 0].

    ``rolling`` is c_r g (m/s^2) and ``drag`` rho CdA / (2 m) (1/m). The interval is cut into
    equal substeps of at most ``max_step`` s; the speed is kept at or above 0 after each (the
    brake holds a stopped cart).
    """
    n = max(1, math.ceil(dt / max_step))
    h = dt / n
    s = 0.0
    for _ in range(n):
        k1 = drag_rate(s, v, push, gap, lag, rolling, drag)
        k2 = drag_rate(s + 0.5 * h, v + 0.5 * h * k1, push, gap, lag, rolling, drag)
        k3 = drag_rate(s + 0.5 * h, v + 0.5 * h * k2, push, gap, lag, rolling, drag)
        k4 = drag_rate(s + h, v + h * k3, push, gap, lag, rolling, drag)
        v = max0(v + h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0)
        s += h
    return v


def throttle_read(speed, rng, pitch, frequency, overflow_speed, noise):
    """One reading: the period with its jitter, rounded to a tick, 65535 on overflow (NaN if not finite)."""
    e = rng.standard_normal()
    if not speed > overflow_speed:
        return TIMER_MAX_TICKS
    period = pitch * frequency / speed * (1.0 + noise * e)  # period_ticks (1 + noise e)
    if not math.isfinite(period + 0.5):
        return math.nan
    return round_clip(period + 0.5, TIMER_MAX_TICKS)


#: The functions :mod:`.compiled` compiles (in dependency order, callees first).
FUNCTIONS = ("clip01", "sign", "round_clip", "max0", "aibo_velocity", "aibo_step", "aibo_edges", "aibo_read",
             "peltier_current", "peltier_heat", "temperature_velocity", "thermistor_exponent", "divider_counts",
             "temperature_read", "newton_step", "temperature_step", "pedal", "throttle_velocity", "drag_rate", "drag_step",
             "throttle_step", "throttle_read")


def elementwise(function, x, *args):
    """``function(v, *args)`` for every element of ``x``: an array of x's shape (a float for a scalar x)."""
    array = np.asarray(x, dtype=float)
    out = np.array([function(float(v), *args) for v in array.ravel()], dtype=float).reshape(array.shape)
    return out
