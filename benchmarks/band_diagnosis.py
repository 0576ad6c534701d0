"""Why a band misses (issue 24): the records of ``benchmarks/band_coverage.py``, taken apart, no refit.

For each domain, fraction and model, from the cached trial records (``--cache``, the same
settings as the coverage run; it runs the trials it does not find):

* ``|z| q50, q95``: quantiles of the standardised errors |error| / std (a normal band: 0.67, 1.96);
* ``k50, k95``: the factor on the *discrepancy* parts (delta and the local term) that would bring
  the 50 % (95 %) band to its level, the coefficients' part unchanged (``inf``: not reachable;
  equal factors mean the band's size is wrong, different ones its shape, or tails);
* ``c95``: the factor on the *coefficients'* part alone that would (discrepancy unchanged);
* ``coef share``: the median over points of the coefficients' share of the variance;
* ``95 % by position``: the 95 % coverage in thirds of the evaluation points ordered along the
  input (low, middle, high: where along the range the band misses);
* sensor only, ``inside / past refs``: the 50 % / 95 % coverage and k95 of the points between the
  fit's two pinned references (the run's 1 % and 99 % readings) and of those past them (where the
  model extrapolates).

``--aibo-walking``: the Aibo's sensor coverage also against the mean reading *while walking*
(``Aibo.mean_reading(d, noise=walking_noise)``, what every reading of a log is drawn from) in
place of the truth's standing-still staircase (``ground_truth``: the paper's measured points),
the same gauge: how much of the Aibo's miss is that difference, which no log shows.

``--drift-level``: where the truth has a drift (the tank, some random machines), the action
coverage with the level removed by the median difference over the commands (what
:func:`asami_prob.coverage.truth_in_gauge` does) and by the mean (what it did before: the records'
errors less their mean).

``--alternatives``: two candidate changes scored by the cells (domain, fraction, model, level 50
or 95 %) whose coverage falls in issue 24's targets: the discrepancy parts scaled by one factor
inside the references and another past them (a grid, sensor model), and the normal quantiles
replaced by a unit-variance Student t's at the same width (both models).

Tuning seeds only (``--half tuning``, the default here): this is where settings are chosen.

Run::

    python benchmarks/band_diagnosis.py --n 100 --domains aibo,temperature,throttle --cache .band_cache
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from scipy.optimize import brentq

import band_coverage as bc
from asami_prob.coverage import z_value
from asami_prob.experiments.coverage_trials import DOMAINS, FRACTIONS, run_cached


def _pool(records, which, fraction):
    cells = [r["fractions"][str(fraction)][which] for r in records if "crashed" not in r["fractions"][str(fraction)]]
    return {k: np.concatenate([np.asarray(c[k], dtype=float) for c in cells]) for k in cells[0]}, cells


def _coverage(p, level, k=1.0, c=1.0):
    std = np.sqrt((c * p["coefficients"]) ** 2 + k * k * (p["discrepancy"] ** 2 + p["local"] ** 2))
    return float(np.mean(np.abs(p["error"]) <= z_value(level) * std))


def _factor(p, level, which="k"):
    f = (lambda x: _coverage(p, level, k=x) - level) if which == "k" else (lambda x: _coverage(p, level, c=x) - level)
    lo, hi = 1e-3, 1e3
    if f(hi) < 0:
        return np.inf
    if f(lo) > 0:
        return 0.0
    return brentq(f, lo, hi, xtol=1e-3)


def diagnose(records):
    lines = ["| domain | run | model | |z| q50 | |z| q95 | k50 | k95 | c95 | coef share | 95 % low / mid / high "
             "| inside refs: 50 / 95 %, k95 | past refs: 50 / 95 %, k95 |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for domain in dict.fromkeys(r["domain"] for r in records):
        mine = [r for r in records if r["domain"] == domain]
        for fraction in FRACTIONS:
            for which in ("sensor", "action"):
                p, cells = _pool(mine, which, fraction)
                std = np.sqrt(p["coefficients"] ** 2 + p["discrepancy"] ** 2 + p["local"] ** 2)
                with np.errstate(divide="ignore", invalid="ignore"):
                    z = np.abs(p["error"]) / std
                    share = np.nanmedian(p["coefficients"] ** 2 / std**2)
                q50, q95 = np.nanquantile(z, [0.5, 0.95])
                thirds = []
                for part in np.array_split(np.arange(len(cells[0]["error"])), 3):  # the truth's points are in input order
                    hit = [np.abs(np.asarray(c["error"])[part]) <= 1.96 * np.sqrt(
                        np.asarray(c["coefficients"])[part] ** 2 + np.asarray(c["discrepancy"])[part] ** 2
                        + np.asarray(c["local"])[part] ** 2) for c in cells]
                    thirds.append(f"{100 * np.mean(hit):.0f}")
                regions = ["", ""]
                fits = [r["fractions"][str(fraction)] for r in mine if "crashed" not in r["fractions"][str(fraction)]]
                if which == "sensor" and all("references" in c for c in fits):
                    inside = np.concatenate([(np.asarray(c["sensor"]["x"]) >= min(c["references"]))
                                             & (np.asarray(c["sensor"]["x"]) <= max(c["references"])) for c in fits])
                    for i, mask in enumerate((inside, ~inside)):
                        if mask.any():
                            q = {k: v[mask] for k, v in p.items()}
                            regions[i] = (f"{100 * _coverage(q, 0.5):.0f} / {100 * _coverage(q, 0.95):.0f} %, "
                                          f"{_factor(q, 0.95):.2f} (n {mask.sum()})")
                lines.append(f"| {domain} | {100 * fraction:.0f} % | {which[0].upper()} | {q50:.2f} | {q95:.2f} | "
                             f"{_factor(p, 0.5):.2f} | {_factor(p, 0.95):.2f} | {_factor(p, 0.95, 'c'):.2f} | "
                             f"{share:.2f} | {' / '.join(thirds)} | {regions[0]} | {regions[1]} |")
    return "\n".join(lines)


def aibo_walking(records) -> str:
    """The Aibo's sensor coverage at 50 % / 95 % against the standing truth and the walking mean reading."""
    from asami_prob.coverage import truth_in_gauge
    from asami_prob.sims import Aibo

    aibo = Aibo()
    truth = aibo.ground_truth()
    dense = np.linspace(600.0, 5000.0, 200001)
    walking = np.asarray(aibo.mean_reading(dense, noise=aibo.walking_noise))
    order = np.argsort(walking)
    if not np.all(np.diff(walking[order]) > 0):
        raise ValueError("the walking mean reading is not strictly monotone")
    lines = ["| run | trials | standing truth 50 % / 95 % | walking mean reading 50 % / 95 % |", "|---|---|---|---|"]
    for fraction in FRACTIONS:
        cells = [r["fractions"][str(fraction)] for r in records
                 if r["domain"] == "aibo" and "references" in r["fractions"][str(fraction)]]
        hits = {"standing": [], "walking": []}
        for c in cells:
            p = {k: np.asarray(v) for k, v in c["sensor"].items()}
            std = np.sqrt(p["coefficients"] ** 2 + p["discrepancy"] ** 2 + p["local"] ** 2)
            standing, _ = truth_in_gauge(truth, references=c["references"], span=c["span"], domain=aibo)
            w = np.interp(np.r_[c["references"], truth.observations], walking[order], dense[order])
            walking_g = (w[2:] - w[0]) * c["span"] / (w[1] - w[0])
            model = p["error"] + standing
            for name, target in (("standing", standing), ("walking", walking_g)):
                e = np.abs(model - target)
                hits[name].append([np.mean(e <= z_value(0.5) * std), np.mean(e <= z_value(0.95) * std)])
        cover = {k: 100 * np.mean(v, axis=0) for k, v in hits.items()}
        lines.append(f"| {100 * fraction:.0f} % | {len(cells)} | {cover['standing'][0]:.0f} / {cover['standing'][1]:.0f} % "
                     f"| {cover['walking'][0]:.0f} / {cover['walking'][1]:.0f} % |")
    return "\n".join(lines)


