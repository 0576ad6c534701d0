"""A sweep's results as a tidy frame, and its summary: rates with Wilson intervals, convergence, curves.

Frame columns (``FRAME_COLUMNS``): ``configuration`` (label), ``settings``
(the configuration's estimator, described by :func:`~.sweep_keys.describe`,
snapshot interval included), ``params`` (JSON of ``{name: description}``),
``domain`` (name), ``state_dependent``, ``domain_repr``, ``seed`` (a string:
the integer given, or ``"ENTROPY/SPAWN.KEY"`` of a ``SeedSequence``),
``duration`` (s), ``snapshot`` (index), ``final``, ``t`` (s),
``sensor_error``, ``action_error`` (NaN where the models are not finite or
do not exist yet), ``sensor_floor``, ``action_floor`` (floors of the
configuration's bases), ``sensor_ratio``, ``action_ratio`` (error / floor),
``scale_consistency``, ``success`` (of the models at that snapshot),
``trial_success`` (of the final models), ``reason`` (why the final models
diverged), ``fit_seconds`` (wall time in the estimator), ``trial_seconds``
(wall time of the whole trial, simulation and evaluation included),
``n_observations``; then the oracle's figures of the final models, the same on
every row of a trial: ``family`` (a random machine's sensor family, ''
otherwise), ``sensor_oracle_error``, ``action_oracle_error``,
``sensor_oracle_ratio``, ``action_oracle_ratio`` (error / the oracle's: the
same bases fitted by least squares to the same log with the true state known;
inf for a model that is not finite, NaN without an oracle, as for a trial
stored before the oracle was) and ``oracle_reason`` (why there is none).
"""

from __future__ import annotations

import math

import numpy as np

from .store import ADDED_TRIAL_COLUMNS, KEY_COLUMNS, SNAPSHOT_COLUMNS, TRIAL_COLUMNS, ResultStore, _key
from .trials import MISSING, quantile

__all__ = ["FRAME_COLUMNS", "GROUP", "wilson_interval", "convergence_time", "summarise_sweep", "learning_curves",
           "format_summary", "load_sweep", "MISSING"]

FRAME_COLUMNS = (
    "configuration",
    "settings",
    "params",
    "domain",
    "state_dependent",
    "domain_repr",
    "seed",
    "duration",
    "snapshot",
    "final",
    "t",
    "sensor_error",
    "action_error",
    "sensor_floor",
    "action_floor",
    "sensor_ratio",
    "action_ratio",
    "scale_consistency",
    "success",
    "trial_success",
    "reason",
    "fit_seconds",
    "trial_seconds",
    "n_observations",
    "family",
    "sensor_oracle_error",
    "action_oracle_error",
    "sensor_oracle_ratio",
    "action_oracle_ratio",
    "oracle_reason",
)

#: The columns a summary groups by.
GROUP = ["configuration", "domain", "state_dependent", "duration"]
#: How a summary groups random machines (each has its own duration): by family, and all families (``"all"``).
FAMILY_GROUP = ["configuration", "domain", "family"]

Z95 = 1.959963984540054


def _group_rows(rows: list[dict]) -> dict:
    """Store rows (one per snapshot, joined with the trial) to key -> (trial, snapshots)."""
    grouped: dict = {}
    for row in rows:
        key = _key(tuple(row[c] for c in KEY_COLUMNS))
        if key not in grouped:
            trial = {c: row.get(c) for c in TRIAL_COLUMNS + tuple(ADDED_TRIAL_COLUMNS)}
            trial.update(zip(KEY_COLUMNS, key))
            grouped[key] = (trial, [])
        grouped[key][1].append({c: row[f"snap_{c}"] for c in SNAPSHOT_COLUMNS})
    return grouped


