"""The compiled event loop (numba): every domain's ``simulate``, the same logs bit for bit as :func:`.base.explore`.

:func:`.base.explore` is the readable reference: a Python loop calling the domain's ``step``,
``read`` and ``velocity`` and the policy's ``draw`` and ``turn`` at every event. Here the same
loop, :func:`explore_kernel`, runs compiled. The physics it calls is not a copy: it is the very
code of :mod:`.physics` (the Aibo, the heater block, the cart) and :mod:`.plant` (the generic
machine of the tank and the random machines), which the readable domains call, compiled here by
:func:`jit_functions` (one source). The policies' ``draw`` and ``turn`` (:class:`BackAndForth`,
:class:`Constant`, :class:`RandomLevels`, :class:`Ramp`) are :mod:`.policy`'s rules, compiled
the same way (:data:`.policy.FUNCTIONS`), drawing from the same ``numpy.random.Generator`` in
the same order. numba's Generator
support calls numpy's own bit generator and distribution code, so the draws are numpy's and the
caller's Generator advances exactly as it would in the Python loop; ``math`` functions are the
C library's, as in Python.

Two numpy functions are not the C library's: on a CPU with AVX-512 numpy evaluates ``np.exp``
and ``np.tanh`` with its own SIMD code, which differs from ``math.exp`` and ``math.tanh`` (and so
from numba's) in the last bit for a few per cent of arguments. The Temperature's sensor uses
``np.exp`` (the thermistor, at every reading) and the Throttle's action curve ``np.tanh`` (the
motor's torque, at every command). For those the kernel keeps a *ledger*: each call's argument
and the value used, the C library's as a first guess. :func:`run` then evaluates numpy's
function on the recorded arguments (one vectorised call) and, if any value differs, runs the
kernel again from the same seed with numpy's values given for those arguments; the log is
returned only once every value used is numpy's, which is the Python loop's arithmetic exactly
(two runs in practice; after a few the Python loop is used). This assumes what numpy's loops
do, that a ufunc gives an element the same value in a long array as alone (checked in
``tests/test_sims_compiled.py``). The power ``x ** y`` of numpy *scalars*, which is what the
Python loop evaluates, is the C library's ``pow`` and needs no ledger.

The kernel is compiled on first use and cached on disk (numba's ``cache=True``, in
``__pycache__`` next to this file); ``benchmarks/bench_simulators.py`` measures both.

Public names: :data:`ENGINES`, :data:`DOMAIN_KERNELS`, :func:`use_compiled`, :func:`run`, :func:`explore_kernel`,
:func:`jit_functions`, the domain and policy codes, the parameter packers :func:`aibo_parameters`,
:func:`temperature_parameters`, :func:`throttle_parameters`, :func:`policy_parameters`, and the compiled
physics and policy rules under :mod:`.physics`'s and :mod:`.policy`'s names (``aibo_step``, ``newton_step``,
``drag_step``, ``threshold_turn``, ...).
"""

from __future__ import annotations

import math
import types

import numpy as np

from ..compiling import cached_njit
from ..log import Log
from . import physics, plant
from . import policy as policies
from .physics import ADC_FULL_SCALE, ADC_MAX, TIMER_MAX_TICKS, ZERO_CELSIUS_K  # noqa: F401 (public here too)
from .policy import BackAndForth, Constant, Ramp, RandomLevels
from .seeding import as_generator

__all__ = [
    "ENGINES",
    "DOMAIN_KERNELS",
    "AIBO",
    "TEMPERATURE",
    "THROTTLE",
    "MACHINE",
    "CONSTANT",
    "BACK_AND_FORTH",
    "RANDOM_LEVELS",
    "RAMP",
    "jit_plant",
    "jit_functions",
    "use_compiled",
    "unsupported",
    "policy_unsupported",
    "run",
    "explore_kernel",
    "aibo_parameters",
    "temperature_parameters",
    "throttle_parameters",
    "policy_parameters",
]

