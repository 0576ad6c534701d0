"""The ``asami-prob`` parser, each command's help, and :func:`main`, which runs a command and reports its failures in one line."""

from __future__ import annotations

import argparse
import os
import sqlite3
import sys
import warnings

from ..compiling import interrupted
from ..sims import DOMAINS
from .arguments import (
    _basis,
    _check_outputs,
    _columns,
    _duration,
    _fraction,
    _jobs,
    _noise,
    _plant,
    _positive_float,
    _protocol_arguments,
    _screening,
    _seed,
    _units,
)
from .fitting import _fit, _validate
from .studies import _calibrate, _compare, _domains, _simulate, _sweep, _table1

__all__ = ["main", "build_parser", "ABOUT"]


#: Each command's description and example, shown by ``asami-prob COMMAND --help``.
ABOUT = {
    "simulate": ("Write a simulated log as CSV (with the true state column, for evaluation). The same domain, "
                 "duration and seed give the same log, bit for bit.",
                 "asami-prob simulate aibo --duration 60 --seed 0 --out aibo.csv"),
    "calibrate": ("Print a simulated domain's calibration figures: for the Aibo beside the paper's measurements, "
                  "for the others against their own ranges.",
                  "asami-prob calibrate aibo"),
    "table1": ("Reproduce the paper's Table 1 with classic ASAMI: three starting action models, identical logs, "
               "errors as mean ± std over the successful trials.",
               "asami-prob table1 --trials 5 --jobs 2 --json table1.json"),
    "compare": ("Classic, Kalman and scalar-fused ASAMI (and the offline batch optimum) on identical logs under "
                "the Table 1 protocol, for one or several model backends. For your own grid of settings, "
                "domains and seeds, use sweep.",
                "asami-prob compare --trials 5 --backend polynomial rbf"),
    "fit": ("Fit sensor and action models to a CSV log of your own machine: a report with no ground truth in it, "
            "the models saved as JSON (asami_prob.load_models reads them) and drawn.",
            "asami-prob fit my_robot.csv --columns t=time,command=pwm,observation=range --out models.json "
            "--plot models.png"),
    "validate": ("Judge saved models as system identification does, on a log they were not fitted on: the "
                 "readings predicted free from the log's commands and k time units ahead with the filter's "
                 "updates, their RMSE, normalised RMSE and fit %, beside persistence, a first-order-plus-dead-time "
                 "and an ARX model fitted on the raw readings.",
                 "asami-prob validate models.json held_out.csv --train my_robot.csv --plot validation.png"),
    "domains": ("Every estimator, with and without the drift option, on every simulated domain, with and without "
                "state-dependent rates.",
                "asami-prob domains --trials 3 --jobs 2"),
    "warmup": ("Compile the estimators' and the simulators' kernels now and cache them on disk, so that no "
               "later command waits for a first compile: a short fit of each estimator on each engine and a short "
               "log of each domain. Prints what it compiled and the CPU time it took.",
               "asami-prob warmup"),
    "sweep": ("Run configurations x domains x seeds from a TOML file (its keys: docs/sweep_file.md), each trial "
              "stored in an SQLite file as it finishes; rerun the same command to resume; Ctrl-C keeps what is "
              "done. Prints success rates with 95 % intervals and convergence times.",
              "asami-prob sweep benchmarks/sweep_example.toml --store results.sqlite --executor process --jobs 2"),
}


