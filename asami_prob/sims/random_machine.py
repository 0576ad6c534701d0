"""Random 1-D machines: a whole plant drawn from a seed, to choose and judge defaults on more than three domains.

:func:`random_machine` draws, in a fixed order from one ``numpy.random.Generator``:

* a unit of time for the log (seconds, milliseconds or minutes) and a state unit (a label);
* a frame rate, log-uniform in 1-50 Hz, with a jitter of 0-20 %, and a log length of 2-60 minutes;
* a state range (a random offset and span) and a traverse time (how long full command takes
  to cross it, 1 s up to an eighth of the log, never under 20 frames);
* an action curve of one family (``"dead-band"``: an asymmetric dead band; ``"saturation"``: a
  hard and a soft saturation; ``"power"``: a power law; ``"creep"``: a slow creep segment before
  the fast part), each side of the command its own gain, and a full command (1 to 4095);
* a drift: ``"none"``, ``"linear"`` (cooling to an equilibrium) or ``"sqrt"`` (a tank's outflow,
  with a one-sided command);
* an actuation lag and a sensing lag, each none or 1-30 % of the traverse time;
* process noise (Ornstein-Uhlenbeck on the rate);
* a monotone raw sensor response of one family (``"hyperbolic"``, ``"logarithmic"``,
  ``"power"``, ``"saturating"``, ``"piecewise"``), rising or falling, with a random offset and
  span in raw units on a 10-, 12- or 16-bit ADC, its noise constant plus (sometimes)
  proportional;
* a command policy: random levels held (where a drift keeps the state in range), switching at
  reading thresholds (:class:`~asami_prob.sims.policy.BackAndForth`), or ramps
  (:class:`~asami_prob.sims.policy.Ramp`);
* how messy the log is: the command repeated in every row (as many loggers write it), and a
  slow sensor (updated only every few frames, coarsely quantised, its value repeated between).

The plant is :mod:`.plant`'s machine, so the log comes from the compiled loop (or the readable
one, the same bits). The machine's ``family`` is its sensor response's family; every other draw
is in :meth:`RandomMachine.describe` and :attr:`RandomMachine.params`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..log import Log, held_commands
from . import plant
from .base import GroundTruth, measured_truth
from .machine import MachineDomain
from .policy import BackAndForth, Ramp, RandomLevels
from .seeding import as_generator

__all__ = ["RandomMachine", "random_machine", "MachineSpec", "ACTIONS", "DRIFTS", "RESPONSES", "POLICIES",
           "TIME_UNITS"]

#: Seconds per unit of time of the log.
TIME_UNITS = {"s": 1.0, "ms": 0.001, "min": 60.0}
ACTIONS = ("dead-band", "saturation", "power", "creep")
DRIFTS = ("none", "linear", "sqrt")
RESPONSES = tuple(plant.RESPONSES)
POLICIES = ("levels", "thresholds", "ramps")
STATE_UNITS = ("mm", "degC", "m/s", "deg", "kPa", "L", "rpm", "cm")
FULL_COMMANDS = (1.0, 10.0, 100.0, 255.0, 300.0, 1000.0, 4095.0)


@dataclass(frozen=True)
class MachineSpec:
    """Everything drawn for one machine: plain numbers and names, times in seconds (see :func:`random_machine`).

    Examples
    --------
    >>> spec = RandomMachine(3).spec
    >>> spec.response in RESPONSES and spec.action in ACTIONS and 1.0 <= spec.frame_rate <= 50.0
    True
    """

    time_unit: str
    state_unit: str
    frame_rate: float          # Hz
    jitter: float
    duration: float            # s
    w_low: float
    w_high: float
    traverse: float            # s at full command across [w_low, w_high]
    action: str
    full_command: float
    gain_pos: float            # state units per second
    gain_neg: float
    dead_pos: float
    dead_neg: float
    saturation_pos: float
    saturation_neg: float
    exponent_pos: float
    exponent_neg: float
    creep_pos: float
    creep_neg: float
    soft: float
    drift: str
    drift_level: float
    drift_rate: float          # linear: tau (s); sqrt: k (state units^0.5 per s)
    floor: float
    actuation_lag: float       # s
    sensing_lag: float         # s
    rate_noise: float          # state units per second
    rate_noise_time: float     # s
    response: str
    f1: float
    f2: float
    f3: float
    raw0: float
    raw1: float
    adc_bits: int
    lsb: float
    noise_const: float
    noise_prop: float
    policy: str
    hold: float                # s
    command_low: float         # RandomLevels
    command_high: float
    ramp_step: float
    repeat_command: bool
    sensor_period: float       # s; 0 for a sensor read at every frame


def _log_uniform(rng, low, high) -> float:
    return float(math.exp(rng.uniform(math.log(low), math.log(high))))


def _shape_inverse(target, dead, saturation, exponent, creep, soft) -> float:
    """The smallest u in [0, 1] with shape(u) >= target (bisection: the shape is monotone)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if plant.shape(mid, dead, saturation, exponent, creep, soft) >= target:
            hi = mid
        else:
            lo = mid
    return hi


