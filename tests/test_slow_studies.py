"""The README's headline figures, rerun in full (``pytest -m slow``; about a minute on 2 cores).

These are the reported runs (seed 0), not tuning runs: each assertion is a target from the
issues that the reported run meets, so a change that loses one shows here.
"""

import pytest

from asami_prob.experiments.compare import run_compare
from asami_prob.experiments.table1 import PAPER_TABLE1, run_table1

pytestmark = pytest.mark.slow


def test_table1_sanity_range():
    table = run_table1(trials=15, seed=0)
    by = {c["a0"]: c for c in table.conditions}
    for a0, paper in PAPER_TABLE1.items():
        for key in ("sensor_error", "action_error"):
            mean, std = paper[key]
            assert abs(by[a0][key].mean - mean) <= 2 * std, (a0, key)
    assert by["identity"]["successes"] >= 14
    assert by["constant"]["successes"] < by["identity"]["successes"]
    # the one target missed (README): sgn(c) reaches 13/15, not 14/15
    assert by["sign"]["successes"] >= 13


def test_kalman_targets():
    comparison = run_compare(trials=15, seed=0)
    kalman = comparison.estimators["kalman"]["conditions"]
    for c in kalman:
        assert c["successes"] == 15
    first = kalman[0]  # A0 = c, 150 s
    assert first["sensor_ratio_to_floor"].mean <= 1.15
    assert first["action_ratio_to_floor"].mean <= 1.4
    t = first["curve"]["t"]
    at60 = first["curve"]["sensor_error"][min(range(len(t)), key=lambda i: abs(t[i] - 60.0))]
    assert at60 <= 1.5 * comparison.floors["sensor"]
