"""Constructor arguments checked at ``reset``: each refusal names the argument, its value and what is accepted."""

from __future__ import annotations

import math
import numbers

__all__ = ["number"]


def number(name: str, value, accepted: str, test=None, none: bool = False):
    """``value`` as a float if it is a real number (not a bool, not a string) passing ``test``.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    accepted : str
        What is accepted, completing "``name`` must ...", e.g. ``"lie in (0, 1]"``.
    test : callable, optional
        A predicate of the float (finite numbers only when omitted).
    none : bool
        Whether None is accepted (returned as None).

    Raises
    ------
    TypeError
        For a value that is not a real number (a string, a bool, None where it is not accepted).
    ValueError
        For a number that fails ``test``.

    Examples
    --------
    >>> number("gamma", 0.99, "lie in (0, 1]", lambda g: 0 < g <= 1)
    0.99
    >>> number("gamma", "0.99", "lie in (0, 1]")
    Traceback (most recent call last):
    ...
    TypeError: gamma must be a number and lie in (0, 1], got '0.99' (str)
    """
    if value is None and none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number and {accepted}, got {value!r} ({type(value).__name__})")
    value = float(value)
    if not (test(value) if test is not None else math.isfinite(value)):
        raise ValueError(f"{name} must {accepted}, got {value!r}")
    return value