def _frame(records):
    """The tidy frame of (trial, snapshots) records."""
    import pandas as pd

    rows = []
    for trial, snapshots in records:
        for s in snapshots:
            rows.append(
                {
                    **{c: trial[c] for c in KEY_COLUMNS},
                    "params": trial["params"],
                    "snapshot": s["snapshot"],
                    "final": s["final"],
                    "t": s["t"],
                    "sensor_error": s["sensor_error"],
                    "action_error": s["action_error"],
                    "sensor_floor": trial["sensor_floor"],
                    "action_floor": trial["action_floor"],
                    "scale_consistency": s["scale_consistency"],
                    "success": s["success"],
                    "trial_success": trial["success"],
                    "reason": trial["reason"],
                    "fit_seconds": trial["fit_seconds"],
                    "trial_seconds": trial["trial_seconds"],
                    "n_observations": trial["n_observations"],
                    **{c: trial.get(c) for c in ADDED_TRIAL_COLUMNS},
                }
            )
    frame = pd.DataFrame(rows, columns=[c for c in FRAME_COLUMNS if c not in ("sensor_ratio", "action_ratio")])
    floats = ["duration", "t", "sensor_error", "action_error", "sensor_floor", "action_floor", "scale_consistency",
              "fit_seconds", "trial_seconds", "sensor_oracle_error", "action_oracle_error", "sensor_oracle_ratio",
              "action_oracle_ratio"]
    frame[floats] = frame[floats].astype(float)  # NULL (None) -> NaN
    for c in ("state_dependent", "final", "success", "trial_success"):
        frame[c] = frame[c].astype(bool)
    for c in ("snapshot", "n_observations"):
        frame[c] = frame[c].astype(int)
    frame["seed"] = frame["seed"].astype(str)
    for c in ("reason", "family", "oracle_reason"):
        frame[c] = frame[c].fillna("").astype(str)
    frame["sensor_ratio"] = frame["sensor_error"] / frame["sensor_floor"]
    frame["action_ratio"] = frame["action_error"] / frame["action_floor"]
    return frame[list(FRAME_COLUMNS)]


def load_sweep(path):
    """The frame of every trial in a store file, from the store alone (trial then snapshot order)."""
    with ResultStore(path) as store:
        grouped = _group_rows(store.rows())
    return _frame(list(grouped.values()))


