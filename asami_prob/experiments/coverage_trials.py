"""Coverage trials of the learned models' bands (issue 24): fits on the first 25 %, 50 % and 100 % of a log.

One trial is one domain and one seed: the log ``domain.simulate(domain.trial_duration,
seed=[seed, 1])``, and an estimator (from a factory) fitted afresh on the first ``fraction`` of its
duration for each fraction (a fresh fit on the truncated log: its references, and so its gauge,
are the truncated log's). At each fraction the record keeps, at every evaluation point of the
truth (``truth.observations`` for the sensor model, ``truth.commands`` for the action model), the
error of the learned model against the truth in its gauge and the parts of its band
(:func:`asami_prob.coverage.band_parts`): the coefficients' standard deviation, the
discrepancy's and the local difference's. A band of any level, and any recombination of the
parts, is then a computation on the record, without refitting: the reliability diagram (nominal
level against covered fraction) and the diagnosis of a miss (is it the coefficients' part, the
discrepancy's size, its shape) both read the records.

Records are plain JSON (lists and numbers), cached one file per trial by :func:`run_cached`
(``benchmarks/band_coverage.py --cache``, ``notebooks/convergence.ipynb``), so a rerun with more
trials or another summary computes only what it has not seen.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from ..coverage import band_parts, reading_inverse, z_value
from ..estimators import ClassicASAMI, KalmanASAMI
from ..estimators.discrepancy import BANDS
from ..log import Log
from ..models import Polynomial
from ..models.sandwich import Sandwich
from ..sims import Aibo, RandomMachine, Tank, Temperature, Throttle

__all__ = ["FRACTIONS", "DIAGRAM_LEVELS", "DOMAINS", "head", "coverage_trial", "covered", "pooled_coverage",
           "trial_fractions", "Factory", "run_cached"]

#: Parts of the run each trial is fitted on.
FRACTIONS = (0.25, 0.5, 1.0)
#: The reliability diagram's nominal levels.
DIAGRAM_LEVELS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)


def head(log: Log, fraction: float) -> Log:
    """The events of the first ``fraction`` of the log's duration."""
    if fraction >= 1.0:
        return log
    n = int(np.searchsorted(log.t, log.t[0] + fraction * log.duration, side="right"))
    return Log(log.t[:n], log.command[:n], log.observation[:n], log.state[:n])


def _gauge(fitted, inverse, gauge: str) -> dict:
    if gauge == "pinned":
        return dict(gauge="pinned", references=fitted.references_, span=fitted.span, inverse=inverse)
    return dict(gauge="affine")


