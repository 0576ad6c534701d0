"""The commands for a log of your own machine: fit (with --holdout, validated too) and validate."""

from __future__ import annotations

import sys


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

    from ..diagnostics import diagnose
    from ..estimators import BatchASAMI, ClassicASAMI, KalmanASAMI
    from ..io import save_models
    from ..log import read_log

    import warnings

    from ..log import LogFormatWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogFormatWarning)
        log = read_log(args.log, columns=args.columns)
    for warning in caught:
        print(f"asami-prob fit: warning: {warning.message}", file=sys.stderr)
    held_out = None
    if getattr(args, "holdout", None):
        from ..validation import split_log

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
        from ..structure import parse_structure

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
    runs = {} if log.segment is None else {"runs": log.segment}  # a segment column: a log of several runs
    if plant == "auto" and runs and log.run_starts.size > 1:
        print("asami-prob fit: --plant auto does not take a log of several runs (a segment column) yet: give the "
              "structure (--plant command|drift:...)", file=sys.stderr)
        return 2
    if plant == "auto":
        from ..structure import choose_structure

        estimator = choose_structure(events, estimator=estimator, fit_options={
            "progress": _progress(sys.stderr), **({} if screening is None else {"screening": screening})})
    else:
        estimator.fit(events, progress=_progress(sys.stderr), **runs,
                      **({} if screening is None else {"screening": screening}))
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
        from ..plotting import plot_diagnosis

        figure = plot_diagnosis(estimator, log, diagnosis=diagnosis if diagnosis is not None else False)
        figure.savefig(args.plot, dpi=120, bbox_inches="tight")
        print(f"wrote {args.plot}")
    if held_out is not None:
        _holdout_report(estimator, held_out, log, args)
    return 0


def _fit_summary(estimator, log) -> str:
    """One line: the events, commands, command levels and readings the fit used (after the screening)."""
    import numpy as np

    from ..diagnostics import command_levels, fitted_events

    used = fitted_events(estimator, log)
    report = getattr(estimator, "fit_report_", None)
    n_c = int(np.count_nonzero(~np.isnan(used.command)))
    n_o = int(np.count_nonzero(~np.isnan(used.observation)))
    n_e = int(np.count_nonzero(~np.isnan(used.command) | ~np.isnan(used.observation)))
    return (
        f"fit used {n_e} events: {n_c} commands at {command_levels(used)} held levels, {n_o} readings"
        + (f" (screening: {report.summary()})" if report is not None else " (no screening)")
    )


def _read_for(command: str, path, columns):
    """read_log with its LogFormatWarnings printed as one-line warnings of ``command``."""
    import warnings

    from ..log import LogFormatWarning, read_log

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", LogFormatWarning)
        log = read_log(path, columns=columns)
    for warning in caught:
        print(f"asami-prob {command}: warning: {warning.message}", file=sys.stderr)
    return log


def _save_validation_plot(validation, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from ..plotting import plot_validation

    plot_validation(validation).savefig(path, dpi=120, bbox_inches="tight")
    print(f"wrote {path}")


def _validate(args) -> int:
    """asami-prob validate MODELS.json LOG.csv: free-run and k-step errors beside the baselines."""
    from ..io import load_models
    from ..validation import validate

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
    from ..validation import validate

    validation = validate(estimator, held_out, train=train, time_unit=getattr(args, "time_unit", "s"))
    print(f"held out: the last {args.holdout:g} of the log ({held_out.n_observations} readings), not fitted on")
    print(validation)
    if getattr(args, "validation_plot", None):
        _save_validation_plot(validation, args.validation_plot)
