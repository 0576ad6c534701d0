"""A simulated water tank: a pump fills it, it drains through an outlet, a pressure sensor reads its level.

State
    The water level above the outlet, mm.
Action
    A command c in [0, 100] % is the pump's PWM duty. Below ``dead_band`` (25 %) the motor
    cannot lift the water to the inlet and nothing flows; from there the flow rises as a power
    law (exponent 0.8: the pump loses efficiency against its head as it speeds up) to its
    maximum ``max_flow`` at ``saturation`` (90 %: the supply's current limit), and stays there.
    A negative command is the pump off. A(c) = Q(c) / area, mm/s: 0 up to 25 %, 11.94 mm/s from
    90 % (3.6 L/min into a tube of 80 mm bore). The flow lags the command by ``lag`` (default 0: a small pump spins up in well under
    a second) and fluctuates (Ornstein-Uhlenbeck noise, ``rate_noise`` mm/s: the supply's ripple,
    air in the line).
Outflow
    Torricelli through a sharp-edged orifice of 5 mm at the bottom: Q_out = C_d a sqrt(2 g h),
    so dh/dt = A(c) + D(h), D(h) = -k sqrt(h), k = C_d a sqrt(2 g) / area = 0.334 mm^0.5/s:
    the plant is always state-dependent (``state_dependent`` is true). At full pump the level
    settles at 1279 mm (below a 1500 mm rim: the tank never overflows); the linearised time
    constant 2 sqrt(h) / k is 73 s at 150 mm and 180 s at 900 mm.
Sensor
    A low-cost resistive pressure sensor at the bottom of the tank (a force-sensing resistor
    under a diaphragm: its conductance grows in proportion to the pressure, G = G0 + G1 rho g h)
    at the top of a divider with a fixed resistor R to ground, read ratiometrically by a 10-bit
    ADC: counts = 1024 x / (1 + x), x = R G, plus Gaussian noise of ``adc_noise`` counts,
    rounded and clipped to 0..1023. With R G0 = 0.2 and R G1 rho g = 2.5 per metre the
    reading rises from 171 counts (empty) through 374 (150 mm) to 727 (900 mm), ever more
    slowly: 1.03 counts per mm at 150 mm, 0.22 at 900 mm. The sensor may lag the level
    (``sensor_lag``, s: the diaphragm's damping, a firmware filter; default 0).
Integration
    The classical fourth-order Runge-Kutta method in substeps of at most ``max_step`` (0.05 s;
    the outflow's own time scale is over 100 s), the level kept at or above 0
    (:func:`~asami_prob.sims.plant.machine_step`).
Policy
    :class:`~asami_prob.sims.policy.RandomLevels`: random pump levels, uniform in 30-100 %,
    each held 3 minutes, at 1 Hz (the sensor is read once a second, with 5 % jitter). The
    outlet keeps the level in range by itself. The lower end, 30 %, was chosen on tuning seeds
    1000-1023 (never the tests'): over an hour the level visited 82-1120 mm (medians; worst
    seeds 221 and 842 mm); from 0 % it spent 34 % of the time below 150 mm, from 30 % 6 %.

Measured by a person: a ruler on the tank's side at 150, 200, ..., 900 mm (16 points), the
reading there being the exact expectation of the noisy rounded ADC count; the flow at the
commands 0, 2.5, ..., 100 % (a measuring jug and a stopwatch); the outflow at the same levels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import plant
from .base import GroundTruth, measured_truth
from .machine import MachineDomain
from .policy import Policy, RandomLevels

__all__ = ["Tank"]

#: Standard gravity, m/s^2.
STANDARD_GRAVITY = 9.80665
#: The 10-bit ADC, read ratiometrically: full scale 1024 counts, readings 0..1023.
ADC_FULL_SCALE = 1024.0
ADC_MAX = 1023.0


@dataclass(frozen=True)
class Tank(MachineDomain, kernel="machine"):
    """The simulated water tank; see the module docstring.

    Parameters
    ----------
    area : float
        The tank's cross-section, m^2: an acrylic tube of 80 mm inner diameter, pi 0.04^2.
    max_flow : float
        The pump's flow at saturation, m^3/s: 3.6 L/min (chosen, a small 12 V pump against
        about 1.5 m of head).
    dead_band, saturation : float
        Fractions of full duty where the flow starts and where it stops growing (0.25, 0.9).
    flow_exponent : float
        The flow's power law in the duty above the dead band (0.8).
    outlet_diameter : float
        The orifice's diameter, m (chosen: 5 mm).
    discharge_coefficient : float
        C_d of a sharp-edged orifice, 0.61.
    gravity : float
        g, m/s^2.
    lag : float
        Time constant of the flow's lag behind the command, s (0: none).
    rate_noise, rate_noise_time : float
        Standard deviation (mm/s) and correlation time (s) of the inflow's noise (0.05 mm/s, 20 s).
    divider_empty, divider_slope : float
        R G0 and R G1 rho g (per metre of water) of the sensor's divider (0.2, 2.5).
    adc_noise : float
        Standard deviation of a reading before rounding, counts (1.5).
    sensor_lag : float
        Time constant of the sensor's lag behind the level, s (0: none).
    sample_interval, sample_jitter : float
        Mean time between readings (1 s) and relative jitter (0.05).
    initial_level : (float, float)
        Start level drawn uniformly from this interval, mm.
    max_step : float
        Largest Runge-Kutta substep, s.
    policy : Policy or None
        Exploration policy; None (default) for :class:`RandomLevels` 30-100 % held 180 s.

    Examples
    --------
    >>> tank = Tank()
    >>> log = tank.simulate(duration=300.0, seed=0)
    >>> log.has_state, 280 < log.n_observations < 320
    (True, True)
    >>> float(tank.state_velocity(20.0)), round(float(tank.state_velocity(100.0)), 2)   # mm/s
    (0.0, 11.94)
    >>> round(float(tank.drift(900.0)), 2), round(tank.full_pump_level)   # mm/s, mm
    (-10.01, 1279)
    >>> round(float(tank.raw_response(900.0)))   # counts
    727
    """

    name: str = field(default="tank", init=False)
    area: float = math.pi * 0.04**2
    max_flow: float = 6.0e-5
    dead_band: float = 0.25
    saturation: float = 0.9
    flow_exponent: float = 0.8
    outlet_diameter: float = 0.005
    discharge_coefficient: float = 0.61
    gravity: float = STANDARD_GRAVITY
    lag: float = 0.0
    rate_noise: float = 0.05
    rate_noise_time: float = 20.0
    divider_empty: float = 0.2
    divider_slope: float = 2.5
    adc_noise: float = 1.5
    sensor_lag: float = 0.0
    sample_interval: float = 1.0
    sample_jitter: float = 0.05
    initial_level: tuple[float, float] = (300.0, 600.0)
    max_step: float = 0.05
    policy: Policy | None = None

    state_unit = "mm"
    velocity_unit = "mm/s"
    #: A trial: an hour at 1 Hz, 20 pump levels.
    trial_duration = 3600.0

    def __post_init__(self):
        for name in ("area", "max_flow", "outlet_diameter", "discharge_coefficient", "gravity", "divider_slope",
                     "sample_interval", "max_step"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        if not 0.0 <= self.dead_band < self.saturation <= 1.0:
            raise ValueError("need 0 <= dead_band < saturation <= 1")
        for name in ("lag", "sensor_lag", "rate_noise", "adc_noise", "divider_empty"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and at least 0, got {value!r}")

    def _default_policy(self) -> RandomLevels:
        """The policy for ``policy=None``: random levels 30-100 % held 3 minutes."""
        return RandomLevels(low_command=30.0, high_command=100.0, hold=180.0)

    @property
    def initial_state(self) -> tuple[float, float]:
        return self.initial_level

    @property
    def outflow_coefficient(self) -> float:
        """k of D(h) = -k sqrt(h), mm^0.5 / s: C_d a sqrt(2 g) / area in millimetres."""
        orifice = math.pi * (self.outlet_diameter / 2.0) ** 2
        return self.discharge_coefficient * orifice * math.sqrt(2.0 * self.gravity * 1000.0) / self.area

    @property
    def full_pump_level(self) -> float:
        """The level the tank settles at with the pump saturated, mm: (A_max / k)^2."""
        return (self.max_flow * 1000.0 / self.area / self.outflow_coefficient) ** 2

    def machine_parameters(self) -> np.ndarray:
        """The plant as :mod:`~asami_prob.sims.plant`'s machine (state in mm, time in s)."""
        slope = self.divider_slope / 1000.0  # per mm
        return plant.parameters(
            full_command=100.0,
            gain_pos=self.max_flow * 1000.0 / self.area, dead_pos=self.dead_band, saturation_pos=self.saturation,
            exponent_pos=self.flow_exponent, creep_pos=0.0,
            gain_neg=0.0, dead_neg=0.0, saturation_neg=1.0, exponent_neg=1.0, creep_neg=0.0,  # the pump off
            soft=0.0, lag=self.lag,
            drift=plant.DRIFT_SQRT, drift_level=0.0, drift_rate=self.outflow_coefficient, floor=0.0,
            max_step=self.max_step,
            # counts = 1024 x / (1 + x) = 1024 - (1024 / slope) / (h + (1 + x0) / slope), x = x0 + slope h
            response=plant.HYPERBOLIC, z0=0.0, zs=1.0, f1=(1.0 + self.divider_empty) / slope, f2=0.0, f3=1.0,
            raw0=ADC_FULL_SCALE, raw1=ADC_FULL_SCALE / slope,
            noise_const=self.adc_noise, noise_prop=0.0, lsb=1.0, raw_max=ADC_MAX,
        )

    def ground_truth(self) -> GroundTruth:
        """Commands 0..100 % step 2.5; a ruler at 150..900 mm step 50."""
        commands = np.linspace(0.0, 100.0, 41)
        states = np.linspace(150.0, 900.0, 16)
        return measured_truth(self, commands, states)