def coverage_trial(domain, seed: int, factory, gauge: str = "pinned", fractions=FRACTIONS, inverse=None,
                   inverse_points: int = 200001) -> dict:
    """One trial's record: at each fraction, the errors and band parts of both models, the fit's mean NIS.

    Parameters
    ----------
    domain : Domain
        A simulated domain (``ground_truth``, ``simulate``, ``trial_duration``).
    seed : int
        The log is ``domain.simulate(domain.trial_duration, seed=[seed, 1])``.
    factory : callable
        ``factory(drift)`` returns an unfitted estimator; ``drift`` is whether the truth's rate
        depends on the state (the estimator should then be given a drift model).
    gauge : {"pinned", "affine"}
        How the truth is mapped into the reported model's gauge (:func:`asami_prob.coverage.truth_in_gauge`).
    inverse : ReadingInverse, optional
        ``reading_inverse(domain, domain.ground_truth())``, if already computed (the costly part of
        a trial on a domain whose mean reading is slow); computed once per trial otherwise, on
        ``inverse_points`` states.

    Returns
    -------
    dict
        ``{"seed", "drift", "seconds", "fractions": {str(fraction): cell}}``, a cell
        ``{"sensor": parts, "action": parts, "nis": float or None}`` (and, in the pinned gauge,
        ``references`` and ``span``) (parts as lists, see
        :func:`asami_prob.coverage.band_parts`) or ``{"crashed": message}`` for a fit that raised.
    """
    start = time.process_time()
    truth = domain.ground_truth()
    drift = truth.drift_states is not None
    log = domain.simulate(domain.trial_duration, seed=[seed, 1])
    if gauge == "pinned" and inverse is None:
        inverse = reading_inverse(domain, truth, inverse_points)
    record = {"seed": int(seed), "drift": drift, "fractions": {}}
    for fraction in fractions:
        try:
            fitted = factory(drift).fit(head(log, fraction))
            parts = band_parts(fitted.sensor_model, fitted.action_model, truth, **_gauge(fitted, inverse, gauge))
        except Exception as error:  # a crash: counted by the summaries, never hidden
            record["fractions"][str(fraction)] = {"crashed": f"{type(error).__name__}: {error}"}
            continue
        cell = {which: {k: np.asarray(v, dtype=float).tolist() for k, v in part.items()} for which, part in parts.items()}
        nis = None
        if "innovation" in fitted.history.columns and len(fitted.history.t):
            values = fitted.history.normalised_innovation_squared()
            values = values[np.isfinite(values)]
            nis = float(np.mean(values)) if values.size else None
        cell["nis"] = nis
        if gauge == "pinned":
            cell["references"], cell["span"] = [float(r) for r in fitted.references_], float(fitted.span)
        record["fractions"][str(fraction)] = cell
    record["seconds"] = time.process_time() - start
    return record


def _std(part: dict, discrepancy_scale: float = 1.0, coefficient_scale: float = 1.0) -> np.ndarray:
    coefficients = coefficient_scale * np.asarray(part["coefficients"])
    delta = discrepancy_scale * np.asarray(part["discrepancy"])
    local = discrepancy_scale * np.asarray(part["local"])
    return np.sqrt(coefficients**2 + delta**2 + local**2)


def covered(part: dict, level: float, parts: str = "all", **scales) -> np.ndarray:
    """Whether each point's error is inside the band of ``level`` (bool array).

    ``parts="coefficients"``: the coefficients' part alone; ``scales``: ``discrepancy_scale``,
    ``coefficient_scale`` multiply those parts' standard deviations (a diagnosis, not the method).
    A point with zero error and a zero band (a pinned reference) is covered.
    """
    error = np.abs(np.asarray(part["error"]))
    if parts == "coefficients":
        std = scales.get("coefficient_scale", 1.0) * np.asarray(part["coefficients"])
    else:
        std = _std(part, **scales)
    return error <= z_value(level) * std


def trial_fractions(records, which: str, fraction: float, level: float, **options) -> np.ndarray:
    """Per trial (crashes left out), the covered fraction of the ``which`` model's points."""
    out = []
    for record in records:
        cell = record["fractions"][str(fraction)]
        if "crashed" not in cell:
            out.append(float(np.mean(covered(cell[which], level, **options))))
    return np.array(out)


