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
