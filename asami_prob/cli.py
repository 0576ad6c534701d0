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

import argparse
import math
import os
import signal
import sqlite3
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from .evaluation import PAPER_CALIBRATION, calibration_figures
from .models.spec import parse_basis  # noqa: F401  (the basis strings; here for the commands)
from .sims import DOMAINS, get_domain

__all__ = ["main"]


#: The longest simulated log (seconds): a day; beyond it the arrays run to gigabytes.
MAX_DURATION = 86400.0

#: The most trials per condition of table1, compare and domains, and the most worker processes.
MAX_TRIALS = 10_000
MAX_JOBS = 256

#: The largest seed (numpy's SeedSequence takes any non-negative integer; this keeps them readable).
MAX_SEED = 2**63 - 1


def _positive_float(text: str, limit: float = math.inf) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    if value > limit:
        raise argparse.ArgumentTypeError(f"must be at most {limit:g}, got {text}")
    return value


def _duration(text: str) -> float:
    return _positive_float(text, MAX_DURATION)


def _int(text: str, low: int, high: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not low <= value <= high:
        raise argparse.ArgumentTypeError(f"must lie in {low}..{high}, got {text}")
    return value


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be a fraction between 0 and 1, got {text}")
    return value


def _positive_int(text: str) -> int:
    return _int(text, 1, MAX_TRIALS)


def _jobs(text: str) -> int:
    return _int(text, 1, MAX_JOBS)


def _seed(text: str) -> int:
    try:
        return _int(text, 0, MAX_SEED)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer below 2**63, got {text!r}") from None


def _basis(text: str):
    """A basis from its command-line form (:func:`parse_basis`), of at most ``MAX_BASIS_SIZE`` features."""
    from .experiments.sweep_config import MAX_BASIS_SIZE

    basis = parse_basis(text)
    size = max(int(getattr(basis, "n_features", 0) or 0), int(getattr(basis, "max_degree", 0) or 0))
    if size > MAX_BASIS_SIZE:
        raise argparse.ArgumentTypeError(f"{text!r} has {size} features, more than the {MAX_BASIS_SIZE} allowed")
    return basis


def _plant(text: str) -> str:
    """--plant: ``auto``, or a structure :func:`asami_prob.structure.parse_structure` reads."""
    from .structure import parse_structure

    text = text.strip().lower()
    if text == "auto":
        return text
    try:
        parse_structure(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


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

    with _executor_map(args.jobs, "table1") as map_fn:
        table = run_table1(args.trials, args.seed, map_fn=map_fn)
    return _report(args, format_table1(table), lambda path: to_json(table, path))


def _ignore_interrupt() -> None:
    """In a worker process: Ctrl-C is the parent's to report (once, without a traceback per worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _with_progress(map_fn, desc: str):
    """``map_fn`` that draws a tqdm bar of its finished tasks on stderr (where stderr is a terminal)."""
    from tqdm import tqdm

    def run(fn, items):
        items = list(items)
        with tqdm(total=len(items), desc=desc, unit="batch", file=sys.stderr, disable=not sys.stderr.isatty()) as bar:
            for result in map_fn(fn, items):
                bar.update()
                yield result

    return run


def _executor_map(jobs: int, desc: str = "trials"):
    """A ``map`` over ``jobs`` worker processes (the builtin map for 1), with a progress bar, as a context manager."""
    from contextlib import contextmanager

    @contextmanager
    def context():
        if jobs <= 1:
            yield _with_progress(map, desc)
            return
        with ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_interrupt) as pool:
            yield _with_progress(lambda f, xs: pool.map(f, xs, chunksize=1), desc)

    return context()


def _compare(args) -> int:
    from .experiments.compare import format_backend_table, format_compare, run_compare, write_compare_json

    comparisons = []
    with _executor_map(args.jobs, "compare") as map_fn:
        for backend in args.backend:
            comparison = run_compare(args.trials, args.seed, map_fn=map_fn, backend=backend)
            print(format_compare(comparison))
            print()
            comparisons.append(comparison)
    text = format_backend_table(comparisons) if len(comparisons) > 1 else ""
    return _report(args, text, lambda path: write_compare_json(comparisons, path))


def _domains(args) -> int:
    from .experiments.domains import format_domains, run_domains, write_domains_json

    with _executor_map(args.jobs, "domains") as map_fn:
        table = run_domains(args.trials, args.seed, map_fn=map_fn)
    return _report(args, format_domains(table), lambda path: write_domains_json(table, path))


def _sweep(args) -> int:
    from .experiments.sweep import format_summary, load_config, summarise_sweep

    _check_store(args.store)
    sweep = load_config(args.config)

    def on_start(done: int, to_run: int) -> None:
        if done:
            print(f"resumed: {done} done, {to_run} to run", file=sys.stderr)

    run = dict(store=args.store, progress=True, on_start=on_start)
    try:
        if args.executor == "dask" or args.scheduler:
            from distributed import Client, LocalCluster

            if args.scheduler:
                with Client(args.scheduler) as client:
                    frame = sweep.run(executor=client, **run)
            else:
                with LocalCluster(n_workers=args.jobs, threads_per_worker=1) as cluster, Client(cluster) as client:
                    frame = sweep.run(executor=client, **run)
        elif args.executor == "process" and args.jobs > 1:
            with ProcessPoolExecutor(max_workers=args.jobs, initializer=_ignore_interrupt) as pool:
                frame = sweep.run(executor=pool, **run)
        else:
            frame = sweep.run(**run)
    except KeyboardInterrupt:
        saved = _saved(sweep, args.store)
        print(f"asami-prob sweep: interrupted: {saved} trial{'s' if saved != 1 else ''} saved in {args.store}; "
              "rerun the same command to resume", file=sys.stderr)
        return 130
    print(format_summary(summarise_sweep(frame, threshold=args.threshold)))
    print(
        f"{sweep.n_trials} trials in {args.store}; diverged: final models failing the success criteria "
        f"(Wilson 95 % interval); converged: sensor error within {args.threshold:g} x floor from a snapshot on "
        f"(median and quartiles over the converged trials); S, A x floor: mean final error ratios of the "
        f"successful trials; S, A x oracle: median over all trials of the final error over the oracle's (the "
        f"same bases fitted to the same log with the true state known); random machines by sensor family "
        f"and over all (\"all\"), their convergence times in % of each trial; n/a: no successful or converged trial"
    )
    return 0


def _saved(sweep, path) -> int:
    """How many of the sweep's trials the store holds (counted there: exact whenever the interrupt came)."""
    from .experiments.store import ResultStore

    try:
        with ResultStore(path) as store:
            stored = store.finished_keys()
        return sum(1 for key in sweep.keys() if key in stored)
    except (sqlite3.Error, OSError):
        return sweep.last_run.saved


def _check_store(path) -> None:
    """The results store opens (or can be made) here: before the sweep file is read or any trial run."""
    from .experiments.store import ResultStore

    place = Path(path)
    if place.exists() or place.is_symlink():
        if not place.is_file():
            raise ValueError(f"--store {path}: not a file")
    else:
        ancestor = place.parent
        while not ancestor.exists() and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if not ancestor.is_dir() or not os.access(ancestor, os.W_OK | os.X_OK):
            raise ValueError(f"--store {path}: cannot create it: the folder {ancestor} is not writable")
        return
    ResultStore(place).close()  # a corrupt file, another schema, a read-only place: refused here


def _check_output(path, flag: str, formats=None) -> None:
    """An output file can be written at ``path``: its folder exists and is writable, it is no folder,
    and (``formats``) its suffix is one of them. Checked before any work."""
    if path is None:
        return
    place = Path(path)
    if place.is_dir():
        raise ValueError(f"{flag} {path}: is a folder; give a file name")
    folder = place.parent
    if not folder.exists():
        raise ValueError(f"{flag} {path}: the folder {folder} does not exist")
    if not folder.is_dir():
        raise ValueError(f"{flag} {path}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {path}: the folder {folder} is not writable")
    if place.exists() and not os.access(place, os.W_OK):
        raise ValueError(f"{flag} {path}: the file is not writable")
    if formats is not None:
        suffix = place.suffix.lstrip(".").lower()
        if suffix not in formats:
            raise ValueError(f"{flag} {path}: unknown image format {suffix!r}; use one of {', '.join(sorted(formats))}")


def _plot_formats() -> set:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    return set(FigureCanvasAgg(Figure()).get_supported_filetypes())


def _check_outputs(args) -> None:
    """Every output path of the command, checked before it starts."""
    if args.command == "sweep":
        return  # the store is checked by _sweep (it may be created with its folders)
    _check_output(getattr(args, "out", None), "--out")
    _check_output(getattr(args, "json", None), "--json")
    if getattr(args, "plot", None) is not None:
        _check_output(args.plot, "--plot", _plot_formats())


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
    held_out = None
    if getattr(args, "holdout", None):
        from .validation import split_log

        full, (log, held_out) = log, split_log(log, args.holdout)
    events = log.events()
    cls = {"classic": ClassicASAMI, "kalman": KalmanASAMI, "batch": BatchASAMI}[args.estimator]
    plant = getattr(args, "plant", None)  # --plant: auto (chosen from the log), command, drift[:poly:D]
    if plant is not None and args.drift is not None:
        print("asami-prob fit: give --plant or --drift, not both (--drift poly:D is --plant drift:poly:D)", file=sys.stderr)
        return 2
    if plant is not None and cls is BatchASAMI and plant != "command":
        print("asami-prob fit: --plant auto|drift is not offered with --estimator batch (it has no drift model)",
              file=sys.stderr)
        return 2
    lag = None
    if plant is not None and plant != "auto":
        from .structure import parse_structure

        structure = parse_structure(plant)
        args.drift, lag, plant = structure.drift, structure.lag, None
        if lag is not None and cls is not KalmanASAMI:
            print("asami-prob fit: a lag in --plant is for --estimator kalman", file=sys.stderr)
            return 2
    if cls is BatchASAMI:  # the offline optimum has no drift model
        if args.drift is not None:
            print("asami-prob fit: --drift is not offered with --estimator batch", file=sys.stderr)
            return 2
        estimator = cls(args.sensor, args.action, units=args.units)
    else:
        estimator = cls(args.sensor, args.action, drift=args.drift, units=args.units)
        if lag is not None:
            estimator.set_params(lag=lag)
    if getattr(args, "noise", None):
        if cls is not KalmanASAMI:
            print("asami-prob fit: --noise is for --estimator kalman", file=sys.stderr)
            return 2
        estimator.set_params(**args.noise)
    screening = getattr(args, "screening", None)
    if screening is not None and cls is BatchASAMI:
        print("asami-prob fit: --screening is not offered with --estimator batch", file=sys.stderr)
        return 2
    if plant == "auto":
        from .structure import choose_structure

        estimator = choose_structure(events, estimator=estimator, fit_options={
            "progress": _progress(sys.stderr), **({} if screening is None else {"screening": screening})})
    else:
        estimator.fit(events, progress=_progress(sys.stderr), **({} if screening is None else {"screening": screening}))
    estimator.sensor_model, estimator.action_model  # a fit that learned no models (shorter than t_start) fails here
    n_commands = int(np.count_nonzero(~np.isnan(events.command)))
    n_readings = int(np.count_nonzero(~np.isnan(events.observation)))
    print(
        f"{args.log}: {len(log)} events over {log.duration:g} {getattr(args, 'time_unit', 's')}: {n_commands} commands, "
        f"{n_readings} readings (a row with both is the command, then the reading)"
        + (f"; fitted on the first {1 - args.holdout:g} of the log" if held_out is not None else "")
    )
    print(_fit_summary(estimator, log))
    if getattr(estimator, "structure_choice_", None) is not None:
        print(estimator.structure_choice_)
    print(f"estimator: {estimator!r}")
    # the fit's products first: a diagnosis that cannot be made must not lose them
    if args.out:
        save_models(args.out, estimator, log=log)
        print(f"wrote {args.out}")
    try:
        diagnosis = diagnose(estimator, log, time_unit=getattr(args, "time_unit", "s"))
    except ValueError as exc:
        diagnosis = None
        print(f"asami-prob fit: warning: no diagnosis: {exc}", file=sys.stderr)
    else:
        print(diagnosis)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from .plotting import plot_diagnosis

        figure = plot_diagnosis(estimator, log, diagnosis=diagnosis if diagnosis is not None else False)
        figure.savefig(args.plot, dpi=100, bbox_inches="tight")
        print(f"wrote {args.plot}")
    if held_out is not None:
        _holdout_report(estimator, held_out, log, args)
    return 0


def _fit_summary(estimator, log) -> str:
    """One line: the events, commands, command levels and readings the fit used (after the screening)."""
    import numpy as np

    from .diagnostics import command_levels, fitted_events

    used = fitted_events(estimator, log)
    report = getattr(estimator, "fit_report_", None)
    n_c = int(np.count_nonzero(~np.isnan(used.command)))
    n_o = int(np.count_nonzero(~np.isnan(used.observation)))
    n_e = int(np.count_nonzero(~np.isnan(used.command) | ~np.isnan(used.observation)))
    return (
        f"fit used {n_e} events: {n_c} commands at {command_levels(used)} held levels, {n_o} readings"
        + (f" (screening: {report.summary()})" if report is not None else " (no screening)")
    )


def _screening(text: str):
    from .screening import Screening

    try:
        return Screening.from_text(text)
    except (ValueError, TypeError) as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _noise(text: str) -> dict:
    """``reading_noise=V,measurement_noise=V,process_noise=V`` for the Kalman estimator."""
    known = ("reading_noise", "measurement_noise", "process_noise")
    out = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or key.strip() not in known:
            raise argparse.ArgumentTypeError(f"bad noise setting {item!r}: use {', '.join(k + '=VALUE' for k in known)}")
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad noise setting {item!r}: not a number") from None
        if not number > 0:
            raise argparse.ArgumentTypeError(f"bad noise setting {item!r}: must be positive")
        out[key.strip()] = number
    return out


def _read_for(command: str, path, columns):
    """read_log with its LogFormatWarnings printed as one-line warnings of ``command``."""
    import warnings

    from .log import LogFormatWarning, read_log

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogFormatWarning)
        log = read_log(path, columns=columns)
    for warning in caught:
        print(f"asami-prob {command}: warning: {warning.message}", file=sys.stderr)
    return log


def _save_validation_plot(validation, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from .plotting import plot_validation

    plot_validation(validation).savefig(path, dpi=100, bbox_inches="tight")
    print(f"wrote {path}")


def _validate(args) -> int:
    """asami-prob validate MODELS.json LOG.csv: free-run and k-step errors beside the baselines."""
    from .io import load_models
    from .validation import validate

    models = load_models(args.models)
    log = _read_for("validate", args.log, args.columns)
    train = _read_for("validate", args.train, args.columns) if args.train else None
    validation = validate(models, log, k=args.k, train=train, time_unit=args.time_unit)
    print(f"{args.log}: {len(log)} events, {log.n_observations} readings; models from {args.models}")
    print(validation)
    if args.plot:
        _save_validation_plot(validation, args.plot)
    return 0


def _holdout_report(estimator, held_out, train, args) -> None:
    """asami-prob fit --holdout: validate the fit on the held-out part of the log."""
    from .validation import validate

    validation = validate(estimator, held_out, train=train, time_unit=getattr(args, "time_unit", "s"))
    print(f"held out: the last {args.holdout:g} of the log ({held_out.n_observations} readings), not fitted on")
    print(validation)
    if getattr(args, "validation_plot", None):
        _save_validation_plot(validation, args.validation_plot)


def _protocol_arguments(p, trials_help: str) -> None:
    """The arguments every fixed protocol takes (table1, compare, domains)."""
    p.add_argument("--trials", type=_positive_int, default=15, help=trials_help + f", at most {MAX_TRIALS}")
    p.add_argument("--seed", type=_seed, default=0, help="master seed, a non-negative integer (default 0)")
    p.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    p.add_argument("--jobs", type=_jobs, default=1, help="worker processes (default 1)")


def _report(args, text: str, write=None) -> int:
    """Print a protocol's text (if any); with --json, ``write(path)`` and say so."""
    if text:
        print(text)
    if args.json:
        write(args.json)
        print(f"wrote {args.json}")
    return 0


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
    from . import __version__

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


#: Commands that compile the kernels on their first use.
_COMPILING = frozenset({"simulate", "fit", "validate", "table1", "compare", "domains", "sweep"})


def _compile_notice(command: str) -> None:
    """One line before a command's first compile of the kernels, so a first run does not wait in silence."""
    from .compiling import cache_is_warm
    from .estimators.kernels import classic, kalman

    if command in _COMPILING and not all(cache_is_warm(m.__file__) for m in (classic, kalman)):
        print(
            f"asami-prob {command}: compiling the numerical kernels on first use (15-45 s of CPU, once per "
            "install; `asami-prob warmup` does it ahead)",
            file=sys.stderr, flush=True,
        )


def _warmup(args) -> int:
    """asami-prob warmup: compile (and cache) every kernel a command would compile on first use."""
    import time

    from .estimators import ClassicASAMI, KalmanASAMI
    from .models import Polynomial
    from .sims import DOMAINS

    start = time.process_time()
    for name, domain in DOMAINS.items():
        domain().simulate(10.0, 0)
        print(f"simulator: {name}", flush=True)
    log = DOMAINS["aibo"]().simulate(30.0, 0)
    for cls in (ClassicASAMI, KalmanASAMI):
        estimator = cls(Polynomial(3), Polynomial(4), t_start=5.0) if cls is ClassicASAMI else cls(Polynomial(3), Polynomial(4))
        estimator.fit(log)
        estimator.reset(*(m.basis.domain for m in (estimator.sensor_model, estimator.action_model)))
        estimator.on_command(0.0, 100.0)
        estimator.on_observation(0.05, 30.0)  # the streaming steps, compiled apart from the replay
        print(f"estimator: {cls.__name__}", flush=True)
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
            _compile_notice(args.command)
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
            if os.environ.get("ASAMI_PROB_TRACEBACK"):
                raise
            return fail(f"internal error (please report it; ASAMI_PROB_TRACEBACK=1 shows where): "
                        f"{type(exc).__name__}: {exc}", 1)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