#: The values of ``simulate``'s ``engine``.
ENGINES = ("auto", "compiled", "python")

#: Domain codes (the kernel's ``kind``): MACHINE is :mod:`.plant`'s generic machine (the tank, random machines).
AIBO, TEMPERATURE, THROTTLE, MACHINE = 0, 1, 2, 3
#: Policy codes.
CONSTANT, BACK_AND_FORTH, RANDOM_LEVELS, RAMP = 0, 1, 2, 3

#: Kernel status codes.
OK, FULL, NOT_FINITE = 0, 1, 2

#: Runs of the kernel before the ledger gives up and the Python loop is used.
MAX_LEDGER_RUNS = 6
#: The largest log (events) the kernel preallocates; longer runs use the Python loop.
MAX_CAPACITY = 50_000_000

# ---- parameter slots (one float64 array per domain) ------------------------------------
# Aibo
(A_FULL_COMMAND, A_FORWARD, A_BACKWARD, A_CREEP, A_DEAD_ZONE, A_SATURATION, A_EXPONENT,
 A_CREEP_SLOPE, A_CREEP_KNEE, A_CREEP_EXPONENT, A_LAG, A_TOP, A_BOTTOM, A_FOCAL, A_ROW_OFFSET,
 A_NOISE) = range(16)
# Temperature
(T_FULL_COMMAND, T_FULL_CURRENT, T_DEAD_BAND, T_ALPHA, T_RESISTANCE, T_REFERENCE, T_CAPACITY,
 T_AMBIENT, T_LAG, T_COOLING, T_R25, T_BETA, T_DIVIDER, T_NOISE) = range(14)
# Throttle
(V_DEAD_BAND, V_SHAPE, V_TANH_SHAPE, V_DRIVE, V_BRAKE, V_BRAKE_EXPONENT, V_LAG, V_DRAG_ON,
 V_ROLLING, V_DRAG, V_MAX_STEP, V_PITCH, V_FREQUENCY, V_OVERFLOW, V_NOISE) = range(15)
# Policies
(P_COMMAND, P_HOLD, P_LOW, P_HIGH, P_MAX_COMMAND, P_RAISE, P_LOW_COMMAND, P_HIGH_COMMAND, P_STEP) = range(9)

# ---- the physics: physics.py's and plant.py's own functions, compiled -----------------------
#: The functions of :mod:`.plant` the kernel calls (callees first).
PLANT_FUNCTIONS = ("clip01", "shape", "machine_velocity", "machine_drift", "_rate", "machine_step", "response",
                   "machine_mean_raw", "quantise", "machine_read", "sense_step", "noise_step")


def jit_functions(module, names) -> dict:
    """numba-compiled versions of a module's functions, from their own code (one source).

    Each is the function's code object bound to a copy of its module's globals in which every
    listed function is replaced by its compiled version, so compiled functions call compiled
    functions; the readable engine calls the originals.
    """
    namespace = dict(vars(module))
    for name in names:
        f = getattr(module, name)
        namespace[name] = cached_njit(types.FunctionType(f.__code__, namespace, name, f.__defaults__, f.__closure__))
    return {name: namespace[name] for name in names}


def jit_plant(names=PLANT_FUNCTIONS) -> dict:
    """:func:`jit_functions` of :mod:`.plant`."""
    return jit_functions(plant, names)


_PLANT = jit_plant()
machine_velocity, machine_step, machine_read = _PLANT["machine_velocity"], _PLANT["machine_step"], _PLANT["machine_read"]
sense_step, noise_step = _PLANT["sense_step"], _PLANT["noise_step"]
_PHYSICS = jit_functions(physics, physics.FUNCTIONS)
aibo_velocity, aibo_step, aibo_read = _PHYSICS["aibo_velocity"], _PHYSICS["aibo_step"], _PHYSICS["aibo_read"]
temperature_velocity, temperature_read = _PHYSICS["temperature_velocity"], _PHYSICS["temperature_read"]
newton_step, temperature_step, thermistor_exponent = (_PHYSICS["newton_step"], _PHYSICS["temperature_step"],
                                                      _PHYSICS["thermistor_exponent"])
