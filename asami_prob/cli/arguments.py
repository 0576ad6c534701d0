"""The command line's arguments: what each may be (argparse types), and the output paths, checked before any work."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from ..models.spec import parse_basis


#: The longest simulated log (seconds): a day; beyond it the arrays run to gigabytes.
MAX_DURATION = 86400.0

#: The most trials per condition of table1, compare and domains, and the most worker processes.
MAX_TRIALS = 10_000
MAX_JOBS = 256

#: The largest seed (numpy's SeedSequence takes any non-negative integer; this keeps them readable).
MAX_SEED = 2**63 - 1


def _positive_float(text: str, limit: float = math.inf) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    if value > limit:
        raise argparse.ArgumentTypeError(f"must be at most {limit:g}, got {text}")
    return value


def _duration(text: str) -> float:
    return _positive_float(text, MAX_DURATION)


def _int(text: str, low: int, high: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not low <= value <= high:
        raise argparse.ArgumentTypeError(f"must lie in {low}..{high}, got {text}")
    return value


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be a fraction between 0 and 1, got {text}")
    return value


def _positive_int(text: str) -> int:
    return _int(text, 1, MAX_TRIALS)


def _jobs(text: str) -> int:
    return _int(text, 1, MAX_JOBS)


def _seed(text: str) -> int:
    try:
        return _int(text, 0, MAX_SEED)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer below 2**63, got {text!r}") from None


def _basis(text: str):
    """A basis from its command-line form (:func:`parse_basis`), of at most ``MAX_BASIS_SIZE`` features."""
    from ..experiments.sweep_config import MAX_BASIS_SIZE

    basis = parse_basis(text)
    size = max(int(getattr(basis, "n_features", 0) or 0), int(getattr(basis, "max_degree", 0) or 0))
    if size > MAX_BASIS_SIZE:
        raise argparse.ArgumentTypeError(f"{text!r} has {size} features, more than the {MAX_BASIS_SIZE} allowed")
    return basis


def _plant(text: str) -> str:
    """--plant: ``auto``, or a structure :func:`asami_prob.structure.parse_structure` reads."""
    from ..structure import parse_structure

    text = text.strip().lower()
    if text == "auto":
        return text
    try:
        parse_structure(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _columns(text: str) -> dict:
    from ..log import parse_column_mapping

    try:
        return parse_column_mapping(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _units(text: str):
    """``R1:S1,R2:S2``: two readings and the states they were measured at."""
    try:
        pairs = [item.split(":") for item in text.split(",")]
        units = tuple((float(r), float(w)) for r, w in pairs)
        if len(units) != 2:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad units {text!r}: use READING:STATE,READING:STATE") from None
    return units


def _screening(text: str):
    from ..screening import Screening

    try:
        return Screening.from_text(text)
    except (ValueError, TypeError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _noise(text: str) -> dict:
    """``reading_noise=V,measurement_noise=V,process_noise=V`` for the Kalman estimator."""
    known = ("reading_noise", "measurement_noise", "process_noise")
    out = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or key.strip() not in known:
            raise argparse.ArgumentTypeError(f"bad noise setting {item!r}: use {', '.join(k + '=VALUE' for k in known)}")
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad noise setting {item!r}: not a number") from None
        if not number > 0:
            raise argparse.ArgumentTypeError(f"bad noise setting {item!r}: must be positive")
        out[key.strip()] = number
    return out


def _protocol_arguments(p, trials_help: str) -> None:
    """The arguments every fixed protocol takes (table1, compare, domains)."""
    p.add_argument("--trials", type=_positive_int, default=15, help=trials_help + f", at most {MAX_TRIALS}")
    p.add_argument("--seed", type=_seed, default=0, help="master seed, a non-negative integer (default 0)")
    p.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    p.add_argument("--jobs", type=_jobs, default=1, help="worker processes (default 1)")


def _check_store(path) -> None:
    """The results store opens (or can be made) here: before the sweep file is read or any trial run."""
    from ..experiments.store import ResultStore

    place = Path(path)
    if place.exists() or place.is_symlink():
        if not place.is_file():
            raise ValueError(f"--store {path}: not a file")
    else:
        ancestor = place.parent
        while not ancestor.exists() and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
            raise ValueError(f"--store {path}: cannot create it: the folder {ancestor} is not writable")
        return
    ResultStore(place).close()  # a corrupt file, another schema, a read-only place: refused here


def _check_output(path, flag: str, formats=None) -> None:
    """An output file can be written at ``path``: its folder exists and is writable, it is no folder,
    and (``formats``) its suffix is one of them. Checked before any work."""
    if path is None:
        return
    place = Path(path)
    if place.is_dir():
        raise ValueError(f"{flag} {path}: is a folder; give a file name")
    folder = place.parent
    if not folder.exists():
        raise ValueError(f"{flag} {path}: the folder {folder} does not exist")
    if not folder.is_dir():
        raise ValueError(f"{flag} {path}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {path}: the folder {folder} is not writable")
    if place.exists() and not os.access(place, os.W_OK):
        raise ValueError(f"{flag} {path}: the file is not writable")
    if formats is not None:
        suffix = place.suffix.lstrip(".").lower()
        if suffix not in formats:
            raise ValueError(f"{flag} {path}: unknown image format {suffix!r}; use one of {', '.join(sorted(formats))}")


def _plot_formats() -> set:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    return set(FigureCanvasAgg(Figure()).get_supported_filetypes())


def _check_outputs(args) -> None:
    """Every output path of the command, checked before it starts."""
    if args.command == "sweep":
        return  # the store is checked by _sweep (it may be created with its folders)
    _check_output(getattr(args, "out", None), "--out")
    _check_output(getattr(args, "json", None), "--json")
    if getattr(args, "plot", None) is not None:
        _check_output(args.plot, "--plot", _plot_formats())
    if getattr(args, "validation_plot", None) is not None:
        _check_output(args.validation_plot, "--validation-plot", _plot_formats())
