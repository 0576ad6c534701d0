"""Sweep files: the TOML form of ``asami-prob sweep``, read and checked before any trial runs.

The schema is documented in ``docs/sweep_file.md``. Every error is a
``ValueError`` that names the key (``seeds``, ``configuration 'x': sensor``)
and says what it takes; nothing is run, allocated or stored before the whole
file has been checked.
"""

from __future__ import annotations

import functools
import math
import os
import stat

from .sweep_core import Sweep

__all__ = ["ESTIMATORS", "MAX_BASIS_SIZE", "MAX_FILE_BYTES", "MAX_SEEDS", "check_basis", "configuration_factory",
           "sweep_from_config", "load_config"]

#: Estimator names of a configuration file.
ESTIMATORS = ("classic", "kalman", "scalar-fused")

#: The largest basis (features, or the maximum degree of ``auto``) a sweep file or the command line
#: accepts: a model's covariance grows with its square (``poly:100000`` would want 75 GiB).
MAX_BASIS_SIZE = 200

#: The largest sweep file read (a sweep file is a few dozen lines).
MAX_FILE_BYTES = 1 << 20

#: The most trials per configuration and domain (``seeds``).
MAX_SEEDS = 10**9

#: How deeply a value in a sweep file may nest (a domain table holding a policy table is two).
MAX_NESTING = 6

_TOP_LEVEL = {"configuration", "domains", "seeds", "seed", "duration", "snapshots"}

_BASIS_FORMS = 'a basis string: "poly:D", "auto", "auto:D" or "rbf:N"'


def _parse_basis(text: str):
    from ..models.spec import parse_basis

    return parse_basis(text)


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _kind(value) -> str:
    """What a TOML value is, in the file's words."""
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"the string {value!r}"
    return f"{type(value).__name__} {value!r}"


def _check_nesting(value, where: str, depth: int = 0) -> None:
    if depth > MAX_NESTING:
        raise ValueError(f"{where}: nested more than {MAX_NESTING} levels deep")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_nesting(v, f"{where}.{k}", depth + 1)
    elif isinstance(value, list):
        for v in value:
            _check_nesting(v, where, depth + 1)


def check_basis(basis, where: str):
    """``basis``, if its size is at most ``MAX_BASIS_SIZE``; ValueError naming ``where`` if not."""
    size = max(int(getattr(basis, "n_features", 0) or 0), int(getattr(basis, "max_degree", 0) or 0))
    if size > MAX_BASIS_SIZE:
        raise ValueError(f"{where}: {basis!r} has {size} features, more than the {MAX_BASIS_SIZE} allowed")
    return basis


def _estimator_class(name, where: str):
    from ..estimators import ClassicASAMI, KalmanASAMI, ScalarFusedASAMI

    classes = {"classic": ClassicASAMI, "kalman": KalmanASAMI, "scalar-fused": ScalarFusedASAMI}
    if not isinstance(name, str) or name not in classes:
        raise ValueError(f"{where}: estimator: unknown estimator {name!r}; use one of {', '.join(ESTIMATORS)}")
    return classes[name]


def configuration_factory(table: dict, where: str = "configuration"):
    """(label, factory) of one ``[[configuration]]`` table: ``label``, ``estimator``, ``sensor``,
    ``action`` (bases as on the command line: ``poly:3``), ``drift`` and any constructor setting.

    Raises
    ------
    ValueError
        For a missing label, an unknown estimator or setting, a bad basis or a bad value, naming it.
    """
    table = dict(table)
    label = table.pop("label", None)
    if not isinstance(label, str) or not label:
        raise ValueError(f"{where}: label: needs a label = \"...\" (a non-empty string)")
    where = f"configuration {label!r}"
    cls = _estimator_class(table.pop("estimator", "classic"), where)
    for name, value in table.items():
        _check_nesting(value, f"{where}: {name}", 1)
    for name in ("sensor", "action", "drift"):
        if name in table:
            if not isinstance(table[name], str):
                raise ValueError(f"{where}: {name}: needs {_BASIS_FORMS}, got {_kind(table[name])}")
            try:
                table[name] = check_basis(_parse_basis(table[name]), f"{where}: {name}")
            except ValueError:
                raise
            except Exception as exc:  # argparse.ArgumentTypeError is no ValueError
                raise ValueError(f"{where}: {name}: {exc}") from None
    table.setdefault("sensor", _parse_basis("poly:3"))
    table.setdefault("action", _parse_basis("poly:4"))
    valid = cls._param_names()
    unknown = sorted(set(table) - set(valid))
    if unknown:
        raise ValueError(f"{where}: {cls.__name__} has no setting {', '.join(map(repr, unknown))}; "
                         f"its settings: {', '.join(valid)}")
    _check_types(cls, table, where)
    factory = functools.partial(cls, **table)
    try:  # validate the settings now, not in a worker: reset() checks them
        factory().reset(observation_domain=(0.0, 1.0), command_domain=(-1.0, 1.0))
    except (ValueError, TypeError, AttributeError, KeyError, IndexError, ArithmeticError) as exc:
        raise ValueError(f"{where}: {exc}") from None
    return label, factory


