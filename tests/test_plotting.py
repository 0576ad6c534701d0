import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from asami_prob.estimators import ClassicASAMI, KalmanASAMI  # noqa: E402
from asami_prob.models import Polynomial  # noqa: E402
from asami_prob.plotting import plot_action_model, plot_sensor_model  # noqa: E402
from asami_prob.sims import Aibo  # noqa: E402


def test_models_are_drawn_with_their_bands_in_true_units(tmp_path):
    aibo = Aibo()
    truth = aibo.ground_truth()
    log = aibo.simulate(60.0, seed=3)
    kalman = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    classic = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(log)
    fig, (left, right) = plt.subplots(1, 2)
    plot_sensor_model(kalman.sensor_model, truth, ax=left)
    plot_sensor_model(classic.sensor_model, truth, ax=left, label="classic")
    plot_action_model(kalman.action_model, truth, ax=right)
    assert len(left.collections) == 1  # one band: the Kalman model's; the classic model has none
    y = left.lines[0].get_ydata()
    assert 800 < np.median(y) < 4000  # mapped into mm
    assert len(right.collections) == 1 and right.get_xlabel() == "command"
    fig.savefig(tmp_path / "models.png")
    assert (tmp_path / "models.png").stat().st_size > 1000
    plt.close(fig)


def test_plot_validation_draws_both_predictions_with_bands():
    import warnings

    from asami_prob.estimators import KalmanASAMI
    from asami_prob.models import Polynomial
    from asami_prob.plotting import plot_validation
    from asami_prob.sims import Aibo
    from asami_prob.validation import split_log, validate

    train, test = split_log(Aibo().simulate(duration=40.0, seed=6021), 0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(train)
    fig = plot_validation(validate(est, test, train=train))
    top, bottom = fig.axes
    assert "free run" in top.get_title() and "ahead" in bottom.get_title()
    assert len(top.collections) == 1 and len(bottom.collections) == 1  # the bands
    assert any("fit" in t.get_text() for t in bottom.get_legend().get_texts())


def test_every_helper_that_takes_ax_returns_axes():
    """Given ``ax=`` each helper draws into it and returns it; without, it returns a new figure's Axes (issue 26).

    ``plot_diagnosis`` and ``plot_validation`` take ``fig=`` (several panels) and return the Figure.
    """
    import inspect

    from matplotlib.axes import Axes

    from asami_prob import plotting

    aibo = Aibo()
    truth = aibo.ground_truth()
    log = aibo.simulate(30.0, seed=4)
    est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    calls = {
        "plot_sensor_model": lambda ax: plotting.plot_sensor_model(est.sensor_model, truth, ax=ax),
        "plot_action_model": lambda ax: plotting.plot_action_model(est.action_model, truth, ax=ax),
        "plot_learned_sensor": lambda ax: plotting.plot_learned_sensor(est, log, ax=ax),
        "plot_learned_action": lambda ax: plotting.plot_learned_action(est, log, ax=ax),
        "plot_state_estimates": lambda ax: plotting.plot_state_estimates(est, log, ax=ax),
        "plot_innovations": lambda ax: plotting.plot_innovations(est, log, ax=ax),
        "plot_learning_curves": lambda ax: plotting.plot_learning_curves(
            {"kalman": {"t": [1.0, 2.0], "sensor_error": [3.0, 2.0]}}, ax=ax),
    }
    taking_ax = {name for name in plotting.__all__ if "ax" in inspect.signature(getattr(plotting, name)).parameters}
    assert taking_ax == set(calls)  # a new helper with ax= is added here
    for name, call in calls.items():
        fig, ax = plt.subplots()
        assert call(ax) is ax, name
        assert ax.has_data(), name
        plt.close(fig)
        new = call(None)
        assert isinstance(new, Axes), name
        plt.close(new.figure)
