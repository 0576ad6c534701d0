"""The ``sensor-disagreement`` warning's numbers: its statistic on clean and faulty two-sensor Aibo logs.

    python benchmarks/sensor_disagreement.py --seeds 101 102 103 104 105 106 107 108 109 110   # tuning
    python benchmarks/sensor_disagreement.py --seeds 0 1 2 3 4 5 6 7 8 9                     # reported

For each seed, :class:`~asami_prob.sims.TwoSensorAibo` 150 s, clean and with one fault on one sensor
(``sims.faults``: a 10 % bias jump, a frozen sensor; and ``noisy``, defined here: from a time in
40-60 % of the run, normal noise of 5 % of that sensor's reading span added), each fitted with
``KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(3)}, action=Polynomial(4))``; the
statistic is :func:`asami_prob.disagreement.sensor_disagreement`'s ``relative`` (the largest shift of
one sensor's disagreement with the other, over the learned state range) and the sensor it names.
Prints every row, then precision and recall of the rule at ``--threshold`` (default: the
warning's), and whether the faulty sensor was named, the other one, or neither (not told apart).
The threshold was chosen on tuning seeds 101-110; seeds 0-9 are reported.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from asami_prob.disagreement import sensor_disagreement
from asami_prob.estimators import KalmanASAMI
from asami_prob.log import Log
from asami_prob.models import Polynomial
from asami_prob.sims import TwoSensorAibo
from asami_prob.sims.faults import _replace, _time_in, bias_jump, frozen_sensor, per_sensor, reading_range
from asami_prob.warnings_rules import SENSOR_DISAGREEMENT


@per_sensor
def noisy(log: Log, seed, size: float = 0.05, start=(0.4, 0.6)) -> Log:
    """From a time in the ``start`` fractions of the run on, normal noise of ``size`` x the reading span added."""
    rng = np.random.default_rng(seed)
    low, high = reading_range(log)
    t_from = _time_in(log, rng, start)
    observation = log.observation.copy()
    after = (log.t >= t_from) & ~np.isnan(observation)
    observation[after] += size * (high - low) * rng.standard_normal(np.count_nonzero(after))
    return _replace(log, observation=observation)


FAULTS = {"bias": bias_jump, "frozen": frozen_sensor, "noisy": noisy}


def rows(seed: int, duration: float):
    log = TwoSensorAibo().simulate(duration, seed)
    cases = [("clean", None, log)]
    for fault, inject in FAULTS.items():
        for sensor in ("camera", "ir"):
            cases.append((fault, sensor, inject(log, seed, sensor=sensor)))
    for fault, sensor, faulty in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the screening's FitWarning (a frozen sensor's stuck readings)
            kf = KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(3)}, action=Polynomial(4)).fit(faulty)
        found = sensor_disagreement(kf, faulty)
        yield seed, fault, sensor, found.relative, found.worst, found.at


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    parser.add_argument("--duration", type=float, default=150.0)
    parser.add_argument("--threshold", type=float, default=SENSOR_DISAGREEMENT)
    args = parser.parse_args(argv)
    table = [row for seed in args.seeds for row in rows(seed, args.duration)]
    print(f"{'seed':>5s} {'fault':>7s} {'sensor':>7s} {'relative':>9s} {'named':>7s} {'at s':>6s}")
    for seed, fault, sensor, relative, worst, at in table:
        print(f"{seed:5d} {fault:>7s} {str(sensor):>7s} {relative:9.4f} {str(worst):>7s} {at:6.1f}")
    th = args.threshold
    clean = [r for r in table if r[1] == "clean"]
    print(f"\nthreshold {th:g}; clean: max {max(r[3] for r in clean):.4f}")
    false = sum(r[3] > th for r in clean)
    fired_all = false
    for fault in FAULTS:
        mine = [r for r in table if r[1] == fault]
        fired = [r for r in mine if r[3] > th]
        fired_all += len(fired)
        right = sum(r[4] == r[2] for r in fired)
        wrong = sum(r[4] is not None and r[4] != r[2] for r in fired)
        print(f"{fault:7s}: relative {min(r[3] for r in mine):.4f}-{max(r[3] for r in mine):.4f}; "
              f"recall {len(fired)}/{len(mine)}; of those warned: the faulty sensor named {right}, the other {wrong}, "
              f"not told apart {len(fired) - right - wrong}")
    print(f"clean logs warned: {false}/{len(clean)}; precision {fired_all - false}/{fired_all}")


if __name__ == "__main__":
    main()