pedal, throttle_velocity, throttle_step = _PHYSICS["pedal"], _PHYSICS["throttle_velocity"], _PHYSICS["throttle_step"]
drag_step, throttle_read = _PHYSICS["drag_step"], _PHYSICS["throttle_read"]
_POLICIES = jit_functions(policies, policies.FUNCTIONS)
directed_draw, level_draw = _POLICIES["directed_draw"], _POLICIES["level_draw"]
ramp_command, threshold_turn = _POLICIES["ramp_command"], _POLICIES["threshold_turn"]


# ---- choosing the engine --------------------------------------------------------------
def use_compiled(engine: str, unsupported: str | None) -> bool:
    """Whether ``simulate`` runs on the kernel; ``unsupported`` names what it does not cover (or None).

    Parameters
    ----------
    engine : {"auto", "compiled", "python"}
        ``"auto"``: the kernel when it covers the domain, else the Python loop;
        ``"python"``: always :func:`.base.explore`; ``"compiled"``: the kernel or an error.
    unsupported : str or None

    Raises
    ------
    ValueError
        For an unknown engine, or ``"compiled"`` with a domain the kernel does not cover.

    Examples
    --------
    >>> use_compiled("auto", None), use_compiled("auto", "a subclass"), use_compiled("python", None)
    (True, False, False)
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "compiled" and unsupported is not None:
        raise ValueError(f"engine='compiled' does not cover {unsupported}: use engine='auto' or 'python'")
    return engine != "python" and unsupported is None


def unsupported(domain, cls, policy) -> str | None:
    """What about ``domain`` the kernel does not cover, or None.

    The kernel covers the class ``cls`` itself (a subclass may override ``_step``, ``read`` or
    ``state_velocity``, which the kernel would not see) with a policy :func:`policy_unsupported`
    accepts.
    """
    if type(domain) is not cls:
        return f"{type(domain).__name__}, a subclass of {cls.__name__} (its methods may differ)"
    return policy_unsupported(policy)


def policy_unsupported(policy) -> str | None:
    """What about ``policy`` the kernel does not cover, or None: it covers exactly the two policy classes.

    A subclass may override ``draw`` or ``turn``, so only the classes themselves are covered.
    """
    if type(policy) in (BackAndForth, RandomLevels, Ramp):
        return None
    if type(policy) is Constant:
        return None if policy.hold > 0 else "a Constant policy with hold <= 0"
    return f"the policy {type(policy).__name__} (only BackAndForth, Constant, RandomLevels and Ramp are compiled)"


def policy_parameters(policy) -> tuple[int, np.ndarray]:
    """The kernel's policy code and parameter array for a :class:`BackAndForth`, :class:`Constant`,
    :class:`RandomLevels` or :class:`Ramp`."""
    q = np.zeros(9)
    q[P_HOLD] = policy.hold
    if type(policy) is Constant:
        q[P_COMMAND] = float(policy.command)
        return CONSTANT, q
    if type(policy) is RandomLevels:
        q[P_LOW_COMMAND], q[P_HIGH_COMMAND] = policy.low_command, policy.high_command
        return RANDOM_LEVELS, q
    q[P_LOW], q[P_HIGH], q[P_MAX_COMMAND] = policy.low_reading, policy.high_reading, policy.max_command
    q[P_RAISE] = 1.0 if policy.positive_raises_reading else -1.0
    if type(policy) is Ramp:
        q[P_STEP] = policy.step
        return RAMP, q
    return BACK_AND_FORTH, q


def aibo_parameters(aibo) -> np.ndarray:
    """The kernel's parameter array for an :class:`~asami_prob.sims.Aibo` (slots ``A_*``)."""
    p = np.empty(16)
    p[A_FULL_COMMAND], p[A_FORWARD], p[A_BACKWARD] = aibo.full_command, aibo.forward_speed, aibo.backward_speed
    p[A_CREEP] = 1.0 if aibo.slow_commands == "creep" else 0.0
    p[A_DEAD_ZONE], p[A_SATURATION], p[A_EXPONENT] = aibo.dead_zone, aibo.saturation, aibo.exponent
    p[A_CREEP_SLOPE], p[A_CREEP_KNEE], p[A_CREEP_EXPONENT] = aibo.creep_slope, aibo.creep_knee, aibo.creep_exponent
    p[A_LAG], p[A_TOP], p[A_BOTTOM] = aibo.lag, aibo.beacon_top, aibo.beacon_bottom
    p[A_FOCAL], p[A_ROW_OFFSET], p[A_NOISE] = aibo.focal_length, aibo.row_offset, aibo.walking_noise
    return p