class _Parser(argparse.ArgumentParser):
    """Errors in one line, not the usage block."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="asami-prob",
        description="ASAMI: a machine learns its sensor and actuator models from each other.",
    )
    from ..version import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("simulate", help="write a simulated log as CSV")
    p.add_argument("domain", choices=sorted(DOMAINS))
    p.add_argument(
        "--duration", type=_duration, default=None,
        help="seconds, at most a day (default: the domain's trial length: aibo 150, temperature 1800, throttle 150)",
    )
    p.add_argument("--seed", type=_seed, required=True, help="random seed, a non-negative integer (same seed, same log)")
    p.add_argument("--out", required=True, help="CSV path to write")
    p.set_defaults(run=_simulate)

    p = sub.add_parser("calibrate", help="the simulator's calibration figures beside the paper's")
    p.add_argument("domain", choices=sorted(DOMAINS))
    p.set_defaults(run=_calibrate)

    p = sub.add_parser("table1", help="reproduce the paper's Table 1 with classic ASAMI")
    _protocol_arguments(p, "trials per condition (default 15)")
    p.set_defaults(run=_table1)

    p = sub.add_parser("compare", help="classic, Kalman and scalar-fused ASAMI on identical logs")
    _protocol_arguments(p, "trials per condition (default 15)")
    p.add_argument(
        "--backend",
        nargs="+",
        default=["polynomial"],
        choices=["polynomial", "auto", "rbf"],
        help="model backends: polynomial (cubic sensor, quartic action), auto (AutoPolynomial up to "
        "degree 7), rbf (4 centres each); several give a table of estimator by backend",
    )
    p.set_defaults(run=_compare)

    p = sub.add_parser("fit", help="fit sensor and action models to a log of your own machine")
    p.add_argument("log", help="CSV log (the format: docs/guide/log-format.md)")
    p.add_argument(
        "--columns", type=_columns, default=None, metavar="t=NAME,command=NAME,observation=NAME",
        help="the file's names for the log's columns (other columns are ignored); several sensors: "
        "observations.NAME=COLUMN for each",
    )
    p.add_argument("--estimator", choices=["classic", "kalman", "batch"], default="kalman",
                   help="default kalman; batch: the offline optimum (BatchASAMI)")
    p.add_argument("--sensor", type=_basis, default="poly:3", help="sensor basis: poly:D, auto[:D], rbf:N (default poly:3)")
    p.add_argument("--action", type=_basis, default="poly:4", help="action basis (default poly:4)")
    p.add_argument("--drift", type=_basis, default=None, help="a drift basis, e.g. poly:1 (default none)")
    p.add_argument("--plant", type=_plant, default=None, metavar="auto|command|drift[:poly:D]",
                   help="the plant's structure: auto (chosen from the log by held-out free-run prediction, "
                        "docs/structure.md), command (dW/dt = A(c)) or drift[:poly:D] (+ D(W)), and with the "
                        "kalman estimator the learned lags lag (rate behind command) and sensor-lag (reading "
                        "behind state), joined by +, e.g. lag+sensor-lag; default: command, or the --drift given")
    p.add_argument(
        "--units", type=_units, default=None, metavar="R1:S1,R2:S2",
        help="two readings at known states, to give the models your units",
    )
    p.add_argument("--out", metavar="models.json", help="write the models (asami_prob.load_models reads them)")
    p.add_argument("--plot", metavar="models.png", help="draw the models, the state estimate and the innovations")
    p.add_argument("--holdout", type=_fraction, default=None, metavar="FRACTION",
                   help="fit on the first 1 - FRACTION of the log (in time), validate on the rest (e.g. 0.3)")
    p.add_argument("--screening", type=_screening, default=None, metavar="KEY=VALUE,...",
                   help="screening settings (asami_prob.screening.Screening), e.g. stuck_readings=200,gap=none,"
                   "merge_repeated_commands=false")
    p.add_argument("--noise", type=_noise, default=None, metavar="KEY=VALUE,...",
                   help="Kalman noise settings: reading_noise=, measurement_noise=, process_noise= (default: tuned)")
    p.add_argument("--time-unit", dest="time_unit", default="s", help="the log's unit of time, for the messages (default s)")
    p.add_argument("--validation-plot", dest="validation_plot", metavar="validation.png", default=None,
                   help="with --holdout: draw the held-out predictions")
    p.set_defaults(run=_fit)

    p = sub.add_parser("validate", help="free-run and k-step prediction errors of saved models on a log, beside baselines")
    p.add_argument("models", metavar="MODELS.json", help="models written by asami-prob fit --out")
    p.add_argument("log", metavar="LOG.csv", help="a log of the same machine, best one not fitted on")
    p.add_argument(
        "--columns", type=_columns, default=None, metavar="t=NAME,command=NAME,observation=NAME",
        help="the file's names for the log's columns (other columns are ignored); several sensors: "
        "observations.NAME=COLUMN for each",
    )
    p.add_argument("--k", type=_positive_float, default=None,
                   help="the k-step horizon in the log's time unit (default max(20 reading intervals, 1 %% of the log))")
    p.add_argument("--train", metavar="TRAIN.csv", default=None,
                   help="the log the models were fitted on: the baselines are fitted on it (default: on LOG.csv itself)")
    p.add_argument("--time-unit", dest="time_unit", default="s", help="the log's unit of time, for the messages (default s)")
    p.add_argument("--plot", metavar="out.png", help="draw predicted against measured readings with the bands")
    p.set_defaults(run=_validate)

    p = sub.add_parser("domains", help="every estimator on every domain, with and without state-dependent rates")
    _protocol_arguments(p, "trials per domain and estimator (default 15)")
    p.set_defaults(run=_domains)

    p = sub.add_parser("sweep", help="configurations x domains x seeds into a resumable SQLite store")
    p.add_argument("config", metavar="CONFIG.toml", help="the sweep file (its keys: docs/sweep_file.md)")
    p.add_argument("--store", required=True, metavar="results.sqlite", help="results file (finished trials are skipped)")
    p.add_argument("--executor", choices=["serial", "process", "dask"], default="serial", help="default serial")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None, help="a dask scheduler address (implies dask)")
    p.add_argument("--jobs", type=_jobs, default=1, help="worker processes (process, local dask; default 1)")
    p.add_argument("--threshold", type=_positive_float, default=2.0, help="convergence: sensor error within this x floor (default 2)")
    p.set_defaults(run=_sweep)

    p = sub.add_parser("warmup", help="compile every numerical kernel now (once per install), not at the first fit")
    p.set_defaults(run=_warmup)
    for command, sub_parser in sub.choices.items():
        if command in ABOUT:
            sub_parser.description, example = ABOUT[command]
            sub_parser.epilog = "example:\n  " + example
            sub_parser.formatter_class = argparse.RawDescriptionHelpFormatter
    return parser


#: The compiled modules each command runs on its first use (fit and validate: their estimator's, below).
_COMPILING = {
    "simulate": ("sims.compiled",),
    "table1": ("estimators.kernels.classic", "sims.compiled"),
    "compare": ("estimators.kernels.classic", "estimators.kernels.kalman", "sims.compiled"),
    "domains": ("estimators.kernels.classic", "estimators.kernels.kalman", "sims.compiled"),
    "sweep": ("estimators.kernels.classic", "estimators.kernels.kalman", "sims.compiled"),
}


def _compiled_modules(args) -> tuple[str, ...]:
    """The modules (below ``asami_prob``) whose kernels ``args``'s command compiles on first use."""
    if args.command in ("fit", "validate"):
        # classic runs its own kernel; kalman and batch the Kalman steps (batch: for the validation's filter)
        return ("estimators.kernels.classic",) if getattr(args, "estimator", "kalman") == "classic" else (
            "estimators.kernels.kalman",)
    return _COMPILING.get(args.command, ())


