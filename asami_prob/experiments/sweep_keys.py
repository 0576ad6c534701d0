"""Sweep keys: what a configuration, a domain and a seed mean, as stable strings.

A trial is stored under a key (``KEY_COLUMNS`` of the store) and a rerun skips
the trials whose key is already there, so the key must be the same in every
run of the same sweep, in every process, on every machine. ``repr`` is not:
the default ``repr`` of a function or an object holds its memory address
(``<function f at 0x7f...>``), which changes from run to run. :func:`describe`
writes a value from what it means instead:

- numbers, strings, None and booleans by their ``repr``; numpy scalars as the
  Python number they hold; arrays by their values and dtype (never
  summarised with ``...``); lists, tuples and dicts element by element (dict
  keys sorted);
- an estimator (anything with ``get_params``) and a dataclass as
  ``Name(parameter=..., ...)``, each value described in turn: the same text as
  their ``repr`` when nothing in it holds an address, so stores written before
  keep resuming;
- a named function or class by its qualified name (``module.name``), a
  ``functools.partial`` by its function and arguments, a bound method by its
  object and name;
- any other object by its ``repr`` when that holds no address, else by its
  class and attributes.

An unnamed ``lambda`` and a function defined inside another function have no
stable name (and the second may close over values that differ between
runs): they are refused with a message saying how to name them.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import re

import numpy as np

__all__ = ["describe", "settings_key", "seed_key", "UnstableKeyError"]

#: ``at 0x7f3a...``: the memory address in a default repr.
_ADDRESS = re.compile(r"\bat 0x[0-9a-fA-F]+")

#: How deep a value may nest before it is refused (a configuration is a few levels deep).
MAX_DEPTH = 30


class UnstableKeyError(ValueError):
    """A configuration value with no stable description (an unnamed lambda, an address-only object).

    Examples
    --------
    >>> issubclass(UnstableKeyError, ValueError)
    True
    """


def seed_key(seed) -> str:
    """A stable string for a trial seed: the integer, or ``"ENTROPY/SPAWN.KEY"`` of a SeedSequence.

    Examples
    --------
    >>> seed_key(7), seed_key(np.random.SeedSequence(0).spawn(3)[2])
    ('7', '0/2')
    """
    if isinstance(seed, np.random.SeedSequence):
        return f"{seed.entropy}/{'.'.join(str(k) for k in seed.spawn_key)}"
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return str(int(seed))
    raise TypeError(f"a seed must be an integer or a numpy SeedSequence, got {seed!r}")


def _function(value, where: str) -> str:
    qualname = getattr(value, "__qualname__", None) or getattr(value, "__name__", None)
    if qualname is None:
        raise UnstableKeyError(f"{where}: {value!r} has no name to key a trial by")
    if "<lambda>" in qualname:
        raise UnstableKeyError(
            f"{where} is an unnamed lambda, which has no stable name to store its trials under: define it "
            f"with def at module level (def my_a0(c): return ...) and pass my_a0 (or a functools.partial of it)"
        )
    if "<locals>" in qualname:
        raise UnstableKeyError(
            f"{where} is {qualname}, a function defined inside another function, which has no stable name "
            f"(and may close over values): define it with def at module level and pass that"
        )
    module = getattr(value, "__module__", None)
    return f"{module}.{qualname}" if module else qualname


def describe(value, where: str = "value", _depth: int = 0) -> str:
    """A stable string for a configuration value (see the module's docstring).

    Parameters
    ----------
    value : object
    where : str
        What the value is, for the error message (``"configuration 'c': a0"``).

    Raises
    ------
    UnstableKeyError
        For an unnamed lambda, a local function, an object whose only description is its address,
        or a value nested deeper than ``MAX_DEPTH``.

    Examples
    --------
    >>> import functools, math
    >>> describe(functools.partial(math.copysign, 2.0)), describe({"b": np.float64(0.5), "a": (1,)})
    ('functools.partial(math.copysign, 2.0)', "{'a': (1,), 'b': 0.5}")
    >>> try:
    ...     describe(lambda c: c, "a0")
    ... except UnstableKeyError as exc:
    ...     print(str(exc)[:24])
    a0 is an unnamed lambda,
    """
    if _depth > MAX_DEPTH:
        raise UnstableKeyError(f"{where} is nested more than {MAX_DEPTH} levels deep")
    d = _depth + 1
    if isinstance(value, np.generic):  # before float: np.float64 is one
        return repr(value.item())
    if value is None or isinstance(value, (bool, str, int, float, complex)):
        return repr(value)
    if isinstance(value, np.ndarray):
        return f"array({value.tolist()!r}, dtype='{value.dtype.str}')"
    if isinstance(value, list):
        return "[" + ", ".join(describe(v, where, d) for v in value) + "]"
    if isinstance(value, tuple) and not hasattr(value, "_fields"):
        items = [describe(v, where, d) for v in value]
        return "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"
    if isinstance(value, dict):
        items = sorted((describe(k, where, d), describe(v, where, d)) for k, v in value.items())
        return "{" + ", ".join(f"{k}: {v}" for k, v in items) + "}"
    if isinstance(value, (set, frozenset)):
        return "{" + ", ".join(sorted(describe(v, where, d) for v in value)) + "}"
    if isinstance(value, functools.partial):
        parts = [describe(value.func, where, d)] + [describe(a, where, d) for a in value.args]
        parts += [f"{k}={describe(v, where, d)}" for k, v in sorted(value.keywords.items())]
        return f"functools.partial({', '.join(parts)})"
    if isinstance(value, type) or inspect.isfunction(value) or inspect.isbuiltin(value):
        return _function(value, where)
    if inspect.ismethod(value):
        return f"{describe(value.__self__, where, d)}.{value.__name__}"
    if hasattr(type(value), "get_params"):
        params = value.get_params()
        return f"{type(value).__name__}(" + ", ".join(
            f"{k}={describe(v, f'{where}: {k}', d)}" for k, v in params.items()) + ")"
    if dataclasses.is_dataclass(value):
        fields = [f for f in dataclasses.fields(value) if f.repr]
        return f"{type(value).__name__}(" + ", ".join(
            f"{f.name}={describe(getattr(value, f.name), f'{where}: {f.name}', d)}" for f in fields) + ")"
    text = repr(value)
    if not _ADDRESS.search(text):
        return text
    attributes = getattr(value, "__dict__", None)
    if attributes is None:
        raise UnstableKeyError(
            f"{where}: {type(value).__name__} has no stable description (its repr holds a memory address "
            f"and it has no attributes): give its class a __repr__ that says what it is"
        )
    name = _function(type(value), where)
    return f"{name}(" + ", ".join(
        f"{k}={describe(v, f'{where}: {k}', d)}" for k, v in sorted(attributes.items())) + ")"


def settings_key(prototype, label: str) -> str:
    """The ``settings`` key of a configuration: ``Name(parameter=..., ...)`` of its estimator.

    The same text as ``repr(prototype)`` where no parameter's repr holds an address.

    Raises
    ------
    UnstableKeyError
        Naming the configuration and the parameter with no stable description.
    """
    return describe(prototype, f"configuration {label!r}")


def params_key(prototype, label: str) -> dict:
    """``{name: describe(value)}`` of the prototype's parameters (the ``params`` column, before JSON)."""
    return {k: describe(v, f"configuration {label!r}: {k}") for k, v in prototype.get_params().items()}