def temperature_parameters(block) -> np.ndarray:
    """The kernel's parameter array for a :class:`~asami_prob.sims.Temperature` (slots ``T_*``).

    ``T_COOLING`` is ``block.cooling_time``: Newton cooling's time constant, or inf for the
    command-only block.
    """
    p = np.empty(14)
    p[T_FULL_COMMAND], p[T_FULL_CURRENT], p[T_DEAD_BAND] = block.full_command, block.full_current, block.dead_band
    p[T_ALPHA], p[T_RESISTANCE] = block.peltier_alpha, block.peltier_resistance
    p[T_REFERENCE], p[T_CAPACITY], p[T_AMBIENT] = block.reference_temperature, block.heat_capacity, block.ambient
    p[T_LAG] = block.lag
    p[T_COOLING] = block.cooling_time
    p[T_R25], p[T_BETA], p[T_DIVIDER], p[T_NOISE] = block.ntc_r25, block.ntc_beta, block.divider, block.adc_noise
    return p


def throttle_parameters(cart) -> np.ndarray:
    """The kernel's parameter array for a :class:`~asami_prob.sims.Throttle` (slots ``V_*``).

    Products of fields are the cart's own properties (the drive's T G / (r m), c_r g,
    rho CdA / (2 m)), which its readable methods use too.
    """
    p = np.empty(15)
    p[V_DEAD_BAND], p[V_SHAPE] = cart.dead_band, cart.torque_shape
    p[V_TANH_SHAPE] = math.tanh(cart.torque_shape)
    p[V_DRIVE] = cart.drive  # motor_acceleration
    p[V_BRAKE], p[V_BRAKE_EXPONENT] = cart.brake_deceleration, cart.brake_exponent
    p[V_LAG] = cart.lag
    p[V_DRAG_ON] = 1.0 if cart.state_dependent else 0.0
    p[V_ROLLING] = cart.rolling_deceleration
    p[V_DRAG] = cart.drag_coefficient
    p[V_MAX_STEP] = cart.max_step
    p[V_PITCH], p[V_FREQUENCY], p[V_OVERFLOW] = cart.tooth_pitch, cart.timer_frequency, cart.overflow_speed
    p[V_NOISE] = cart.period_noise
    return p


