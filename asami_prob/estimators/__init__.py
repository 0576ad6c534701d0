"""Estimators: events in, sensor and action models out.

Public names: :class:`Estimator` (the protocol), :class:`ClassicASAMI`,
:class:`KalmanASAMI` (joint state and model estimation),
:class:`ScalarFusedASAMI` (an ablation: the literal fused estimate),
:class:`BatchASAMI` (the offline optimum: one convex problem over a whole log),
:class:`ParticleASAMI` (a Rao-Blackwellised particle filter),
:class:`History`, :class:`Snapshot`, and the one-model-from-the-other
functions of Section 5.2.
"""

from ..models.gaussian import GaussianLinearModel
from .base import Estimator, History, Snapshot, StreamingEstimator, clone, replay
from .batch import BatchASAMI
from .classic import ClassicASAMI, starting_action_model
from .fused import ScalarFusedASAMI
from .gauge import default_references, pin_sensor
from .kalman import KalmanASAMI
from .particle import GrossOutliers, ParticleASAMI, Quantisation, Resampling, StudentT
from .measurements import Measurement, PseudoMeasurement, ReadingMeasurement
from .one_model import (
    action_from_sensor,
    sensor_from_action,
    sensor_from_constant_action,
    state_from_action,
)

__all__ = [
    "Estimator",
    "StreamingEstimator",
    "History",
    "Snapshot",
    "replay",
    "clone",
    "Measurement",
    "PseudoMeasurement",
    "ReadingMeasurement",
    "ClassicASAMI",
    "KalmanASAMI",
    "BatchASAMI",
    "ScalarFusedASAMI",
    "ParticleASAMI",
    "Resampling",
    "StudentT",
    "GrossOutliers",
    "Quantisation",
    "GaussianLinearModel",
    "pin_sensor",
    "default_references",
    "starting_action_model",
    "sensor_from_constant_action",
    "sensor_from_action",
    "action_from_sensor",
    "state_from_action",
]
