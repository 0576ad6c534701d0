"""asami_prob: a machine learns its own sensor and actuator models from each other.

ASAMI (Autonomous Sensor and Actuator Model Induction; Stronger and Stone)
as a probabilistic state-space framework.

The names a script needs are here, imported the first time they are used
(PEP 562), so ``import asami_prob`` itself loads nothing heavy::

    from asami_prob import Aibo, KalmanASAMI, Polynomial, read_log

Subpackages: :mod:`asami_prob.models` (bases and learners),
:mod:`asami_prob.estimators`, :mod:`asami_prob.sims` (domain simulators),
:mod:`asami_prob.evaluation`, :mod:`asami_prob.experiments`; :func:`diagnose` judges a
fit without ground truth (:mod:`asami_prob.diagnostics`); :func:`save_models` /
:func:`load_models` keep learned models (:mod:`asami_prob.io`); :mod:`asami_prob.planning`
uses them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: Each top-level name and the module it comes from (imported on first use).
_EXPORTS = {
    "__version__": ".version",
    # the log
    "Log": ".log",
    "Events": ".log",
    "SensorEvents": ".log",
    "LogFormatError": ".log",
    "LogFormatWarning": ".log",
    "read_log": ".log",
    "parse_column_mapping": ".log",
    # bases, models and constraints
    "Polynomial": ".models",
    "AutoPolynomial": ".models",
    "RBF": ".models",
    "LinearModel": ".models",
    "GaussianLinearModel": ".models",
    "Monotone": ".models",
    "FixedValue": ".models",
    "Bounds": ".models",
    # estimators
    "ClassicASAMI": ".estimators",
    "KalmanASAMI": ".estimators",
    "BatchASAMI": ".estimators",
    "ScalarFusedASAMI": ".estimators",
    "ParticleASAMI": ".estimators",
    "History": ".estimators",
    "clone": ".estimators",
    "choose_structure": ".structure",
    # domains
    "Aibo": ".sims",
    "Temperature": ".sims",
    "Throttle": ".sims",
    "Tank": ".sims",
    "RandomMachine": ".sims",
    "BackAndForth": ".sims",
    "get_domain": ".sims",
    # judging a fit, screening it
    "evaluate": ".evaluation",
    "Evaluation": ".evaluation",
    "diagnose": ".diagnostics",
    "predict": ".prediction",
    "validate": ".validation",
    "Diagnosis": ".diagnostics",
    "Screening": ".screening",
    "FitReport": ".screening",
    "FitWarning": ".screening",
    # saved models
    "save_models": ".io",
    "load_models": ".io",
    "LearnedModels": ".io",
    "ModelFileError": ".io",
    # studies
    "Sweep": ".experiments",
}

_SUBMODULES = frozenset(
    {
        "cli",
        "diagnostics",
        "estimators",
        "evaluation",
        "experiments",
        "io",
        "log",
        "models",
        "planning",
        "plotting",
        "screening",
        "sims",
    }
)

__all__ = [*_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module, __name__), name)
        globals()[name] = value  # the next access is a plain attribute
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS, *_SUBMODULES})


if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names come from __getattr__
    from .version import __version__
    from .diagnostics import Diagnosis, diagnose
    from .estimators import BatchASAMI, ClassicASAMI, History, KalmanASAMI, ParticleASAMI, ScalarFusedASAMI, clone
    from .evaluation import Evaluation, evaluate
    from .experiments import Sweep
    from .io import LearnedModels, ModelFileError, load_models, save_models
    from .log import Events, Log, LogFormatError, LogFormatWarning, SensorEvents, parse_column_mapping, read_log
    from .models import RBF, AutoPolynomial, Bounds, FixedValue, GaussianLinearModel, LinearModel, Monotone, Polynomial
    from .screening import FitReport, FitWarning, Screening
    from .prediction import predict
    from .sims import Aibo, BackAndForth, RandomMachine, Tank, Temperature, Throttle, get_domain
    from .structure import choose_structure
    from .validation import validate