# ---- the driver -------------------------------------------------------------------------
def run(
    kind: int,
    p: np.ndarray,
    policy,
    duration: float,
    seed,
    initial: tuple[float, float],
    sample_interval: float,
    sample_jitter: float,
    noise_std: float,
    noise_time: float,
    python,
    sensor_lag: float = 0.0,
) -> Log:
    """One log from the kernel, or from ``python()`` (the reference loop) where the kernel cannot give it.

    Parameters
    ----------
    kind : int
        :data:`AIBO`, :data:`TEMPERATURE` or :data:`THROTTLE`.
    p : ndarray
        The domain's parameters (``aibo_parameters`` and so on).
    policy : BackAndForth or Constant
    duration, seed, initial, sample_interval, sample_jitter, noise_std, noise_time
        As :func:`.base.explore`.
    python : callable
        ``python(duration, seed) -> Log``: the domain's Python loop, used (from the same seed
        and Generator state) for an invalid duration or seed (it raises the reference's error),
        a sampling that cannot be bounded, a reading that is not finite, or a ledger that does
        not settle.
    sensor_lag : float
        As :func:`.base.explore`.

    Returns
    -------
    Log
        Bit-identical to ``python(duration, seed)``.
    """
    try:
        duration = float(duration)
        rng = as_generator(seed)
    except (TypeError, ValueError):
        return python(duration, seed)
    if not (math.isfinite(sensor_lag) and sensor_lag >= 0):
        return python(duration, rng)  # the reference raises its error
    capacity = _capacity(duration, sample_interval, sample_jitter, policy.hold)
    if capacity is None:
        return python(duration, rng)
    low, high = initial
    policy_kind, q = policy_parameters(policy)
    exact = _LEDGER_FUNCTIONS.get(kind)
    start = rng.bit_generator.state  # for a second run, or the reference's, from the same state
    known_x = known_f = np.empty(0)
    for _ in range(MAX_LEDGER_RUNS):
        t, command, observation, state, status, seen_x, used_f = explore_kernel(
            kind, p, policy_kind, q, duration, float(low), float(high), float(sample_interval), float(sample_jitter),
            float(noise_std), float(noise_time), float(sensor_lag), rng, capacity, known_x, known_f,
        )
        if status != OK:
            break
        # numpy's own values of the ledger's function at the arguments the run met
        numpy_f = exact(seen_x) if exact is not None else used_f
        if np.array_equal(numpy_f, used_f):
            return Log(t=t, command=command, observation=observation, state=state)
        known_x, known_f = seen_x, numpy_f
        rng.bit_generator.state = start
    rng.bit_generator.state = start
    return python(duration, rng)


#: The numpy function each domain's ledger stands for (see the module docstring).
_LEDGER_FUNCTIONS = {TEMPERATURE: np.exp, THROTTLE: np.tanh}


def _capacity(duration: float, sample_interval: float, sample_jitter: float, hold: float) -> int | None:
    """A bound on the events of a log: readings, command draws on the hold timer and turns.

    Readings are at least ``sample_interval (1 - sample_jitter)`` apart; each turn is at a
    reading; the hold timer fires at most once per ``hold`` after each draw. None when there is
    no bound (a jitter of 1 or more, a non-positive interval) or it is too large to preallocate.
    """
    if not (math.isfinite(duration) and duration > 0):
        return None
    shortest = sample_interval * (1.0 - sample_jitter)
    if not (shortest > 0 and hold > 0):
        return None
    readings = math.floor(duration / shortest) + 2
    timer = 0 if math.isinf(hold) else math.ceil(duration / hold) + 1
    capacity = 2 * readings + timer + 4
    return capacity if capacity <= MAX_CAPACITY else None