def pooled_coverage(records, which: str, fraction: float, level: float, **options) -> tuple:
    """(pooled covered fraction over the trials' points, its standard error over trials, trials).

    The standard error is that of the mean of the per-trial covered fractions (the points of one
    trial are correlated, so the trial is the unit): sd / sqrt(n).
    """
    hits = points = 0
    for record in records:
        cell = record["fractions"][str(fraction)]
        if "crashed" not in cell:
            inside = covered(cell[which], level, **options)
            hits, points = hits + int(inside.sum()), points + inside.size
    per_trial = trial_fractions(records, which, fraction, level, **options)
    n = per_trial.size
    se = float(np.std(per_trial, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return (hits / points if points else math.nan), se, n


# ---- the five domains, the usual estimators, and a cache of records -------------------------
#: classic ASAMI's bands settings: the block sandwich (the option's default) or HC0 (every row its own group)
CLASSIC_BANDS = {"sandwich": Sandwich(), "hc0": Sandwich(blocks=None)}
#: The domains by name, each a function of the trial's seed (a random machine is a new machine per seed).
DOMAINS = {
    "aibo": lambda seed: Aibo(),
    "temperature": lambda seed: Temperature(),
    "throttle": lambda seed: Throttle(),
    "tank": lambda seed: Tank(),
    "random": lambda seed: RandomMachine(seed),
}
#: Random machines: each trial's mean reading is inverted on 20001 states, not 200001 (their mean reading is
#: a Python loop, 8 s a trial; linear interpolation on the coarser grid moves W(o_1) by ~1e-9 of the range).
RANDOM_INVERSE_POINTS = 20001
#: Bumped when what a record holds or how it is computed changes (old cache files are then not read).
#: 3: the drift's level removed by the median, not the mean (coverage.truth_in_gauge).
RECORD_VERSION = 3


def bands_setting(estimator: str, bands: str):
    """The bands object of a run: ``bands`` a key of ``discrepancy.BANDS`` (Kalman) or of ``CLASSIC_BANDS``."""
    if estimator == "classic":
        return CLASSIC_BANDS["sandwich" if bands == "default" else bands]
    return BANDS["discrepancy" if bands == "default" else bands]


class Factory:
    """The project's usual bases (cubic sensor, quartic action), with a linear drift where the truth has one.

    ``Factory("kalman", "default")(drift)`` is ``KalmanASAMI(Polynomial(3), Polynomial(4),
    bands=Discrepancy()[, drift=Polynomial(1)])``.

    Examples
    --------
    >>> type(Factory("classic")(False)).__name__, Factory()(True).drift.degree
    ('ClassicASAMI', 1)
    """

    def __init__(self, estimator: str = "kalman", bands: str = "default"):
        self.estimator, self.bands = estimator, bands_setting(estimator, bands)

    def __call__(self, drift: bool):
        s, a = Polynomial(3), Polynomial(4)
        options = {"drift": Polynomial(1)} if drift else {}
        if self.estimator == "classic":
            return ClassicASAMI(s, a, bands=self.bands, **options)
        return KalmanASAMI(s, a, bands=self.bands, **options)


def cache_path(cache, estimator: str, bands: str, domain: str, seed: int) -> Path | None:
    """The record's file in the folder ``cache`` (None: no cache), keyed by the settings, domain and seed."""
    if cache is None:
        return None
    key = f"{RECORD_VERSION}|{estimator}|{bands_setting(estimator, bands)!r}"
    digest = hashlib.sha1(key.encode()).hexdigest()[:10]
    return Path(cache) / f"{estimator}-{digest}-{domain}-{seed}.json"


#: Per process, the reading inverse of each domain that is the same machine whatever the seed.
_INVERSES: dict = {}


def run_cached(domain: str, seed: int, estimator: str = "kalman", bands: str = "default", cache=None,
               fractions=FRACTIONS) -> dict:
    """One trial's record (:func:`coverage_trial`) of a named domain, read from ``cache`` if it is there, else run and stored.

    The cache holds records of the default ``fractions`` only (another choice is never cached).
    """
    path = cache_path(cache, estimator, bands, domain, seed) if tuple(fractions) == FRACTIONS else None
    if path is not None and path.exists():
        return json.loads(path.read_text())
    machine = DOMAINS[domain](seed)
    inverse = None
    if estimator == "kalman" and domain != "random":  # random machines: a new machine per seed
        if domain not in _INVERSES:
            _INVERSES[domain] = reading_inverse(machine, machine.ground_truth())
        inverse = _INVERSES[domain]
    record = coverage_trial(machine, seed, Factory(estimator, bands),
                            gauge="pinned" if estimator == "kalman" else "affine", inverse=inverse,
                            inverse_points=RANDOM_INVERSE_POINTS, fractions=fractions)
    record["domain"] = domain
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(record))
        tmp.replace(path)
    return record
