"""Plotting helpers (the face of the library: nothing below it draws).

matplotlib is imported when a function is called, not at import time.
"""

from __future__ import annotations

import numpy as np

from .evaluation import action_error, sensor_error
from .sims.base import GroundTruth

__all__ = ["plot_sensor_model", "plot_action_model"]


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
    return ax


def _band(ax, x, mean, std, sigmas, label, color):
    line = ax.plot(x, mean, color=color, label=label)[0]
    if std is not None:
        ax.fill_between(x, mean - sigmas * std, mean + sigmas * std, color=line.get_color(), alpha=0.25,
                        label=f"± {sigmas:g} std")
    return line


def plot_sensor_model(
    model, truth: GroundTruth, ax=None, sigmas: float = 2.0, label: str = "learned", n: int = 200, measured: bool = True
):
    """Draw a learned sensor model in true units, with its band, against the measured points.

    The model is mapped by the evaluation's least-squares affine map a + b S
    (Section 5.3); a model with ``std(x)`` (a
    :class:`~asami_prob.estimators.GaussianLinearModel`) gets a band of
    ``sigmas`` standard deviations, scaled by |b|. ``measured=False`` leaves
    out the measured points (when several models share the axes).

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _axes(ax)
    _, a, b = sensor_error(model, truth)
    obs = np.linspace(truth.observations.min(), truth.observations.max(), n)
    mean = a + b * model(obs)
    std = abs(b) * model.std(obs) if hasattr(model, "std") else None
    _band(ax, obs, mean, std, sigmas, label, None)
    if measured:
        ax.plot(truth.observations, truth.states, "k.", label="measured")
    ax.set_xlabel("observation")
    ax.set_ylabel(f"state ({truth.state_unit})" if truth.state_unit else "state")
    ax.legend()
    return ax


def plot_action_model(
    model, truth: GroundTruth, ax=None, sigmas: float = 2.0, label: str = "learned", n: int = 200, measured: bool = True
):
    """Draw a learned action model in true units (after the scale k), with its band, against the measured points."""
    ax = _axes(ax)
    _, k = action_error(model, truth)
    commands = np.linspace(truth.commands.min(), truth.commands.max(), n)
    mean = k * model(commands)
    std = abs(k) * model.std(commands) if hasattr(model, "std") else None
    _band(ax, commands, mean, std, sigmas, label, None)
    if measured:
        ax.plot(truth.commands, truth.velocities, "k.", label="measured")
    ax.set_xlabel("command")
    ax.set_ylabel(f"state velocity ({truth.velocity_unit})" if truth.velocity_unit else "state velocity")
    ax.legend()
    return ax
