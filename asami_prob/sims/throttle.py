"""A simulated electric cart on a level track: throttle and brake in, a wheel encoder's pulse period out.

State
    The cart's speed, m/s.
Sensor
    A 36-tooth tone wheel on the rear axle passes a Hall sensor; a
    microcontroller's 16-bit timer captures the time between two teeth
    (an ATmega328P's Timer1 input capture at 16 MHz / 64 = 250 kHz, 4 us
    ticks). The reading is that period in ticks, ``f_timer * pitch / v``
    with the tooth pitch ``2 pi r / 36`` = 24.4 mm, times (1 + ``period_noise``
    e) for the tone wheel's pitch errors and the sensor's switching jitter,
    rounded to a whole tick: 1527 ticks at 4 m/s, 509 at 12 m/s. It falls
    as the speed rises (proportional to 1/v) and is strictly monotone.
Low speeds
    The timer overflows after 65535 ticks (0.262 s), at 0.093 m/s: any
    slower speed, and a cart at standstill, reads the saturated value 65535,
    as a firmware that reports "no pulse in a full timer period" would; a
    reading is never NaN or infinite. The exploration policy keeps the cart
    above 3.1 m/s, over 30 times the overflow speed (in all 96 trials of
    seeds 0-23 and 1000-1023 in both settings), so no reading of a trial is
    saturated and the sensor is invertible over everything explored.
Action
    A command c in [-1, 1]: c > 0 opens the throttle, c < 0 presses the
    brake, with a dead band around 0 (pedal free play). For u the pedal
    travel past the dead band, in [0, 1], the motor's torque demand
    saturates at the controller's current limit (a soft limit,
    tanh(k u) / tanh(k)), giving a_motor = T_peak G / (r m) = 1.0 m/s^2 at
    full throttle; the brake's deceleration grows progressively, as
    u^1.5, to 2.5 m/s^2: braking is stronger than driving. The motor's base
    speed (15 m/s at the wheel) lies above the explored range, so it works
    in its constant-torque region and the acceleration is a function of the
    command alone. The acceleration lags the command (first order, ``lag``
    seconds: the controller's torque ramp, the brake hydraulics) and
    fluctuates (Ornstein-Uhlenbeck noise, ``accel_noise`` m/s^2: track
    unevenness, gusts).
State dependence
    With ``state_dependent=False`` (default) dv/dt = A(c): the idealised cart
    of the ASAMI setting. With ``state_dependent=True`` rolling resistance and
    aerodynamic drag act too: dv/dt = A(c) + D(v), D(v) = -(c_r g +
    rho CdA v^2 / (2 m)) for v > 0 (0 at standstill), from -0.17 m/s^2 at
    4 m/s to -0.36 m/s^2 at 12 m/s.
Integration
    Command only: exact between events, as for the Aibo. With drag: the
    classical fourth-order Runge-Kutta method with substeps of at most
    ``max_step`` = 0.01 s over each inter-event interval, the lagged
    acceleration being known in closed form (:func:`.physics.drag_step`). The drag's
    own time scale, m / (rho CdA v), is over 25 s and the lag's 0.25 s, so
    substeps of 0.01 s are small: over a 150 s trial the speeds differ from
    those with ten times smaller substeps by less than 1e-9 m/s. The speed is kept at or above 0: a brake
    held at standstill holds the cart.
Policy
    :class:`~asami_prob.sims.policy.BackAndForth` on the raw periods (with
    ``positive_raises_reading=False``: throttle shortens the period),
    commands held 1.5 s, thresholds tuned for each setting so that both
    explore about 3.7-12.4 m/s.

Measured by a person: a radar speed gun beside the track while the cart is
held at 4.0, 4.5, ..., 12.0 m/s (17 points), the reading there being the
exact expectation of the noisy rounded period; the acceleration at the
commands -1, -0.95, ..., 1. Run ``asami-prob calibrate throttle`` for the
floors of the paper's cubic sensor and quartic action models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import physics
from .aibo import _expected_round
from .base import GroundTruth, measured_truth
from .engine import Exploration, SimulatedDomain
from .policy import BackAndForth, Policy

__all__ = ["Throttle", "motor_acceleration"]

#: Standard gravity, m/s^2.
STANDARD_GRAVITY = 9.80665
#: Dry air at 20 °C and 1013.25 hPa, kg/m^3.
AIR_DENSITY = 1.204
#: The encoder's timer: 16-bit, so periods of 65535 ticks and longer read 65535.
TIMER_MAX_TICKS = int(physics.TIMER_MAX_TICKS)


def motor_acceleration(peak_torque: float, gear_ratio: float, wheel_radius: float, mass: float) -> float:
    """Acceleration at the motor's peak torque, m/s^2: T G / (r m).

    Parameters
    ----------
    peak_torque : float
        N m, at the motor shaft.
    gear_ratio : float
        Motor turns per wheel turn.
    wheel_radius : float
        m.
    mass : float
        kg (rotating inertia left out).

    Examples
    --------
    >>> round(motor_acceleration(7.0, 4.0, 0.14, 200.0), 9)   # m/s^2
    1.0
    """
    return peak_torque * gear_ratio / (wheel_radius * mass)


@dataclass(frozen=True)
class Throttle(SimulatedDomain, kernel="throttle"):
    """The simulated cart; see the module docstring.

    Parameters
    ----------
    state_dependent : bool
        False: dv/dt = A(c). True: dv/dt = A(c) - c_r g - rho CdA v^2 / (2 m).
    mass : float
        kg: a small electric kart with a 75 kg occupant, 200 (chosen).
    wheel_radius : float
        m: an 11 x 7.10-5 kart tyre, 279 mm in diameter, 0.14.
    gear_ratio : float
        Chain reduction, 12:48 sprockets, 4.0.
    peak_torque : float
        Motor torque at the controller's current limit, N m (chosen: 7.0, for a
        48 V, 3 kW brushless kart motor; its base speed is then
        3000 W / 7 N m = 429 rad/s, 15 m/s at the wheel).
    torque_shape : float
        k of the motor's saturating torque curve tanh(k u) / tanh(k) (chosen: 2;
        76 % of the peak at half throttle).
    brake_deceleration : float
        Deceleration at full brake, m/s^2 (chosen: 2.5, a firm stop well below
        the tyres' grip of about 8 m/s^2 on dry asphalt).
    brake_exponent : float
        The brake's progression, deceleration proportional to u ** 1.5 (chosen).
    dead_band : float
        Pedal travel around 0 with no effect, fraction of full travel (0.05).
    lag : float
        Time constant of the acceleration's lag behind the command, s (chosen: 0.25).
    accel_noise, accel_noise_time : float
        Standard deviation (m/s^2) and correlation time (s) of the
        acceleration noise (chosen: 0.05 m/s^2, 1 s).
    rolling_resistance : float
        c_r, 0.015: pneumatic tyres on asphalt (0.010-0.015 is the usual range).
    drag_area : float
        CdA, m^2: a kart with its occupant, Cd about 0.8 over a frontal area
        of about 0.6 m^2, 0.5.
    air_density : float
        rho, kg/m^3 (dry air at 20 °C, sea level).
    gravity : float
        g, m/s^2.
    teeth : int
        Teeth of the tone wheel (36).
    timer_frequency : float
        Timer ticks per second: 16 MHz / 64 = 250 kHz.
    period_noise : float
        Relative standard deviation of a period before rounding (chosen: 0.01,
        the tone wheel's tooth-to-tooth pitch errors and the Hall sensor's
        switching jitter).
    sample_interval, sample_jitter : float
        Mean time between readings (s: 20 Hz) and relative jitter: intervals
        are uniform in sample_interval * [1 - jitter, 1 + jitter].
    initial_speed : (float, float)
        Start speed drawn uniformly from this interval, m/s: the log starts
        with the cart rolling, as the encoder reads nothing at standstill.
    max_step : float
        Largest Runge-Kutta substep with drag, s.
    policy : Policy or None
        Exploration policy; None (default) for the
        :class:`~asami_prob.sims.policy.BackAndForth` tuned for the setting
        (see :attr:`exploration_policy`).
    sensor_lag : float
        Time constant of the sensor's first-order lag behind the state, s (the firmware's averaging of periods):
        the reading is taken of W_s, dW_s/dt = (W - W_s) / sensor_lag. 0 (the default): none, the
        logs of earlier versions bit for bit. With ``lag=0`` too the plant has no lag at all.

    Examples
    --------
    >>> cart = Throttle()
    >>> log = cart.simulate(duration=5.0, seed=0)
    >>> log.has_state, 95 < log.n_observations < 105
    (True, True)
    >>> round(float(cart.acceleration(1.0)), 3), round(float(cart.acceleration(-1.0)), 3)
    (1.0, -2.5)
    >>> float(cart.acceleration(0.04))   # in the dead band
    0.0
    >>> round(float(cart.mean_reading(8.0)))   # ticks between two teeth at 8 m/s
    764
    """

    name: str = field(default="throttle", init=False)
    state_dependent: bool = False
    mass: float = 200.0
    wheel_radius: float = 0.14
    gear_ratio: float = 4.0
    peak_torque: float = 7.0
    torque_shape: float = 2.0
    brake_deceleration: float = 2.5
    brake_exponent: float = 1.5
    dead_band: float = 0.05
    lag: float = 0.25
    accel_noise: float = 0.05
    accel_noise_time: float = 1.0
    rolling_resistance: float = 0.015
    drag_area: float = 0.5
    air_density: float = AIR_DENSITY
    gravity: float = STANDARD_GRAVITY
    teeth: int = 36
    timer_frequency: float = 250_000.0
    period_noise: float = 0.01
    sample_interval: float = 0.05
    sample_jitter: float = 0.1
    initial_speed: tuple[float, float] = (6.0, 10.0)
    max_step: float = 0.01
    policy: Policy | None = None
    sensor_lag: float = 0.0

    state_unit = "m/s"
    velocity_unit = "m/s^2"
    #: A trial: 3000 readings at 20 Hz and about 100 commands, as the Aibo's 150 s, but
    #: 12-15 traverses of 4-12 m/s (10-12 with drag) where the Aibo makes 6-8.
    trial_duration = 150.0

    def _default_policy(self) -> BackAndForth:
        """The policy for ``policy=None``: back and forth between periods tuned for the setting."""
        # Thresholds chosen on tuning seeds 1000-1023 (never the tests' seeds) so
        # that a 150 s trial covers the 4-12 m/s measurement points with a margin
        # (the lag carries the cart past each threshold). Command only: 500
        # ticks (12.2 m/s) and 1480 ticks (4.13 m/s); over 150 s the range visited
        # was 3.72-12.38 m/s (medians; worst seeds 3.85 and 12.23 m/s). With drag
        # the cart overshoots less at the top, hence 490 ticks (12.5 m/s):
        # 3.61-12.45 m/s (medians; worst seeds 3.91 and 12.32 m/s).
        high = 1480.0
        low = 490.0 if self.state_dependent else 500.0
        return BackAndForth(low_reading=low, high_reading=high, max_command=1.0, hold=1.5,
                            positive_raises_reading=False)

    @property
    def tooth_pitch(self) -> float:
        """Arc length between two teeth at the tyre's tread, m."""
        return 2.0 * math.pi * self.wheel_radius / self.teeth

    @property
    def overflow_speed(self) -> float:
        """m/s: at or below it the timer overflows and the reading saturates at 65535."""
        return self.tooth_pitch * self.timer_frequency / TIMER_MAX_TICKS

    # ---- the true models -------------------------------------------------
    @property
    def drive(self) -> float:
        """The acceleration at full throttle, m/s^2: :func:`motor_acceleration`."""
        return motor_acceleration(self.peak_torque, self.gear_ratio, self.wheel_radius, self.mass)

    @property
    def rolling_deceleration(self) -> float:
        """c_r g, m/s^2 (with drag)."""
        return self.rolling_resistance * self.gravity

    @property
    def drag_coefficient(self) -> float:
        """rho CdA / (2 m), 1/m (with drag)."""
        return 0.5 * self.air_density * self.drag_area / self.mass

    def pedal(self, command):
        """u: pedal travel past the dead band, in [0, 1] (:func:`.physics.pedal`)."""
        return physics.elementwise(physics.pedal, command, self.dead_band)

    def _acceleration_one(self, command: float) -> float:
        """A(c) of one command, with numpy's tanh of the torque curve (:func:`.physics.throttle_velocity`)."""
        u = physics.pedal(command, self.dead_band)
        tanh_ku = float(np.tanh(self.torque_shape * u))
        return physics.throttle_velocity(command, u, tanh_ku, math.tanh(self.torque_shape), self.drive,
                                         self.brake_deceleration, self.brake_exponent)

    def acceleration(self, command):
        """A(c), m/s^2: motor torque curve for c > 0, brake for c < 0."""
        return physics.elementwise(self._acceleration_one, command)

    def state_velocity(self, command):
        """dv/dt in m/s^2 for a held command, without the state-dependent part: A(c)."""
        return self.acceleration(command)

    def drift(self, speed):
        """D(v), m/s^2: rolling resistance and drag (0 at standstill), or 0 when not ``state_dependent``."""
        v = np.asarray(speed, dtype=float)
        if not self.state_dependent:
            return np.zeros_like(v)
        resist = self.rolling_resistance * self.gravity + 0.5 * self.air_density * self.drag_area * v * v / self.mass
        return np.where(v > 0, -resist, 0.0)

    def period_ticks(self, speed):
        """The noise-free, unrounded period between two teeth in ticks (inf at standstill)."""
        v = np.asarray(speed, dtype=float)
        with np.errstate(divide="ignore"):
            return np.where(v > 0, self.tooth_pitch * self.timer_frequency / np.where(v > 0, v, 1.0), np.inf)

    def mean_reading(self, speed, noise: float | None = None):
        """Expected reading at ``speed`` m/s: E[round(P (1 + noise e))], exactly, for P the period.

        The saturation at 65535 ticks is left out: at the 0.5 m/s and more
        where this is meant to be used it is over 100 standard deviations
        away.
        """
        noise = self.period_noise if noise is None else noise
        periods = np.atleast_1d(self.period_ticks(speed))
        means = np.array([float(_expected_round(p, noise * p)) for p in periods])
        return means.reshape(np.shape(speed))

    def ground_truth(self) -> GroundTruth:
        """Commands -1..1 step 0.05; speed gun at 4..12 m/s step 0.5."""
        commands = np.linspace(-1.0, 1.0, 41)
        states = np.linspace(4.0, 12.0, 17)
        return measured_truth(self, commands, states)

    # ---- simulation ------------------------------------------------------
    def read(self, speed: float, rng: np.random.Generator) -> float:
        """One raw reading: the period with its jitter, rounded to a tick, 65535 on overflow (:func:`.physics.throttle_read`)."""
        return float(physics.throttle_read(speed, rng, self.tooth_pitch, self.timer_frequency, self.overflow_speed,
                                           self.period_noise))

    def _exploration(self) -> Exploration:
        """What ``simulate`` explores with: the encoder's periods, the acceleration's noise, the sensor's lag."""
        return Exploration(self.read, self.initial_speed, self.sample_interval, self.sample_jitter, self.accel_noise,
                           self.accel_noise_time, self.sensor_lag, velocity=self._acceleration_one)

    def _step(self, speed: float, accel: float, target: float, wobble: float, dt: float) -> tuple[float, float]:
        """Speed and lagged acceleration after ``dt`` s with the noise held at ``wobble`` (:func:`.physics.throttle_step`)."""
        return physics.throttle_step(speed, accel, target, wobble, dt, self.lag, self.state_dependent,
                                     self.rolling_deceleration, self.drag_coefficient, self.max_step)


#: The Runge-Kutta step with drag (:func:`.physics.drag_step`), by its earlier name.
_drag_step = physics.drag_step
