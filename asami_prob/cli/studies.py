"""The commands that simulate and study: simulate, calibrate, table1, compare, domains, sweep."""

from __future__ import annotations

import signal
import sqlite3
import sys
from concurrent.futures import ProcessPoolExecutor

from ..compiling import interrupted
from ..evaluation import PAPER_CALIBRATION, calibration_figures
from ..sims import get_domain
from .arguments import _check_store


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
    from ..experiments.table1 import format_table1, run_table1, to_json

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
    from ..experiments.compare import format_backend_table, format_compare, run_compare, write_compare_json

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
    from ..experiments.domains import format_domains, run_domains, write_domains_json

    with _executor_map(args.jobs, "domains") as map_fn:
        table = run_domains(args.trials, args.seed, map_fn=map_fn)
    return _report(args, format_domains(table), lambda path: write_domains_json(table, path))


def _sweep(args) -> int:
    from ..experiments.sweep import format_summary, load_config, summarise_sweep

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
    except (KeyboardInterrupt, SystemError) as exc:
        if not interrupted(exc):  # a SystemError of another cause is an internal error
            raise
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
    from ..experiments.store import ResultStore

    try:
        with ResultStore(path) as store:
            stored = store.finished_keys()
        return sum(1 for key in sweep.keys() if key in stored)
    except (sqlite3.Error, OSError):
        return sweep.last_run.saved


def _report(args, text: str, write=None) -> int:
    """Print a protocol's text (if any); with --json, ``write(path)`` and say so."""
    if text:
        print(text)
    if args.json:
        write(args.json)
        print(f"wrote {args.json}")
    return 0
