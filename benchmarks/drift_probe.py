"""Probe of the tank's drift fit: the free-run RMSE of benchmarks/tank_free_run.py's ``drift:poly:1``
structure, its slope D' and the sensor error, against the oracle (same bases, true state), per variant.

Variants (``--variant``): ``default`` (whatever the package on PYTHONPATH does; run it with
PYTHONPATH at a copy of main's package for main's behaviour), ``passes1`` / ``passes2`` (``passes=``
given), ``noprior`` (d's variance prior_std^2 from the first reading, as main); ``--passes`` gives
``passes=`` to ``default`` and ``noprior``. Seeds: tuning 5000+ (``--start``); report seeds are 6000+ and are run by
tank_free_run.py only. Run::

    python benchmarks/drift_probe.py --variant default --start 5000 --n 20
    python benchmarks/drift_probe.py --slope-only 1800 --n 20   # tests/test_drift.py's slope band
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.evaluation import oracle_fit, sensor_error
from asami_prob.log import Log
from asami_prob.models import Polynomial
from asami_prob.prediction import predict
from asami_prob.sims import Tank
from asami_prob.validation import split_log

TRAIN_SECONDS, TEST_SECONDS = 7200.0, 3600.0


def free_rmse(prediction) -> float:
    start = int(np.searchsorted(prediction.t, prediction.start, side="left"))
    err = (prediction.reading - prediction.readings)[start + 1 :]
    return float(np.sqrt(np.nanmean(err**2)))


def no_prior() -> None:
    """d's variance prior_std^2 from the first reading (main's prior), in place of the drift prior."""
    from asami_prob.estimators import kalman_extended

    def give(self, t):
        i_d = self._layout.id
        self.filter_.P[i_d, i_d] += np.eye(i_d.stop - i_d.start) * self.prior_std**2
        self._drift_readings = None

    kalman_extended.KalmanObjectPath._give_drift_prior = give


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", default="default", choices=("default", "passes1", "passes2", "noprior"))
    parser.add_argument("--passes", type=int, default=None)
    parser.add_argument("--start", type=int, default=5000, help="first seed (tuning seeds: 5000+)")
    parser.add_argument("--n", type=int, default=3)
    parser.add_argument("--slope-only", type=float, default=None, metavar="SECONDS",
                        help="fit a whole SECONDS-long log and print D' against the oracle's only")
    args = parser.parse_args(argv)
    kwargs = {}
    if args.variant in ("passes1", "passes2"):
        kwargs["passes"] = int(args.variant[-1])
    if args.variant in ("default", "noprior") and args.passes is not None:
        kwargs["passes"] = args.passes
    if args.variant == "noprior":
        no_prior()
    tank = Tank()
    truth = tank.ground_truth()
    for seed in range(args.start, args.start + args.n):
        began = time.process_time()
        if args.slope_only is not None:
            log = tank.simulate(args.slope_only, seed=seed)
            f = KalmanASAMI(Polynomial(3), Polynomial(4), drift=Polynomial(1), **kwargs).fit(
                Log(t=log.t, command=log.command, observation=log.observation))
            o = oracle_fit(log, f.sensor_model.basis, f.action_model.basis, f.drift_model.basis)
            d_learned = float(np.diff(f.drift_model(np.array([0.0, 1.0])))[0])
            d_oracle = float(np.diff(o.drift_model(np.array([300.0, 700.0])))[0] / 400)
            w = np.array([0.0, 1.0])
            dpsi = np.diff(np.atleast_2d(f.drift_model.basis.features(w)).reshape(2, -1), axis=0)[0]
            i_d = f._layout.id
            sd = float(np.sqrt(dpsi @ f.filter_.P[i_d, i_d] @ dpsi))  # the filter's posterior std of D'
            print(f"{args.variant:8s} seed {seed} {args.slope_only:g} s: D' {d_learned:+.5f} +- {sd:.5f} oracle {d_oracle:+.5f} "
                  f"ratio {d_learned / d_oracle:.3f}", flush=True)
            continue
        log = tank.simulate(TRAIN_SECONDS + TEST_SECONDS, seed=seed)
        train, test = split_log(log, TEST_SECONDS / (TRAIN_SECONDS + TEST_SECONDS))
        n = train.t.size
        with_state = Log(t=log.t[:n], command=log.command[:n], observation=log.observation[:n], state=log.state[:n])
        f = KalmanASAMI(Polynomial(3), Polynomial(4), drift=Polynomial(1), **kwargs).fit(train)
        o = oracle_fit(with_state, f.sensor_model.basis, f.action_model.basis, f.drift_model.basis)
        learned, oracle = free_rmse(predict(f, test)), free_rmse(predict(o, test))
        se, *_ = sensor_error(f.sensor_model, truth)
        so, *_ = sensor_error(o.sensor_model, truth)
        d_learned = float(np.diff(f.drift_model(np.array([0.0, 1.0])))[0])
        d_oracle = float(np.diff(o.drift_model(np.array([300.0, 700.0])))[0] / 400)
        print(f"{args.variant:8s} seed {seed} free-run learned {learned:6.1f} oracle {oracle:6.1f} ratio "
              f"{learned / oracle:5.2f} | sensor {se:6.1f} oracle {so:5.1f} | D' {d_learned:+.5f} oracle "
              f"{d_oracle:+.5f} | switch {f.switch_time_} ({time.process_time() - began:.0f} s CPU)", flush=True)


if __name__ == "__main__":
    main()
