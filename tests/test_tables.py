"""The printed tables: one way to print a missing figure (n/a), and compare's identical rows shown once."""

from __future__ import annotations

import math

from asami_prob.experiments.compare import Comparison, format_backend_table, format_compare
from asami_prob.experiments.trials import MISSING, Summary, format_number, summarise


def test_missing_figures_print_one_way():
    assert MISSING == "n/a"
    assert format(summarise([]), ".1f") == "n/a"
    assert format(summarise([2.0]), ".1f") == "2.0 ± n/a"  # a spread needs two trials, not 0.0
    assert format(summarise([1.0, 3.0]), ".2f") == "2.00 ± 1.41"
    assert format(Summary(math.nan, math.nan, 3), ".1f") == "n/a"
    assert format_number(math.inf) == format_number(None) == format_number(math.nan) == "n/a"


def _condition(label, duration, error, successes=2, curve=None):
    ok = summarise([error, error + 2.0][:successes])
    return {"label": label, "duration": duration, "sensor_error": ok, "action_error": ok, "successes": successes,
            "trials": 2, "scale_consistency": ok, "sensor_ratio_to_floor": ok, "action_ratio_to_floor": ok,
            "curve": curve or {}}


def _comparison():
    labels = ["A0(c) = c", "A0(c) = sgn(c)", "A0(c) = 1"]
    return Comparison(
        protocol={"trials": 2, "seed": 0, "domain": "aibo", "backend": "polynomial", "sensor": "S", "action": "A"},
        floors={"sensor": 10.0, "action": 5.0},
        units={"sensor": "mm", "action": "mm/s"},
        estimators={
            "classic": {"conditions": [_condition(l, 150.0, 20.0 + i) for i, l in enumerate(labels)]
                        + [_condition("A0(c) = 1", 300.0, 15.0)]},
            "batch": {"conditions": [_condition(l, 150.0, 12.0) for l in labels]
                      + [_condition("A0(c) = 1", 300.0, 12.0, successes=0)]},
        },
    )


def test_compare_merges_identical_rows_and_says_so():
    text = format_compare(_comparison())
    rows = [line for line in text.splitlines() if line.startswith(("classic ", "batch "))]
    assert len([r for r in rows if r.startswith("classic")]) == 4 + 1  # 4 conditions, the sensor curve row
    batch = [r for r in rows if r.startswith("batch")]
    assert len(batch) == 2 + 1  # the three 150 s rows as one, the 300 s row; one curve row starts with the name
    assert "any A0 *" in batch[0] and "150s" in batch[0] and "300s" in batch[1]
    assert "* any A0: the rows of these starting models were identical" in text
    assert "nan" not in text and "± 0.0" not in text and "n/a" in text


def test_the_backend_table_prints_no_nan():
    text = format_backend_table([_comparison()], condition=3)
    assert "nan" not in text and "n/a" in text
