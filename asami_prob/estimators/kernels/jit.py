"""The engines' contract: a step is written once, as a plain function, and run two ways.

Every numerical step of an estimator (a regression update, a Kalman predict, a measurement
update, the noise tuning, the clock, ...) is a plain Python function over one float64 state
vector (:func:`allocate` lays it out: named scalar slots, then the arrays). :func:`step`
hands it to numba, which compiles it on first use for the compiled engine; :func:`readable`
gives back the same function uncompiled, every step it calls uncompiled too, for the
readable engine (``engine="python"``: a debugger steps through it line by line). The two
engines differ only in being compiled.

Compilation is cached on disk where numba finds a writable place (``NUMBA_CACHE_DIR``, the
package's ``__pycache__``, the user's cache); where it finds none, the steps compile in
memory, with one :class:`CacheWarning`, rather than fail.
"""

from __future__ import annotations

import types

import numpy as np
from numba.core.dispatcher import Dispatcher

from ...compiling import CacheWarning, cached_njit

__all__ = ["step", "readable", "allocate", "vec", "mat", "view", "plain", "CacheWarning", "ARRAY_SLOTS"]


def step(fn=None, *, inline: bool = False):
    """``fn`` as a compiled step (numba, cached on disk where it can be, numpy's error model).

    ``inline=True`` for a small helper called with constant slot numbers: numba would otherwise
    compile one specialisation per constant (its literal typing); inlined, it compiles none.
    A step is compiled once, lazily, on its first call (a kernel's first use). Without a
    writable cache it compiles in memory (:func:`asami_prob.compiling.cached_njit`).
    """
    if fn is None:
        return lambda f: step(f, inline=inline)
    options = dict(error_model="numpy", inline="always") if inline else dict(error_model="numpy")
    return cached_njit(fn, **options)


_readable: dict[int, types.FunctionType] = {}
_namespaces: dict[str, dict] = {}


def readable(compiled):
    """The uncompiled twin of a step: its own source, calling the uncompiled twins of its steps."""
    if not isinstance(compiled, Dispatcher):
        return compiled
    found = _readable.get(id(compiled))
    if found is None:
        source = compiled.py_func
        found = types.FunctionType(source.__code__, _namespace(source.__globals__), source.__name__,
                                   source.__defaults__, source.__closure__)
        _readable[id(compiled)] = found
    return found


def _namespace(module_globals: dict) -> dict:
    """A module's globals with each compiled step replaced by its uncompiled twin (built lazily)."""
    name = module_globals["__name__"]
    namespace = _namespaces.get(name)
    if namespace is None:
        namespace = _namespaces[name] = dict(module_globals)
        for key, value in module_globals.items():
            if isinstance(value, Dispatcher):
                namespace[key] = readable(value)
    return namespace


#: Header slots an array takes: its offset in the vector, its rows, its columns (-1: a vector).
ARRAY_SLOTS = 3


def allocate(header: int, slots: tuple[int, ...], shapes: tuple) -> np.ndarray:
    """One float64 vector: ``header`` scalar slots (zero), then one array per shape.

    The offset and shape of array ``k`` go in ``st[slots[k] : slots[k] + 3]``, so that a step
    finds it from the vector alone (:func:`vec`, :func:`mat`).
    """
    sizes = [int(np.prod(shape)) for shape in shapes]
    st = np.zeros(header + sum(sizes))
    offset = header
    for slot, shape, size in zip(slots, shapes, sizes):
        st[slot] = offset
        st[slot + 1] = shape[0]
        st[slot + 2] = shape[1] if len(shape) > 1 else -1
        offset += size
    return st


@step(inline=True)
def vec(st, slot):
    """The vector whose offset and length are in ``st[slot], st[slot + 1]`` (a view)."""
    start = int(st[slot])
    return st[start : start + int(st[slot + 1])]


@step(inline=True)
def mat(st, slot):
    """The matrix whose offset and shape are in ``st[slot : slot + 3]`` (a view)."""
    start, rows, cols = int(st[slot]), int(st[slot + 1]), int(st[slot + 2])
    return st[start : start + rows * cols].reshape((rows, cols))


def plain(values) -> np.ndarray:
    """A C-contiguous, writable float64 copy where needed: every call then hits one compiled specialisation."""
    values = np.asarray(values)
    if values.dtype == np.float64 and values.flags.c_contiguous and values.flags.writeable:
        return values
    return np.array(values, dtype=np.float64, order="C")


def view(st: np.ndarray, slot: int) -> np.ndarray:
    """From Python: the array whose header slots start at ``slot`` (a vector or a matrix view)."""
    start, rows, cols = int(st[slot]), int(st[slot + 1]), int(st[slot + 2])
    if cols < 0:
        return st[start : start + rows]
    return st[start : start + rows * cols].reshape(rows, cols)
