"""Estimators: events in, sensor and action models out.

Public names: :class:`Estimator` (the protocol), :class:`ClassicASAMI`,
:class:`History`, :class:`Snapshot`, and the one-model-from-the-other
functions of Section 5.2.
"""

from .base import Estimator, History, Snapshot, StreamingEstimator, replay
from .classic import ClassicASAMI, starting_action_model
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
    "ClassicASAMI",
    "starting_action_model",
    "sensor_from_constant_action",
    "sensor_from_action",
    "action_from_sensor",
    "state_from_action",
]
