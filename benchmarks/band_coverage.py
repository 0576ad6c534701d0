"""Coverage of the learned models' bands against the truth, and the filter's NIS (issue 24).

For every domain (the simulated Aibo, the temperature block, the throttle cart, the tank, and
random machines) and N trials, each trial's log is ``domain.simulate(domain.trial_duration,
seed=[seed, 1])`` (a random machine is ``RandomMachine(seed)`` itself); the estimator is fitted on
the first 25 %, 50 % and 100 % of the log's duration (the usual bases, ``Polynomial(3)`` sensor and
``Polynomial(4)`` action, and ``drift=Polynomial(1)`` where the truth's rate depends on the state:
the tank, random machines with a drift) (a fresh fit on the truncated log: its
references, and so its gauge, are the truncated log's), and at each fraction the 50 % and 95 %
bands (``model.std(x)``) of both models are checked at the truth's evaluation points
(``truth.observations``/``states`` and ``truth.commands``), the truth mapped into the reported
model's gauge by :mod:`asami_prob.coverage` (the pinned gauge for the Kalman estimator, the
least-squares affine map for classic ASAMI). NIS is the mean normalised innovation squared of the
whole run (every observation of the 100 % fit), one mean per trial, then the median and the
pooled mean over trials.

Seeds: trial i has seed ``first + i``. Tuning seeds (anything chosen on measurements, such as the
discrepancy options) are 5000-5999 (``--seeds tune``); reported figures are on 6000 and up
(``--seeds report``, the default). The two are never mixed.

Run::

    python benchmarks/band_coverage.py --quick                 # 3 trials a domain, report seeds
    python benchmarks/band_coverage.py --n 100                 # the record
    python benchmarks/band_coverage.py --n 20 --seeds tune --bands none   # tuning: coefficient bands only
    python benchmarks/band_coverage.py --n 20 --estimator classic
    python benchmarks/band_coverage.py --n 20 --bands discrepancy   # also the same fits' coefficient bands

Classic ASAMI with ``bands=None`` has no band (plain ``LinearModel``, no ``std``): nothing to cover.

A fit that raises is counted as a crash and left out of the coverage (never hidden: the count is
printed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace

import numpy as np

from asami_prob.coverage import LEVELS, band_coverage
from asami_prob.estimators.discrepancy import BANDS
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.log import Log
from asami_prob.models import GaussianLinearModel, Polynomial
from asami_prob.models.sandwich import Sandwich
from asami_prob.sims import Aibo, RandomMachine, Tank, Temperature, Throttle

FRACTIONS = (0.25, 0.5, 1.0)
#: classic ASAMI's --bands: the block sandwich (the option's default) or HC0 (every row its own group)
CLASSIC_BANDS = {"sandwich": Sandwich(), "hc0": Sandwich(blocks=None)}
SEEDS = {"tune": 5000, "report": 6000}
DOMAINS = {
    "aibo": lambda seed: Aibo(),
    "temperature": lambda seed: Temperature(),
    "throttle": lambda seed: Throttle(),
    "tank": lambda seed: Tank(),
    "random": lambda seed: RandomMachine(seed),
}


def make_estimator(name: str, bands: str, drift: bool):
    """The project's usual bases (cubic sensor, quartic action), with a linear drift where the truth has one."""
    s, a = Polynomial(3), Polynomial(4)
    options = {"drift": Polynomial(1)} if drift else {}
    if name == "classic":
        return ClassicASAMI(s, a, bands=CLASSIC_BANDS["sandwich" if bands == "default" else bands], **options)
    if bands != "default":
        options["bands"] = BANDS[bands]
    return KalmanASAMI(s, a, **options)


def coefficients_only(model):
    """The same model with the coefficients' band alone (the means untouched): ``bands="coefficients"``."""
    if isinstance(model, GaussianLinearModel) and (model.discrepancy or model.local_discrepancy is not None):
        return replace(model, discrepancy=0.0, local_discrepancy=None)
    return model


def head(log: Log, fraction: float) -> Log:
    """The events of the first ``fraction`` of the log's duration."""
    if fraction >= 1.0:
        return log
    n = int(np.searchsorted(log.t, log.t[0] + fraction * log.duration, side="right"))
    return Log(log.t[:n], log.command[:n], log.observation[:n], log.state[:n])


def _cell(c) -> dict:
    return {"sensor": list(c.sensor), "action": list(c.action), "n_sensor": c.n_sensor, "n_action": c.n_action}


