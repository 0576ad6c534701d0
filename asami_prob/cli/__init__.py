"""The ``asami-prob`` command line.

Commands
--------
simulate DOMAIN --duration S --seed N --out PATH
    Write a simulated log as CSV (with the true state column).
calibrate DOMAIN
    Print the simulator's calibration figures beside the paper's.
table1 [--trials 15] [--seed 0] [--json PATH] [--jobs 1]
    Reproduce the paper's Table 1 with classic ASAMI.
compare [--trials 15] [--seed 0] [--json PATH] [--jobs 1] [--backend polynomial auto rbf]
    Classic, Kalman and scalar-fused ASAMI on identical logs, per model backend.
domains [--trials 15] [--seed 0] [--json PATH] [--jobs 1]
    Every estimator (with and without the drift option) on every domain.
fit LOG.csv [--columns t=..,command=..,observation=..] [--estimator kalman|classic|batch] [--sensor poly:3]
    [--action poly:4] [--drift poly:1 | --plant auto|command|drift:poly:1] [--units R1:S1,R2:S2] [--out models.json]
    [--plot models.png]
    Fit a log of your own machine: a report with no ground truth in it, the models saved and drawn.
validate MODELS.json LOG.csv [--columns ..] [--k K] [--train TRAIN.csv] [--time-unit s] [--plot out.png]
    Free-run and k-step prediction errors of saved models on a log, beside persistence, FOPDT and ARX.
    (``fit --holdout 0.3`` fits on the first 70 % of a log and validates on the rest.)
sweep CONFIG.toml --store results.sqlite [--executor serial|process|dask] [--scheduler ADDRESS] [--jobs N]
    Configurations x domains x seeds, each trial stored as it finishes (resumable); the summary table.
"""

from __future__ import annotations

# arguments.py: what each argument may be, and the output paths checked before any work;
# studies.py: simulate, calibrate, table1, compare, domains, sweep; fitting.py: fit, validate;
# app.py: the parser, each command's help, main. The names below are importable from here, as before.
from ..models.spec import parse_basis  # noqa: F401  (the basis strings; the commands take them from the models)
from .app import ABOUT, build_parser, main  # noqa: F401
from .arguments import MAX_DURATION, MAX_JOBS, MAX_SEED, MAX_TRIALS  # noqa: F401
from .studies import _executor_map  # noqa: F401

__all__ = ["main"]
