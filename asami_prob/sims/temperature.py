"""A simulated heater block: a Peltier module heats and cools it, an NTC thermistor reads it.

State
    The block's temperature, °C.
Sensor
    A Semitec 103AT-2 NTC thermistor (10 kΩ at 25 °C, B25/85 = 3435 K,
    Beta equation) at the top of a voltage divider with a 10 kΩ resistor to
    ground, read ratiometrically by a 12-bit ADC: the reading is
    ``4096 R_f / (R_f + R_ntc(T))`` plus Gaussian noise of ``adc_noise``
    counts, rounded to an integer and clipped to 0..4095. It rises with the
    temperature, about 39 counts per °C over 10-40 °C, and is strictly
    monotone: the divider never comes near either end of the ADC's range
    (1442 counts at 10 °C, 2599 at 40 °C).
Action
    A command c in [-100, 100] % sets the Peltier driver's current
    I = I_full sgn(c) clip((|c|/100 - d) / (1 - d), 0, 1), with a dead band
    d around 0. The heat flow into the block is the Peltier term plus half
    the module's Joule heat, Q(I) = alpha T_ref I + R I^2 / 2, so the block
    heats at +100 % (51.1 W) faster than it cools at -100 % (-35.3 W): both
    directions carry the Joule heat into the block. The rate is
    A(c) = Q(I(c)) / C with C the block's heat capacity: +0.319 °C/s at +100 %,
    -0.221 °C/s at -100 %. The heat flow lags the current (first order,
    ``lag`` seconds: the module's ceramic plates and the thermal pad) and
    fluctuates (Ornstein-Uhlenbeck noise, ``rate_noise`` °C/s).
State dependence
    With ``state_dependent=False`` (default) dT/dt = A(c): the idealised
    block of the ASAMI setting, whose rate depends on the command only. With
    ``state_dependent=True`` the block also loses heat to the room through the
    module's own thermal conductance (the heat sink is taken to be at
    ambient) and its exposed faces, Newton's law of cooling:
    dT/dt = A(c) + D(T), D(T) = -(T - T_ambient) / tau, tau = C / G = 253 s.
    The Peltier term alpha T I is evaluated at T_ref = 25 °C in both cases (the
    middle of the explored range; the true block temperature changes it by
    +-5 % over 10-40 °C), so that A stays a function of the command alone.
Integration
    Exact between events: the lagged heat flow relaxes exponentially and the
    noise is held over each interval, and with Newton cooling the whole
    linear system is solved in closed form (:func:`.physics.newton_step`).
Policy
    :class:`~asami_prob.sims.policy.BackAndForth` on the raw ADC counts,
    commands held 30 s, thresholds tuned for each setting so that both
    explore about 9-41 °C.

Measured by a person: a reference thermometer in the block at 10, 12.5, ...,
40 °C (13 points, the Aibo has 13 distances), the reading there being the
exact expectation of the noisy rounded ADC count; the rate at the commands
-100, -95, ..., 100 %. Run ``asami-prob calibrate temperature`` for the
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
from .physics import ADC_FULL_SCALE, ADC_MAX, ZERO_CELSIUS_K  # noqa: F401 (the hardware, named here too)
from .policy import BackAndForth, Policy

__all__ = ["Temperature", "ntc_resistance", "tec_parameters"]

#: Semitec 103AT-2 NTC thermistor (datasheet): R25 = 10 kΩ, B25/85 = 3435 K.
NTC_R25_OHM = 10_000.0
NTC_BETA_K = 3435.0
#: The divider's fixed resistor: equal to R25, the usual choice (most sensitive at 25 °C).
DIVIDER_OHM = 10_000.0
#: A 12-bit ADC read ratiometrically: full scale 4096 counts, readings 0..4095 (ADC_FULL_SCALE, ADC_MAX, from
#: :mod:`.physics`).

#: A 127-couple, 6 A class Peltier module (TEC1-12706), ratings at a hot side of
#: 25 °C as commonly listed for it: I_max 6.4 A, V_max 14.4 V, dT_max 66 K (the
#: many vendors' sheets for this part differ somewhat; the implied Q_max, 56 W,
#: lies in the 50-60 W they give).
TEC_I_MAX_A = 6.4
TEC_V_MAX_V = 14.4
TEC_DT_MAX_K = 66.0
TEC_T_HOT_K = 25.0 + ZERO_CELSIUS_K


def ntc_resistance(temperature, r25: float = NTC_R25_OHM, beta: float = NTC_BETA_K):
    """Thermistor resistance in ohms at ``temperature`` °C, Beta equation.

    R(T) = R25 exp(B (1/T - 1/T25)), temperatures in kelvin.

    Examples
    --------
    >>> round(float(ntc_resistance(25.0)), 6), round(float(ntc_resistance(85.0)), 1)
    (10000.0, 1451.3)
    """
    return r25 * np.exp(physics.thermistor_exponent(np.asarray(temperature, dtype=float), beta))


def tec_parameters(i_max: float, v_max: float, dt_max: float, t_hot: float) -> tuple[float, float, float]:
    """A Peltier module's Seebeck coefficient, resistance and thermal conductance from its datasheet.

    The usual conversion of the maximum ratings (S. Lineykin and S. Ben-Yaakov,
    "Modeling and analysis of thermoelectric modules", IEEE Trans. Industry
    Applications 43(2), 2007): alpha = V_max / T_h, R = (T_h - dT_max) V_max /
    (T_h I_max), K = (T_h - dT_max) V_max I_max / (2 T_h dT_max).

    Parameters
    ----------
    i_max : float
        A.
    v_max : float
        V.
    dt_max : float
        K.
    t_hot : float
        Hot-side temperature of the ratings, K.

    Returns
    -------
    alpha : float
        V/K.
    resistance : float
        Ohm.
    conductance : float
        W/K.

    Examples
    --------
    >>> alpha, r, k = tec_parameters(TEC_I_MAX_A, TEC_V_MAX_V, TEC_DT_MAX_K, TEC_T_HOT_K)
    >>> round(alpha, 4), round(r, 3), round(k, 3)
    (0.0483, 1.752, 0.544)
    """
    t_cold = t_hot - dt_max
    return v_max / t_hot, t_cold * v_max / (t_hot * i_max), t_cold * v_max * i_max / (2.0 * t_hot * dt_max)


TEC_ALPHA, TEC_RESISTANCE, TEC_CONDUCTANCE = tec_parameters(TEC_I_MAX_A, TEC_V_MAX_V, TEC_DT_MAX_K, TEC_T_HOT_K)


@dataclass(frozen=True)
class Temperature(SimulatedDomain, kernel="temperature"):
    """The simulated heater block; see the module docstring.

    Parameters
    ----------
    state_dependent : bool
        False: dT/dt = A(c). True: dT/dt = A(c) - (T - ambient) / tau.
    full_command : float
        The command of full drive, 100 (%).
    full_current : float
        Driver current at |c| = 100 %, A: 3.0, about half the module's
        I_max, as TEC drivers are usually run at 25-80 % of I_max.
    dead_band : float
        Fraction of the command range around 0 where the driver outputs no
        current (chosen: 0.05, to keep the H-bridge from chattering at
        the sign change).
    peltier_alpha, peltier_resistance, peltier_conductance : float
        Module Seebeck coefficient (V/K), resistance (ohm) and thermal
        conductance (W/K), from the TEC1-12706 ratings by :func:`tec_parameters`.
    reference_temperature : float
        °C at which the Peltier term alpha T I is evaluated (25).
    heat_capacity : float
        J/K: a 50 x 50 x 27 mm aluminium block, 0.18 kg at 897 J/(kg K),
        with its sample: 160.
    surface_conductance : float
        W/K lost from the block's faces other than the Peltier's: free
        convection, about 10 W/(m^2 K) over the 0.009 m^2 of that block
        left uncovered by the 40 x 40 mm module: 0.09.
    ambient : float
        Room and heat-sink temperature, °C (22).
    lag : float
        Time constant of the heat flow's lag behind the current, s (chosen: 8).
    rate_noise, rate_noise_time : float
        Standard deviation (°C/s) and correlation time (s) of the heating-rate
        noise: air currents, the heat-sink fan (chosen: 0.005 °C/s, 30 s).
    ntc_r25, ntc_beta : float
        The thermistor's resistance at 25 °C (ohm) and Beta (K): 103AT-2.
    divider : float
        The divider's fixed resistor, ohm: 10 kΩ, equal to R25 (the usual
        choice, most sensitive near 25 °C).
    adc_noise : float
        Standard deviation of a reading before rounding, counts (chosen: 3,
        a microcontroller's 12-bit SAR ADC on a board with a switching driver,
        no averaging).
    sample_interval, sample_jitter : float
        Mean time between readings (s) and relative jitter: intervals are
        uniform in sample_interval * [1 - jitter, 1 + jitter] (a 1 Hz loop on
        a host without real-time scheduling).
    initial_temperature : (float, float)
        Start temperature drawn uniformly from this interval, °C.
    policy : Policy or None
        Exploration policy; None (default) for the
        :class:`~asami_prob.sims.policy.BackAndForth` tuned for the setting
        (see :attr:`exploration_policy`).
    sensor_lag : float
        Time constant of the sensor's first-order lag behind the state, s (the thermistor's own thermal mass and its mounting):
        the reading is taken of W_s, dW_s/dt = (W - W_s) / sensor_lag. 0 (the default): none, the
        logs of earlier versions bit for bit. With ``lag=0`` too the plant has no lag at all.

    Examples
    --------
    >>> block = Temperature()
    >>> log = block.simulate(duration=120.0, seed=0)
    >>> log.has_state, 110 < log.n_observations < 130
    (True, True)
    >>> round(float(block.heating_rate(100.0)), 3), round(float(block.heating_rate(-100.0)), 3)
    (0.319, -0.221)
    >>> float(block.heating_rate(4.0))   # in the driver's dead band
    0.0
    >>> round(Temperature(state_dependent=True).time_constant, 1)   # s
    252.5
    """

    name: str = field(default="temperature", init=False)
    state_dependent: bool = False
    full_command: float = 100.0
    full_current: float = 3.0
    dead_band: float = 0.05
    peltier_alpha: float = TEC_ALPHA
    peltier_resistance: float = TEC_RESISTANCE
    peltier_conductance: float = TEC_CONDUCTANCE
    reference_temperature: float = 25.0
    heat_capacity: float = 160.0
    surface_conductance: float = 0.09
    ambient: float = 22.0
    lag: float = 8.0
    rate_noise: float = 0.005
    rate_noise_time: float = 30.0
    ntc_r25: float = NTC_R25_OHM
    ntc_beta: float = NTC_BETA_K
    divider: float = DIVIDER_OHM
    adc_noise: float = 3.0
    sample_interval: float = 1.0
    sample_jitter: float = 0.05
    initial_temperature: tuple[float, float] = (17.5, 32.5)
    policy: Policy | None = None
    sensor_lag: float = 0.0

    state_unit = "°C"
    velocity_unit = "°C/s"
    #: A trial: 1800 readings and 6-8 traverses of 10-40 °C (the Aibo's 150 s: 3000 readings, 6-8 traverses).
    trial_duration = 1800.0

    def _default_policy(self) -> BackAndForth:
        """The policy for ``policy=None``: back and forth between thresholds tuned for the setting."""
        # Thresholds chosen on tuning seeds 1000-1023 (never the tests' seeds) so
        # that a 1800 s trial covers the 10-40 °C measurement points with a
        # margin: the 8 s lag carries the block past each threshold. Command
        # only: 1442 counts (10.0 °C) and 2592 (39.8 °C); over 1800 s the range
        # visited was 9.1-41.2 °C (medians; worst seeds 9.65 and 40.30 °C). With
        # Newton cooling towards 22 °C the block overshoots less at both ends,
        # hence 1432 (9.8 °C) and 2602 (40.1 °C): 9.3-40.8 °C (medians; worst
        # seeds 9.58 and 40.38 °C).
        if self.state_dependent:
            return BackAndForth(low_reading=1432.0, high_reading=2602.0, max_command=100.0, hold=30.0)
        return BackAndForth(low_reading=1442.0, high_reading=2592.0, max_command=100.0, hold=30.0)

    @property
    def thermal_conductance(self) -> float:
        """G, W/K: the block's total conductance to the room (module plus faces)."""
        return self.peltier_conductance + self.surface_conductance

    @property
    def time_constant(self) -> float:
        """tau = C / G, s: Newton cooling's time constant (used when ``state_dependent``)."""
        return self.heat_capacity / self.thermal_conductance

    # ---- the true models -------------------------------------------------
    def _velocity_parameters(self) -> tuple:
        return (self.full_command, self.full_current, self.dead_band, self.peltier_alpha, self.peltier_resistance,
                self.reference_temperature, self.heat_capacity)

    def current(self, command):
        """Driver current in A (positive heats the block) for a command in % (:func:`.physics.peltier_current`)."""
        return physics.elementwise(physics.peltier_current, command, self.full_command, self.full_current,
                                   self.dead_band)

    def heat_flow(self, command):
        """Q(c), W into the block: Peltier heat plus half the module's Joule heat (:func:`.physics.peltier_heat`)."""
        return physics.peltier_heat(self.current(command), self.peltier_alpha, self.peltier_resistance,
                                    self.reference_temperature)

    def heating_rate(self, command):
        """A(c) = Q(c) / C, °C/s: the true action model (:func:`.physics.temperature_velocity`)."""
        return physics.elementwise(physics.temperature_velocity, command, *self._velocity_parameters())

    def state_velocity(self, command):
        """dT/dt in °C/s for a held command, without the state-dependent part: A(c)."""
        return self.heating_rate(command)

    def drift(self, temperature):
        """D(T), °C/s: Newton cooling towards ambient, or 0 when not ``state_dependent``."""
        t = np.asarray(temperature, dtype=float)
        if not self.state_dependent:
            return np.zeros_like(t)
        return -(t - self.ambient) / self.time_constant

    def adc_value(self, temperature):
        """The noise-free, unrounded divider reading in counts at ``temperature`` °C."""
        x = physics.thermistor_exponent(np.asarray(temperature, dtype=float), self.ntc_beta)
        return physics.divider_counts(np.exp(x), self.ntc_r25, self.divider)

    def mean_reading(self, temperature, noise: float | None = None):
        """Expected reading at ``temperature`` °C: E[round(counts + noise e)], exactly.

        The clip to 0..4095 is left out: it is more than 150 standard
        deviations away anywhere in -20..80 °C.
        """
        noise = self.adc_noise if noise is None else noise
        return _expected_round(self.adc_value(temperature), noise)

    def ground_truth(self) -> GroundTruth:
        """Commands -100..100 % step 5; reference thermometer at 10..40 °C step 2.5."""
        commands = np.linspace(-100.0, 100.0, 41)
        states = np.linspace(10.0, 40.0, 13)
        return measured_truth(self, commands, states)

    # ---- simulation ------------------------------------------------------
    def read(self, temperature: float, rng: np.random.Generator) -> float:
        """One raw reading: the divider's counts plus ADC noise, rounded and clipped to 0..4095.

        :func:`.physics.temperature_read`, given numpy's exp of :func:`.physics.thermistor_exponent`.
        """
        exp_x = float(np.exp(physics.thermistor_exponent(temperature, self.ntc_beta)))
        return float(physics.temperature_read(exp_x, rng, self.ntc_r25, self.divider, self.adc_noise))

    def _exploration(self) -> Exploration:
        """What ``simulate`` explores with: the ADC's readings, the heating rate's noise, the sensor's lag."""
        parameters = self._velocity_parameters()
        return Exploration(self.read, self.initial_temperature, self.sample_interval, self.sample_jitter,
                           self.rate_noise, self.rate_noise_time, self.sensor_lag,
                           velocity=lambda c: physics.temperature_velocity(c, *parameters))

    @property
    def cooling_time(self) -> float:
        """Newton cooling's time constant in the motion, s: ``time_constant``, or inf for the command-only block."""
        return self.time_constant if self.state_dependent else math.inf

    def _step(self, temperature: float, rate: float, target: float, wobble: float, dt: float) -> tuple[float, float]:
        """Exact motion over ``dt``: the lagged heating rate, the noise held, Newton cooling if state-dependent
        (:func:`.physics.temperature_step`)."""
        return physics.temperature_step(temperature, rate, target, wobble, dt, self.lag, self.cooling_time, self.ambient)


#: The exact step of the block's linear system (:func:`.physics.newton_step`), by its earlier name.
_newton_step = physics.newton_step
