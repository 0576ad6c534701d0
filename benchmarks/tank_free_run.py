"""The tank's free-run prediction of a held-out hour: the learned plant against the same bases fitted with the true state.

Issue 22 asks that the tank's free run of a held-out log be within 1.5 x that of the same
structure fitted with the true state. For each report seed, ``sims.Tank()`` is simulated for
3 h (1 Hz, random pump levels held 3 min); the first 2 h are the training log, the last hour is
held out (the command held at the cut carried over, :func:`asami_prob.validation.split_log`).
On the training log:

* ``learned``: ``KalmanASAMI(Polynomial(3), Polynomial(4), drift=...)`` fitted from the readings
  and commands alone (``command``: drift=None, ``drift:poly:1``: drift=Polynomial(1));
* ``oracle``: the same bases fitted by least squares with the true level
  (:func:`asami_prob.evaluation.oracle_fit`);
* the baselines of :mod:`asami_prob.baselines` (FOPDT, ARX), fitted on the training readings.

Each is run free from the held-out hour's commands by :func:`asami_prob.predict` (the initial state
from the first readings, as ``asami-prob validate`` does) and scored by the RMSE of the predicted
readings (reading units, raw ADC counts). The ratio learned / oracle is the issue's figure.

Seeds: report 6000+ (the default ``--start``; nothing was chosen on them); tuning 5000+
(``--start 5000``, and benchmarks/drift_probe.py for the drift fit alone). Run::

    python benchmarks/tank_free_run.py --n 5
    python benchmarks/tank_free_run.py --start 6000 --n 3   # docs/structure.md, "Drift that converges"
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from asami_prob.baselines import fit_baselines
from asami_prob.estimators import KalmanASAMI
from asami_prob.evaluation import oracle_fit
from asami_prob.log import Log
from asami_prob.models import Polynomial
from asami_prob.prediction import predict
from asami_prob.sims import Tank
from asami_prob.validation import split_log

TRAIN_SECONDS, TEST_SECONDS = 7200.0, 3600.0
STRUCTURES = {"command": None, "drift:poly:1": 1}


def free_rmse(prediction) -> float:
    """RMSE of the free run's readings after its initial state (the first reading is where it starts)."""
    start = int(np.searchsorted(prediction.t, prediction.start, side="left"))
    err = (prediction.reading - prediction.readings)[start + 1 :]
    return float(np.sqrt(np.nanmean(err**2)))


def one_seed(seed: int) -> dict:
    log = Tank().simulate(TRAIN_SECONDS + TEST_SECONDS, seed=seed)
    holdout = TEST_SECONDS / (TRAIN_SECONDS + TEST_SECONDS)
    train, test = split_log(log, holdout)
    n = train.t.size
    train_with_state = Log(t=log.t[:n], command=log.command[:n], observation=log.observation[:n], state=log.state[:n])
    row = {"seed": seed}
    for name, degree in STRUCTURES.items():
        drift = None if degree is None else Polynomial(degree)
        fitted = KalmanASAMI(Polynomial(3), Polynomial(4), drift=drift).fit(train)
        row[f"learned {name}"] = free_rmse(predict(fitted, test))
        oracle = oracle_fit(train_with_state, fitted.sensor_model.basis, fitted.action_model.basis,
                            None if drift is None else fitted.drift_model.basis)
        row[f"oracle {name}"] = free_rmse(predict(oracle, test))
    for name, model, error in fit_baselines(train, names=("FOPDT", "ARX")):
        if model is None:
            row[name] = float("nan")  # could not be fitted: error says why
            continue
        free, _ = model.predict(test, k=None)  # at the held-out readings, from the first
        y = test.observation[np.isfinite(test.observation)]
        row[name] = float(np.sqrt(np.nanmean((np.asarray(free) - y)[1:] ** 2)))
    return row


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--start", type=int, default=6000, help="first seed (report seeds: 6000+)")
    parser.add_argument("--n", type=int, default=5, help="number of seeds")
    args = parser.parse_args(argv)
    rows, began = [], time.process_time()
    for seed in range(args.start, args.start + args.n):
        rows.append(one_seed(seed))
    names = [k for k in rows[0] if k != "seed"]
    print(f"Tank, {TRAIN_SECONDS / 3600:g} h fitted, the next {TEST_SECONDS / 3600:g} h run free; seeds "
          f"{args.start}-{args.start + args.n - 1}; free-run RMSE of the readings (raw counts)")
    print("seed  " + "".join(f"{k:>20}" for k in names) + "   learned/oracle (drift:poly:1)")
    for r in rows:
        ratio = r["learned drift:poly:1"] / r["oracle drift:poly:1"]
        print(f"{r['seed']:<6}" + "".join(f"{r[k]:20.1f}" for k in names) + f"   {ratio:8.2f}")
    med = {k: float(np.median([r[k] for r in rows])) for k in names}
    ratios = [r["learned drift:poly:1"] / r["oracle drift:poly:1"] for r in rows]
    print("median" + "".join(f"{med[k]:20.1f}" for k in names) + f"   {np.median(ratios):8.2f}")
    print(f"({time.process_time() - began:.0f} s CPU)")


if __name__ == "__main__":
    main()
