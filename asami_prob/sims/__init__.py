"""Domain simulators: each emits the :class:`~asami_prob.Log` a robot would record and holds its ground truth.

Public names: :class:`Domain` (the protocol), :class:`GroundTruth`,
:class:`Aibo`, :class:`BackAndForth`, :func:`get_domain`.
"""

from .aibo import Aibo
from .base import Domain, GroundTruth, as_generator
from .policy import BackAndForth, Constant, Policy

DOMAINS = {"aibo": Aibo}


def get_domain(name: str) -> Domain:
    """A domain simulator with its default settings, by name (``"aibo"``)."""
    try:
        return DOMAINS[name]()
    except KeyError:
        raise ValueError(f"unknown domain {name!r}; known: {sorted(DOMAINS)}") from None


__all__ = ["Domain", "GroundTruth", "Aibo", "BackAndForth", "Constant", "Policy", "as_generator", "get_domain", "DOMAINS"]
