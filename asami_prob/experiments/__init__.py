"""Experiments: trials, the paper's Table 1, and their reports.

Public names: :class:`TrialSpec`, :func:`run_trial`, :func:`run_batch`, :func:`trial_seeds`,
:func:`run_table1`, :func:`format_table1`;
sweeps at scale: :class:`Sweep`, :class:`ResultStore`, :func:`summarise_sweep`,
:func:`learning_curves`, :func:`load_sweep`.
"""

from .table1 import format_table1, run_table1
from .store import ResultStore
from .sweep import Sweep, learning_curves, load_sweep, summarise_sweep, wilson_interval
from .trials import Summary, TrialResult, TrialSpec, run_batch, run_trial, summarise, trial_seeds

__all__ = ["TrialSpec", "TrialResult", "run_trial", "run_batch", "trial_seeds", "summarise", "Summary", "run_table1", "format_table1",
           "Sweep", "ResultStore", "summarise_sweep", "learning_curves", "load_sweep", "wilson_interval"]