def _draw_spec(rng: np.random.Generator) -> MachineSpec:
    """The draws, in their fixed order (changing the order changes every machine)."""
    time_unit = ("s", "ms", "min")[int(rng.choice(3, p=[0.6, 0.3, 0.1]))]
    state_unit = STATE_UNITS[int(rng.integers(len(STATE_UNITS)))]
    frame_rate = _log_uniform(rng, 1.0, 50.0)
    jitter = float(rng.uniform(0.0, 0.2))
    duration = 60.0 * float(rng.uniform(2.0, 60.0))
    span = _log_uniform(rng, 0.1, 1000.0)
    w_low = float(rng.uniform(-1.0, 2.0)) * span
    w_high = w_low + span
    frames = 1.0 / frame_rate
    traverse = _log_uniform(rng, max(1.0, 20.0 * frames), max(duration / 8.0, 1.5 * max(1.0, 20.0 * frames)))

    # the action curve
    action = ACTIONS[int(rng.integers(len(ACTIONS)))]
    full_command = FULL_COMMANDS[int(rng.integers(len(FULL_COMMANDS)))]
    gain_pos = span / traverse
    gain_neg = gain_pos * _log_uniform(rng, 0.5, 2.0)
    dead = [0.0, 0.0]
    saturation = [1.0, 1.0]
    exponent = [1.0, 1.0]
    creep = [0.0, 0.0]
    soft = 0.0
    for side in range(2):
        if action == "dead-band":
            dead[side] = float(rng.uniform(0.02, 0.3))
        elif action == "saturation":
            dead[side] = float(rng.uniform(0.0, 0.05))
            saturation[side] = float(rng.uniform(0.5, 1.0))
        elif action == "power":
            exponent[side] = _log_uniform(rng, 0.5, 2.5)
        else:  # creep: a straight creep segment up to d, then the fast part
            dead[side] = float(rng.uniform(0.1, 0.3))
            creep[side] = float(rng.uniform(0.02, 0.15)) / dead[side]
            exponent[side] = float(rng.uniform(0.8, 1.5))
    if action == "saturation":
        soft = float(rng.uniform(0.0, 3.0))

    # the drift
    drift = DRIFTS[int(rng.choice(3, p=[0.4, 0.4, 0.2]))]
    # the policy: random levels need a drift to hold the state in range; thresholds and ramps do not
    if drift == "sqrt":
        policy = "levels"
    elif drift == "linear":
        policy = POLICIES[int(rng.choice(3, p=[0.4, 0.4, 0.2]))]
    else:
        policy = ("thresholds", "ramps")[int(rng.choice(2, p=[0.6, 0.4]))]
    drift_level, drift_rate, floor = 0.0, 0.0, -math.inf
    margin = 0.2 * span
    if drift == "linear":
        # the equilibrium inside the range; tau long enough that full command reaches past both ends
        drift_level = w_low + span * float(rng.uniform(0.3, 0.7))
        reach = max((w_high + margin - drift_level) / gain_pos, (drift_level - w_low + margin) / gain_neg)
        drift_rate = reach * _log_uniform(rng, 1.0, 10.0)
        if policy == "levels":  # short enough for a dozen levels to settle in the log
            drift_rate = max(reach, min(drift_rate, duration / 30.0))
    elif drift == "sqrt":
        gain_neg = 0.0  # a pump: the command is one-sided
        drift_level = w_low - span * float(rng.uniform(0.05, 0.5))
        drift_rate = gain_pos / math.sqrt(w_high + margin - drift_level)  # full command settles past w_high
        floor = drift_level

    actuation_lag = 0.0 if rng.uniform() < 0.4 else traverse * _log_uniform(rng, 0.01, 0.3)
    sensing_lag = 0.0 if rng.uniform() < 0.5 else traverse * _log_uniform(rng, 0.01, 0.3)
    rate_noise = gain_pos * _log_uniform(rng, 0.003, 0.1)
    rate_noise_time = traverse * _log_uniform(rng, 0.03, 1.0)

    # the sensor: f on z = (W - w_low) / span, mapped onto part of the ADC's range
    response = RESPONSES[int(rng.integers(len(RESPONSES)))]
    f2, f3 = 0.0, 1.0
    if response == "hyperbolic":
        f1 = float(rng.uniform(0.25, 1.0))
    elif response == "logarithmic":
        f1 = float(rng.uniform(0.25, 1.0))
    elif response == "power":
        f1 = float(rng.uniform(0.25, 0.6))
        f2 = _log_uniform(rng, 0.3, 3.0)
    elif response == "saturating":
        f1 = float(rng.uniform(0.3, 1.5))
    else:
        f1 = float(rng.uniform(0.3, 0.7))
        f2 = _log_uniform(rng, 0.2, 5.0)
        f3 = float(rng.uniform(0.02, 0.15))
    adc_bits = (10, 12, 16)[int(rng.integers(3))]
    raw_max = 2.0**adc_bits - 1.0
    raw_span = raw_max * float(rng.uniform(0.1, 0.7))
    raw_start = float(rng.uniform(0.1 * raw_max, 0.9 * raw_max - raw_span))
    rising = rng.uniform() < 0.5
    probe = np.array([-0.1, 1.1])  # the span of f over the range and a margin (f is finite down to z = -0.25)
    p_probe = [plant.response(float(z), _response_parameters(response, f1, f2, f3)) for z in probe]
    raw1 = raw_span / (p_probe[1] - p_probe[0])
    if rising:
        raw0 = raw_start - raw1 * p_probe[0]
    else:
        raw1 = -raw1
        raw0 = raw_start + raw_span + (-raw1) * p_probe[0]
    noise_const = raw_span * _log_uniform(rng, 3e-4, 1e-2)
    noise_prop = 0.0 if rng.uniform() < 0.5 else _log_uniform(rng, 1e-4, 1e-2)
    slow = rng.uniform() < 0.2
    lsb = 1.0
    sensor_period = 0.0
    if slow:  # a slow, coarse sensor: 30-200 levels over its span, updated every 2-10 frames
        lsb = max(1.0, float(np.floor(raw_span / _log_uniform(rng, 30.0, 200.0))))
        sensor_period = frames * int(rng.integers(2, 11))
    repeat_command = bool(rng.uniform() < 0.25)

    # the policy's settings
    command_low = command_high = ramp_step = 0.0
    if policy == "levels":
        # uniform levels whose steady states span the range (with the margin)
        if drift == "sqrt":
            lo_rate = drift_rate * math.sqrt(max(w_low - margin - drift_level, 0.0))
            command_low = full_command * _shape_inverse(lo_rate / gain_pos, dead[0], saturation[0], exponent[0],
                                                        creep[0], soft)
            command_high = full_command
        else:
            lo_rate = (w_low - margin - drift_level) / drift_rate  # negative
            hi_rate = (w_high + margin - drift_level) / drift_rate
            command_low = -full_command * _shape_inverse(-lo_rate / gain_neg, dead[1], saturation[1], exponent[1],
                                                         creep[1], soft)
            command_high = full_command * _shape_inverse(hi_rate / gain_pos, dead[0], saturation[0], exponent[0],
                                                         creep[0], soft)
        settle = drift_rate if drift == "linear" else 2.0 * math.sqrt(span) / drift_rate
        hold = max(2.0 * frames, min(settle * float(rng.uniform(1.0, 3.0)), duration / 15.0))
    elif policy == "thresholds":
        hold = max(2.0 * frames, traverse * float(rng.uniform(0.1, 0.5)))
    else:
        hold = frames * int(rng.integers(1, 4))
        ramp_time = traverse * float(rng.uniform(0.3, 1.5))
        ramp_step = full_command * hold / ramp_time
    return MachineSpec(
        time_unit=time_unit, state_unit=state_unit, frame_rate=frame_rate, jitter=jitter, duration=duration,
        w_low=w_low, w_high=w_high, traverse=traverse, action=action, full_command=full_command,
        gain_pos=gain_pos, gain_neg=gain_neg, dead_pos=dead[0], dead_neg=dead[1], saturation_pos=saturation[0],
        saturation_neg=saturation[1], exponent_pos=exponent[0], exponent_neg=exponent[1], creep_pos=creep[0],
        creep_neg=creep[1], soft=soft, drift=drift, drift_level=drift_level, drift_rate=drift_rate, floor=floor,
        actuation_lag=actuation_lag, sensing_lag=sensing_lag, rate_noise=rate_noise,
        rate_noise_time=rate_noise_time, response=response, f1=f1, f2=f2, f3=f3, raw0=raw0, raw1=raw1,
        adc_bits=adc_bits, lsb=lsb, noise_const=noise_const, noise_prop=noise_prop, policy=policy, hold=hold,
        command_low=command_low, command_high=command_high, ramp_step=ramp_step, repeat_command=repeat_command,
        sensor_period=sensor_period,
    )