# ---- statistics ------------------------------------------------------------
def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a proportion k / n (95 % by default); (NaN, NaN) for n = 0.

    (p + z²/2n ± z sqrt(p(1-p)/n + z²/4n²)) / (1 + z²/n), p = k/n.

    Examples
    --------
    >>> [round(x, 4) for x in wilson_interval(0, 10)]
    [0.0, 0.2775]
    """
    if n == 0:
        return math.nan, math.nan
    p = k / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    # the interval always holds p: at k = 0 or k = n rounding can leave an end a hair past it
    return min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half))


def convergence_time(t, ratio, threshold: float) -> float:
    """The first time after which ``ratio`` stays at or below ``threshold`` (NaN if it never does).

    ``t`` and ``ratio`` in snapshot order; a NaN ratio (no model yet) is not within.

    Examples
    --------
    >>> convergence_time([0, 10, 20, 30], [float("nan"), 1.5, 3.0, 1.9], 2.0)
    30.0
    """
    within = np.asarray(ratio, dtype=float) <= threshold  # NaN compares False
    if within.size == 0 or not within[-1]:
        return math.nan
    stays = np.flip(np.logical_and.accumulate(np.flip(within)))
    return float(np.asarray(t, dtype=float)[int(np.argmax(stays))])


def _quantile(values, q) -> float:
    values = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    return float(np.quantile(values, q)) if values.size else math.nan


def summarise_sweep(frame, threshold: float = 2.0):
    """Rates and times by configuration and domain; random machines by family.

    Rows: one per ``GROUP`` (configuration, domain, state_dependent, duration) of the
    ordinary domains; for random machines (a non-empty ``family``: each has its own duration),
    one per configuration, domain and family, and one over all families (``family`` ``"all"``),
    with ``duration`` NaN and the convergence times as fractions of each trial's duration (the
    machines' logs are in different units of time and of different lengths). Column ``family`` is
    '' for the ordinary rows.

    Columns: ``trials``, ``successes``, ``divergences``, ``divergence_rate``
    (of the final models) with its Wilson 95 % interval ``divergence_low``,
    ``divergence_high``; ``converged`` (trials whose sensor error stays
    within ``threshold`` x floor from some snapshot on) and
    ``convergence_median``, ``convergence_q25``, ``convergence_q75`` (seconds,
    over the converged trials; NaN when none); the final error ratios to the
    floors over the successful trials, ``sensor_ratio_mean``,
    ``sensor_ratio_median``, ``action_ratio_mean``, ``action_ratio_median``;
    the oracle ratios over all trials (diverged ones included, inf for a model that is not
    finite; NaN without any oracle), ``sensor_oracle_ratio_median``, ``sensor_oracle_ratio_p90``,
    ``action_oracle_ratio_median``, ``action_oracle_ratio_p90``, and ``oracle_trials`` (the trials
    with an oracle); ``fit_seconds_mean``.
    """
    import pandas as pd

    if "family" in frame.columns:
        machines = frame["family"].fillna("").astype(str) != ""
    else:
        machines = pd.Series(False, index=frame.index)
    out = []
    for key, group in frame[~machines].groupby(GROUP, sort=False):
        out.append({**dict(zip(GROUP, key)), "family": "", **_group_summary(group, threshold)})
    if machines.any():
        rows = frame[machines]
        for label, by_label in rows.groupby(["configuration", "domain"], sort=False):
            parts = list(by_label.groupby("family", sort=True)) + [("all", by_label)]
            for family, group in parts:
                out.append({"configuration": label[0], "domain": label[1], "state_dependent": False,
                            "duration": math.nan, "family": family,
                            **_group_summary(group, threshold, relative=True)})
    return pd.DataFrame(out)


def _group_summary(group, threshold: float, relative: bool = False) -> dict:
    """The summary figures of one group's trials (see :func:`summarise_sweep`); with ``relative``,
    convergence times as fractions of each trial's duration."""
    import pandas as pd

    group = group.sort_values("snapshot", kind="stable")
    per_trial = group.groupby(["settings", "domain_repr", "seed", "duration"], sort=False)
    times, finals = [], []
    for (_, _, _, duration), trial in per_trial:
        t = convergence_time(trial["t"], trial["sensor_ratio"], threshold)
        times.append(t / duration if relative else t)
        finals.append(trial[trial["final"]].iloc[-1])
    finals = pd.DataFrame(finals)
    n = len(finals)
    successes = int(finals["success"].sum())
    low, high = wilson_interval(n - successes, n)
    ok = finals[finals["success"]]
    converged = [x for x in times if math.isfinite(x)]
    oracle = {}
    for side in ("sensor", "action"):
        column = f"{side}_oracle_ratio"
        values = finals[column].astype(float).tolist() if column in finals.columns else []
        oracle[f"{column}_median"] = quantile(values, 0.5)
        oracle[f"{column}_p90"] = quantile(values, 0.9)
    if "sensor_oracle_ratio" in finals.columns:
        oracle["oracle_trials"] = int(finals["sensor_oracle_ratio"].notna().sum())
    else:
        oracle["oracle_trials"] = 0
    return {
        "trials": n,
        "successes": successes,
        "divergences": n - successes,
        "divergence_rate": (n - successes) / n,
        "divergence_low": low,
        "divergence_high": high,
        "converged": len(converged),
        "convergence_median": _quantile(converged, 0.5),
        "convergence_q25": _quantile(converged, 0.25),
        "convergence_q75": _quantile(converged, 0.75),
        "sensor_ratio_mean": float(ok["sensor_ratio"].mean()) if len(ok) else math.nan,
        "sensor_ratio_median": float(ok["sensor_ratio"].median()) if len(ok) else math.nan,
        "action_ratio_mean": float(ok["action_ratio"].mean()) if len(ok) else math.nan,
        "action_ratio_median": float(ok["action_ratio"].median()) if len(ok) else math.nan,
        **oracle,
        "fit_seconds_mean": float(finals["fit_seconds"].mean()),
    }