def _compile_notice(args) -> None:
    """One line before a command's first compile of the kernels, so a first run does not wait in silence;
    nothing when the kernels that command runs are cached already."""
    import importlib

    from ..compiling import cache_is_warm

    modules = [importlib.import_module(f"asami_prob.{name}") for name in _compiled_modules(args)]
    if modules and not all(cache_is_warm(m.__file__) for m in modules):
        print(
            f"asami-prob {args.command}: compiling the numerical kernels on first use (7-20 s of CPU a first fit, once per "
            "install; `asami-prob warmup` does it ahead)",
            file=sys.stderr, flush=True,
        )


def _warmup(args) -> int:
    """asami-prob warmup: compile (and cache) every kernel a command would compile on first use."""
    import functools
    import time

    from ..estimators import ClassicASAMI, KalmanASAMI
    from ..estimators.options import Lag
    from ..models import Polynomial
    from ..sims import DOMAINS

    start = time.process_time()
    for name, domain in DOMAINS.items():
        domain().simulate(10.0, 0)
        print(f"simulator: {name}", flush=True)
    log = DOMAINS["aibo"]().simulate(30.0, 0)
    lagged = functools.partial(KalmanASAMI, lag=Lag(actuation="learn", sensing="learn"))  # the lag steps, apart
    for cls in (ClassicASAMI, KalmanASAMI, lagged):
        estimator = cls(Polynomial(3), Polynomial(4), t_start=5.0) if cls is ClassicASAMI else cls(Polynomial(3), Polynomial(4))
        estimator.fit(log)
        estimator.reset(*(m.basis.domain for m in (estimator.sensor_model, estimator.action_model)))
        estimator.on_command(0.0, 100.0)
        estimator.on_observation(0.05, 30.0)  # the streaming steps, compiled apart from the replay
        print(f"estimator: {'KalmanASAMI with lags' if cls is lagged else cls.__name__}", flush=True)
    print(f"compiled in {time.process_time() - start:.1f} s of CPU; cached for later runs")
    return 0


def _one_line(text) -> str:
    return " ".join(str(text).split())


def main(argv=None) -> int:
    """Run ``asami-prob`` with ``argv``; the exit status.

    Every failure is one line on stderr (``asami-prob COMMAND: error: ...``) and a non-zero status: 2
    for a bad input (arguments, files, stores, values), 130 for Ctrl-C, 1 for an internal error (set
    ``ASAMI_PROB_TRACEBACK=1`` to see its traceback). Warnings are one line each too.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    name = f"asami-prob {args.command}"

    def fail(message, status: int = 2) -> int:
        print(f"{name}: error: {_one_line(message)}", file=sys.stderr)
        return status

    def show(message, category, filename, lineno, file=None, line=None):
        print(f"{name}: warning: {_one_line(message)}", file=sys.stderr if file is None else file)

    with warnings.catch_warnings():
        warnings.showwarning = show
        try:
            _check_outputs(args)
            _compile_notice(args)
            return args.run(args)
        except KeyboardInterrupt:
            print(f"{name}: interrupted", file=sys.stderr)
            return 130
        except sqlite3.Error as exc:  # a store's own errors name the file (StoreError); others say SQLite
            return fail(exc if type(exc).__name__ == "StoreError" else f"the results store: SQLite: {exc}")
        except RecursionError:
            return fail("an input is nested too deeply to read")
        except MemoryError:
            return fail("out of memory: is an input (a size, a duration, a basis) too large?")
        except (ValueError, OSError) as exc:
            return fail(exc)
        except Exception as exc:
            if interrupted(exc):  # Ctrl-C inside a compiled kernel: a SystemError caused by it
                print(f"{name}: interrupted", file=sys.stderr)
                return 130
            if os.environ.get("ASAMI_PROB_TRACEBACK"):
                raise
            return fail(f"internal error (please report it; ASAMI_PROB_TRACEBACK=1 shows where): "
                        f"{type(exc).__name__}: {exc}", 1)