def run_trial(domain_name: str, seed: int, estimator: str, bands: str) -> dict:
    """One trial's coverage at each fraction. With Kalman discrepancy bands, ``"coefficients"`` is
    also the coverage of the same fit's coefficient bands alone (``coefficient_std``: the means are
    bit-identical, so this is what ``bands="coefficients"`` reports, without a second fit)."""
    domain = DOMAINS[domain_name](seed)
    truth = domain.ground_truth()
    log = domain.simulate(domain.trial_duration, seed=[seed, 1])
    row = {"domain": domain_name, "seed": seed, "drift": truth.drift_states is not None, "fractions": {}}
    for fraction in FRACTIONS:
        try:
            fitted = make_estimator(estimator, bands, truth.drift_states is not None).fit(head(log, fraction))
            s, a = fitted.sensor_model, fitted.action_model
            if estimator == "kalman":
                gauge = dict(gauge="pinned", references=fitted.references_, span=fitted.span, domain=domain)
            else:
                gauge = dict(gauge="affine")
            c = band_coverage(s, a, truth, **gauge)
            cell = _cell(c)
            s0, a0 = coefficients_only(s), coefficients_only(a)
            if estimator == "kalman" and (s0 is not s or a0 is not a):
                cell["coefficients"] = _cell(band_coverage(s0, a0, truth, **gauge))
        except Exception as error:  # a crash: counted, never hidden
            row["fractions"][fraction] = {"crashed": f"{type(error).__name__}: {error}"}
            continue
        row["fractions"][fraction] = cell
        if fraction == 1.0 and "innovation" in fitted.history.columns:
            nis = fitted.history.normalised_innovation_squared()
            row["nis"] = float(np.mean(nis[np.isfinite(nis)]))
    return row


def summarise(rows: list[dict], part: str | None = None) -> list[dict]:
    """Per (domain, fraction): pooled coverage at each level of each model, and the NIS of the trials.

    ``part="coefficients"``: the coefficient bands of the same fits (where run_trial recorded them)."""
    out = []
    for domain in dict.fromkeys(r["domain"] for r in rows):
        mine = [r for r in rows if r["domain"] == domain]
        nis = np.array([r["nis"] for r in mine if "nis" in r])
        for fraction in FRACTIONS:
            cells = [r["fractions"][fraction] for r in mine]
            ok = [c for c in cells if "crashed" not in c]
            if part is not None:
                ok = [c[part] if part in c else c for c in ok]
            entry = {"domain": domain, "fraction": fraction, "trials": len(ok), "crashed": len(cells) - len(ok)}
            for which in ("sensor", "action"):
                n = sum(c[f"n_{which}"] for c in ok)
                for i, level in enumerate(LEVELS):
                    entry[f"{which}_{level:g}"] = sum(c[which][i] for c in ok) / n if n else math.nan
            if fraction == 1.0:
                entry["nis_median"] = float(np.median(nis)) if nis.size else math.nan
                entry["nis_mean"] = float(np.mean(nis)) if nis.size else math.nan
            out.append(entry)
    return out


def format_table(summary: list[dict]) -> str:
    lines = ["| domain | run | trials | sensor 50 % | sensor 95 % | action 50 % | action 95 % | NIS median (mean) |",
             "|---|---|---|---|---|---|---|---|"]
    for e in summary:
        nis = f"{e['nis_median']:.2f} ({e['nis_mean']:.2f})" if "nis_median" in e else ""
        crashed = f" (+{e['crashed']} crashed)" if e["crashed"] else ""
        lines.append(
            f"| {e['domain']} | {100 * e['fraction']:.0f} % | {e['trials']}{crashed} | {100 * e['sensor_0.5']:.0f} % "
            f"| {100 * e['sensor_0.95']:.0f} % | {100 * e['action_0.5']:.0f} % | {100 * e['action_0.95']:.0f} % | {nis} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=100, help="trials per domain (the record: 100)")
    parser.add_argument("--quick", action="store_true", help="3 trials per domain")
    parser.add_argument("--seeds", choices=sorted(SEEDS), default="report")
    parser.add_argument("--domains", default=",".join(DOMAINS), help="comma-separated, of " + ", ".join(DOMAINS))
    parser.add_argument("--estimator", choices=("kalman", "classic"), default="kalman")
    parser.add_argument("--bands", default="default",
                        help="kalman: 'default' (the estimator's) or a key of discrepancy.BANDS (with a discrepancy, "
                             "the coefficient bands of the same fits are printed too); classic: 'sandwich' or 'hc0'")
    parser.add_argument("--json", help="write every trial's figures here")
    args = parser.parse_args(argv)
    n = 3 if args.quick else args.n
    first = SEEDS[args.seeds]
    rows = []
    start = time.perf_counter()
    for domain in args.domains.split(","):
        for seed in range(first, first + n):
            rows.append(run_trial(domain, seed, args.estimator, args.bands))
    summary = summarise(rows)
    print(f"{args.estimator} (bands={args.bands}), {n} trials a domain, {args.seeds} seeds {first}-{first + n - 1}, "
          f"{time.perf_counter() - start:.0f} s")
    print(format_table(summary))
    out = {"args": vars(args), "summary": summary, "rows": rows}
    if any("coefficients" in c for r in rows for c in r["fractions"].values()):
        out["summary_coefficients"] = summarise(rows, "coefficients")
        print("\nthe same fits, coefficient bands alone (bands='coefficients'; the means are bit-identical)")
        print(format_table(out["summary_coefficients"]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