def _response_parameters(response, f1, f2, f3) -> list:
    """A parameter list with only the response's slots set (for probing f)."""
    p = [0.0] * len(plant.MACHINE_SLOTS)
    p[plant.M_RESPONSE] = plant.RESPONSES[response]
    p[plant.M_F1], p[plant.M_F2], p[plant.M_F3] = f1, f2, f3
    return p


class RandomMachine(MachineDomain, kernel="machine"):
    """A random 1-D machine drawn from a seed; see the module docstring.

    Parameters
    ----------
    seed : int, SeedSequence or Generator
        The draws' seed: the same seed gives the same machine (and, with
        :meth:`simulate`'s seed, the same log bit for bit).
    spec : MachineSpec, optional
        The machine's draws, instead of a seed (:func:`random_machine` passes them).

    Attributes
    ----------
    family : str
        The sensor response's family (one of :data:`RESPONSES`).
    spec : MachineSpec
        Every draw, times in seconds.
    trial_duration : float
        The drawn log length, in the machine's time unit.
    state_unit, velocity_unit, time_unit : str

    Examples
    --------
    >>> machine = RandomMachine(7)
    >>> machine.family in RESPONSES, machine.spec == RandomMachine(7).spec
    (True, True)
    >>> log = machine.simulate(machine.trial_duration / 10, seed=0)
    >>> log.has_state and bool(np.all(np.isfinite(log.state)))
    True
    """

    name = "random-machine"

    def __init__(self, seed=None, *, spec: MachineSpec | None = None):
        if spec is None:
            if seed is None:
                raise ValueError("a seed (or a spec) is required: random machines are reproducible by construction")
            spec = _draw_spec(as_generator(seed))
        elif seed is not None:
            raise ValueError("give a seed or a spec, not both")
        self.spec = spec
        unit = TIME_UNITS[spec.time_unit]
        self.time_unit = spec.time_unit
        self.state_unit = spec.state_unit
        self.velocity_unit = f"{spec.state_unit}/{spec.time_unit}"
        self.family = spec.response
        self.trial_duration = spec.duration / unit
        self.sample_interval = 1.0 / spec.frame_rate / unit
        self.sample_jitter = spec.jitter
        self.sensor_lag = spec.sensing_lag / unit
        self.rate_noise = spec.rate_noise * unit
        self.rate_noise_time = spec.rate_noise_time / unit
        width = spec.w_high - spec.w_low
        self.initial_state = (spec.w_low + 0.3 * width, spec.w_high - 0.3 * width)
        self._parameters = self._build_parameters()

    def __repr__(self) -> str:
        s = self.spec
        return (f"RandomMachine(family={self.family!r}, action={s.action!r}, drift={s.drift!r}, "
                f"policy={s.policy!r}, {s.frame_rate:.3g} Hz, {s.duration / 60:.3g} min)")

    @property
    def params(self) -> dict:
        """Every draw by name (times in seconds): :class:`MachineSpec` as a dict."""
        return asdict(self.spec)

    def describe(self) -> str:
        """The machine in a few readable lines (times in seconds)."""
        s = self.spec
        lags = ", ".join(f"{name} lag {value:.3g} s" if value > 0 else f"no {name} lag"
                         for name, value in (("actuation", s.actuation_lag), ("sensing", s.sensing_lag)))
        drift = {"none": "no drift", "linear": f"linear drift to {s.drift_level:.4g} (tau {s.drift_rate:.3g} s)",
                 "sqrt": f"square-root outflow above {s.drift_level:.4g} (k {s.drift_rate:.3g})"}[s.drift]
        messy = [text for flag, text in ((s.repeat_command, "the command repeated in every row"),
                                         (s.sensor_period > 0, f"a slow sensor (every {s.sensor_period:.3g} s, "
                                                               f"LSB {s.lsb:g})")) if flag]
        return "\n".join([
            f"state {s.w_low:.4g}..{s.w_high:.4g} {s.state_unit}; log in {s.time_unit}, {s.frame_rate:.3g} Hz "
            f"(jitter {100 * s.jitter:.0f} %), {s.duration / 60:.3g} min",
            f"action {s.action}: full command {s.full_command:g}, gains {s.gain_pos:.3g} / {s.gain_neg:.3g} "
            f"{s.state_unit}/s, traverse {s.traverse:.3g} s",
            f"{drift}; {lags}",
            f"sensor {s.response} ({'rising' if s.raw1 > 0 else 'falling'}) on a {s.adc_bits}-bit ADC, noise "
            f"{s.noise_const:.3g} + {s.noise_prop:.3g} x signal",
            f"policy {s.policy}, hold {s.hold:.3g} s" + (f"; messy: {', '.join(messy)}" if messy else ""),
        ])

    # ---- the plant -------------------------------------------------------
    def _build_parameters(self) -> np.ndarray:
        s = self.spec
        unit = TIME_UNITS[s.time_unit]
        p = plant.parameters(
            full_command=s.full_command,
            gain_pos=s.gain_pos * unit, dead_pos=s.dead_pos, saturation_pos=s.saturation_pos,
            exponent_pos=s.exponent_pos, creep_pos=s.creep_pos,
            gain_neg=s.gain_neg * unit, dead_neg=s.dead_neg, saturation_neg=s.saturation_neg,
            exponent_neg=s.exponent_neg, creep_neg=s.creep_neg,
            soft=s.soft, lag=s.actuation_lag / unit,
            drift=plant.DRIFTS[s.drift], drift_level=s.drift_level,
            drift_rate=(s.drift_rate / unit) if s.drift == "linear" else (s.drift_rate * unit),
            floor=s.floor,
            max_step=self._max_step() / unit,
            response=plant.RESPONSES[s.response], z0=s.w_low, zs=s.w_high - s.w_low, f1=s.f1, f2=s.f2, f3=s.f3,
            raw0=s.raw0, raw1=s.raw1, noise_const=s.noise_const, noise_prop=s.noise_prop, lsb=s.lsb,
            raw_max=2.0**s.adc_bits - 1.0,
        )
        p.flags.writeable = False
        return p

    def _max_step(self) -> float:
        """The square-root drift's Runge-Kutta substep, s: a fiftieth of its fastest time constant or lag."""
        s = self.spec
        fastest = 2.0 * math.sqrt(0.05 * (s.w_high - s.w_low)) / s.drift_rate if s.drift == "sqrt" else math.inf
        for lag in (s.actuation_lag,):
            if lag > 0:
                fastest = min(fastest, lag)
        return min(fastest / 50.0, 1.0 / s.frame_rate) if math.isfinite(fastest) else 1.0 / s.frame_rate

    def machine_parameters(self) -> np.ndarray:
        """The plant as :mod:`~asami_prob.sims.plant`'s machine, in the machine's time unit."""
        return self._parameters

    @property
    def exploration_policy(self):
        s = self.spec
        unit = TIME_UNITS[s.time_unit]
        if s.policy == "levels":
            return RandomLevels(s.command_low, s.command_high, hold=s.hold / unit)
        low, high = sorted(float(x) for x in self.raw_response(np.array([s.w_low, s.w_high])))
        rising = s.raw1 > 0
        if s.policy == "thresholds":
            return BackAndForth(low_reading=low, high_reading=high, max_command=s.full_command, hold=s.hold / unit,
                                positive_raises_reading=rising)
        return Ramp(low_reading=low, high_reading=high, max_command=s.full_command, hold=s.hold / unit,
                    step=s.ramp_step, positive_raises_reading=rising)

    def ground_truth(self) -> GroundTruth:
        """Commands over the whole command range (41 points; 0..full for a one-sided pump), states over the range (17)."""
        s = self.spec
        low = 0.0 if s.gain_neg == 0.0 else -s.full_command
        commands = np.linspace(low, s.full_command, 41)
        states = np.linspace(s.w_low, s.w_high, 17)
        return measured_truth(self, commands, states)

    @property
    def true_lags(self) -> dict:
        """The actuation and sensing lags, in the machine's time unit (0 for none)."""
        unit = TIME_UNITS[self.spec.time_unit]
        return {"actuation": self.spec.actuation_lag / unit, "sensing": self.spec.sensing_lag / unit}

    # ---- simulation ------------------------------------------------------
    def simulate(self, duration: float, seed, *, engine: str = "auto") -> Log:
        """A log of ``duration`` (in the machine's time unit), messy where the machine's spec says so.

        The plant's log is :func:`~asami_prob.sims.base.explore` (or its compiled twin) in the
        machine's time unit; then, for a slow sensor, each reading is replaced by the first of its
        sensor period (the value a sensor updated every ``sensor_period`` holds), and with
        ``repeat_command`` every row carries the command in force. Both are deterministic: the
        draws are the plant's alone.
        """
        log = super().simulate(duration, seed, engine=engine)
        s = self.spec
        observation, command = log.observation, log.command
        if s.sensor_period > 0:
            observation = _sample_and_hold(log.t, observation, s.sensor_period / TIME_UNITS[s.time_unit])
        if s.repeat_command:
            command = held_commands(command)
        if observation is log.observation and command is log.command:
            return log
        return Log(t=log.t, command=command, observation=observation, state=log.state)


def _sample_and_hold(t: np.ndarray, observation: np.ndarray, period: float) -> np.ndarray:
    """Each reading replaced by the first reading of its period floor(t / period)."""
    out = observation.copy()
    rows = np.flatnonzero(np.isfinite(observation))
    block = np.floor(t[rows] / period)
    first = np.concatenate([[True], block[1:] != block[:-1]])
    held = np.maximum.accumulate(np.where(first, np.arange(rows.size), 0))
    out[rows] = observation[rows[held]]
    return out


def random_machine(rng: np.random.Generator) -> RandomMachine:
    """A random machine drawn from ``rng`` (advanced in place): see the module docstring.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> machines = [random_machine(rng) for _ in range(3)]
    >>> [m.family in RESPONSES for m in machines]
    [True, True, True]
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    return RandomMachine(spec=_draw_spec(rng))
