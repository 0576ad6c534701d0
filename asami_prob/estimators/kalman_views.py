"""The Kalman estimator's filter and noise levels as views of its steps' state vector."""

from __future__ import annotations

import math

import numpy as np

from .kernels import kalman as _steps
from .kernels.jit import view

__all__ = ["FilterView", "NoiseView"]


class FilterView:
    """The filter of the steps' state vector, as filterpy's attributes: ``x`` (dim, 1) and ``P`` (dim, dim)
    are views of the state (current after every event), ``y`` and ``S`` the last innovation and its variance."""

    def __init__(self, st: np.ndarray):
        self._st = st
        self.x = view(st, _steps.X).reshape(-1, 1)
        self.P = view(st, _steps.P)
        self.dim_x = self.x.shape[0]

    def __reduce__(self):
        return FilterView, (self._st,)  # the views rebuilt on the (shared) state vector

    @property
    def y(self) -> np.ndarray:
        return np.array([[self._st[_steps.INNOVATION]]])

    @property
    def S(self) -> np.ndarray:
        return np.array([[self._st[_steps.INNOVATION_VARIANCE]]])


class NoiseView:
    """The noise levels of the steps' state vector (as :class:`~asami_prob.estimators.noise.NoiseSettings` names them)."""

    def __init__(self, st: np.ndarray):
        self._st = st

    r = property(lambda self: float(self._st[_steps.R]), doc="The pseudo-measurement noise in use.")
    q = property(lambda self: float(self._st[_steps.Q]), doc="The process noise q_W in use.")
    tuned = property(lambda self: bool(self._st[_steps.TUNED]), doc="Whether r and q_W are set from sigma_o.")
    matched = property(lambda self: bool(self._st[_steps.MATCHED]), doc="Whether q_W has been matched to NIS = 1.")
    fixed_r = property(lambda self: not math.isnan(self._st[_steps.FIXED_R]))
    fixed_q = property(lambda self: not math.isnan(self._st[_steps.FIXED_Q]))

    def reading_std(self) -> float:
        """sigma_o: given, or the running estimate (NaN before it exists)."""
        return float(_steps.reading_std.py_func(self._st))
