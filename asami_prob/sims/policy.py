"""Exploration policies: how a robot chooses commands from raw readings alone (Section 5.1)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["BackAndForth", "Constant", "Policy"]


class Policy(Protocol):
    """How a simulated robot picks commands, from raw readings only.

    Attributes
    ----------
    hold : float
        Seconds a drawn command is held before the next draw.

    Methods
    -------
    draw(direction, rng)
        A new command for the current direction (+1 or -1).
    turn(direction, reading)
        The direction after seeing a raw reading.
    """

    hold: float

    def draw(self, direction: int, rng: np.random.Generator) -> float: ...

    def turn(self, direction: int, reading: float) -> int: ...


@dataclass(frozen=True)
class Constant:
    """One command, held for the whole run (Section 3.2's constant action, Figure 7a).

    Examples
    --------
    >>> Constant(250.0).draw(-1, np.random.default_rng(0)), Constant(250.0).turn(1, 99.0)
    (250.0, 1)
    """

    command: float
    hold: float = math.inf

    def draw(self, direction: int, rng: np.random.Generator) -> float:
        return float(self.command)

    def turn(self, direction: int, reading: float) -> int:
        return direction


@dataclass(frozen=True)
class BackAndForth:
    """The paper's exploration policy: random commands, back and forth between two reading thresholds.

    While going in the positive direction the robot picks a command uniformly
    in ``[0, max_command]``, in the negative direction in
    ``[-max_command, 0]``; each is held ``hold`` seconds. It turns round when
    a raw reading crosses a threshold: with ``positive_raises_reading`` true
    (the Aibo: walking forwards makes the beacon look bigger), a reading at or
    above ``high_reading`` while going positive turns it negative, and one at
    or below ``low_reading`` while going negative turns it positive.

    The policy sees only raw readings: never the state, never a model.

    Parameters
    ----------
    low_reading, high_reading : float
        The reading thresholds, ``low_reading < high_reading``.
    max_command : float
        Commands lie in ``[-max_command, max_command]``.
    hold : float
        Seconds each random command is held.
    positive_raises_reading : bool
        Whether positive commands move the state towards higher readings.

    Examples
    --------
    >>> policy = BackAndForth(low_reading=17.0, high_reading=53.0)
    >>> policy.turn(+1, 54.0), policy.turn(+1, 40.0), policy.turn(-1, 16.0)
    (-1, 1, 1)
    >>> 0.0 <= policy.draw(+1, np.random.default_rng(0)) <= 300.0
    True
    """

    low_reading: float
    high_reading: float
    max_command: float = 300.0
    hold: float = 3.0
    positive_raises_reading: bool = True

    def __post_init__(self):
        if not self.low_reading < self.high_reading:
            raise ValueError("need low_reading < high_reading")
        if not (self.max_command > 0 and self.hold > 0):
            raise ValueError("max_command and hold must be positive")

    def draw(self, direction: int, rng: np.random.Generator) -> float:
        """A random command in the given direction (+1 or -1)."""
        return direction * self.max_command * rng.uniform()

    def turn(self, direction: int, reading: float) -> int:
        """The direction to go after seeing ``reading`` while going ``direction``."""
        if math.isnan(reading):
            return direction
        raise_dir = 1 if self.positive_raises_reading else -1
        if direction == raise_dir and reading >= self.high_reading:
            return -raise_dir
        if direction == -raise_dir and reading <= self.low_reading:
            return raise_dir
        return direction
