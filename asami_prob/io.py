"""Saving and loading learned models: a documented, versioned JSON format.

:func:`save_models` writes the models of a fitted estimator (the sensor
model S, the action model A and, with the ``drift`` option, the drift model
D), with what is needed to use and interpret them: the estimator and its
settings, the gauge that fixes the state's origin and units, the input
ranges the models were fitted over. :func:`load_models` reads such a file
back into a :class:`LearnedModels`; the models it returns equal the fitted
ones bit for bit (every float is written with the shortest decimal form
that reads back to the same double, as :func:`repr` gives).

File format, version 1
----------------------
A models file is one JSON object (RFC 8259, UTF-8). ``NaN`` and
``Infinity`` are not JSON and appear nowhere: :func:`save_models` refuses a
non-finite number, naming its field, and :func:`load_models` refuses one
(Python's ``json`` would accept them). Members, in the order written::

    {"format": "asami-prob-models", "version": 1, "library_version": "0.1.0",
     "estimator": {"class": ..., "params": {...}},
     "models": {"sensor": MODEL, "action": MODEL[, "drift": MODEL]},
     "gauge": {...}, "units": ..., "domains": {"observation": [lo, hi], "command": [lo, hi]},
     "extra": {...}}

``format`` : string
    Always ``"asami-prob-models"``.
``version`` : integer
    The format version: 1. A change that a reader of an older version would
    misread gets a new version number; this library reads the versions in
    :data:`READABLE_VERSIONS` and refuses the others. Readers ignore members
    they do not know, so members may be added within a version.
``library_version`` : string
    ``asami_prob.__version__`` of the writer (informative).
``estimator`` : object
    ``class`` (string): the estimator's class name, e.g. ``"KalmanASAMI"``.
    ``params`` (object): every constructor argument (``get_params()``) by
    name, each as a VALUE (below).
``models`` : object
    ``sensor`` (MODEL): S, reading to state. ``action`` (MODEL): A, command
    to state velocity (state units per second). ``drift`` (MODEL), present
    only when the estimator was built with a ``drift`` basis: D, state to
    rate (state units per second; its intercept is 0, its level is in A's).
    The states are in the estimator's own units (see ``gauge``), or in the
    user's (see ``units``).
``gauge`` : object
    What fixes the state's origin and units (S and A are learned only up
    to an affine change of the state). KalmanASAMI: ``{"references": [o_1,
    o_2], "span": D}``, the sensor model is pinned at S(o_1) = 0 and
    S(o_2) = D. ClassicASAMI (and its subclasses): ``{"a0": VALUE}``, the
    preset action model whose integral over the ramp-up gives the state its
    units. Any other estimator: ``{}``.
``units`` : VALUE or null
    The estimator's ``units`` parameter, null when it has none or it is
    None: ``[[o_a, w_a], [o_b, w_b]]``, two readings at states known in the
    user's units. With it, the saved models are in those units (states, and
    states per second); the gauge above is still that of the estimator's
    own units, which the two points map from.
``domains`` : object
    ``observation`` and ``command``: each ``[low, high]`` (low < high) or
    null. The ranges of readings and of commands the models were fitted
    over: those of the ``log`` given to :func:`save_models` (null for a
    range that is a single value), or else the domains of the sensor and
    action model bases. Outside them a model extrapolates.
``extra`` : object
    The caller's ``extra``, each member a VALUE; ``{}`` when none was given.

MODEL, a fitted linear-in-parameters model
    ``f(x) = intercept + sum_{j=1..p} coefficients[j-1] * phi_j(x)``, with
    the phi_j of its basis. Members:

    ``basis`` : BASIS, with a domain.
    ``intercept`` : number.
    ``coefficients`` : array of p numbers, p the basis's number of
    features (``degree`` for a polynomial, ``n_centers`` for an rbf).
    ``covariance`` : null, or an array of 1 + p arrays of 1 + p numbers:
    the (symmetric) posterior covariance of [intercept, coefficients]
    (KalmanASAMI's models). The posterior standard deviation at x is
    sqrt(g' C g), g = [1, phi_1(x), ..., phi_p(x)] (the coefficients' part,
    ``coefficient_std``), plus the ``discrepancy`` term where there is one.
    ``discrepancy`` : absent, or (a model with a covariance and a
    discrepancy term, ``KalmanASAMI(bands="discrepancy")``'s) an object
    ``{"level": delta, "references": null or [o_1, o_2], "mean_shape": null
    or b, "local": null or {"basis": BASIS, "intercept": ..., "coefficients":
    [...]}}``: the standard deviation at x is then sqrt(g' C g +
    delta(x)**2 + d(x)**2), delta(x) = delta without references, else
    delta sqrt(b(x) / mean_shape) with b the Brownian bridge's shape tied to
    zero at o_1 and o_2 (:class:`~asami_prob.models.gaussian.PinnedDiscrepancy`),
    and d the local model (zero when null). Added within version 1 (older
    readers ignore it and read the coefficients' part alone). Saving
    computes the term if it was not yet (the embedded richer fit).
    ``power_coefficients`` : null, or (polynomial basis) an array of
    degree + 1 numbers c_0 .. c_d, lowest power first, with
    f(x) = sum_k c_k x**k in the raw input
    (:meth:`~asami_prob.models.LinearModel.to_polynomial`). Informative,
    for software without Legendre polynomials: read the warning there on
    its conditioning; :func:`load_models` checks its shape and uses the
    Legendre form. Null for an rbf basis.

BASIS, a feature map (:mod:`asami_prob.models.bases`)
    ``{"type": "polynomial", "degree": d, "domain": [low, high]}``
        phi_j(x) = P_j(z), j = 1 .. d (d >= 1): the Legendre polynomial of
        degree j (P_0 = 1, P_1 = z, (n + 1) P_{n+1} = (2n + 1) z P_n -
        n P_{n-1}) of z = (2 x - (low + high)) / (high - low), the input
        mapped from the domain onto [-1, 1].
    ``{"type": "rbf", "n_centers": n, "domain": [low, high], "width": w}``
        phi_j(x) = exp(-(x - c_j)**2 / (2 w**2)), j = 1 .. n, centres
        c_j = low + (j - 1) (high - low) / (n - 1) (c_1 = low when n = 1).
        In a model, w is the width in use, always a number; in estimator
        params it may be null, meaning the spacing (high - low) / (n - 1).
    ``{"type": "auto_polynomial", "max_degree": ..., "domain": ..., "criterion": ...,
    "start_degree": ..., "threshold": ..., "min_points": ..., "check_every": ...,
    "n_bins": ..., "min_segment": ...}``
        In estimator params only: the constructor fields of
        :class:`~asami_prob.models.AutoPolynomial`. The models of such an
        estimator have a polynomial basis of the selected degree.

    In estimator params ``domain`` may be null: a basis the estimator gave
    the range of the data.

VALUE, a setting
    null, booleans, numbers and strings as they are; tuples and lists as
    arrays; a basis as BASIS; numpy scalars and arrays as numbers and
    arrays; an object (string keys) and an option object (``Noise``, ``Lag``, ``Forgetting``)
    member by member; a callable (such as a
    function given as ``a0``) as ``{"callable": repr(it)}``. A callable
    cannot be saved: the file records only that it was one and its repr
    (e.g. ``"<function <lambda> at 0x7f...>"``), so an estimator cannot be
    rebuilt from such params without supplying the function again.

Integers (``version``, ``degree``, ``n_centers``, ...) are JSON integers.

Examples
--------
>>> import pathlib, tempfile
>>> from asami_prob.estimators import KalmanASAMI
>>> from asami_prob.models import Polynomial
>>> from asami_prob.sims import Aibo
>>> log = Aibo().simulate(30.0, seed=1)
>>> est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
>>> with tempfile.TemporaryDirectory() as tmp:
...     path = pathlib.Path(tmp) / "aibo-models.json"
...     save_models(path, est, log=log, extra={"robot": "ers7-1"})
...     learned = load_models(path)
>>> readings = np.linspace(16.0, 30.0, 5)
>>> bool(np.array_equal(learned.sensor_model(readings), est.sensor_model(readings)))
True
>>> bool(np.array_equal(learned.action_model.std(readings), est.action_model.std(readings)))
True
>>> learned.estimator["class"], learned.gauge["span"], learned.domains["observation"], learned.extra
('KalmanASAMI', 1.0, (16.0, 30.0), {'robot': 'ers7-1'})
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .estimators.options import _Option
from .models.bases import RBF, Polynomial
from .models.gaussian import GaussianLinearModel, PinnedDiscrepancy
from .models.regressions import LinearModel
from .models.selection import AutoPolynomial
from .version import __version__

__all__ = [
    "save_models",
    "load_models",
    "LearnedModels",
    "ModelFileError",
    "FORMAT",
    "FORMAT_VERSION",
    "READABLE_VERSIONS",
]

#: The value of the ``format`` member.
FORMAT = "asami-prob-models"
#: The version :func:`save_models` writes.
FORMAT_VERSION = 1
#: The versions :func:`load_models` reads.
READABLE_VERSIONS = (1,)

#: The largest models file :func:`load_models` reads (bytes). A file of this library is a few
#: kilobytes (a 200-feature basis with its covariance, about 1 MB).
MAX_BYTES = 16 * 1024 * 1024

#: The deepest nesting of arrays and objects read (a file of this library nests 5 deep; ``extra``
#: and ``params`` may add some).
MAX_DEPTH = 32

#: The most features a basis in a models file may have (a polynomial's degree, an rbf's centres).
MAX_FEATURES = 1000

class ModelFileError(ValueError):
    """A file that cannot be read as a models file.

    Attributes
    ----------
    path : str or None
        The file.
    field : str or None
        The member at fault, dotted from the top (``"models.sensor.coefficients"``).
    """

    def __init__(self, message: str, path=None, field: str | None = None):
        self.path = None if path is None else os.fspath(path)
        self.field = field
        super().__init__(f"{self.path}: {message}" if self.path is not None else message)


@dataclass(frozen=True)
class LearnedModels:
    """The contents of a models file (see the module docstring for each member).

    Attributes
    ----------
    sensor_model, action_model : LinearModel
        :class:`~asami_prob.models.GaussianLinearModel` where a covariance
        was saved.
    drift_model : LinearModel or None
        None when the file has no drift model.
    estimator : dict
        ``{"class": name, "params": {...}}`` as saved (params in their JSON
        form: a basis as a dict, a callable as ``{"callable": repr}``).
    gauge : dict
        As saved; ``references`` as a tuple.
    units : object
        As saved, arrays as tuples; None for null.
    domains : dict
        ``{"observation": (low, high) or None, "command": (low, high) or None}``.
    library_version : str
        The writer's ``asami_prob.__version__``.
    format_version : int
    extra : dict
        The caller's extra data, as saved.
    """

    sensor_model: LinearModel
    action_model: LinearModel
    drift_model: LinearModel | None
    estimator: dict
    gauge: dict
    units: Any
    domains: dict
    library_version: str
    format_version: int
    extra: dict = field(default_factory=dict)


# ---- writing ----------------------------------------------------------------


def save_models(path, estimator, *, log=None, extra=None) -> None:
    """Write the learned models of a fitted estimator to a JSON file (format: the module docstring).

    Parameters
    ----------
    path : str or path-like
        The file to write (replaced whole: it is written next to it and
        renamed, so a failed save leaves no half-written file).
    estimator : ClassicASAMI, KalmanASAMI or another estimator
        Fitted (or run by its streaming methods); its ``sensor_model``,
        ``action_model`` and, if it was built with ``drift=`` a basis,
        ``drift_model`` are saved, with ``get_params()``.
    log : Log or Events, optional
        The data the models were fitted on: its reading and command ranges
        are saved as ``domains`` (default: the domains of the models' bases).
    extra : dict, optional
        Anything else to keep with the models (string keys; values as in
        VALUE), e.g. the robot's name or the date.

    Raises
    ------
    ValueError
        If the estimator has no models yet, a model's basis has no form in
        the format, or a number to be written is not finite (the message
        names the field, e.g. ``models.action.coefficients[2]``).
    TypeError
        For a setting or an extra value with no JSON form.

    Notes
    -----
    A callable setting (a function given as ``a0``) is written as
    ``{"callable": repr(it)}``: the function itself cannot be saved.
    """
    document = _document(estimator, log, extra)
    deep = _nested_deeper_than(document, MAX_DEPTH)
    if deep is not None:
        raise ValueError(f"{deep} is nested more than {MAX_DEPTH} deep: load_models would not read the file")
    text = _dumps(document) + "\n"
    path = Path(path)
    folder = path.parent
    if not folder.is_dir():  # said of the folder, not of the temporary file written in it
        raise FileNotFoundError(f"cannot write {path}: the folder {folder} does not exist")
    if path.is_dir():
        raise IsADirectoryError(f"cannot write {path}: it is a folder")
    temporary = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies
    except PermissionError:
        raise PermissionError(f"cannot write {path}: the folder {folder} is not writable") from None
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def _dumps(value, depth: int = 0) -> str:
    """JSON text: objects one member a line, arrays of numbers on one line (floats by ``repr``)."""
    inner = "  " * (depth + 1)
    if isinstance(value, dict) and value:
        members = [f"{inner}{json.dumps(key)}: {_dumps(v, depth + 1)}" for key, v in value.items()]
        return "{\n" + ",\n".join(members) + "\n" + "  " * depth + "}"
    if isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        items = [inner + _dumps(v, depth + 1) for v in value]
        return "[\n" + ",\n".join(items) + "\n" + "  " * depth + "]"
    if isinstance(value, list):
        return "[" + ", ".join(json.dumps(v, allow_nan=False) for v in value) + "]"
    return json.dumps(value, allow_nan=False)


def _document(estimator, log, extra) -> dict:
    models = {}
    try:
        models["sensor"] = estimator.sensor_model
        models["action"] = estimator.action_model
        if getattr(estimator, "drift", None) is not None:
            models["drift"] = estimator.drift_model
    except ValueError as exc:
        raise ValueError(f"cannot save the models of this {type(estimator).__name__}: {exc}") from None
    get_params = getattr(estimator, "get_params", None)
    params = dict(get_params()) if get_params is not None else {}

    if log is not None:
        from .diagnostics import fitted_events
        from .estimators.base import data_domains

        observation, command = data_domains(fitted_events(estimator, log))  # the domains the fit took
    else:
        observation, command = models["sensor"].basis.domain, models["action"].basis.domain

    if hasattr(estimator, "references_"):
        gauge = {
            "references": [_number(r, f"gauge.references[{i}]") for i, r in enumerate(estimator.references_)],
            "span": _number(params.get("span", 1.0), "gauge.span"),
        }
    elif "a0" in params:
        gauge = {"a0": _value(params["a0"], "gauge.a0")}
    else:
        gauge = {}

    if extra is None:
        extra = {}
    if not isinstance(extra, dict):
        raise TypeError(f"extra must be a dict, got {type(extra).__name__}")

    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "library_version": __version__,
        "estimator": {
            "class": type(estimator).__name__,
            "params": {name: _value(v, f"estimator.params.{name}") for name, v in params.items()},
        },
        "models": {name: _model(m, f"models.{name}") for name, m in models.items()},
        "gauge": gauge,
        "units": _value(params.get("units"), "units"),
        "domains": {
            "observation": _pair(observation, "domains.observation"),
            "command": _pair(command, "domains.command"),
        },
        "extra": _value(extra, "extra"),
    }


def _number(value, where: str) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{where} is not finite ({value!r}): JSON has no NaN or Infinity; nothing was written")
    return value


def _numbers(values, where: str) -> list[float]:
    return [_number(v, f"{where}[{i}]") for i, v in enumerate(np.asarray(values, dtype=float).reshape(-1))]


def _pair(domain, where: str):
    if domain is None:
        return None
    return _numbers(domain, where)


def _basis(basis, where: str, in_model: bool) -> dict:
    """BASIS of a basis; ``in_model``: a fitted model's (domain required, rbf width resolved)."""
    if in_model and basis.domain is None:
        raise ValueError(f"{where}: the basis has no domain")
    domain = _pair(basis.domain, f"{where}.domain")
    if isinstance(basis, Polynomial):
        return {"type": "polynomial", "degree": int(basis.degree), "domain": domain}
    if isinstance(basis, RBF):
        width = basis.resolved_width if in_model else basis.width
        return {
            "type": "rbf",
            "n_centers": int(basis.n_centers),
            "domain": domain,
            "width": None if width is None else _number(width, f"{where}.width"),
        }
    if isinstance(basis, AutoPolynomial) and not in_model:
        out = {"type": "auto_polynomial"}
        for f in dataclasses.fields(basis):
            out[f.name] = domain if f.name == "domain" else _value(getattr(basis, f.name), f"{where}.{f.name}")
        return out
    raise ValueError(
        f"{where}: a {type(basis).__name__} basis has no form in the models file "
        f"(it knows polynomial and rbf{'' if in_model else ' and auto_polynomial'})"
    )


def _model(model, where: str) -> dict:
    if not isinstance(model, LinearModel):
        raise TypeError(f"{where} is a {type(model).__name__}, not a LinearModel")
    if isinstance(model.basis, AutoPolynomial):  # the Legendre basis of its largest degree
        model = dataclasses.replace(model, basis=Polynomial(model.basis.max_degree, model.basis.domain))
    out = {
        "basis": _basis(model.basis, f"{where}.basis", in_model=True),
        "intercept": _number(model.intercept, f"{where}.intercept"),
        "coefficients": _numbers(model.coefficients, f"{where}.coefficients"),
        "covariance": None,
        "power_coefficients": None,
    }
    covariance = getattr(model, "covariance", None)
    if covariance is not None:
        out["covariance"] = [_numbers(row, f"{where}.covariance[{i}]") for i, row in enumerate(np.asarray(covariance))]
    if out["basis"]["type"] == "polynomial":
        out["power_coefficients"] = _numbers(model.to_polynomial(), f"{where}.power_coefficients")
    terms = _discrepancy(model, f"{where}.discrepancy")
    if terms is not None:
        out["discrepancy"] = terms
    return out


def _discrepancy(model, where: str):
    """The ``discrepancy`` member of a Gaussian model with a discrepancy term (computed now if lazy), else None."""
    if not isinstance(model, GaussianLinearModel):
        return None
    level, local = model.discrepancy, model.local_discrepancy
    if level == 0.0 and local is None:
        return None
    out = {"level": _number(level, f"{where}.level"), "references": None, "mean_shape": None, "local": None}
    if isinstance(level, PinnedDiscrepancy):
        out["references"] = _numbers(level.references, f"{where}.references")
        out["mean_shape"] = _number(level.mean_shape, f"{where}.mean_shape")
    if local is not None:
        out["local"] = {"basis": _basis(local.basis, f"{where}.local.basis", in_model=True),
                        "intercept": _number(local.intercept, f"{where}.local.intercept"),
                        "coefficients": _numbers(local.coefficients, f"{where}.local.coefficients")}
    return out


def _value(value, where: str):
    """The JSON form of a setting (VALUE in the module docstring)."""
    if value is None or isinstance(value, (bool, str, np.bool_)):
        return bool(value) if isinstance(value, np.bool_) else value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _number(value, where)
    if isinstance(value, (Polynomial, RBF, AutoPolynomial)):
        return _basis(value, where, in_model=False)
    if isinstance(value, np.ndarray):
        return _value(value.tolist(), where)
    if isinstance(value, (tuple, list)):
        return [_value(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        out = {}
        for key, v in value.items():
            if not isinstance(key, str):
                raise TypeError(f"{where}: keys must be strings, got {key!r}")
            out[key] = _value(v, f"{where}.{key}")
        return out
    if callable(value):
        return {"callable": repr(value)}
    if isinstance(value, _Option):  # an option object (Noise, Lag, Forgetting): its fields
        return {f.name: _value(getattr(value, f.name), f"{where}.{f.name}") for f in dataclasses.fields(value)}
    raise TypeError(f"{where}: {type(value).__name__} has no JSON form in the models file ({value!r})")


# ---- reading ----------------------------------------------------------------


def load_models(path) -> LearnedModels:
    """Read a models file written by :func:`save_models` (format: the module docstring).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    LearnedModels
        The models (:class:`~asami_prob.models.GaussianLinearModel` where a
        covariance was saved), equal to the saved ones bit for bit, and the
        rest of the file.

    Raises
    ------
    ModelFileError
        A :class:`ValueError` naming the file and the problem: not JSON (with
        the line and column), not a models file (``format``), a version this
        library does not read, a missing member (named, e.g.
        ``models.sensor.coefficients``), a member of the wrong type or shape
        (coefficients against the basis, the covariance), an unknown basis
        type, a non-finite number. And the limits: a path that is not a
        regular file (a FIFO, a device), a file over ``MAX_BYTES`` (16 MiB),
        nesting over ``MAX_DEPTH`` (32), an integer over ``MAX_DIGITS`` (100)
        digits, a basis over ``MAX_FEATURES`` (1000) features.
    OSError
        If the file cannot be read.
    """
    from .log import read_regular_file

    path = os.fspath(path)
    reader = _Reader(path)
    raw = read_regular_file(path, MAX_BYTES, lambda message: ModelFileError(message, path))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ModelFileError(f"not JSON: not UTF-8 text ({exc})", path) from None
    try:
        document = json.loads(text, parse_constant=float, parse_int=_integer)  # NaN/Infinity refused below by name
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"not JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}", path) from None
    except RecursionError:
        raise ModelFileError(f"not a models file: arrays or objects nested more than {MAX_DEPTH} deep", path) from None
    except ValueError as exc:  # an integer too long to read
        raise ModelFileError(f"not a models file: {exc}", path) from None
    deep = _nested_deeper_than(document, MAX_DEPTH)
    if deep is not None:
        raise ModelFileError(f"not a models file: {deep} is nested more than {MAX_DEPTH} deep", path, deep)
    return reader.document(document)


#: The most digits of an integer in a models file (Python refuses to read more than 4300 at all).
MAX_DIGITS = 100


def _integer(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_DIGITS:
        raise ValueError(f"an integer of {digits} digits (at most {MAX_DIGITS} are read)")
    return int(text)


def _nested_deeper_than(value, limit: int):
    """The field (dotted) of the first value nested more than ``limit`` deep, or None; without recursion."""
    stack = [(value, "", 0)]
    while stack:
        item, where, depth = stack.pop()
        if isinstance(item, (dict, list)):
            if depth >= limit:
                return where or "the document"
            children = item.items() if isinstance(item, dict) else enumerate(item)
            for key, child in children:
                name = f"{where}[{key}]" if isinstance(item, list) else (f"{where}.{key}" if where else str(key))
                stack.append((child, name, depth + 1))
    return None


def _json_type(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    return "an object"


def _first_nonfinite(value, where: str):
    """(field, value) of the first non-finite number in a parsed JSON value, or None."""
    if isinstance(value, float):
        return None if math.isfinite(value) else (where, value)
    if isinstance(value, list):
        items = ((f"{where}[{i}]", v) for i, v in enumerate(value))
    elif isinstance(value, dict):
        items = ((f"{where}.{k}" if where else k, v) for k, v in value.items())
    else:
        return None
    for name, v in items:
        found = _first_nonfinite(v, name)
        if found is not None:
            return found
    return None


def _tuples(value):
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value


class _Reader:
    """Checks of one file's members, each failure a ModelFileError naming the member."""

    def __init__(self, path: str):
        self.path = path

    def fail(self, message: str, field: str | None = None):
        raise ModelFileError(message, self.path, field)

    def member(self, obj: dict, key: str, where: str):
        name = f"{where}.{key}" if where else key
        if key not in obj:
            self.fail(f"missing field {name!r}", name)
        return obj[key], name

    def object(self, value, name: str) -> dict:
        if not isinstance(value, dict):
            self.fail(f"{name} must be an object, got {_json_type(value)}", name)
        return value

    def string(self, value, name: str) -> str:
        if not isinstance(value, str):
            self.fail(f"{name} must be a string, got {_json_type(value)}", name)
        return value

    def number(self, value, name: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(f"{name} must be a number, got {_json_type(value)}", name)
        return float(value)

    def integer(self, value, name: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            got = repr(value) if isinstance(value, float) else _json_type(value)
            self.fail(f"{name} must be an integer, got {got}", name)
        return value

    def numbers(self, value, name: str, length: int | None = None, why: str = "") -> np.ndarray:
        if not isinstance(value, list):
            self.fail(f"{name} must be an array of numbers, got {_json_type(value)}", name)
        if length is not None and len(value) != length:
            self.fail(f"{name} has {len(value)} entries; {why} needs {length}", name)
        return np.array([self.number(v, f"{name}[{i}]") for i, v in enumerate(value)], dtype=float)

    def domain(self, value, name: str, nullable: bool):
        if value is None and nullable:
            return None
        if not isinstance(value, list) or len(value) != 2:
            got = f"{len(value)} entries" if isinstance(value, list) else _json_type(value)
            self.fail(f"{name} must be a pair [low, high], got {got}", name)
        low, high = (self.number(v, f"{name}[{i}]") for i, v in enumerate(value))
        if not high > low:
            self.fail(f"{name} is empty: need low < high, got [{low!r}, {high!r}]", name)
        return (low, high)

    # ---- the document ----------------------------------------------------
    def document(self, doc) -> LearnedModels:
        if not isinstance(doc, dict):
            self.fail(f"not an asami-prob models file: the JSON is {_json_type(doc)}, not an object")
        if "format" not in doc:
            self.fail(f"not an asami-prob models file: no 'format' field (expected {FORMAT!r})", "format")
        if doc["format"] != FORMAT:
            self.fail(f"not an asami-prob models file: format is {doc['format']!r}, expected {FORMAT!r}", "format")
        version, _ = self.member(doc, "version", "")
        readable = ", ".join(str(v) for v in READABLE_VERSIONS)
        if isinstance(version, bool) or not isinstance(version, int):
            self.fail(f"version must be an integer, got {version!r} (this library reads version {readable})", "version")
        if version not in READABLE_VERSIONS:
            newer = " (written by a newer asami_prob: upgrade to read it)" if version > max(READABLE_VERSIONS) else ""
            self.fail(
                f"format version {version} is not supported{newer}: asami_prob "
                f"{__version__} reads version {readable}",
                "version",
            )
        found = _first_nonfinite(doc, "")
        if found is not None:
            self.fail(f"{found[0]} is not finite ({found[1]!r}): a models file holds finite numbers only", found[0])

        library_version = self.string(*self.member(doc, "library_version", ""))
        estimator = self.object(*self.member(doc, "estimator", ""))
        name = self.string(*self.member(estimator, "class", "estimator"))
        params = self.object(*self.member(estimator, "params", "estimator"))
        models = self.object(*self.member(doc, "models", ""))
        sensor = self.model(*self.member(models, "sensor", "models"))
        action = self.model(*self.member(models, "action", "models"))
        drift = self.model(models["drift"], "models.drift") if "drift" in models else None
        gauge = self.object(*self.member(doc, "gauge", ""))
        if "references" in gauge:
            references = self.numbers(gauge["references"], "gauge.references", 2, "a gauge")
            gauge = dict(gauge, references=tuple(references.tolist()))
        if "span" in gauge:
            self.number(gauge["span"], "gauge.span")
        units, _ = self.member(doc, "units", "")
        domains = self.object(*self.member(doc, "domains", ""))
        domains = {
            key: self.domain(*self.member(domains, key, "domains"), nullable=True) for key in ("observation", "command")
        }
        extra = self.object(*self.member(doc, "extra", ""))
        return LearnedModels(
            sensor_model=sensor,
            action_model=action,
            drift_model=drift,
            estimator={"class": name, "params": params},
            gauge=gauge,
            units=_tuples(units),
            domains=domains,
            library_version=library_version,
            format_version=version,
            extra=extra,
        )

    def basis(self, value, where: str):
        spec = self.object(value, where)
        kind = self.string(*self.member(spec, "type", where))
        if kind not in ("polynomial", "rbf"):
            self.fail(
                f"{where}.type is {kind!r}: an unknown basis type (this library reads 'polynomial' and 'rbf')",
                f"{where}.type",
            )
        domain = self.domain(*self.member(spec, "domain", where), nullable=False)
        size_name = "degree" if kind == "polynomial" else "n_centers"
        size = spec.get(size_name)
        if isinstance(size, int) and not isinstance(size, bool) and size > MAX_FEATURES:
            self.fail(f"{where}.{size_name} is {size}: more than the {MAX_FEATURES} features a models file may have",
                      f"{where}.{size_name}")
        if kind == "polynomial":
            args = (self.integer(*self.member(spec, "degree", where)), domain)
            make = Polynomial
        else:
            args = (
                self.integer(*self.member(spec, "n_centers", where)),
                domain,
                self.number(*self.member(spec, "width", where)),
            )
            make = RBF
        try:
            return make(*args)
        except (TypeError, ValueError) as exc:
            self.fail(f"{where}: {exc}", where)

    def model(self, value, where: str) -> LinearModel:
        spec = self.object(value, where)
        basis = self.basis(*self.member(spec, "basis", where))
        p = basis.n_features
        why = f"its basis ({_describe(basis)})"
        intercept = self.number(*self.member(spec, "intercept", where))
        coefficients = self.numbers(*self.member(spec, "coefficients", where), length=p, why=why)
        covariance, name = self.member(spec, "covariance", where)
        if covariance is not None:
            n = p + 1
            if not isinstance(covariance, list) or len(covariance) != n:
                got = f"{len(covariance)} rows" if isinstance(covariance, list) else _json_type(covariance)
                self.fail(f"{name} must be a {n} x {n} array (1 + the {p} features of {why}), got {got}", name)
            covariance = np.array(
                [self.numbers(row, f"{name}[{i}]", n, f"a {n} x {n} covariance") for i, row in enumerate(covariance)]
            )
        power, name = self.member(spec, "power_coefficients", where)
        if power is not None:
            if not isinstance(basis, Polynomial):
                self.fail(f"{name} must be null for {why}, which has no polynomial form", name)
            self.numbers(power, name, basis.degree + 1, f"a polynomial of degree {basis.degree}")
        terms = spec.get("discrepancy")
        if covariance is None:
            if terms is not None:
                self.fail(f"{where}.discrepancy needs a covariance (null here)", f"{where}.discrepancy")
            return LinearModel(basis, intercept, coefficients)
        discrepancy, local = (0.0, None) if terms is None else self.discrepancy(terms, f"{where}.discrepancy")
        return GaussianLinearModel(basis, intercept, coefficients, covariance=covariance, discrepancy=discrepancy,
                                   local_discrepancy=local)

    def discrepancy(self, value, where: str) -> tuple:
        """(discrepancy, local_discrepancy) of a model's ``discrepancy`` member."""
        spec = self.object(value, where)
        level = self.number(*self.member(spec, "level", where))
        references, name = self.member(spec, "references", where)
        try:
            if references is not None:
                references = self.numbers(references, name, 2, "a pinned gauge's two references")
                level = PinnedDiscrepancy(level, references, self.number(*self.member(spec, "mean_shape", where)))
            elif not (math.isfinite(level) and level >= 0.0):
                raise ValueError(f"level must be a nonnegative finite standard deviation, got {level!r}")
        except ValueError as exc:
            self.fail(f"{where}: {exc}", where)
        local, name = self.member(spec, "local", where)
        if local is not None:
            local = self.object(local, name)
            basis = self.basis(*self.member(local, "basis", name))
            coefficients = self.numbers(*self.member(local, "coefficients", name), length=basis.n_features,
                                        why=f"its basis ({_describe(basis)})")
            local = LinearModel(basis, self.number(*self.member(local, "intercept", name)), coefficients)
        return level, local


def _describe(basis) -> str:
    if isinstance(basis, Polynomial):
        return f"polynomial of degree {basis.degree}"
    return f"rbf of {basis.n_centers} centres"
