"""Domain simulators: each emits the :class:`~asami_prob.Log` a robot would record and holds its ground truth.

Public names: :class:`Domain` (the protocol), :class:`GroundTruth`,
:class:`Aibo` (the paper's testbed), :class:`Temperature` (a Peltier-driven
heater block read by an NTC thermistor), :class:`Throttle` (an electric cart
read by a wheel encoder's pulse period), :class:`Tank` (a pumped water tank
draining through an outlet, read by a pressure sensor), the policies
:class:`BackAndForth`, :class:`Constant`, :class:`RandomLevels`, :class:`Ramp`,
:class:`RandomMachine` and :func:`random_machine` (a whole random 1-D plant from a seed),
:func:`get_domain`; :class:`TwoSensorAibo` (the Aibo with an IR ranger too: a log of two sensors,
not in ``DOMAINS``, whose estimators learn one sensor).
"""

from .aibo import Aibo
from .base import Domain, GroundTruth, as_generator
from .policy import BackAndForth, Constant, Policy, Ramp, RandomLevels
from . import plant
from .random_machine import RandomMachine, random_machine
from .tank import Tank
from .temperature import Temperature
from .throttle import Throttle
from .two_sensor_aibo import TwoSensorAibo

DOMAINS = {"aibo": Aibo, "temperature": Temperature, "throttle": Throttle, "tank": Tank}


def get_domain(name: str) -> Domain:
    """A domain simulator with its default settings, by name (``"aibo"``, ``"temperature"``, ``"throttle"``, ``"tank"``)."""
    try:
        return DOMAINS[name]()
    except KeyError:
        raise ValueError(f"unknown domain {name!r}; known: {sorted(DOMAINS)}") from None


__all__ = [
    "Domain",
    "GroundTruth",
    "Aibo",
    "Temperature",
    "Throttle",
    "Tank",
    "TwoSensorAibo",
    "RandomMachine",
    "random_machine",
    "BackAndForth",
    "Constant",
    "RandomLevels",
    "Ramp",
    "Policy",
    "as_generator",
    "get_domain",
    "DOMAINS",
]