def _check_types(cls, table: dict, where: str) -> None:
    """A number where the estimator's default is a number, a boolean where it is one: TOML has the types,
    so ``gamma = "0.9"`` or ``robust = 1`` is a mistake in the file, refused by name."""
    import inspect

    defaults = {name: p.default for name, p in inspect.signature(cls.__init__).parameters.items()}
    for name, value in table.items():
        default = defaults.get(name, inspect.Parameter.empty)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise ValueError(f"{where}: {name}: needs true or false, got {_kind(value)}")
        elif _is_number(default) and not _is_number(value):
            raise ValueError(f"{where}: {name}: needs a number, got {_kind(value)}")


def _domains(value):
    if not isinstance(value, list) or not value:
        raise ValueError(f'domains: needs a list of domains, e.g. domains = ["aibo"], got {_kind(value)}')
    for i, domain in enumerate(value):
        if isinstance(domain, dict):
            if not isinstance(domain.get("name"), str):
                raise ValueError(f"domains[{i}]: a domain table needs name = \"...\" (a string)")
            _check_nesting(domain, f"domains[{i}]", 1)
        elif not isinstance(domain, str):
            raise ValueError(f"domains[{i}]: needs a domain name or a table {{name = ...}}, got {_kind(domain)}")
    return value


def _seeds(value):
    if _is_int(value):
        if not 1 <= value <= MAX_SEEDS:
            raise ValueError(f"seeds: a count must lie in 1..{MAX_SEEDS}, got {value}")
        return value
    if isinstance(value, list) and value:
        for i, s in enumerate(value):
            if not _is_int(s) or s < 0:
                raise ValueError(f"seeds[{i}]: a seed is a non-negative integer, got {_kind(s)}")
        if len(set(value)) != len(value):
            raise ValueError(f"seeds: the seeds must be distinct, got {value}")
        return value
    raise ValueError(f"seeds: needs a count (a positive integer) or a list of non-negative integers, got {_kind(value)}")


def sweep_from_config(config: dict) -> Sweep:
    """A :class:`Sweep` from a parsed configuration (the TOML form of ``asami-prob sweep``)::

        domains = ["aibo", "temperature"]   # or tables {name = "temperature", state_dependent = true}
        seeds = 20                          # a count (master seed `seed`, default 0) or a list of integers
        duration = 60.0                     # optional: default each domain's trial length
        snapshots = 15                      # an integer count per trial, or an interval in seconds (float)

        [[configuration]]
        label = "classic"
        estimator = "classic"               # classic | kalman | scalar-fused
        sensor = "poly:3"
        action = "poly:4"
        a0 = "identity"                     # any constructor setting

    Every key is checked (see ``docs/sweep_file.md``) before any estimator is built or trial run.

    Raises
    ------
    ValueError
        Naming the key at fault and what it takes.
    """
    if not isinstance(config, dict):
        raise ValueError(f"a sweep configuration is a table, got {_kind(config)}")
    unknown = sorted(set(config) - _TOP_LEVEL)
    if unknown:
        raise ValueError(f"unknown key {', '.join(map(repr, unknown))}; known: {', '.join(sorted(_TOP_LEVEL))}")
    tables = config.get("configuration")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise ValueError("configuration: needs at least one [[configuration]] table")
    domains = _domains(config.get("domains"))
    seeds = _seeds(config.get("seeds", 10))
    seed = config.get("seed", 0)
    if not _is_int(seed) or seed < 0:
        raise ValueError(f"seed: the master seed is a non-negative integer, got {_kind(seed)}")
    duration = config.get("duration")
    if duration is not None and any(isinstance(d, dict) and d.get("name") == "random" for d in domains):
        raise ValueError("duration: random machines run their own drawn log length, each in its own time unit; "
                         "leave duration out of a sweep file with a random domain")
    if duration is not None and not (_is_number(duration) and math.isfinite(duration) and 0 < duration <= 1e7):
        raise ValueError(f"duration: needs a positive number of seconds (at most 1e7), got {_kind(duration)}")
    snapshots = config.get("snapshots", 15)
    if not (_is_number(snapshots) and math.isfinite(snapshots) and snapshots > 0) \
            or (_is_int(snapshots) and snapshots > 10**6):
        raise ValueError(f"snapshots: needs a count per trial (an integer, 1 to 10^6) or an interval in seconds "
                         f"(a float), got {_kind(snapshots)}")
    configurations = [configuration_factory(t, f"configuration {i + 1}") for i, t in enumerate(tables)]
    try:
        return Sweep(configurations, domains, seeds=seeds, seed=seed,
                     duration=float(duration) if duration is not None else None, snapshots=snapshots)
    except TypeError as exc:
        raise ValueError(str(exc)) from None


def _read(path) -> bytes:
    """The bytes of a regular file of at most ``MAX_FILE_BYTES`` (a FIFO or a device is refused unread)."""
    with open(path, "rb", opener=lambda p, flags: os.open(p, flags | os.O_NONBLOCK)) as handle:
        info = os.fstat(handle.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise ValueError("not a regular file")
        if info.st_size > MAX_FILE_BYTES:
            raise ValueError(f"{info.st_size} bytes, more than the {MAX_FILE_BYTES} a sweep file may have")
        return handle.read(MAX_FILE_BYTES + 1)


def load_config(path) -> Sweep:
    """A :class:`Sweep` from a TOML file (see :func:`sweep_from_config`); ValueError naming the file."""
    import tomllib

    try:
        data = _read(path)
        config = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: bad TOML: {exc}") from None
    except RecursionError:
        raise ValueError(f"{path}: bad TOML: nested too deep to read") from None
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    try:
        return sweep_from_config(config)
    except RecursionError:
        raise ValueError(f"{path}: nested too deep") from None
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
