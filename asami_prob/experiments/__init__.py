"""Experiments: trials, the paper's Table 1, and their reports.

Public names: :class:`TrialSpec`, :func:`run_trial`, :func:`trial_seeds`,
:func:`run_table1`, :func:`format_table1`.
"""

from .table1 import format_table1, run_table1
from .trials import Summary, TrialResult, TrialSpec, run_trial, summarise, trial_seeds

__all__ = ["TrialSpec", "TrialResult", "run_trial", "trial_seeds", "summarise", "Summary", "run_table1", "format_table1"]
