"""The paper's Table 1 on a simulated domain: classic ASAMI from three starting action models.

Protocol (Sections 5.3-5.4): cubic sensor and quartic action models,
gamma = 0.999, lambda = 1/30, t_start = 20 s; 15 trials of 150 s for
A0(c) = c and A0(c) = sgn(c), 15 trials of 300 s for A0(c) = 1. Trial i of
every condition runs on the log of seed ``SeedSequence(seed).spawn(trials)[i]``
(the 300 s log begins with the 150 s one), so the conditions are compared on
identical logs. Errors are mean ± sample std over the successful trials, as
in the paper.

JSON form (``to_json``)::

    {"protocol": {"trials", "seed", "domain", "sensor", "action", "gamma", "lam", "t_start"},
     "floors": {"sensor", "action"},                    # best errors of the bases
     "units": {"sensor", "action"},
     "conditions": [
        {"a0", "label", "duration", "trials", "successes",
         "sensor_error": {"mean", "std", "n"}, "action_error": {...},
         "scale_consistency": {...},
         "sensor_ratio_to_floor": {...}, "action_ratio_to_floor": {...},
         "sensor_oracle_ratio_median", "sensor_oracle_ratio_p90",        # over all trials
         "action_oracle_ratio_median", "action_oracle_ratio_p90", "oracle_trials",
         "paper": {"sensor_error": [mean, std], "action_error": [mean, std], "successes"},
         "per_trial": [{"sensor_error", "action_error", "action_scale", "sensor_offset",
                        "sensor_scale", "scale_consistency", "success", "reason",
                        "sensor_oracle_error", "action_oracle_error", "sensor_oracle_ratio",
                        "action_oracle_ratio", "fit_seconds", "n_observations", "oracle_reason"}, ...],
         "curve": {"t": [...], "sensor_error": [...], "action_error": [...]}}   # trial means
     ]}

Non-finite numbers are written as null.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

from ..estimators.classic import ClassicASAMI
from ..evaluation import floors
from ..models.bases import Polynomial
from ..sims.aibo import Aibo
from .protocol import Condition, condition_summary, oracle_pair, run_protocol, write_json
from .trials import MISSING

__all__ = ["CONDITIONS", "PAPER_TABLE1", "run_table1", "format_table1", "to_json", "Table1"]

#: (a0, label, duration in seconds)
CONDITIONS = (
    ("identity", "A0(c) = c", 150.0),
    ("sign", "A0(c) = sgn(c)", 150.0),
    ("constant", "A0(c) = 1", 300.0),
)

#: Table 1 of the paper: sensor error (mm), action error (mm/s), successes of 15.
PAPER_TABLE1 = {
    "identity": {"sensor_error": (70.4, 13.9), "action_error": (29.6, 12.4), "successes": 15},
    "sign": {"sensor_error": (85.3, 24.5), "action_error": (31.3, 9.2), "successes": 15},
    "constant": {"sensor_error": (88.6, 11.5), "action_error": (27.3, 6.2), "successes": 10},
}
#: Section 5.3: scale consistency with A0(c) = c.
PAPER_SCALE_CONSISTENCY = (0.08, 0.06)

GAMMA, LAM, T_START = 0.999, 1.0 / 30.0, 20.0


@dataclass
class Table1:
    protocol: dict
    floors: dict
    units: dict
    conditions: list


def run_table1(trials: int = 15, seed: int = 0, domain=None, map_fn=map) -> Table1:
    """Run the Table 1 protocol.

    Parameters
    ----------
    trials : int
        Trials per condition (paper: 15).
    seed : int
        Master seed; trial i uses ``SeedSequence(seed).spawn(trials)[i]``.
    domain : Domain, optional
        Default: :class:`~asami_prob.sims.Aibo` with its calibrated settings.
    map_fn : callable
        ``map``-like function used to run the trials (e.g. an executor's ``map``).
    """
    domain = domain if domain is not None else Aibo()
    sensor, action = Polynomial(3), Polynomial(4)
    make = partial(ClassicASAMI, sensor, action, gamma=GAMMA, lam=LAM, t_start=T_START)
    conditions = [Condition(a0, label, duration) for a0, label, duration in CONDITIONS]
    runs = run_protocol(domain, [("classic", make)], conditions, trials, seed, map_fn)["classic"]
    floor = floors(sensor, action, domain.ground_truth())
    summaries = [condition_summary(c, results, floor, PAPER_TABLE1.get(c.a0)) for c, results in runs]
    return Table1(
        protocol={
            "trials": trials,
            "seed": seed,
            "domain": domain.name,
            "sensor": repr(sensor),
            "action": repr(action),
            "gamma": GAMMA,
            "lam": LAM,
            "t_start": T_START,
        },
        floors={"sensor": floor.sensor, "action": floor.action},
        units={"sensor": domain.state_unit, "action": domain.velocity_unit},
        conditions=summaries,
    )


def format_table1(table: Table1) -> str:
    """The table as text, ours beside the paper's."""
    us, ua = table.units["sensor"], table.units["action"]
    fs, fa = table.floors["sensor"], table.floors["action"]
    p = table.protocol
    header = (
        f"{'A0':<16}{'time':>5}  {'sensor (' + us + ')':<15}{'paper':<13}{'action (' + ua + ')':<16}"
        f"{'paper':<13}{'success':<9}{'paper':<7}{'scale consist.':<15}{'paper':<13}{'x floor (S, A)':<16}"
        f"{'x oracle (S, A)'}"
    )
    lines = [
        f"Table 1 on the simulated {p['domain']}: {p['trials']} trials per condition, seed {p['seed']}; "
        f"sensor {p['sensor']}, action {p['action']}; gamma {p['gamma']}, lambda 1/{1 / p['lam']:.0f}, "
        f"t_start {p['t_start']:g} s",
        f"floors (best possible): sensor {fs:.1f} {us}, action {fa:.1f} {ua}",
        "",
        header,
    ]
    for c in table.conditions:
        paper = c["paper"] or {}
        ps, pa = paper.get("sensor_error"), paper.get("action_error")
        psc = "{:.2f} ± {:.2f}".format(*PAPER_SCALE_CONSISTENCY) if c["a0"] == "identity" else MISSING
        ratio = (
            f"{c['sensor_ratio_to_floor'].mean:.2f}, {c['action_ratio_to_floor'].mean:.2f}"
            if c["successes"]
            else "n/a"
        )
        lines.append(
            f"{c['label']:<16}{c['duration']:>4.0f}s  {format(c['sensor_error']):<15}"
            f"{(f'{ps[0]} ± {ps[1]}' if ps else MISSING):<13}{format(c['action_error']):<16}"
            f"{(f'{pa[0]} ± {pa[1]}' if pa else MISSING):<13}{str(c['successes']) + '/' + str(c['trials']):<9}"
            f"{(str(paper['successes']) + '/15') if paper else MISSING:<7}"
            f"{format(c['scale_consistency'], '.2f'):<15}{psc:<13}{ratio:<16}{oracle_pair(c)}"
        )
    lines.append("")
    lines.append(
        "errors: mean ± sample std over the successful trials; scale consistency: | |k|/|b| - 1 |; "
        "x floor: mean ratio of error to the basis's floor; x oracle: median over all trials of the error's ratio "
        "to the oracle's (the same bases fitted to the same log with the true state known)"
    )
    for c in table.conditions:
        for i, t in enumerate(c["per_trial"]):
            if not t["success"]:
                lines.append(f"  {c['label']}: trial {i} diverged: {t['reason']}")
    return "\n".join(lines)


def to_json(table: Table1, path) -> None:
    """Write the table in the documented JSON form."""
    write_json(
        {"protocol": table.protocol, "floors": table.floors, "units": table.units, "conditions": table.conditions},
        path,
    )
