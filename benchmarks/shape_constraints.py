"""When shape constraints help, and what they cost in time: every domain, three estimators, four situations.

Constraints are what a user knows of the machine without measuring it: whether the reading grows or
shrinks as the state grows, whether a positive command raises or lowers the state, and that the zero
command leaves the state at rest. In each estimator's own units (the constraints are stated there):

* sensor: ``Monotone`` (increasing for the Kalman and batch estimators, whose pinned gauge has
  S(o_1) = 0 < S(o_2) = D; for classic ASAMI with A0(c) = c, increasing when the reading moves
  with the state the commands push, decreasing otherwise);
* action: ``Monotone`` (increasing for classic ASAMI with A0(c) = c; for the pinned gauge, increasing
  when the reading and the command move the state the same way) and ``FixedValue(0.0, 0.0)``.

Situations, on each domain's default simulator and trial duration T: ``full`` (the whole trial),
``early`` (the first T / 5: early in a run), ``sparse`` (the whole trial with 90 % of the frames
dropped, ``sims.faults.drop_frames``: few data), ``outliers`` (5 % of the readings replaced by wrong
detections uniform over the reading range, ``sims.faults.gross_outliers``).

Figures per (domain, situation, estimator): successes (the evaluation's criteria), the mean sensor
and action errors over the successful trials as ratios to the floors of the cubic and quartic bases,
and the mean wall time of ``fit``. ``+c``: with the constraints; ``huber``: BatchASAMI's robust loss.

Seeds: reported on 7100-7107 (``--seeds 8``); nothing here was tuned (the constraints follow from
the domains' physics; every estimator keeps its defaults).

    .venv/bin/python benchmarks/shape_constraints.py [--seeds 8] [--domains aibo temperature throttle]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from asami_prob.estimators import BatchASAMI, ClassicASAMI, KalmanASAMI
from asami_prob.evaluation import evaluate, floors
from asami_prob.models import FixedValue, Monotone, Polynomial
from asami_prob.sims import get_domain
from asami_prob.sims.faults import drop_frames, gross_outliers

#: The physics a user knows: does the reading grow with the state; does a positive command raise it.
#: Aibo: the beacon looks taller as the distance shrinks, and a forward command shrinks it.
#: Temperature: the thermistor's reading grows with the temperature; heating raises it.
#: Throttle: the encoder's pulse period shrinks as the speed grows; throttle raises the speed.
READING_GROWS = {"aibo": False, "temperature": True, "throttle": False}
COMMAND_RAISES = {"aibo": False, "temperature": True, "throttle": True}


def _direction(increasing: bool) -> str:
    return "increasing" if increasing else "decreasing"


def constraints_for(domain: str, estimator: str) -> tuple:
    """(sensor constraints, action constraints) in the estimator's own units."""
    same = READING_GROWS[domain] == COMMAND_RAISES[domain]
    if estimator == "classic":  # own units follow A0(c) = c: A increasing
        sensor, action = _direction(same), "increasing"
    else:  # the pinned gauge: S increasing
        sensor, action = "increasing", _direction(same)
    return Monotone(sensor), [Monotone(action), FixedValue(0.0, 0.0)]


def configurations(domain: str):
    s, a = Polynomial(3), Polynomial(4)
    out = []
    for name, make in (("classic", lambda **kw: ClassicASAMI(s, a, **kw)), ("kalman", lambda **kw: KalmanASAMI(s, a, **kw)),
                       ("batch", lambda **kw: BatchASAMI(s, a, **kw))):
        sc, ac = constraints_for(domain, name)
        out.append((name, lambda make=make: make()))
        out.append((name + " +c", lambda make=make, sc=sc, ac=ac: make(sensor_constraints=sc, action_constraints=ac)))
    sc, ac = constraints_for(domain, "batch")
    out.append(("batch huber +c", lambda: BatchASAMI(s, a, loss="huber", sensor_constraints=sc, action_constraints=ac)))
    return out


def situation_log(domain, situation: str, seed: int):
    duration = domain.trial_duration
    if situation == "early":
        return domain.simulate(duration / 5.0, seed=seed)
    log = domain.simulate(duration, seed=seed)
    if situation == "sparse":
        return drop_frames(log, seed=seed, fraction=0.9)
    if situation == "outliers":
        return gross_outliers(log, seed=seed, fraction=0.05)
    return log


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--domains", nargs="+", default=["aibo", "temperature", "throttle"])
    parser.add_argument("--situations", nargs="+", default=["full", "early", "sparse", "outliers"])
    args = parser.parse_args(argv)
    seeds = [7100 + i for i in range(args.seeds)]
    print(f"shape constraints: seeds {seeds[0]}-{seeds[-1]}; cubic sensor, quartic action; "
          "S, A: mean error / floor over the successful trials")
    print(f"{'domain':<13}{'situation':<10}{'estimator':<16}{'success':>8}{'S x floor':>11}{'A x floor':>11}{'fit (s)':>9}")
    for name in args.domains:
        domain = get_domain(name)
        truth = domain.ground_truth()
        floor = floors(Polynomial(3), Polynomial(4), truth)
        for situation in args.situations:
            logs = [situation_log(domain, situation, seed) for seed in seeds]
            for label, make in configurations(name):
                sensor, action, seconds, ok = [], [], [], 0
                for log in logs:
                    est = make()
                    start = time.perf_counter()
                    try:
                        est.fit(log)
                        e = evaluate(est.sensor_model, est.action_model, truth)
                    except ValueError:  # a failed fit counts as a failure
                        seconds.append(time.perf_counter() - start)
                        continue
                    seconds.append(time.perf_counter() - start)
                    if e.success:
                        ok += 1
                        sensor.append(e.sensor_error / floor.sensor)
                        action.append(e.action_error / floor.action)
                mean = lambda v: f"{np.mean(v):.2f}" if v else "n/a"
                print(f"{name:<13}{situation:<10}{label:<16}{f'{ok}/{len(logs)}':>8}{mean(sensor):>11}{mean(action):>11}"
                      f"{np.mean(seconds):>9.2f}", flush=True)


if __name__ == "__main__":
    main()
