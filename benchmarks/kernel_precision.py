"""How far each engine's Kalman filter is from the same filter in extended precision.

    python benchmarks/kernel_precision.py

The readable filter (filterpy, ``engine="python"``) is run a second time with its state and
covariance in numpy's ``longdouble`` (80-bit extended precision on x86: 64-bit mantissa, about
3 more digits; its measurement rows stay in double), which serves as the reference. For each
configuration and log the largest difference of the final sensor and action models from that
reference is printed, over the measurement points of the Aibo, in fractions of the model's
range there, for the readable filter in double and for the compiled kernel.

Logs: 150 s Aibo logs of the compare protocol's trial seeds (``trial_seeds(0, 15)``: trials 0
and 14) and of integer seed 3 (60 s).
"""

from __future__ import annotations

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.estimators.base import as_events, data_domains, replay
from asami_prob.estimators.gauge import robust_reading_range
from asami_prob.experiments.trials import trial_seeds
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo

CONFIGS = {
    "defaults": {},
    "a0 = c (compare)": {"a0": "identity"},
    "fixed noise 0.2 / 0.01": {"measurement_noise": 0.2, "process_noise": 0.01},
    "state mode, fixed": {"measurement": "state", "measurement_noise": 0.2, "process_noise": 0.01},
}


def extended(config: dict, log) -> KalmanASAMI:
    """The readable filter with x and P in longdouble."""
    est = KalmanASAMI(Polynomial(3), Polynomial(4), engine="python", **config)
    events = as_events(log)
    est._fit_range = robust_reading_range(events.observation)
    est.reset(*data_domains(events))
    est._fit_range = None
    kf = est.filter_
    kf.x, kf.P = kf.x.astype(np.longdouble), kf.P.astype(np.longdouble)
    kf._I = np.eye(kf.dim_x, dtype=np.longdouble)
    kf.inv = lambda s: 1.0 / s  # numpy's inv has no longdouble; S is 1 x 1
    replay(est, events)
    return est


def distance(est, reference, x, c) -> tuple[float, float]:
    s_ref = reference.sensor_model(x).astype(float)
    a_ref = reference.action_model(c).astype(float)
    return (
        float(np.max(np.abs(est.sensor_model(x) - s_ref)) / np.ptp(s_ref)),
        float(np.max(np.abs(est.action_model(c) - a_ref)) / np.ptp(a_ref)),
    )


def main():
    domain = Aibo()
    truth = domain.ground_truth()
    x, c = truth.observations, truth.commands
    seeds = trial_seeds(0, 15)
    logs = {"trial 0": domain.simulate(150.0, seeds[0]), "trial 14": domain.simulate(150.0, seeds[14]),
            "seed 3, 60 s": domain.simulate(60.0, 3)}
    print("largest |model - extended-precision model| / model range (sensor, action)")
    print(f"{'configuration':<24} {'log':<13} {'readable (double)':>22} {'kernel':>22}")
    for name, config in CONFIGS.items():
        for label, log in logs.items():
            reference = extended(config, log)
            readable = KalmanASAMI(Polynomial(3), Polynomial(4), engine="python", **config).fit(log)
            kernel = KalmanASAMI(Polynomial(3), Polynomial(4), engine="compiled", **config).fit(log)
            r, k = distance(readable, reference, x, c), distance(kernel, reference, x, c)
            print(f"{name:<24} {label:<13} {r[0]:10.1e} {r[1]:10.1e}  {k[0]:10.1e} {k[1]:10.1e}")


if __name__ == "__main__":
    main()
