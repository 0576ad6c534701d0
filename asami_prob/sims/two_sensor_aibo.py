"""The simulated Aibo with a second sensor of its distance: an IR ranger of short range (issue 27).

State
    Distance to the beacon, mm (the :class:`~asami_prob.sims.Aibo`'s).
Sensors
    ``camera``: the Aibo's beacon height in pixels, every frame (about 20 Hz), as
    :class:`~asami_prob.sims.Aibo` reads it. ``ir``: an infrared ranger of the kind of the
    ERS-7's far head sensor (Sharp GP2Y0A02-like, 200-1500 mm), its output in mV:
    V(d) = ``ir_gain`` / (d + ``ir_offset``), Gaussian noise of ``ir_noise`` mV, rounded to the
    ``ir_step`` of its converter. It reads only between ``ir_range`` (beyond it, no reading: the
    log's cell is empty), on its own clock (every ``ir_interval`` s, jittered by ``ir_jitter``),
    so its readings fall between the camera's frames.
Action and policy
    The Aibo's, but the policy turns between 22 and 80 px (about 3.1 m and 0.85 m standing
    still) instead of 17 and 53, so that the robot walks into the IR's range on each approach
    (the default Aibo stays beyond 1.2 m).

The state at an IR reading's time is the simulator's state linearly interpolated between its
two neighbouring events (at most 50 ms apart; with the speed changing at most by about
2 m/s^2 under the 0.15 s lag, the interpolation is off by under 1 mm, against the IR noise of
about 20 mm at 1.2 m).

Where the constants come from: ``ir_gain`` and ``ir_offset`` put V at about 2.7 V at 200 mm and
0.42 V at 1500 mm, the datasheet curve of the GP2Y0A02YK (its typical 2.5-2.8 V and 0.4 V);
``ir_noise`` 8 mV is of the order its datasheet's ripple leaves; ``ir_interval`` 0.08 s
is between its 38 ms measuring period and the 0.1 s of a robot reading it slowly. None of them
was tuned to any result.

Examples
--------
>>> domain = TwoSensorAibo()
>>> log = domain.simulate(duration=20.0, seed=0)
>>> log.sensor_names
('camera', 'ir')
>>> bool(np.nanmax(log.state[~np.isnan(log.readings["ir"])]) < 1500.0)
True
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..log import Log
from .aibo import Aibo, _expected_round
from .base import GroundTruth, as_generator
from .policy import BackAndForth

__all__ = ["TwoSensorAibo"]


def _near_policy() -> BackAndForth:
    # 22 px is ~3080 mm and 80 px ~850 mm standing still (W = 67690 / px for the 350 mm beacon); set by
    # the pinhole geometry to cover the IR's range up to 1500 mm on every approach, not tuned to a result
    return BackAndForth(low_reading=22.0, high_reading=80.0, max_command=300.0, hold=3.0)


@dataclass(frozen=True)
class TwoSensorAibo:
    """The Aibo read by its camera and by an IR ranger; see the module docstring.

    Parameters
    ----------
    aibo : Aibo
        The robot and its camera (default: the Aibo with the policy turning at 22 and 80 px).
    ir_gain, ir_offset : float
        V(d) = ir_gain / (d + ir_offset): mV mm and mm.
    ir_noise, ir_step : float
        Standard deviation of a reading, and the converter's step, mV.
    ir_range : (float, float)
        Distances (mm) between which the IR reads; outside, no reading.
    ir_interval, ir_jitter : float
        Mean time between IR readings (s) and its relative jitter.

    Examples
    --------
    >>> truth = TwoSensorAibo().ground_truths()
    >>> sorted(truth), float(truth["ir"].states.max())
    (['camera', 'ir'], 1500.0)
    """

    name: str = field(default="aibo2", init=False)
    aibo: Aibo = field(default_factory=lambda: Aibo(policy=_near_policy()))
    ir_gain: float = 650000.0
    ir_offset: float = 40.0
    ir_noise: float = 8.0
    ir_step: float = 1.0
    ir_range: tuple[float, float] = (200.0, 1500.0)
    ir_interval: float = 0.08
    ir_jitter: float = 0.2

    state_unit = "mm"
    velocity_unit = "mm/s"
    trial_duration = 150.0
    #: The sensors, in the log's order (the first is the one the estimators pin).
    sensor_names = ("camera", "ir")

    # ---- the true models -------------------------------------------------
    def state_velocity(self, command):
        return self.aibo.state_velocity(command)

    def ir_voltage(self, distance):
        """The IR's noise-free output at ``distance`` mm, mV."""
        return self.ir_gain / (np.asarray(distance, dtype=float) + self.ir_offset)

    def mean_reading(self, distance, sensor: str = "camera"):
        """Expected reading of ``sensor`` at ``distance`` (the camera standing still, as the Aibo's)."""
        if sensor == "camera":
            return self.aibo.mean_reading(distance)
        if sensor == "ir":
            return self.ir_step * _expected_round(self.ir_voltage(distance) / self.ir_step, self.ir_noise / self.ir_step)
        raise ValueError(f"unknown sensor {sensor!r}; the sensors are {list(self.sensor_names)}")

    def ground_truths(self) -> dict[str, GroundTruth]:
        """Each sensor's measurement points: the camera at 1000..3000 mm, the IR at 900..1500 mm (its range)."""
        commands = np.arange(-300.0, 301.0, 20.0)
        states = {"camera": np.arange(1000.0, 3001.0, 200.0), "ir": np.arange(900.0, 1501.0, 100.0)}
        return {
            name: GroundTruth(commands, self.state_velocity(commands), points, self.mean_reading(points, name),
                              self.state_unit, self.velocity_unit)
            for name, points in states.items()
        }

    def ground_truth(self) -> GroundTruth:
        """The camera's (the first sensor's) :class:`GroundTruth`."""
        return self.ground_truths()["camera"]

    # ---- simulation ------------------------------------------------------
    def simulate(self, duration: float, seed, *, engine: str = "auto") -> Log:
        """``duration`` seconds: the Aibo's run, and the IR's readings on its own clock.

        Parameters
        ----------
        duration : float
        seed : int, SeedSequence or Generator
            Draws two seeds, the Aibo's run's and the IR's; the same seed gives a bit-identical log.
        engine : {"auto", "compiled", "python"}
            The Aibo's simulation engine (the same log either way).

        Returns
        -------
        Log
            Sensors ``camera`` and ``ir``; ``state`` the true distance at every event.
        """
        rng = as_generator(seed)
        run_seed, ir_seed = (int(s) for s in rng.integers(0, 2**63 - 1, size=2))
        run = self.aibo.simulate(duration, run_seed, engine=engine)
        ir_rng = np.random.default_rng(ir_seed)
        times = []
        t = float(run.t[0]) + self.ir_interval * ir_rng.uniform()  # its own phase
        while t <= run.t[-1]:
            times.append(t)
            t += self.ir_interval * (1.0 + self.ir_jitter * (2.0 * ir_rng.uniform() - 1.0))
        times = np.array(times)
        distance = np.interp(times, run.t, run.state)
        noisy = self.ir_voltage(distance) + self.ir_noise * ir_rng.standard_normal(times.size)
        voltage = self.ir_step * np.round(noisy / self.ir_step)
        low, high = self.ir_range
        seen = (distance >= low) & (distance <= high)
        times, distance, voltage = times[seen], distance[seen], voltage[seen]
        # merge: the run's rows, then the IR's (an IR reading at a run row's very time joins that row)
        at_row = np.searchsorted(run.t, times)
        same = (at_row < len(run)) & (run.t[np.minimum(at_row, len(run) - 1)] == times)
        n = len(run) + int(np.count_nonzero(~same))
        order = np.argsort(np.concatenate((run.t, times[~same])), kind="stable")
        t_all = np.concatenate((run.t, times[~same]))[order]
        command = np.concatenate((run.command, np.full(n - len(run), np.nan)))[order]
        camera = np.concatenate((run.observation, np.full(n - len(run), np.nan)))[order]
        state = np.concatenate((run.state, distance[~same]))[order]
        ir_column = np.full(len(run), np.nan)
        ir_column[at_row[same]] = voltage[same]
        ir = np.concatenate((ir_column, voltage[~same]))[order]
        return Log(t_all, command, state=state, sensors={"camera": camera, "ir": ir})