def drift_level(records) -> str:
    """50 % / 95 % action coverage of the drift trials, the level by the median against by the mean."""
    lines = ["| domain | run | trials | median level 50 % / 95 % | mean level 50 % / 95 % |", "|---|---|---|---|---|"]
    for domain in dict.fromkeys(r["domain"] for r in records):
        for fraction in FRACTIONS:
            cells = [r["fractions"][str(fraction)]["action"] for r in records if r["domain"] == domain and r["drift"]
                     and "crashed" not in r["fractions"][str(fraction)]]
            if not cells:
                continue
            hits = {"median": [], "mean": []}
            for c in cells:
                p = {k: np.asarray(v) for k, v in c.items()}
                for name, error in (("median", p["error"]), ("mean", p["error"] - np.mean(p["error"]))):
                    hits[name].append([_coverage({**p, "error": error}, level) for level in (0.5, 0.95)])
            cover = {k: 100 * np.mean(v, axis=0) for k, v in hits.items()}
            lines.append(f"| {domain} | {100 * fraction:.0f} % | {len(cells)} | {cover['median'][0]:.0f} / "
                         f"{cover['median'][1]:.0f} % | {cover['mean'][0]:.0f} / {cover['mean'][1]:.0f} % |")
    return "\n".join(lines)


def _in_target(c50, c95) -> int:
    return int(0.4 <= c50 <= 0.6) + int(0.9 <= c95 <= 0.98)


