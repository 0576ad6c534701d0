"""asami_prob: a machine learns its own sensor and actuator models from each other.

ASAMI (Autonomous Sensor and Actuator Model Induction; Stronger and Stone)
as a probabilistic state-space framework.

Subpackages: :mod:`asami_prob.models` (bases and learners),
:mod:`asami_prob.estimators`, :mod:`asami_prob.sims` (domain simulators),
:mod:`asami_prob.evaluation`, :mod:`asami_prob.experiments`; :func:`diagnose` judges a
fit without ground truth (:mod:`asami_prob.diagnostics`); :func:`save_models` /
:func:`load_models` keep learned models (:mod:`asami_prob.io`); :mod:`asami_prob.planning`
uses them.
"""

__version__ = "0.1.0"

from .diagnostics import Diagnosis, diagnose  # noqa: E402
from .io import LearnedModels, ModelFileError, load_models, save_models  # noqa: E402
from .log import Events, Log, LogFormatError, LogFormatWarning, parse_column_mapping, read_log  # noqa: E402
from .validation import predict, validate  # noqa: E402  (helper E: the one line added)

__all__ = [
    "Log",
    "Events",
    "LogFormatError",
    "LogFormatWarning",
    "read_log",
    "parse_column_mapping",
    "diagnose",
    "Diagnosis",
    "save_models",
    "load_models",
    "LearnedModels",
    "ModelFileError",
    "__version__",
]
