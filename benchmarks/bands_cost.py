"""What the discrepancy bands cost a Kalman fit: eager (every fit) against lazy (on the first band).

``KalmanASAMI(bands="discrepancy")`` estimates the bases' misfit by an embedded richer fit of the
same log (:mod:`asami_prob.estimators.discrepancy`). On main that fit ran at the end of every
``fit``; now ``fit`` stores what it needs and it runs on the first band asked of either model
(``std``, ``discrepancy``, ``bands_estimate_``). This times, per domain, the CPU time
(``time.process_time``, per fit: the best of ``--repeat`` timings of ``--inner`` fits each, as one fit
takes some 10-50 ms; the modes in turn within each round) of

* ``coefficients``: ``fit`` with ``bands="coefficients"``;
* ``eager``: ``fit`` with ``bands="discrepancy"`` then ``bands_estimate_`` read at once (the work
  of main's ``fit``; under a package without ``bands_estimate_``, main's own, ``fit`` alone);
* ``lazy``: ``fit`` with ``bands="discrepancy"``;

each without and with a ``std`` call afterwards (both models on 101 points, the estimate included
where it is lazy). The logs: the Aibo, 300 s, and the temperature block, its trial duration
(1800 s), both ``simulate(duration, seed=[6000, 1])``; bases ``Polynomial(3)`` and
``Polynomial(4)``. One untimed fit first warms the compiled kernels.

Run::

    PYTHONPATH=$PWD python benchmarks/bands_cost.py              # both domains, best of 3 x 20 fits
    PYTHONPATH=$PWD python benchmarks/bands_cost.py --domains aibo --repeat 5
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from asami_prob.estimators import KalmanASAMI
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo, Temperature

DOMAINS = {"aibo": (Aibo, 300.0), "temperature": (Temperature, None)}
MODES = ("coefficients", "eager", "lazy")


def log_of(name: str):
    """The domain's log: ``simulate(duration, seed=[6000, 1])`` (None: the domain's trial duration)."""
    make, duration = DOMAINS[name]
    domain = make()
    return domain.simulate(domain.trial_duration if duration is None else duration, seed=[6000, 1])


def one_fit(log, mode: str, with_std: bool, inner: int) -> float:
    """CPU seconds per fit in ``mode`` (and a std call on both models when ``with_std``), over ``inner`` fits."""
    bands = "coefficients" if mode == "coefficients" else "discrepancy"
    start = time.process_time()
    for _ in range(inner):
        k = KalmanASAMI(Polynomial(3), Polynomial(4), bands=bands).fit(log)
        if mode == "eager" and hasattr(type(k), "bands_estimate_"):
            k.bands_estimate_  # the richer fit now, as main's fit ran it
        if with_std:
            s, a = k.sensor_model, k.action_model
            s.std(np.linspace(*s.basis.domain, 101))
            a.std(np.linspace(*a.basis.domain, 101))
    return (time.process_time() - start) / inner


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domains", default=",".join(DOMAINS))
    parser.add_argument("--repeat", type=int, default=3, help="best of this many timings (default 3)")
    parser.add_argument("--inner", type=int, default=20, help="fits per timing, the time per fit reported (default 20)")
    args = parser.parse_args(argv)
    print("| domain | events | mode | fit (s) | fit + std (s) | fit vs coefficients |")
    print("|---|---|---|---|---|---|")
    for name in args.domains.split(","):
        log = log_of(name)
        warm = KalmanASAMI(Polynomial(3), Polynomial(4), bands="discrepancy").fit(log)  # compiles the kernels
        getattr(warm, "bands_estimate_", None)
        best = {}
        for _ in range(args.repeat):  # round robin: the machine's load falls on every mode alike
            for mode in MODES:
                for with_std in (False, True):
                    sample = one_fit(log, mode, with_std, args.inner)
                    best[mode, with_std] = min(sample, best.get((mode, with_std), sample))
        for mode in MODES:
            ratio = best[mode, False] / best["coefficients", False]
            print(f"| {name} | {len(log.t)} | {mode} | {best[mode, False]:.4f} | {best[mode, True]:.4f} | {ratio:.3f} |",
                  flush=True)


if __name__ == "__main__":
    main()