def alternatives(records) -> str:
    """The in/out-of-references scale grid (sensor) and Student-t quantiles (both models), scored on the targets."""
    from scipy.stats import t as student

    pools = {}
    for r in records:
        for fraction, c in r["fractions"].items():
            if "crashed" in c or "references" not in c:
                continue
            x = np.asarray(c["sensor"]["x"])
            inside = (x >= min(c["references"])) & (x <= max(c["references"]))
            for which in ("sensor", "action"):
                p = {k: np.asarray(v) for k, v in c[which].items() if k != "x"}
                p["inside"] = inside if which == "sensor" else np.ones(p["error"].size, bool)
                pools.setdefault((r["domain"], fraction, which), []).append(p)
    pools = {k: {f: np.concatenate([p[f] for p in v]) for f in v[0]} for k, v in pools.items()}

    def coverage(p, q50, q95, a_in=1.0, a_out=1.0):
        scale = np.where(p["inside"], a_in, a_out)
        std = np.sqrt(p["coefficients"] ** 2 + scale * (p["discrepancy"] ** 2 + p["local"] ** 2))
        e = np.abs(p["error"])
        return float(np.mean(e <= q50 * std)), float(np.mean(e <= q95 * std))

    normal = (z_value(0.5), z_value(0.95))
    sensor = {k: v for k, v in pools.items() if k[2] == "sensor"}
    now = sum(_in_target(*coverage(p, *normal)) for p in sensor.values())
    grid = []
    for a_in in (0.05, 0.1, 0.2, 0.3, 0.5, 1.0):
        for a_out in (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0):
            cells = [coverage(p, *normal, a_in, a_out) for p in sensor.values()]
            grid.append((sum(_in_target(*c) for c in cells), a_in, a_out, cells))
    best = max(grid, key=lambda g: g[0])
    lines = [f"sensor, variance factors inside / past the references: {now} of {2 * len(sensor)} cells in the "
             f"targets now (1 / 1), at best {best[0]} ({best[1]:g} / {best[2]:g}):"]
    for (key, _), c, c_now in zip(sensor.items(), best[3], [coverage(p, *normal) for p in sensor.values()]):
        lines.append(f"  {key[0]} {100 * float(key[1]):.0f} %: {100 * c_now[0]:.0f} / {100 * c_now[1]:.0f} % -> "
                     f"{100 * c[0]:.0f} / {100 * c[1]:.0f} %")
    now_all = sum(_in_target(*coverage(p, *normal)) for p in pools.values())
    lines.append(f"normal quantiles: {now_all} of {2 * len(pools)} cells in the targets (both models)")
    for nu in (3, 4, 5, 8):
        q = [float(student.ppf(0.5 + level / 2, nu) * np.sqrt((nu - 2) / nu)) for level in (0.5, 0.95)]
        cells = {k: coverage(p, *q) for k, p in pools.items()}
        shifts = [(100 * (cells[k][i] - coverage(p, *normal)[i])) for k, p in pools.items() for i in (0, 1)]
        lines.append(f"Student t, {nu} degrees of freedom: {sum(_in_target(*c) for c in cells.values())} cells; "
                     f"50 % levels moved {min(shifts[0::2]):+.0f} to {max(shifts[0::2]):+.0f} points, "
                     f"95 % levels {min(shifts[1::2]):+.0f} to {max(shifts[1::2]):+.0f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=30)
    parser.add_argument("--half", choices=sorted(bc.HALVES), default="tuning")
    parser.add_argument("--domains", default=",".join(DOMAINS))
    parser.add_argument("--bands", default="default")
    parser.add_argument("--cache", required=True)
    parser.add_argument("--aibo-walking", action="store_true", help="the Aibo's sensor against its walking mean reading too")
    parser.add_argument("--alternatives", action="store_true", help="score two candidate changes on the targets")
    parser.add_argument("--drift-level", action="store_true", help="drift trials: the action level by the median and the mean")
    args = parser.parse_args(argv)
    first = bc.HALVES[args.half]
    records = [run_cached(d, s, "kalman", args.bands, args.cache)
               for d in args.domains.split(",") for s in range(first, first + args.n)]
    print(f"kalman (bands={args.bands}), {args.n} trials a domain, {args.half} seeds {first}-{first + args.n - 1}")
    print(diagnose(records))
    if args.alternatives:
        print("\ncandidate changes, scored by the cells in issue 24's targets")
        print(alternatives(records))
    if args.drift_level:
        print("\nthe action models of the trials with a drift: its level removed by the median, or by the mean")
        print(drift_level(records))
    if args.aibo_walking:
        print("\nthe Aibo's sensor model against the truth (standing still) and the walking mean reading")
        print(aibo_walking(records))
    return 0


if __name__ == "__main__":
    sys.exit(main())
