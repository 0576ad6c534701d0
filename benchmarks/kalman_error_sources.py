"""Which misfit of the filter's model costs the Kalman estimator most on the simulated Aibo?

    python benchmarks/kalman_error_sources.py

Runs KalmanASAMI with the pseudo-measurement (``measurement="state"``) and
with the reading measurement (the default) on variants of the simulated Aibo
that remove one source of error each: the reading noise (walking noise 0.1
instead of 0.5 px per edge), the actuation lag, the speed noise, and the
action curve's shape (replaced by its own best quartic, which the filter's
action basis represents exactly). Tuning seeds 1000-1011, 150 s, cubic sensor
and quartic action; prints mean sensor error over its floor and mean action
error (mm/s).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.evaluation import evaluate, floors
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo

COMMANDS = np.arange(-300.0, 301.0, 20.0)
QUARTIC = np.polyfit(COMMANDS, Aibo().walking_speed(COMMANDS), 4)


@dataclass(frozen=True)
class QuarticAibo(Aibo):
    """The Aibo with its walking speed replaced by its best quartic."""

    def walking_speed(self, command):
        return np.polyval(QUARTIC, np.asarray(command, dtype=float))


VARIANTS = {
    "as calibrated": Aibo(),
    "reading noise 0.1 px/edge": Aibo(walking_noise=0.1),
    "no actuation lag": Aibo(lag=0.0),
    "no speed noise": Aibo(velocity_noise=0.0),
    "quartic action curve": QuarticAibo(),
}


def one(job):
    name, measurement, seed = job
    domain = VARIANTS[name]
    truth = domain.ground_truth()
    est = KalmanASAMI(Polynomial(3), Polynomial(4), measurement=measurement).fit(domain.simulate(150.0, seed))
    e = evaluate(est.sensor_model, est.action_model, truth)
    floor = floors(Polynomial(3), Polynomial(4), truth)
    return e.sensor_error / floor.sensor, e.action_error


def main():
    print("KalmanASAMI, cubic sensor + quartic action, 150 s, seeds 1000-1011 (means)")
    print(f"{'variant':<28}{'state: S/floor':>16}{'A (mm/s)':>10}{'reading: S/floor':>18}{'A (mm/s)':>10}")
    with ProcessPoolExecutor(2) as pool:
        for name in VARIANTS:
            row = []
            for measurement in ("state", "reading"):
                r = np.array(list(pool.map(one, [(name, measurement, s) for s in range(1000, 1012)])))
                row += [r[:, 0].mean(), r[:, 1].mean()]
            print(f"{name:<28}{row[0]:>16.2f}{row[1]:>10.1f}{row[2]:>18.2f}{row[3]:>10.1f}")


if __name__ == "__main__":
    main()
