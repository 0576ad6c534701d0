"""Plotting helpers (the face of the library: nothing below it draws).

matplotlib is imported when a function is called, not at import time.
"""

from __future__ import annotations

import numpy as np

from .evaluation import action_map, sensor_error
from .sims.base import GroundTruth

__all__ = ["plot_sensor_model", "plot_action_model", "plot_validation"]


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
    return ax


def _draw(ax, x, mean, std, sigmas, label, measured_xy, xlabel, ylabel):
    """One mapped model with its band (if it has a std), optionally the measured points, labels."""
    ax = _axes(ax)
    line = ax.plot(x, mean, label=label)[0]
    if std is not None:
        ax.fill_between(x, mean - sigmas * std, mean + sigmas * std, color=line.get_color(), alpha=0.25,
                        label=f"± {sigmas:g} std")
    if measured_xy is not None:
        ax.plot(*measured_xy, "k.", label="measured")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend()
    return ax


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
    _, a, b = sensor_error(model, truth)
    obs = np.linspace(truth.observations.min(), truth.observations.max(), n)
    std = abs(b) * model.std(obs) if hasattr(model, "std") else None
    unit = f" ({truth.state_unit})" if truth.state_unit else ""
    points = (truth.observations, truth.states) if measured else None
    return _draw(ax, obs, a + b * model(obs), std, sigmas, label, points, "observation", "state" + unit)


def plot_action_model(
    model, truth: GroundTruth, ax=None, sigmas: float = 2.0, label: str = "learned", n: int = 200, measured: bool = True
):
    """Draw a learned action model in true units (after the scale k, and the offset m where the truth has a
    drift), with its band, against the measured points."""
    k, m = action_map(model, truth)
    commands = np.linspace(truth.commands.min(), truth.commands.max(), n)
    std = abs(k) * model.std(commands) if hasattr(model, "std") else None
    unit = f" ({truth.velocity_unit})" if truth.velocity_unit else ""
    points = (truth.commands, truth.velocities) if measured else None
    return _draw(ax, commands, k * model(commands) + m, std, sigmas, label, points, "command", "state velocity" + unit)


# ---- diagnostics without ground truth ---------------------------------------------------------
# Everything below draws only what an estimator learned and recorded and the log's events (times,
# commands, readings): never the true state, so it works on a real robot's log.


def _ax_or_new(ax):
    """``ax``, or the axes of a new figure (Agg-safe: pyplot only makes the figure)."""
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
    return ax