def learning_curves(frame):
    """Mean and 10 / 90 % quantiles of the error ratios by configuration, domain and snapshot.

    Rows are steps: the snapshots by index, then the final models (``final``
    True); ``t`` is the mean time of the step over the trials, ``n`` the
    trials with a finite sensor ratio there. NaN ratios (no model yet, or
    not finite) are left out.
    """
    frame = frame.copy()
    # the final models one step after the group's last snapshot
    last = frame[~frame["final"]].groupby(GROUP, sort=False)["snapshot"].max()
    frame["step"] = frame["snapshot"]
    finals = frame["final"].to_numpy()
    keys = list(frame.loc[finals, GROUP].itertuples(index=False, name=None))
    frame.loc[finals, "step"] = [int(last.get(k, -1)) + 1 for k in keys]
    grouped = frame.groupby(GROUP + ["step"], sort=True)
    curves = grouped.agg(
        final=("final", "all"),
        t=("t", "mean"),
        n=("sensor_ratio", "count"),
        sensor_ratio_mean=("sensor_ratio", "mean"),
        sensor_ratio_q10=("sensor_ratio", lambda x: x.quantile(0.1)),
        sensor_ratio_q90=("sensor_ratio", lambda x: x.quantile(0.9)),
        action_ratio_mean=("action_ratio", "mean"),
        action_ratio_q10=("action_ratio", lambda x: x.quantile(0.1)),
        action_ratio_q90=("action_ratio", lambda x: x.quantile(0.9)),
    )
    return curves.reset_index()


def format_summary(summary) -> str:
    """The summary table as text; a missing figure is printed ``MISSING`` ("n/a")."""
    w = max([20] + [len(c) + 2 for c in summary["configuration"]])
    lines = [
        f"{'configuration':<{w}}{'domain':<28}{'success':>9}{'diverged (95 % CI)':>26}{'converged':>11}"
        f"{'t conv. median [IQR] (s)':>28}{'S x floor':>11}{'A x floor':>11}{'S x oracle':>12}{'A x oracle':>12}"
    ]
    for row in summary.itertuples(index=False):
        family = getattr(row, "family", "") or ""
        domain = row.domain + (", state-dependent" if row.state_dependent else "") + (f", {family}" if family else "")
        rate = f"{row.divergence_rate:.0%} ({row.divergence_low:.0%}-{row.divergence_high:.0%})"
        unit = "%" if family else ""  # random machines: fractions of each trial's duration
        scale = 100.0 if family else 1.0
        conv = (f"{scale * row.convergence_median:.0f}{unit} [{scale * row.convergence_q25:.0f}-"
                f"{scale * row.convergence_q75:.0f}{unit}]" if math.isfinite(row.convergence_median) else MISSING)
        s = f"{row.sensor_ratio_mean:.2f}" if math.isfinite(row.sensor_ratio_mean) else MISSING
        a = f"{row.action_ratio_mean:.2f}" if math.isfinite(row.action_ratio_mean) else MISSING
        so = _ratio_text(getattr(row, "sensor_oracle_ratio_median", math.nan))
        ao = _ratio_text(getattr(row, "action_oracle_ratio_median", math.nan))
        lines.append(
            f"{row.configuration:<{w}}{domain:<28}{f'{row.successes}/{row.trials}':>9}{rate:>26}"
            f"{f'{row.converged}/{row.trials}':>11}{conv:>28}{s:>11}{a:>11}{so:>12}{ao:>12}"
        )
    return "\n".join(lines)


def _ratio_text(x: float) -> str:
    if x == math.inf:
        return "inf"
    return f"{x:.2f}" if math.isfinite(x) else MISSING
