"""Bases from their short text form (``"poly:3"``, ``"auto"``, ``"rbf:9"``), wherever a basis is taken.

The command line, the sweep files and the estimators' constructors all accept the same strings:

* ``poly:D`` (or ``polynomial:D``): :class:`~asami_prob.models.Polynomial` of degree D;
* ``auto`` or ``auto:D``: :class:`~asami_prob.models.AutoPolynomial`, degree selection up to D
  (default 7);
* ``rbf:N``: :class:`~asami_prob.models.RBF` with N centres.

Sizes are bounded (``MAX_DEGREE``, ``MAX_CENTRES``): a basis of 10^5 functions would allocate
tens of gigabytes before its first use.
"""

from __future__ import annotations

import argparse

from .bases import RBF, Polynomial
from .selection import AutoPolynomial

__all__ = ["parse_basis", "as_basis", "BasisSpecError", "MAX_DEGREE", "MAX_CENTRES"]

#: The largest polynomial degree and RBF size a basis string may ask for.
MAX_DEGREE, MAX_CENTRES = 200, 1000


class BasisSpecError(ValueError, argparse.ArgumentTypeError):
    """A basis string that names no basis (a ValueError; argparse shows its message as it is)."""


def parse_basis(text: str):
    """A basis from its text form: ``poly:D``, ``auto`` or ``auto:D`` (degree selection up to D,
    default 7), ``rbf:N``.

    Raises
    ------
    BasisSpecError
        For anything else, or a size out of range (a ValueError).

    Examples
    --------
    >>> parse_basis("poly:3"), parse_basis("rbf:9").n_centers, parse_basis("auto").max_degree
    (Polynomial(degree=3, domain=None), 9, 7)
    """
    if not isinstance(text, str):
        raise BasisSpecError(f"a basis string must be a str like 'poly:3', got {text!r} ({type(text).__name__})")
    kind, _, size = text.strip().partition(":")
    limits = {"poly": MAX_DEGREE, "polynomial": MAX_DEGREE, "auto": MAX_DEGREE, "rbf": MAX_CENTRES}
    if kind not in limits or (not size and kind != "auto"):
        raise BasisSpecError(f"bad basis {text!r}: use poly:DEGREE, auto[:MAX_DEGREE] or rbf:CENTRES")
    try:
        n = int(size) if size else 7
    except ValueError:
        raise BasisSpecError(f"bad basis {text!r}: {size!r} is not a whole number") from None
    if not 1 <= n <= limits[kind]:
        raise BasisSpecError(f"bad basis {text!r}: the size must lie in 1..{limits[kind]}, got {n}")
    try:
        if kind == "auto":
            return AutoPolynomial(max_degree=n)
        return RBF(n) if kind == "rbf" else Polynomial(n)
    except ValueError as exc:
        raise BasisSpecError(f"bad basis {text!r}: {exc}") from None


def as_basis(value, name: str, none: bool = False):
    """``value`` as a basis: a basis object as it is, a basis string parsed (:func:`parse_basis`).

    Raises
    ------
    TypeError
        For anything else, naming the parameter ``name`` (None too, unless ``none``).
    ValueError
        For a bad basis string, naming the parameter.
    """
    if value is None and none:
        return None
    if isinstance(value, str):
        try:
            return parse_basis(value)
        except BasisSpecError as exc:
            raise ValueError(f"{name}: {exc}") from None
    if callable(getattr(value, "features", None)) and hasattr(value, "n_features"):
        return value
    raise TypeError(f"{name} must be a basis (e.g. Polynomial(3)) or a basis string like 'poly:3', 'auto', "
                    f"'rbf:9'; got {value!r} ({type(value).__name__})")
