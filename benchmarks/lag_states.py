"""What the Kalman estimator's lag states buy, and what they cost (issue 22).

On each domain, ``KalmanASAMI(Polynomial(3), Polynomial(4))`` without a lag state and with it
(learned, and fixed at the truth), report seeds 100-104 (not used to choose anything; the lag
prior's default was chosen on seeds 1-3, the tests use 301-304), trial-length logs:

* the sensor and action errors as ratios to the floors of the bases (``evaluation.floors``) and to
  the oracle fit (``evaluation.oracle_fit`` / ``evaluate``): means over the seeds;
* the learned time constant: median, and each seed's, against the truth;
* the CPU per observation of the compiled fit (after a warm-up fit, so no compile time);
* what ``choose_structure`` picks among command only, ``lag`` and ``sensor-lag`` (free-run criterion).

Domains: the throttle with its 0.25 s actuation lag (the default); the throttle with a 0.25 s
sensing lag and no actuation lag; the temperature block with an 8 s sensing lag and no heater lag;
the temperature block with its default 8 s heater (actuation) lag.

Usage: ``python benchmarks/lag_states.py [--seeds 100 101 ...]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.estimators.options import Lag
from asami_prob.evaluation import evaluate, floors, oracle_fit
from asami_prob.models import Polynomial
from asami_prob.sims import Temperature, Throttle
from asami_prob.structure import choose_structure

CASES = (
    ("throttle, actuation lag 0.25 s", Throttle(), "actuation", 0.25),
    ("throttle, sensing lag 0.25 s", Throttle(lag=0.0, sensor_lag=0.25), "sensing", 0.25),
    ("temperature, sensing lag 8 s", Temperature(lag=0.0, sensor_lag=8.0), "sensing", 8.0),
    ("temperature, heater lag 8 s", Temperature(), "actuation", 8.0),
)


def run(domain, lag, seed):
    log = domain.simulate(domain.trial_duration, seed)
    est = KalmanASAMI(Polynomial(3), Polynomial(4), lag=lag)
    start = time.process_time()
    est.fit(log)
    cpu = (time.process_time() - start) / log.n_observations
    truth = domain.ground_truth()
    floor = floors(est.sensor_model.basis, est.action_model.basis, truth)
    e = evaluate(est.sensor_model, est.action_model, truth,
                 oracle=oracle_fit(log, est.sensor_model.basis, est.action_model.basis))
    return (e.sensor_error / floor.sensor, e.action_error / floor.action, e.sensor_oracle_ratio,
            e.action_oracle_ratio, cpu, est.time_constants_)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102, 103, 104])
    args = parser.parse_args(argv)
    KalmanASAMI(Polynomial(3), Polynomial(4), lag=Lag(actuation="learn", sensing="learn")).fit(
        Throttle().simulate(5.0, 1))  # warm-up: the compile is not counted
    KalmanASAMI(Polynomial(3), Polynomial(4)).fit(Throttle().simulate(5.0, 1))
    print(f"seeds {args.seeds}; means over them; S, A: sensor and action error / floor; S/o, A/o: / oracle")
    for name, domain, kind, truth in CASES:
        print(f"\n{name}")
        print(f"  {'filter':<22}{'S':>7}{'A':>7}{'S/o':>7}{'A/o':>7}{'us/obs':>8}  tau (s): median [each seed]")
        for label, lag in (("no lag state", None), (f"{kind} learned", Lag(**{kind: "learn"})),
                           (f"{kind} fixed {truth:g} s", Lag(**{kind: truth}))):
            rows = [run(domain, lag, seed) for seed in args.seeds]
            m = np.array([r[:5] for r in rows]).mean(axis=0)
            taus = [r[5][kind][0] for r in rows] if lag is not None else []
            tau = f"{np.median(taus):.3g} [{', '.join(f'{t:.3g}' for t in taus)}]" if taus else ""
            print(f"  {label:<22}{m[0]:>7.2f}{m[1]:>7.2f}{m[2]:>7.2f}{m[3]:>7.2f}{1e6 * m[4]:>8.1f}  {tau}")
        picks = [choose_structure(domain.simulate(domain.trial_duration, seed),
                                  candidates=["command", "lag", "sensor-lag"]).plant_.name for seed in args.seeds]
        print(f"  choose_structure among command, lag, sensor-lag picked: {', '.join(picks)}")


if __name__ == "__main__":
    main()
