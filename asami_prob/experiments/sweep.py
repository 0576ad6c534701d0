"""Sweeps: many configurations x domains x seeds, stored as they finish, summarised as rates.

A :class:`Sweep` runs every (configuration, domain, seed) trial, with the
configuration's learning curve sampled at snapshots, and returns one tidy
:class:`pandas.DataFrame` row per trial and snapshot (the final models are
the last snapshot, ``final`` True). With a store (:class:`ResultStore`, one
SQLite file) every trial is written as it finishes and a second run skips
the finished ones, so a sweep can be stopped, resumed, spread over worker
processes or a dask cluster, and two sweeps may share a file.

Trial i of every configuration on one domain sees the same log, so
configurations are compared on identical data.

This module gathers the sweep's public names; each concern has its own module:

- :mod:`.sweep_core`: the :class:`Sweep` (building and keying its trials, running them);
- :mod:`.sweep_keys`: the trial keys, from what a configuration means (:func:`describe`, :func:`seed_key`);
- :mod:`.sweep_running`: the picklable task, batches, executors (streamed);
- :mod:`.sweep_summary`: the tidy frame (``FRAME_COLUMNS``), rates, convergence, curves, the summary table;
- :mod:`.sweep_config`: the sweep file (TOML; its schema in ``docs/sweep_file.md``), checked before any trial.
"""

from __future__ import annotations

from .sweep_config import ESTIMATORS, configuration_factory, load_config, sweep_from_config
from .sweep_core import RunCount, Sweep, TrialSeeds
from .sweep_keys import UnstableKeyError, describe, seed_key
from .sweep_running import run_task, run_tasks
from .sweep_summary import (
    FRAME_COLUMNS,
    GROUP,
    MISSING,
    convergence_time,
    format_summary,
    learning_curves,
    load_sweep,
    summarise_sweep,
    wilson_interval,
)

__all__ = [
    "Sweep", "summarise_sweep", "learning_curves", "load_sweep", "wilson_interval", "seed_key", "FRAME_COLUMNS",
    "load_config", "sweep_from_config", "configuration_factory", "format_summary", "convergence_time",
    "describe", "UnstableKeyError", "TrialSeeds", "RunCount", "ESTIMATORS", "GROUP", "MISSING", "run_task",
    "run_tasks",
]