def _limit(ax, values, low_percent: float, high_percent: float) -> None:
    """y limits from percentiles of ``values`` (finite ones), with a 10 % margin."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size:
        low, high = np.percentile(values, [low_percent, high_percent])
        margin = 0.1 * (high - low) if high > low else 1.0
        ax.set_ylim(low - margin, high + margin)


def _band(ax, x, mean, std, sigmas, color, label):
    ax.fill_between(x, mean - sigmas * std, mean + sigmas * std, color=color, alpha=0.25, label=label)


def plot_learned_sensor(estimator, log, ax=None, sigmas: float = 2.0, n: int = 200):
    """The learned sensor model over the learned reading range, with the data behind it.

    The curve is S(reading) over the log's readings, with a band of ``sigmas``
    posterior standard deviations where the model has ``std`` (the Kalman
    estimator); the points are the estimator's own state estimates at each
    reading (``history.state``: the Kalman posterior, classic W_a after the
    pull), the targets the sensor model was learned from. States in the
    units of the estimator's models
    (:func:`~asami_prob.diagnostics.history_states`).

    Parameters
    ----------
    estimator : fitted estimator
    log : Log or Events
        The log it was fitted on.
    ax : matplotlib.axes.Axes, optional
        Drawn into; a new figure when None.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn into (``ax``, or a new figure's), as every helper that takes ``ax`` returns.
    """
    from .diagnostics import fitted_events, history_states

    events = fitted_events(estimator, log)
    ax = _ax_or_new(ax)
    readings = np.asarray(events.observation, dtype=float)
    readings = readings[~np.isnan(readings)]
    model = estimator.sensor_model
    ax.plot(readings, history_states(estimator), ".", color="0.6", markersize=2, label="estimated states")
    grid = np.linspace(readings.min(), readings.max(), n)
    mean = np.asarray(model(grid), dtype=float)
    line = ax.plot(grid, mean, label="learned S")[0]
    if hasattr(model, "std"):
        _band(ax, grid, mean, np.asarray(model.std(grid)), sigmas, line.get_color(), f"± {sigmas:g} std")
    ax.set_xlabel("reading")
    ax.set_ylabel("state")
    ax.set_title("sensor model")
    ax.legend(fontsize="small")
    return ax


def plot_learned_action(estimator, log, ax=None, sigmas: float = 2.0, n: int = 200):
    """The learned action model over the learned command range, with the per-segment velocity estimates.

    The curve is A(command) with a band of ``sigmas`` standard deviations
    where the model has ``std``; each point is one stretch of a held command
    and the slope in time of S(reading) over it
    (:func:`~asami_prob.diagnostics.segment_velocities`): what the sensor
    model says the state did under that command.

    Parameters
    ----------
    estimator : fitted estimator
    log : Log or Events
    ax : matplotlib.axes.Axes, optional

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn into (``ax``, or a new figure's), as every helper that takes ``ax`` returns.
    """
    from .diagnostics import fitted_events, segment_velocities

    events = fitted_events(estimator, log)
    ax = _ax_or_new(ax)
    commands, velocities = segment_velocities(estimator, events)
    ax.plot(commands, velocities, ".", color="0.4", label="per-segment velocity (S)")
    c = np.asarray(events.command, dtype=float)
    c = c[~np.isnan(c)]
    grid = np.linspace(c.min(), c.max(), n) if c.max() > c.min() else np.array([c.min()])
    model = estimator.action_model
    mean = np.asarray(model(grid), dtype=float)
    line = ax.plot(grid, mean, marker="o" if grid.size == 1 else None, label="learned A")[0]
    if hasattr(model, "std"):
        _band(ax, grid, mean, np.asarray(model.std(grid)), sigmas, line.get_color(), f"± {sigmas:g} std")
    ax.set_xlabel("command")
    ax.set_ylabel("state velocity (per s)")
    ax.set_title("action model")
    ax.legend(fontsize="small")
    return ax


def plot_state_estimates(estimator, log, ax=None, sigmas: float = 2.0):
    """The state estimates over time: W_a and W_s (classic), or the filtered state with its band (Kalman).

    Every estimator's history has ``state_from_action`` (W_a, or the
    predicted state) and ``state_from_sensor`` (W_s = S(reading) where the
    sensor model was used); they are drawn with the estimate after each
    reading, ``state``, and with ``sigmas`` times ``state_std`` around it
    where the history records it.

    Parameters
    ----------
    estimator : fitted estimator
    log : Log or Events
        Not needed for the drawing (the history has the times); taken for a uniform signature.
    ax : matplotlib.axes.Axes, optional

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn into (``ax``, or a new figure's), as every helper that takes ``ax`` returns.
    """
    from .diagnostics import history_states

    ax = _ax_or_new(ax)
    h = estimator.history
    states = {name: history_states(estimator, name) for name in ("state", "state_from_action", "state_from_sensor")}
    ax.plot(h.t, states["state_from_sensor"], ".", color="0.6", markersize=2, label="W_s = S(reading)")
    ax.plot(h.t, states["state_from_action"], lw=0.8, label="W_a / predicted")
    line = ax.plot(h.t, states["state"], lw=0.8, label="estimate after the reading")[0]
    if "state_std" in h.columns:
        to_units = getattr(estimator, "to_units", None)  # a + b W: the std scales by |b|
        b = 1.0 if to_units is None else float(np.diff(np.asarray(to_units([0.0, 1.0]), dtype=float))[0])
        _band(ax, h.t, states["state"], abs(b) * h.state_std, sigmas, line.get_color(), f"± {sigmas:g} std")
    _limit(ax, np.concatenate([states["state"], states["state_from_sensor"]]), 0.0, 100.0)  # not the prior's band
    ax.set_xlabel("time (s)")
    ax.set_ylabel("state")
    ax.set_title("state estimates")
    ax.legend(fontsize="small")
    return ax


def plot_innovations(estimator, log, ax=None, sigmas: float = 2.0):
    """The innovations over time, with the band ± ``sigmas`` sqrt(S) the filter expected.

    For an estimator that records ``innovation`` and ``innovation_variance``
    (Kalman): the innovation of each update (state units for the
    pseudo-measurement, reading units once the reading measurement took
    over: the two are drawn in different colours). About 95 % of the points
    should lie in the band if the filter is consistent. For an estimator
    without them (classic): the one-step residual W_s - W_a, without a band.

    Parameters
    ----------
    estimator : fitted estimator
    log : Log or Events
        Taken for a uniform signature.
    ax : matplotlib.axes.Axes, optional

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn into (``ax``, or a new figure's), as every helper that takes ``ax`` returns.
    """
    ax = _ax_or_new(ax)
    h = estimator.history
    if "innovation" in h.columns and "innovation_variance" in h.columns:
        y, s = h.innovation, np.sqrt(np.maximum(h.innovation_variance, 0.0))
        reading = h.reading_update if "reading_update" in h.columns else np.zeros(len(h), dtype=bool)
        ax.fill_between(h.t, -sigmas * s, sigmas * s, color="C0", alpha=0.2, label=f"± {sigmas:g} sqrt(S)")
        ax.plot(h.t[~reading], y[~reading], ".", markersize=2, color="C1", label="pseudo-measurement")
        ax.plot(h.t[reading], y[reading], ".", markersize=2, color="C2", label="reading update")
        _limit(ax, np.concatenate([y, -y]), 0.5, 99.5)  # the first updates' wide band would flatten the rest
        ax.set_ylabel("innovation")
    else:
        from .diagnostics import history_states

        residual = history_states(estimator, "state_from_sensor") - history_states(estimator, "state_from_action")
        ax.plot(h.t, residual, ".", markersize=2, color="C1", label="W_s - W_a")
        ax.set_ylabel("one-step residual (state units)")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_title("innovations")
    ax.legend(fontsize="small")
    return ax


def plot_diagnosis(estimator, log, fig=None, diagnosis=None):
    """All four diagnostic plots on one figure, titled with the diagnosis: no ground truth needed.

    Sensor model with the estimated states, action model with the
    per-segment velocities, state estimates over time, innovations over time.

    Parameters
    ----------
    estimator : fitted estimator
    log : Log or Events
        The log it was fitted on.
    fig : matplotlib.figure.Figure, optional
        Drawn into (cleared first); a new 12 x 8 inch figure when None.
    diagnosis : Diagnosis or False, optional
        For the title; computed by :func:`~asami_prob.diagnose` when None;
        False for a title without one (a log too short to diagnose).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from asami_prob.estimators import KalmanASAMI
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import Aibo
    >>> log = Aibo().simulate(30.0, seed=2)
    >>> fig = plot_diagnosis(KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log), log)
    >>> len(fig.axes) >= 4
    True
    """
    from .diagnostics import diagnose

    if len(getattr(estimator, "sensor_models", None) or ()) > 1:
        raise TypeError(
            f"plot_diagnosis draws a one-sensor estimator's plots; this {type(estimator).__name__} has the sensors "
            f"{list(estimator.sensor_models)}: diagnose it with asami_prob.diagnose (a SensorsDiagnosis), or plot "
            "each sensor's model from estimator.sensor_models")
    if fig is None:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(12, 8))
    else:
        fig.clear()
    axes = fig.subplots(2, 2)
    plot_learned_sensor(estimator, log, ax=axes[0, 0])
    plot_learned_action(estimator, log, ax=axes[0, 1])
    plot_state_estimates(estimator, log, ax=axes[1, 0])
    plot_innovations(estimator, log, ax=axes[1, 1])
    d = diagnose(estimator, log) if diagnosis is None else diagnosis
    if d is False:
        title = f"{type(estimator).__name__} (no diagnosis)"
    else:
        title = f"{d.estimator}: skill ratio {d.skill_ratio:.2f} at {d.horizon:.3g} s"
        if d.nis_mean is not None:
            title += f", NIS {d.nis_mean:.2f}"
        title += "; warnings: " + (", ".join(d.codes) if d.codes else "none")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


__all__ += ["plot_learned_sensor", "plot_learned_action", "plot_state_estimates", "plot_innovations", "plot_diagnosis"]


def plot_learning_curves(curves, key: str = "sensor_error", ax=None, unit: str = ""):
    """Learning curves of several estimators on one axes; an offline estimator as a horizontal line.

    Parameters
    ----------
    curves : mapping of name to curve
        Each curve a mapping with ``"t"`` and ``key`` (the ``"curve"`` of a
        condition in :func:`~asami_prob.experiments.compare.run_compare`'s
        results: ``{"t", "sensor_error", "action_error"}``). A curve with a
        single point is an estimator whose only model is the final one (the
        offline optimum, :class:`~asami_prob.estimators.BatchASAMI`): it is
        drawn as a dashed horizontal reference line across the axes.
    key : str
        ``"sensor_error"`` or ``"action_error"``.
    ax : matplotlib.axes.Axes, optional
    unit : str
        For the y label.

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _ax_or_new(ax)
    for name, curve in curves.items():
        if not curve:
            continue
        t = np.asarray(curve["t"], dtype=float)
        error = np.asarray(curve[key], dtype=float)
        if t.size == 1:
            ax.axhline(float(error[0]), linestyle="--", color="k", linewidth=1.0, label=f"{name} (whole log)")
        else:
            ax.plot(t, error, label=name)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(key.replace("_", " ") + (f" ({unit})" if unit else ""))
    ax.legend()
    return ax


__all__ += ["plot_learning_curves"]


def plot_validation(validation, fig=None, baselines: bool = True, time_unit: str | None = None):
    """Predicted against measured readings over time, with the models' bands: free run above, k ahead below.

    Parameters
    ----------
    validation : asami_prob.validation.Validation
        What :func:`asami_prob.validate` returned.
    fig : matplotlib.figure.Figure, optional
        A figure to draw into (two axes are added); default a new one.
    baselines : bool
        Also draw the baselines' predictions (thin lines).
    time_unit : str, optional
        Default the validation's.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(10, 6.5)) if fig is None else fig
    axes = fig.subplots(2, 1, sharex=True)
    p = validation.prediction
    unit = validation.time_unit if time_unit is None else time_unit
    scores = {s.name: s for s in validation.scores}

    def fit_text(name, which):
        value = getattr(scores[name], f"{which}_fit")
        return "n/a" if not np.isfinite(value) else f"{value:.1f} %"

    rows = (
        ("free", p.reading, p.reading_low, p.reading_high, 0, "free run from the first readings"),
        ("k", p.k_reading, p.k_reading_low, p.k_reading_high, 1, f"{validation.k:.3g} {unit} ahead"),
    )
    for which, mean, low, high, column, title in rows:
        ax = axes[column]
        ax.plot(p.t, p.readings, ".", color="0.35", markersize=2, label="measured")
        line = ax.plot(p.t, mean, lw=1.5, label=f"models (fit {fit_text('models', which)})")[0]
        ax.fill_between(p.t, low, high, color=line.get_color(), alpha=0.2, label="≈ 95 % band")
        if baselines:
            for name, (free, ahead) in validation.baseline_predictions.items():
                values = free if which == "free" else ahead
                ax.plot(p.t, values, lw=0.8, alpha=0.8, label=f"{name} (fit {fit_text(name, which)})")
        finite = p.readings[np.isfinite(p.readings)]
        if finite.size:
            span = float(np.ptp(finite)) or 1.0
            ax.set_ylim(finite.min() - 0.25 * span, finite.max() + 0.25 * span)
        ax.set_title(title)
        ax.set_ylabel("reading")
        ax.legend(fontsize=7, loc="best")
    axes[1].set_xlabel(f"time ({unit})")
    fig.tight_layout()
    return fig