# ---- the event loop ---------------------------------------------------------------------
@cached_njit
def explore_kernel(kind, p, policy_kind, q, duration, low, high, sample_interval, sample_jitter, noise_std,
                   noise_time, sensor_lag, rng, capacity, known_x, known_f):
    """:func:`.base.explore`, compiled: the same events, the same draws in the same order.

    Parameters
    ----------
    kind : int
        The domain code; ``p`` its parameter array.
    policy_kind : int
        The policy code; ``q`` its parameter array.
    duration, sample_interval, sample_jitter, noise_std, noise_time, sensor_lag : float
        As :func:`.base.explore`; ``low, high`` the interval of the initial state.
    rng : numpy.random.Generator
        Advanced in place.
    capacity : int
        Room for this many events (:func:`_capacity`).
    known_x, known_f : ndarray, shape (k,)
        The ledger's known values: the i-th call of the domain's numpy function with argument
        ``known_x[i]`` uses ``known_f[i]``; empty for a first run.

    Returns
    -------
    t, command, observation, state : ndarray, shape (n,)
        The log's columns.
    status : int
        :data:`OK`; :data:`FULL` if the capacity ran out, :data:`NOT_FINITE` for a reading
        the Python loop would fail on (the columns are then cut there).
    seen_x, used_f : ndarray, shape (m,)
        The ledger: each call's argument and the value used.
    """
    t_log = np.empty(capacity)
    command_log = np.empty(capacity)
    reading_log = np.empty(capacity)
    state_log = np.empty(capacity)
    ledger = (known_x, known_f, np.empty(capacity + 1), np.empty(capacity + 1), np.zeros(1, np.int64))
    hold = q[P_HOLD]
    status = OK

    state = rng.uniform(low, high)
    sensed = state  # the lagged state the sensor reads (sensor_lag > 0)
    direction = 1 if rng.uniform() < 0.5 else -1
    lagged = 0.0  # the lagged rate
    wobble = 0.0  # OU rate noise
    command = _draw(policy_kind, q, direction, rng, math.nan)
    target = _velocity(kind, p, command, ledger)

    t = 0.0
    next_sample = 0.0
    next_command = hold
    n = 0
    pending_command = command  # issued at t = 0, logged with the first event
    while True:
        t_next = next_command if next_command < next_sample else next_sample  # Python's min(next_sample, next_command)
        if t_next > duration:
            break
        if n == capacity:
            status = FULL
            break
        dt = t_next - t
        if dt > 0:
            before = state
            state, lagged = _step(kind, p, state, lagged, target, wobble, dt)
            if sensor_lag > 0:
                sensed = sense_step(sensed, before, state, dt, sensor_lag)
            wobble = noise_step(wobble, dt, noise_std, noise_time, rng.standard_normal())
        t = t_next
        reading = math.nan
        drew = False
        if t == next_command:
            pending_command = command = _draw(policy_kind, q, direction, rng, command)
            next_command = t + hold
            drew = True
        if t == next_sample:
            reading = _read(kind, p, sensed if sensor_lag > 0 else state, rng, ledger)
            if not math.isfinite(reading):
                status = NOT_FINITE
                break
            turned = _turn(policy_kind, q, direction, reading)
            if turned != direction:
                direction = turned
                pending_command = command = _draw(policy_kind, q, direction, rng, command)
                next_command = t + hold
                drew = True
            jitter = sample_jitter * (2.0 * rng.uniform() - 1.0)
            next_sample = t + sample_interval * (1.0 + jitter)
        if drew:  # the Python loop evaluates velocity(command) at every event: the same value until a draw
            target = _velocity(kind, p, command, ledger)
        t_log[n] = t
        command_log[n] = pending_command
        reading_log[n] = reading
        state_log[n] = state
        n += 1
        pending_command = math.nan
    calls = ledger[4][0]
    return (t_log[:n], command_log[:n], reading_log[:n], state_log[:n], status,
            ledger[2][:calls].copy(), ledger[3][:calls].copy())


@cached_njit
def _ledger_value(x, guess, ledger):
    """The value of the domain's numpy function at ``x`` for this call: the known one, else ``guess``; recorded."""
    known_x, known_f, seen_x, used_f, calls = ledger
    i = calls[0]
    value = known_f[i] if i < known_x.size and known_x[i] == x else guess
    seen_x[i] = x
    used_f[i] = value
    calls[0] = i + 1
    return value


