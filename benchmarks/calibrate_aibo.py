"""How the simulated Aibo's free constants were chosen (tuning seeds only, never the reported seed 0).

    python benchmarks/calibrate_aibo.py

1. The action curve's dead zone and exponent (saturation fixed at 0.95) are
   solved so that the best quartic has RMSE 17.2 mm/s and the optimally
   scaled A0(c) = c has 43.0 mm/s at the paper's 31 commands.
2. The standing edge noise is solved so that the best cubic sensor model has
   RMSE 48.8 mm at the paper's 13 distances.
3. The exploration range the default policy visits, on tuning seeds 1000-1011.
4. Classic ASAMI's errors (A0(c) = c, 150 s) against the walking edge noise,
   on tuning seeds 1000-1011: the study behind walking_noise = 0.5.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.optimize import brentq, least_squares

from asami_prob.estimators import ClassicASAMI
from asami_prob.evaluation import calibration_figures, evaluate
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo

TUNING_SEEDS = range(1000, 1012)


def action_figures(dead_zone, exponent, saturation=0.95):
    figures = calibration_figures(Aibo(dead_zone=dead_zone, exponent=exponent, saturation=saturation))
    return np.array([figures["action_quartic_floor"], figures["action_identity_scaled"]])


def main():
    fit = least_squares(lambda x: action_figures(*x) - [17.2, 43.0], [0.15, 1.2], xtol=1e-14, ftol=1e-14)
    print(f"1. action curve: dead_zone = {fit.x[0]:.6f}, exponent = {fit.x[1]:.6f} (saturation 0.95)")
    print(f"   with the rounded defaults 0.2059, 1.352: {np.round(action_figures(0.2059, 1.352), 3)} mm/s")

    sensor = lambda s: calibration_figures(Aibo(standing_noise=s))["sensor_cubic_floor"] - 48.8
    root = brentq(sensor, 0.04, 0.075)
    print(f"2. standing edge noise = {root:.6f} px; with the default 0.0553: {sensor(0.0553) + 48.8:.3f} mm")

    aibo = Aibo()
    ranges = np.array([(log.state.min(), log.state.max()) for log in (aibo.simulate(150.0, s) for s in TUNING_SEEDS)])
    print(f"3. visited range over 150 s (medians over seeds 1000-1011): "
          f"{np.median(ranges[:, 0]):.0f} to {np.median(ranges[:, 1]):.0f} mm")

    truth = aibo.ground_truth()
    print("4. walking edge noise -> classic ASAMI A0(c) = c, 150 s, medians over seeds 1000-1011:")
    for noise in (0.3, 0.5, 0.78, 1.0):
        domain = replace(aibo, walking_noise=noise)
        errors = []
        for seed in TUNING_SEEDS:
            est = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(domain.simulate(150.0, seed))
            e = evaluate(est.sensor_model, est.action_model, truth)
            errors.append((e.sensor_error, e.action_error))
        s, a = np.median(errors, axis=0)
        print(f"   {noise:4.2f} px/edge ({noise * np.sqrt(2):.2f} px/reading): sensor {s:6.1f} mm, action {a:5.1f} mm/s")
    print("   (the paper: 70.4 mm and 29.6 mm/s)")


if __name__ == "__main__":
    main()
