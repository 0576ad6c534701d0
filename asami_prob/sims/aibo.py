"""A simulated Sony Aibo ERS-7 walking to and from a beacon: the paper's testbed (Section 5.1).

State
    Distance to the beacon, mm.
Sensor
    The beacon's height in the image, in pixels, through a pinhole camera
    with 160 image rows and a 45.2 degree vertical field of view (the ERS-7's
    camera). The top and bottom edges of the beacon are each rounded to the
    pixel grid after their own noise, and the reading is the difference: an
    integer. Walking shakes the head (``walking_noise`` pixels per edge);
    standing still it is nearly silent (``standing_noise``).
Action
    A command c in [-300, 300] (the desired walking speed of Eq. 6) makes the
    robot walk at v(c), an unknown nonlinear curve with v(300) = 335 mm/s and
    v(-300) = -280 mm/s and saturation near full speed. Near 0 it has, by
    default (``slow_commands="dead-zone"``), a dead zone (the idle walk steps in
    place); with ``slow_commands="creep"`` every command other than 0 moves,
    slow commands creeping along a straight segment of their own (see
    :class:`Aibo`). Walking forwards (c > 0) brings
    the robot closer, so the state velocity is -v(c). The actual speed lags
    the commanded one (first order, ``lag`` seconds) and fluctuates
    (Ornstein-Uhlenbeck noise of ``velocity_noise`` mm/s).
Policy
    :class:`~asami_prob.sims.policy.BackAndForth` on the raw readings.

Calibration against the paper's hand measurements (Section 5.3), evaluated
the paper's way at commands -300, -280, ..., 300 and distances 1200, 1400,
..., 3600 mm standing still: best quartic action model 17.2 mm/s, optimally
scaled A0(c) = c 43.0 mm/s, best cubic sensor model 48.8 mm. Both action
curve shapes (``slow_commands``) reproduce all three within 1 %. Run
``asami-prob calibrate aibo`` to see them (default shape);
``benchmarks/calibrate_aibo.py`` shows how the free constants were chosen.

A pure pinhole model has a cubic floor of only 16.9 mm; it is the separate
quantisation of the two edges, with too little standing noise to dither it,
that makes the standing readings a staircase in distance and lifts the floor
to the measured 48.8 mm. The optical axis falls on the boundary between
rows 79 and 80 of 160, hence the half-pixel ``row_offset``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtr

from . import physics
from .base import GroundTruth, measured_truth
from .engine import Exploration, SimulatedDomain
from .policy import BackAndForth, Policy

__all__ = ["Aibo", "SLOW_COMMANDS"]

#: The shapes of the action curve near 0 (``Aibo.slow_commands``).
SLOW_COMMANDS = ("dead-zone", "creep")

#: ERS-7 camera: 160 image rows over a 45.2 degree vertical field of view.
IMAGE_ROWS = 160
VERTICAL_FOV_DEG = 45.2
FOCAL_LENGTH_PX = (IMAGE_ROWS / 2) / math.tan(math.radians(VERTICAL_FOV_DEG / 2))


def _default_policy() -> BackAndForth:
    # Thresholds chosen by hand, as in the paper, to keep the robot within
    # about the measured range 1200-3600 mm and cover all of it, as the
    # paper's behaviour "covers the full range of relevant distances" (53 px
    # is ~1270 mm and 17 px ~3960 mm standing still; the walking noise makes
    # the robot turn round earlier). Chosen on tuning seeds 1000-1011: over
    # 150 s the range visited was 1219-3718 mm (medians; with 18 px it was
    # 1231-3557 mm, leaving the 3600 mm measurement point to extrapolation).
    return BackAndForth(low_reading=17.0, high_reading=53.0, max_command=300.0, hold=3.0)


@dataclass(frozen=True)
class Aibo(SimulatedDomain, kernel="aibo"):
    """The simulated Aibo domain; see the module docstring.

    Parameters
    ----------
    full_command : float
        The command of the fast walks, 300.
    forward_speed, backward_speed : float
        v(300) and v(-300), mm/s (walking speed, positive forwards).
    slow_commands : {"dead-zone", "creep"}
        What the slow commands do; with u = |c| / full_command and ``speed``
        v(+-full_command) (``forward_speed`` or ``backward_speed``):

        ``"dead-zone"`` (the default; every log is bit-identical to the
        simulator before this option existed): the robot stands still for
        u <= ``dead_zone`` (|c| <= 61.8), then v = speed * clip((u - dead_zone)
        / (saturation - dead_zone), 0, 1) ** exponent.

        ``"creep"``: every command other than 0 moves. Up to the knee u <=
        ``creep_knee`` the robot creeps, v = speed * creep_slope * u (its own,
        small slope); from the knee the fast part rises from the creep speed
        at the knee to ``speed`` at ``saturation``, v = speed * (k0 + (1 - k0)
        * ((u - creep_knee) / (saturation - creep_knee)) ** creep_exponent)
        with k0 = creep_slope * creep_knee; beyond ``saturation`` v = speed.
        Continuous, strictly increasing in |c| up to the saturation, v(0) = 0.
        With ``creep_exponent`` 1 both segments are straight, which leaves
        exactly two unknowns (``creep_slope``, ``creep_knee``) for the paper's
        two action figures, the saturation kept at the dead-zone shape's 0.95:
        solved, they give creep_slope 0.2844, creep_knee 0.4119 (the knee at
        |c| = 123.6, at 39.2 mm/s forwards), and v(20), v(40), v(60) =
        6.4, 12.7, 19.1 mm/s forwards (5.3, 10.6, 15.9 backwards).

        Why these are the paper's "very slow action commands" timed over
        "shorter distances" (footnote 7): taken here to mean that one timing
        across 4.2 m would have taken longer than a minute (v < 70 mm/s; five
        timings per command then take over five minutes, against 12.5 s per
        timing at full speed). At 19.1 mm/s or less a 4.2 m walk takes at
        least 220 s, so the conclusion holds for any budget from 60 s to
        3.5 min. Under the dead-zone shape the commands |c| <= 60 could not
        have been timed at any distance, as the robot does not move. (Under
        either shape 80 <= |c| <= 120 are below 70 mm/s as well, and |c| = 140
        is near it, 58-81 mm/s: the footnote alone does not tell the shapes
        apart, beyond saying that the slow commands were timed, so moved.)
    dead_zone, saturation, exponent : float
        Shape of the dead-zone curve (above); ``saturation`` is shared by both.
    creep_slope, creep_knee, creep_exponent : float
        Shape of the creep curve (above); ``creep_exponent`` is fixed at 1, the
        other two solved in ``benchmarks/calibrate_aibo.py``.
    lag : float
        Time constant of the first-order actuation lag, s.
    velocity_noise, velocity_noise_time : float
        Standard deviation (mm/s) and correlation time (s) of the speed noise.
    beacon_top, beacon_bottom : float
        Heights of the beacon's visible top and bottom edges relative to the
        camera's optical axis, mm.
    focal_length : float
        Pixels; from the ERS-7's field of view.
    row_offset : float
        Sub-pixel position of the optical axis relative to the pixel grid.
    walking_noise, standing_noise : float
        Standard deviation of each edge's position while walking and while
        standing still, pixels. The paper does not give the walking noise;
        0.5 per edge (0.71 px per reading) was chosen on tuning seeds (Table 1
        protocol with seed 1, and seeds 1000-1011), never on the reported
        seed 0, as the level at which classic ASAMI's sensor error under
        A0(c) = c comes out near the paper's 70 mm. At 1.1 px per reading
        (0.78 per edge, the paper's largest *standing* deviation) it is about
        90 mm, at 1.41 px about 130 mm: the sensor column of Table 1 is thus
        partly a calibration of this constant. The standing value, 0.0553, is
        what brings the cubic sensor floor to the measured 48.8 mm.
    frame_interval, frame_jitter : float
        Mean time between camera frames (s) and relative jitter: intervals
        are uniform in frame_interval * [1 - jitter, 1 + jitter].
    initial_distance : (float, float)
        Start distance drawn uniformly from this interval, mm.
    policy : Policy
        Exploration policy (default: :class:`~asami_prob.sims.policy.BackAndForth`
        between 17 and 53 px).

    Examples
    --------
    >>> aibo = Aibo()
    >>> log = aibo.simulate(duration=5.0, seed=0)
    >>> log.has_state, log.n_observations > 90
    (True, True)
    >>> float(aibo.walking_speed(300.0)), float(aibo.walking_speed(-300.0))
    (335.0, -280.0)
    >>> float(aibo.walking_speed(40.0)), round(float(Aibo(slow_commands="creep").walking_speed(40.0)), 1)
    (0.0, 12.7)
    """

    name: str = field(default="aibo", init=False)
    full_command: float = 300.0
    forward_speed: float = 335.0
    backward_speed: float = -280.0
    slow_commands: str = "dead-zone"
    dead_zone: float = 0.2059
    saturation: float = 0.95
    exponent: float = 1.352
    creep_slope: float = 0.2844
    creep_knee: float = 0.4119
    creep_exponent: float = 1.0
    lag: float = 0.15
    velocity_noise: float = 20.0
    velocity_noise_time: float = 0.5
    beacon_top: float = 175.0
    beacon_bottom: float = -175.0
    focal_length: float = FOCAL_LENGTH_PX
    row_offset: float = 0.5
    walking_noise: float = 0.5
    standing_noise: float = 0.0553
    frame_interval: float = 0.05
    frame_jitter: float = 0.2
    initial_distance: tuple[float, float] = (1800.0, 3000.0)
    policy: Policy = field(default_factory=_default_policy)

    state_unit = "mm"
    velocity_unit = "mm/s"
    #: The paper's trial: two and a half minutes (Section 5.3).
    trial_duration = 150.0
    _default_policy = staticmethod(_default_policy)  # for policy=None

    def __post_init__(self):
        if self.slow_commands not in SLOW_COMMANDS:
            raise ValueError(f"slow_commands must be one of {SLOW_COMMANDS}, got {self.slow_commands!r}")
        if self.slow_commands == "creep" and not (
            0.0 < self.creep_knee < self.saturation and 0.0 <= self.creep_slope * self.creep_knee < 1.0
            and self.creep_exponent > 0
        ):
            raise ValueError("creep shape needs 0 < creep_knee < saturation, 0 <= creep_slope * creep_knee < 1 "
                             "and creep_exponent > 0")

    # ---- the true models -------------------------------------------------
    def _velocity_parameters(self) -> tuple:
        return (self.full_command, self.forward_speed, self.backward_speed, self.slow_commands == "creep",
                self.dead_zone, self.saturation, self.exponent, self.creep_slope, self.creep_knee, self.creep_exponent)

    def walking_speed(self, command):
        """v(c): walking speed in mm/s, positive forwards (towards the beacon)."""
        return -self.state_velocity(command)

    def state_velocity(self, command):
        """dW/dt = -v(c) in mm/s for a held command: the true action model (:func:`.physics.aibo_velocity`)."""
        return physics.elementwise(physics.aibo_velocity, command, *self._velocity_parameters())

    def edge_rows(self, distance):
        """Continuous image rows of the beacon's top and bottom edges at ``distance`` mm (:func:`.physics.aibo_edges`)."""
        return physics.aibo_edges(np.asarray(distance, dtype=float), self.beacon_top, self.beacon_bottom,
                                  self.focal_length, self.row_offset)

    def mean_reading(self, distance, noise: float | None = None):
        """Expected reading at ``distance`` with Gaussian edge noise (default: standing still).

        E[round(y + noise * e)] is computed exactly from the normal CDF, so
        this is the limit of averaging infinitely many readings.
        """
        noise = self.standing_noise if noise is None else noise
        top, bottom = self.edge_rows(distance)
        return _expected_round(top, noise) - _expected_round(bottom, noise)

    def ground_truth(self) -> GroundTruth:
        """The paper's measurement points: commands -300..300 step 20, distances 1200..3600 step 200."""
        commands = np.arange(-300.0, 301.0, 20.0)
        states = np.arange(1200.0, 3601.0, 200.0)
        return measured_truth(self, commands, states)

    # ---- simulation ------------------------------------------------------
    def read(self, distance: float, rng: np.random.Generator, noise: float) -> float:
        """One raw reading: each edge noisy and rounded to the pixel grid, then differenced (:func:`.physics.aibo_read`)."""
        return float(physics.aibo_read(distance, rng, self.beacon_top, self.beacon_bottom, self.focal_length,
                                       self.row_offset, noise))

    def _exploration(self) -> Exploration:
        """What ``simulate`` explores with: readings while walking, the camera's frames, the speed noise."""
        parameters = self._velocity_parameters()
        return Exploration(lambda d, rng: self.read(d, rng, self.walking_noise), self.initial_distance,
                           self.frame_interval, self.frame_jitter, self.velocity_noise, self.velocity_noise_time,
                           velocity=lambda c: physics.aibo_velocity(c, *parameters))

    def _step(self, distance: float, speed: float, target: float, wobble: float, dt: float) -> tuple[float, float]:
        """Exact first-order lag of the speed towards the target over ``dt``, the noise held (:func:`.physics.aibo_step`)."""
        return physics.aibo_step(distance, speed, target, wobble, dt, self.lag)


def _expected_round(y, noise: float):
    """E[floor(y + noise * e + 1/2)] for e ~ N(0, 1), elementwise."""
    y = np.asarray(y, dtype=float)
    if noise == 0:
        return np.floor(y + 0.5)
    # floor(x + 1/2) = k  <=>  k - 1/2 <= x < k + 1/2; sum over k within 10 sigma
    span = int(math.ceil(10 * noise)) + 1
    base = np.floor(y + 0.5)
    k = base[..., None] + np.arange(-span, span + 1)
    p = ndtr((k + 0.5 - y[..., None]) / noise) - ndtr((k - 0.5 - y[..., None]) / noise)
    return (k * p).sum(axis=-1)
