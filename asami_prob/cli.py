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
    [--action poly:4] [--drift poly:1] [--units R1:S1,R2:S2] [--out models.json] [--plot models.png]
    Fit a log of your own machine: a report with no ground truth in it, the models saved and drawn.
sweep CONFIG.toml --store results.sqlite [--executor serial|process|dask] [--scheduler ADDRESS] [--jobs N]
    Configurations x domains x seeds, each trial stored as it finishes (resumable); the summary table.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor

from .evaluation import PAPER_CALIBRATION, calibration_figures
from .models.spec import parse_basis  # noqa: F401  (the basis strings; here for the commands)
from .sims import DOMAINS, get_domain

__all__ = ["main"]


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def _simulate(args) -> int:
    domain = get_domain(args.domain)
    duration = args.duration if args.duration is not None else domain.trial_duration
    log = domain.simulate(duration, args.seed)
    log.to_csv(args.out)
    print(
        f"wrote {args.out}: {len(log)} events, {log.n_observations} observations, "
        f"{log.duration:.2f} s of the simulated {domain.name} (seed {args.seed})"
    )
    return 0


def _calibrate(args) -> int:
    domain = get_domain(args.domain)
    figures = calibration_figures(domain)
    rows = [
        ("best quartic action model", "action_quartic_floor", domain.velocity_unit),
        ("optimally scaled A0(c) = c", "action_identity_scaled", domain.velocity_unit),
        ("best cubic sensor model", "sensor_cubic_floor", domain.state_unit),
    ]
    if domain.name == "aibo":
        # the paper's testbed: beside the paper's hand-measured figures
        print(f"calibration of the simulated {domain.name} (RMSE at the paper's measurement points)")
        print(f"{'figure':<30}{'simulated':>11}{'paper':>9}{'difference':>12}")
        worst = 0.0
        for label, key, unit in rows:
            ours, paper = figures[key], PAPER_CALIBRATION[key]
            diff = ours / paper - 1.0
            worst = max(worst, abs(diff))
            print(f"{label:<30}{ours:>8.2f} {unit:<4}{paper:>6.1f}{diff:>+11.1%}")
        print(f"largest difference {worst:.1%} (the target is within 5 %)")
        return 0
    # any other domain: its own figures, against its own ranges (no paper to compare with)
    truth = domain.ground_truth()
    ranges = {domain.velocity_unit: truth.velocity_range, domain.state_unit: truth.state_range}
    print(f"calibration of the simulated {domain.name} (RMSE at its measurement points)")
    print(f"{'figure':<30}{'simulated':>16}{'of the range':>15}")
    for label, key, unit in rows:
        value = figures[key]
        print(f"{label:<30}{value:>9.4g} {unit:<6}{100.0 * value / ranges[unit]:>13.2g} %")
    print(
        f"states: {truth.states.size} points, {truth.states.min():g} to {truth.states.max():g} "
        f"{domain.state_unit} (range {truth.state_range:.4g} {domain.state_unit})"
    )
    print(
        f"velocities: {truth.commands.size} commands {truth.commands.min():g} to {truth.commands.max():g}, "
        f"A(c) {truth.velocities.min():.4g} to {truth.velocities.max():.4g} {domain.velocity_unit} "
        f"(range {truth.velocity_range:.4g} {domain.velocity_unit})"
    )
    return 0


def _table1(args) -> int:
    from .experiments.table1 import format_table1, run_table1, to_json

    with _executor_map(args.jobs) as map_fn:
        table = run_table1(args.trials, args.seed, map_fn=map_fn)
    return _report(args, format_table1(table), lambda path: to_json(table, path))


def _executor_map(jobs: int):
    """A ``map`` over ``jobs`` worker processes (the builtin map for 1), as a context manager."""
    from contextlib import contextmanager

    @contextmanager
    def context():
        if jobs <= 1:
            yield map
            return
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            yield lambda f, xs: pool.map(f, xs, chunksize=1)

    return context()


