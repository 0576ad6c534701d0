"""Why a learned lag crashes on some random machines: the error, the time, tau and P at the failure.

Tuning machines only (``RandomMachine(seed)``, seeds 5000-5999; the log ``simulate(trial_duration,
seed=[seed, 1])`` as in ``benchmarks/tune_on_random_machines.py``), the configurations of its grid
``kalman-lags``. For each run: the error (or none), the time of the last event the filter took, the
learned taus (exp of log tau; the range of the tau states over the snapshots), the condition number
of P, its smallest eigenvalue, its asymmetry, and the oracle ratios when it did not crash.

Run::

    python benchmarks/lag_crashes.py                      # seeds 5014 5020 5032, all three lags
    python benchmarks/lag_crashes.py --seeds 5014 --lags actuation --engine python
    python benchmarks/lag_crashes.py --seeds 5020 --lags sensing --duration 20 --trace 30   # event by event
    python benchmarks/lag_crashes.py --seeds $(seq 5000 5039) --rows rows.json   # the grid's rows, per seed
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.estimators.kernels import kalman as steps
from asami_prob.estimators.options import Lag
from asami_prob.evaluation import evaluate, oracle_fit
from asami_prob.models import Polynomial
from asami_prob.sims import RandomMachine

LAGS = {"actuation": {"actuation": "learn"}, "sensing": {"sensing": "learn"},
        "both": {"actuation": "learn", "sensing": "learn"}}


def state_report(est) -> str:
    """The filter's state as it stands (after a crash: at the failure): time, taus, P's conditioning."""
    st, layout = est._st, est._layout
    x, p = est.filter_.x[:, 0], np.asarray(est.filter_.P)
    parts = [f"t={st[steps.T] - st[steps.T0]:.3f} s"]
    for name, index in (("tau_a", layout.ita), ("tau_s", layout.its)):
        if index is not None:
            parts.append(f"log {name}={x[index]:.4g} ({name}={np.exp(min(x[index], 700.0)):.4g} s, "
                         f"log sd {math.sqrt(max(p[index, index], 0)):.3g})")
    for name, index in (("r", layout.ir), ("L", layout.il)):
        if index is not None:
            parts.append(f"{name}={x[index]:.4g}")
    parts.append(f"W={x[0]:.4g} P00={p[0, 0]:.3g} q_W={st[steps.Q]:.3g}")
    if np.all(np.isfinite(p)):
        eig = np.linalg.eigvalsh(0.5 * (p + p.T))
        parts.append(f"cond(P)={np.linalg.cond(p):.3g} min eig={eig[0]:.3g} max eig={eig[-1]:.3g} "
                     f"asym={np.max(np.abs(p - p.T)):.3g}")
    else:
        parts.append(f"P not finite ({np.sum(~np.isfinite(p))} entries)")
    return "  ".join(parts)


class Traced(KalmanASAMI):
    """KalmanASAMI fed event by event in ``fit`` (the same steps), its state recorded after each event."""

    trace_ = ()

    def _replay(self, events, progress=None):
        return super(KalmanASAMI, self)._replay(events, progress)

    def _record(self, t, c, o):
        if not isinstance(self.trace_, list):
            self.trace_ = []
        x, p, st, layout = self.filter_.x[:, 0], np.asarray(self.filter_.P), self._st, self._layout
        taus = " ".join(f"{name}={x[k]:.4g}+-{math.sqrt(max(p[k, k], 0)):.3g}"
                        for name, k in (("log ta", layout.ita), ("log ts", layout.its)) if k is not None)
        min_eig = np.linalg.eigvalsh(p)[0] if np.all(np.isfinite(p)) else math.nan
        self.trace_.append(f"  t={t:.6g} c={c:.4g} o={o:.4g} {taus} W={x[0]:.4g} y={st[steps.INNOVATION]:.3g} "
                           f"S={st[steps.INNOVATION_VARIANCE]:.3g} q_W={st[steps.Q]:.3g} min eig(P)={min_eig:.3g}")

    def _start_steps(self, engine, x, p):
        super()._start_steps(engine, x, p)
        inner, record = self._steps, self._record

        class Recorded:  # the same steps, the state recorded after each
            replay, snapshot = inner.replay, inner.snapshot

            @staticmethod
            def command(st, t, c):
                status = inner.command(st, t, c)
                record(t, c, math.nan)
                return status

            @staticmethod
            def observation(st, history, hrow, t, o):
                status = inner.observation(st, history, hrow, t, o)
                record(t, math.nan, o)
                return status

        self._steps = Recorded


def trace(seed: int, kind: str, engine: str, last: int, duration: float | None = None) -> str:
    """The fit event by event: the filter's state after each of the last events before a crash."""
    machine = RandomMachine(seed)
    log = machine.simulate(machine.trial_duration if duration is None else duration, seed=[seed, 1])
    est = Traced(Polynomial(3), Polynomial(4), lag=Lag(**LAGS[kind]), engine=engine)
    try:
        est.fit(log)
        end = "  (no crash)"
    except Exception as error:
        end = f"  CRASH {type(error).__name__}: {error}"
    return "\n".join(est.trace_[-last:] + [end])


def run(seed: int, kind: str, engine: str, duration: float | None = None) -> str:
    machine = RandomMachine(seed)
    log = machine.simulate(machine.trial_duration if duration is None else duration, seed=[seed, 1])
    interval = float(np.median(np.diff(log.t[np.isfinite(log.observation)])))
    head = (f"{seed} {kind:<9} ({log.t[-1] - log.t[0]:.0f} s log, reading interval {interval:.3g} s, "
            f"true lags {machine.true_lags})")
    est = KalmanASAMI(Polynomial(3), Polynomial(4), lag=Lag(**LAGS[kind]), engine=engine)
    try:
        est.fit(log)
    except Exception as error:
        return f"{head}\n  CRASH {type(error).__name__}: {error}\n  {state_report(est)}"
    oracle = oracle_fit(log, est.sensor_model.basis, est.action_model.basis)
    e = evaluate(est.sensor_model, est.action_model, machine.ground_truth(), oracle=oracle)
    return (f"{head}\n  ok: S/o={e.sensor_oracle_ratio:.3g} A/o={e.action_oracle_ratio:.3g} success={e.success}\n"
            f"  {state_report(est)}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="*", default=[5014, 5020, 5032])
    parser.add_argument("--lags", nargs="*", default=list(LAGS), choices=list(LAGS))
    parser.add_argument("--engine", default="compiled", choices=["compiled", "python"])
    parser.add_argument("--duration", type=float, default=None, help="log length, s (default: the trial's)")
    parser.add_argument("--rows", help="write the kalman-lags grid's rows (tune_on_random_machines.trial) to "
                        "this JSON file, for the seeds given, and stop")
    parser.add_argument("--trace", type=int, default=0, help="stream the log; print this many last events")
    args = parser.parse_args(argv)
    if args.rows:
        sys.path.insert(0, str(Path(__file__).parent))
        from tune_on_random_machines import GRIDS, trial

        rows = [trial(seed, "kalman-lags", name) for seed in args.seeds for name in GRIDS["kalman-lags"]]
        Path(args.rows).write_text(json.dumps(rows, indent=1))
        return 0
    for seed in args.seeds:
        if not 5000 <= seed < 6000:
            parser.error("tuning seeds are 5000-5999")
        for kind in args.lags:
            if args.trace:
                print(f"{seed} {kind}:\n" + trace(seed, kind, args.engine, args.trace, args.duration), flush=True)
            else:
                print(run(seed, kind, args.engine, args.duration), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