# ---- dispatch on the domain and the policy ------------------------------------------------
@cached_njit
def _velocity(kind, p, command, ledger):
    """The domain's ``state_velocity(command)``: the rate the actuator is driven towards."""
    if kind == AIBO:
        return aibo_velocity(command, p[A_FULL_COMMAND], p[A_FORWARD], p[A_BACKWARD], p[A_CREEP] != 0.0,
                             p[A_DEAD_ZONE], p[A_SATURATION], p[A_EXPONENT], p[A_CREEP_SLOPE], p[A_CREEP_KNEE],
                             p[A_CREEP_EXPONENT])
    if kind == TEMPERATURE:
        return temperature_velocity(command, p[T_FULL_COMMAND], p[T_FULL_CURRENT], p[T_DEAD_BAND], p[T_ALPHA],
                                    p[T_RESISTANCE], p[T_REFERENCE], p[T_CAPACITY])
    if kind == MACHINE:
        return machine_velocity(command, p)
    # THROTTLE: the torque curve's np.tanh(k u) from the ledger
    u = pedal(command, p[V_DEAD_BAND])
    x = p[V_SHAPE] * u
    tanh_ku = _ledger_value(x, math.tanh(x), ledger)
    return throttle_velocity(command, u, tanh_ku, p[V_TANH_SHAPE], p[V_DRIVE], p[V_BRAKE], p[V_BRAKE_EXPONENT])


@cached_njit
def _step(kind, p, state, lagged, target, wobble, dt):
    """The domain's ``_step``: the exact (or RK4) motion over ``dt``."""
    if kind == AIBO:
        return aibo_step(state, lagged, target, wobble, dt, p[A_LAG])
    if kind == TEMPERATURE:
        return temperature_step(state, lagged, target, wobble, dt, p[T_LAG], p[T_COOLING], p[T_AMBIENT])
    if kind == MACHINE:
        return machine_step(state, lagged, target, wobble, dt, p)
    return throttle_step(state, lagged, target, wobble, dt, p[V_LAG], p[V_DRAG_ON] != 0.0, p[V_ROLLING], p[V_DRAG],
                         p[V_MAX_STEP])


@cached_njit
def _read(kind, p, state, rng, ledger):
    """The domain's ``read``: one raw reading at ``state``."""
    if kind == AIBO:
        return aibo_read(state, rng, p[A_TOP], p[A_BOTTOM], p[A_FOCAL], p[A_ROW_OFFSET], p[A_NOISE])
    if kind == MACHINE:
        return machine_read(state, rng, p)
    if kind == TEMPERATURE:
        # ntc_resistance's np.exp(beta (1/T - 1/T25)) from the ledger
        x = thermistor_exponent(state, p[T_BETA])
        e_x = _ledger_value(x, math.exp(x), ledger)
        return temperature_read(e_x, rng, p[T_R25], p[T_DIVIDER], p[T_NOISE])
    return throttle_read(state, rng, p[V_PITCH], p[V_FREQUENCY], p[V_OVERFLOW], p[V_NOISE])


@cached_njit
def _draw(policy_kind, q, direction, rng, previous):
    """The policy's next command (:func:`~asami_prob.sims.policy.next_command`): the ``draw`` of
    :class:`BackAndForth`, :class:`Constant` or :class:`RandomLevels`, :meth:`Ramp.next_command`."""
    if policy_kind == CONSTANT:
        return q[P_COMMAND]
    if policy_kind == RANDOM_LEVELS:
        return level_draw(q[P_LOW_COMMAND], q[P_HIGH_COMMAND], rng)
    if policy_kind == RAMP:
        return ramp_command(previous, direction, q[P_STEP], q[P_MAX_COMMAND])
    return directed_draw(direction, q[P_MAX_COMMAND], rng)


@cached_njit
def _turn(policy_kind, q, direction, reading):
    """The policy's ``turn``: :meth:`BackAndForth.turn` (and :meth:`Ramp.turn`), or no turn."""
    if policy_kind == CONSTANT or policy_kind == RANDOM_LEVELS:
        return direction
    return threshold_turn(direction, reading, q[P_LOW], q[P_HIGH], 1 if q[P_RAISE] > 0 else -1)


#: Each domain's kernel code and parameter packer, by the ``kernel`` its class names (:class:`.engine.SimulatedDomain`).
DOMAIN_KERNELS = {
    "aibo": (AIBO, aibo_parameters),
    "temperature": (TEMPERATURE, temperature_parameters),
    "throttle": (THROTTLE, throttle_parameters),
    "machine": (MACHINE, lambda machine: machine.machine_parameters()),
}