def _compare(args) -> int:
    from .experiments.compare import format_backend_table, format_compare, run_compare, write_compare_json

    comparisons = []
    with _executor_map(args.jobs) as map_fn:
        for backend in args.backend:
            comparison = run_compare(args.trials, args.seed, map_fn=map_fn, backend=backend)
            print(format_compare(comparison))
            print()
            comparisons.append(comparison)
    text = format_backend_table(comparisons) if len(comparisons) > 1 else ""
    return _report(args, text, lambda path: write_compare_json(comparisons, path))


def _domains(args) -> int:
    from .experiments.domains import format_domains, run_domains, write_domains_json

    with _executor_map(args.jobs) as map_fn:
        table = run_domains(args.trials, args.seed, map_fn=map_fn)
    return _report(args, format_domains(table), lambda path: write_domains_json(table, path))


def _sweep(args) -> int:
    from .experiments.sweep import format_summary, load_config, summarise_sweep

    sweep = load_config(args.config)
    if args.executor == "dask" or args.scheduler:
        from distributed import Client, LocalCluster

        if args.scheduler:
            with Client(args.scheduler) as client:
                frame = sweep.run(store=args.store, executor=client, progress=True)
        else:
            with LocalCluster(n_workers=args.jobs, threads_per_worker=1) as cluster, Client(cluster) as client:
                frame = sweep.run(store=args.store, executor=client, progress=True)
    elif args.executor == "process" and args.jobs > 1:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            frame = sweep.run(store=args.store, executor=pool, progress=True)
    else:
        frame = sweep.run(store=args.store, progress=True)
    print(format_summary(summarise_sweep(frame, threshold=args.threshold)))
    print(
        f"{sweep.n_trials} trials in {args.store}; diverged: final models failing the success criteria "
        f"(Wilson 95 % interval); converged: sensor error within {args.threshold:g} x floor from a snapshot on "
        f"(median and quartiles over the converged trials); S, A x floor: mean final error ratios of the "
        f"successful trials"
    )
    return 0


