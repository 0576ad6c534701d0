"""Exploration policies: how a robot chooses commands from raw readings alone (Section 5.1).

The policies' rules (a draw, a ramp's next command, a turn at a threshold) are plain functions
here, written once: the policies' methods call them, and :mod:`.compiled` compiles the very same
functions for its kernel (:data:`FUNCTIONS`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["BackAndForth", "Constant", "Policy", "RandomLevels", "Ramp", "next_command", "directed_draw", "level_draw",
           "ramp_command", "threshold_turn", "FUNCTIONS"]


# ---- the rules, one source for both loops ---------------------------------------------------
def directed_draw(direction, max_command, rng):
    """A command uniform in [0, max_command] in the direction (+1 or -1): one uniform draw."""
    return direction * max_command * rng.uniform()


def level_draw(low_command, high_command, rng):
    """A level uniform in [low_command, high_command]: one uniform draw."""
    return low_command + (high_command - low_command) * rng.uniform()


def ramp_command(previous, direction, step, max_command):
    """The command after ``previous`` going ``direction``: one step further, or the first step after a turn."""
    if previous * direction > 0.0:
        return direction * min(abs(previous) + step, max_command)
    return direction * min(step, max_command)


def threshold_turn(direction, reading, low_reading, high_reading, raise_dir):
    """The direction after ``reading`` while going ``direction``: turned at a threshold crossed.

    ``raise_dir`` is the direction that raises the reading (+1 or -1); a NaN reading (no
    reading) turns nothing.
    """
    if math.isnan(reading):
        return direction
    if direction == raise_dir and reading >= high_reading:
        return -raise_dir
    if direction == -raise_dir and reading <= low_reading:
        return raise_dir
    return direction


#: The functions :mod:`.compiled` compiles.
FUNCTIONS = ("directed_draw", "level_draw", "ramp_command", "threshold_turn")


def _check_thresholds(policy, positive: tuple[str, ...]) -> None:
    """``low_reading < high_reading`` and the named settings positive (:class:`BackAndForth`, :class:`Ramp`)."""
    if not policy.low_reading < policy.high_reading:
        raise ValueError("need low_reading < high_reading")
    if not all(getattr(policy, name) > 0 for name in positive):
        raise ValueError(f"{', '.join(positive[:-1])} and {positive[-1]} must be positive")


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
        _check_thresholds(self, ("max_command", "hold"))

    def draw(self, direction: int, rng: np.random.Generator) -> float:
        """A random command in the given direction (+1 or -1): :func:`directed_draw`."""
        return directed_draw(direction, self.max_command, rng)

    def turn(self, direction: int, reading: float) -> int:
        """The direction to go after seeing ``reading`` while going ``direction``: :func:`threshold_turn`."""
        return threshold_turn(direction, reading, self.low_reading, self.high_reading,
                              1 if self.positive_raises_reading else -1)


@dataclass(frozen=True)
class RandomLevels:
    """Random command levels held ``hold`` seconds each, uniform in ``[low_command, high_command]``; never turns.

    For a plant that holds itself in range (a tank draining through an outlet, a block cooling
    to the room): the commands alone explore the states, as a pump driven by a random staircase
    does. The direction is ignored.

    Examples
    --------
    >>> policy = RandomLevels(0.0, 100.0, hold=180.0)
    >>> 0.0 <= policy.draw(+1, np.random.default_rng(0)) <= 100.0, policy.turn(1, 900.0)
    (True, 1)
    """

    low_command: float
    high_command: float
    hold: float = 180.0

    def __post_init__(self):
        if not (math.isfinite(self.low_command) and math.isfinite(self.high_command)
                and self.low_command < self.high_command):
            raise ValueError("RandomLevels needs finite low_command < high_command")
        if not self.hold > 0:
            raise ValueError(f"hold must be positive, got {self.hold!r}")

    def draw(self, direction: int, rng: np.random.Generator) -> float:
        """A level uniform in [low_command, high_command] (one uniform draw): :func:`level_draw`."""
        return level_draw(self.low_command, self.high_command, rng)

    def turn(self, direction: int, reading: float) -> int:
        return direction


@dataclass(frozen=True)
class Ramp:
    """Ramps between two reading thresholds: the command steps by ``step`` every ``hold`` seconds.

    Going in one direction, the command grows in that direction from 0 by ``step`` at each
    draw, up to ``max_command``; at a threshold (as :class:`BackAndForth`) the direction turns
    and the ramp starts again from 0 the other way. No random draws.

    Examples
    --------
    >>> ramp = Ramp(low_reading=100.0, high_reading=900.0, max_command=1.0, hold=0.5, step=0.25)
    >>> [ramp.next_command(c, +1, None) for c in (math.nan, 0.25, 0.75, 1.0, -0.5)]
    [0.25, 0.5, 1.0, 1.0, 0.25]
    """

    low_reading: float
    high_reading: float
    max_command: float = 1.0
    hold: float = 0.5
    step: float = 0.05
    positive_raises_reading: bool = True

    def __post_init__(self):
        _check_thresholds(self, ("max_command", "hold", "step"))

    def draw(self, direction: int, rng: np.random.Generator) -> float:
        """The ramp's first command in ``direction``."""
        return self.next_command(math.nan, direction, rng)

    def next_command(self, previous: float, direction: int, rng) -> float:
        """The command after ``previous`` going ``direction``: :func:`ramp_command`."""
        return ramp_command(previous, direction, self.step, self.max_command)

    turn = BackAndForth.turn  # the same thresholds, the same rule


def next_command(policy, previous: float, direction: int, rng: np.random.Generator) -> float:
    """The policy's next command: ``policy.next_command(previous, direction, rng)`` where it has one
    (a policy that follows its last command, :class:`Ramp`), else ``policy.draw(direction, rng)``."""
    follow = getattr(policy, "next_command", None)
    if follow is not None:
        return float(follow(previous, direction, rng))
    return policy.draw(direction, rng)