def _columns(text: str) -> dict:
    from .log import parse_column_mapping

    try:
        return parse_column_mapping(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _units(text: str):
    """``R1:S1,R2:S2``: two readings and the states they were measured at."""
    try:
        pairs = [item.split(":") for item in text.split(",")]
        units = tuple((float(r), float(w)) for r, w in pairs)
        if len(units) != 2:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad units {text!r}: use READING:STATE,READING:STATE") from None
    return units


def _progress(stream):
    """A progress printer for long fits, silent when ``stream`` is not a terminal."""
    if not stream.isatty():
        return None
    last = [-1]

    def report(fraction: float) -> None:
        percent = int(100 * fraction)
        if percent != last[0]:
            last[0] = percent
            stream.write(f"\rfitting: {percent:3d} %" + ("\n" if percent == 100 else ""))
            stream.flush()

    return report


def _fit(args) -> int:
    import numpy as np

    from .diagnostics import diagnose
    from .estimators import BatchASAMI, ClassicASAMI, KalmanASAMI
    from .io import save_models
    from .log import read_log

    import warnings

    from .log import LogFormatWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogFormatWarning)
        log = read_log(args.log, columns=args.columns)
    for warning in caught:
        print(f"asami-prob fit: warning: {warning.message}", file=sys.stderr)
    events = log.events()
    cls = {"classic": ClassicASAMI, "kalman": KalmanASAMI, "batch": BatchASAMI}[args.estimator]
    if cls is BatchASAMI:  # the offline optimum has no drift model
        if args.drift is not None:
            print("asami-prob fit: --drift is not offered with --estimator batch", file=sys.stderr)
            return 2
        estimator = cls(args.sensor, args.action, units=args.units)
    else:
        estimator = cls(args.sensor, args.action, drift=args.drift, units=args.units)
    estimator.fit(events, progress=_progress(sys.stderr))
    n_commands = int(np.count_nonzero(~np.isnan(events.command)))
    n_readings = int(np.count_nonzero(~np.isnan(events.observation)))
    print(
        f"{args.log}: {len(log)} events over {log.duration:g} s: {n_commands} commands, {n_readings} readings "
        f"(every event used; a row with both is the command, then the reading)"
    )
    print(f"estimator: {estimator!r}")
    print(diagnose(estimator, log))
    if args.out:
        save_models(args.out, estimator, log=log)
        print(f"wrote {args.out}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from .plotting import plot_diagnosis

        figure = plot_diagnosis(estimator, log)
        figure.savefig(args.plot, dpi=100, bbox_inches="tight")
        print(f"wrote {args.plot}")
    return 0


def _protocol_arguments(p, trials_help: str) -> None:
    """The arguments every fixed protocol takes (table1, compare, domains)."""
    p.add_argument("--trials", type=_positive_int, default=15, help=trials_help)
    p.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    p.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    p.add_argument("--jobs", type=_positive_int, default=1, help="worker processes (default 1)")


def _report(args, text: str, write=None) -> int:
    """Print a protocol's text (if any); with --json, ``write(path)`` and say so."""
    if text:
        print(text)
    if args.json:
        write(args.json)
        print(f"wrote {args.json}")
    return 0


class _Parser(argparse.ArgumentParser):
    """Errors in one line, not the usage block."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="asami-prob",
        description="ASAMI: a machine learns its sensor and actuator models from each other.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("simulate", help="write a simulated log as CSV")
    p.add_argument("domain", choices=sorted(DOMAINS))
    p.add_argument(
        "--duration", type=_positive_float, default=None,
        help="seconds (default: the domain's trial length: aibo 150, temperature 1800, throttle 150)",
    )
    p.add_argument("--seed", type=int, required=True, help="random seed (same seed, same log)")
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
    p.add_argument("log", help="CSV log (see the README's log format)")
    p.add_argument(
        "--columns", type=_columns, default=None, metavar="t=NAME,command=NAME,observation=NAME",
        help="the file's names for the log's columns (other columns are ignored)",
    )
    p.add_argument("--estimator", choices=["classic", "kalman", "batch"], default="kalman",
                   help="default kalman; batch: the offline optimum (BatchASAMI)")
    p.add_argument("--sensor", type=parse_basis, default="poly:3", help="sensor basis: poly:D, auto[:D], rbf:N (default poly:3)")
    p.add_argument("--action", type=parse_basis, default="poly:4", help="action basis (default poly:4)")
    p.add_argument("--drift", type=parse_basis, default=None, help="a drift basis, e.g. poly:1 (default none)")
    p.add_argument(
        "--units", type=_units, default=None, metavar="R1:S1,R2:S2",
        help="two readings at known states, to give the models your units",
    )
    p.add_argument("--out", metavar="models.json", help="write the models (asami_prob.load_models reads them)")
    p.add_argument("--plot", metavar="models.png", help="draw the models, the state estimate and the innovations")
    p.set_defaults(run=_fit)

    p = sub.add_parser("domains", help="every estimator on every domain, with and without state-dependent rates")
    _protocol_arguments(p, "trials per domain and estimator (default 15)")
    p.set_defaults(run=_domains)

    p = sub.add_parser("sweep", help="configurations x domains x seeds into a resumable SQLite store")
    p.add_argument("config", metavar="CONFIG.toml", help="the sweep (see asami_prob/experiments/sweep.py)")
    p.add_argument("--store", required=True, metavar="results.sqlite", help="results file (finished trials are skipped)")
    p.add_argument("--executor", choices=["serial", "process", "dask"], default="serial", help="default serial")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None, help="a dask scheduler address (implies dask)")
    p.add_argument("--jobs", type=_positive_int, default=1, help="worker processes (process, local dask; default 1)")
    p.add_argument("--threshold", type=_positive_float, default=2.0, help="convergence: sensor error within this x floor (default 2)")
    p.set_defaults(run=_sweep)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, OSError) as exc:
        print(f"asami-prob {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
