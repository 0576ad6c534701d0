"""sensor_disagreement (asami_prob.disagreement) and the sensor-disagreement warning (issue 27)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from asami_prob import diagnose
from asami_prob.diagnostics import SensorsDiagnosis, Thresholds, diagnose_sensors
from asami_prob.disagreement import largest_split, robust_spread, sensor_disagreement
from asami_prob.estimators import KalmanASAMI
from asami_prob.log import Log
from asami_prob.models import Polynomial
from asami_prob.sims import TwoSensorAibo
from asami_prob.sims.faults import bias_jump
from asami_prob.warnings_rules import SENSOR_DISAGREEMENT, WARNING_CODES

SEED = 9  # a fixed seed outside the tuning seeds 101-110 the threshold was chosen on


def fit(log):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(3)}, action=Polynomial(4)).fit(log)


@pytest.fixture(scope="module")
def clean():
    log = TwoSensorAibo().simulate(150.0, SEED)
    return log, fit(log)


@pytest.fixture(scope="module")
def biased_ir():
    log = bias_jump(TwoSensorAibo().simulate(150.0, SEED), SEED, sensor="ir")
    return log, fit(log)


# ---- the pure pieces ----------------------------------------------------------------------------


def test_robust_spread_is_the_standard_deviation_of_normal_values():
    values = np.random.default_rng(0).normal(0.0, 2.0, 20000)
    # the MAD's standard error is about 1.17 sigma / sqrt(n) = 0.017: 5 of them
    assert robust_spread(values) == pytest.approx(2.0, abs=0.09)
    assert math.isnan(robust_spread(np.empty(0)))


def test_largest_split_finds_a_shift_in_level_and_one_in_spread():
    rng = np.random.default_rng(1)
    t = np.arange(400.0)
    noise = rng.normal(0.0, 0.1, t.size)
    change, at = largest_split(t, noise + np.where(t >= 250, 1.0, 0.0))
    assert change == pytest.approx(1.0, abs=0.1) and 230 <= at <= 270  # 1 against a spread of 0.1
    change, at = largest_split(t, noise * np.where(t >= 150, 5.0, 1.0))
    # spread 0.1 -> 0.5 at 150: found (0.4, the best of 60 splits biased up by the medians' noise), but placed
    # only after the change (a part that mixes both spreads is in between: the split is loose for a spread)
    assert 0.3 <= change <= 0.7 and 130 <= at
    assert math.isnan(largest_split(t[:10], noise[:10])[0])  # too few to split


class _Model:
    def __init__(self, f):
        self.f = f

    def __call__(self, o):
        return self.f(np.asarray(o, dtype=float))


class _Sensors:
    """A fitted filter's models only: every sensor reads the state itself, S(o) = o, and A(c) = c."""

    def __init__(self, names):
        self.sensor_models = {name: _Model(lambda o: o) for name in names}
        self.action_model = _Model(lambda c: c)


def _synthetic(names=("a", "b"), fault=None, sensor="b", at=25.0, seed=0):
    """The state moves at +-1 unit/s, the command reversed every 5 s; the first sensor reads at 20 Hz,
    the others at 10 Hz, each with noise 0.01. ``fault``: "bias" (+0.5 from ``at``) or "noisy" (noise 0.1)."""
    rng = np.random.default_rng(seed)
    t = np.round(np.arange(0.0, 40.0, 0.05), 10)
    command = np.where(np.arange(t.size) % 100 == 0, np.where((np.arange(t.size) // 100) % 2 == 0, 1.0, -1.0), np.nan)
    held = np.repeat(command[::100], 100)[: t.size]
    state = np.concatenate([[0.0], np.cumsum(held[:-1] * 0.05)])
    readings = {}
    for k, name in enumerate(names):
        values = state + 0.01 * rng.standard_normal(t.size)
        if k:
            values[np.arange(t.size) % 2 == 1] = np.nan
        if name == sensor and fault == "bias":
            values[t >= at] += 0.5
        if name == sensor and fault == "noisy":
            values[t >= at] += 0.1 * rng.standard_normal(np.count_nonzero(t >= at))
        readings[name] = values
    return Log(t, command, state=state, sensors=readings)


def test_sensors_that_agree_show_no_shift():
    quiet = sensor_disagreement(_Sensors("ab"), _synthetic())
    assert quiet.sensors["a"].n_compared > 300 and quiet.sensors["b"].n_compared > 300
    # the noise is 0.01 (the differences' sqrt(2) x 0.01): a median and a spread moving by a few of that at most
    assert quiet.sensors["a"].shift < 0.02 and quiet.sensors["a"].median == pytest.approx(0.0, abs=0.005)


def test_a_bias_is_placed_and_named_among_three_sensors_but_not_told_apart_between_two():
    for sensor in "abc":
        found = sensor_disagreement(_Sensors("abc"), _synthetic("abc", "bias", sensor))
        assert found.worst == sensor and 24.0 <= found.at <= 26.0
        assert found.sensors[sensor].shift == pytest.approx(0.5, abs=0.05)
    found = sensor_disagreement(_Sensors("ab"), _synthetic("ab", "bias", "b"))
    assert found.worst is None and 24.0 <= found.at <= 26.0  # symmetric: a level between two sensors
    assert found.sensors["a"].median == pytest.approx(-found.sensors["b"].median, abs=0.01)


def test_a_sensor_that_gets_noisy_is_named_between_two():
    for sensor in "ab":
        found = sensor_disagreement(_Sensors("ab"), _synthetic("ab", "noisy", sensor))
        assert found.worst == sensor, found.sensors


def test_sensors_that_never_read_together_are_not_compared():
    log = _synthetic()
    a = log.readings["a"].copy()
    b = log.readings["b"].copy()
    a[log.t >= 20] = np.nan
    b[log.t < 20.5] = np.nan
    found = sensor_disagreement(_Sensors("ab"), Log(log.t, log.command, sensors={"a": a, "b": b}))
    assert found.sensors["a"].n_compared == 0 and found.worst is None and math.isnan(found.relative)


# ---- the rule on the two-sensor Aibo --------------------------------------------------------------


def test_the_warning_fires_on_a_biased_ir_and_not_on_the_clean_log(clean, biased_ir):
    """Seed 9: the clean log's statistic is far below the threshold and the biased one far above.

    On tuning seeds 101-110 and reported seeds 0-9 (benchmarks/sensor_disagreement.py, see
    docs/several_sensors.md) clean logs stay below 1.6 % and 10 % IR bias jumps give at least
    2.8 %; the threshold is 2.5 %. Seed 4 is asserted with a margin of its own: at most half the
    threshold clean, at least 1.2 times it biased (measured: see the asserts' messages).
    """
    d_clean = diagnose(clean[1], clean[0])
    d_biased = diagnose(biased_ir[1], biased_ir[0])
    assert isinstance(d_clean, SensorsDiagnosis)
    assert "sensor-disagreement" not in d_clean.codes
    assert d_clean.disagreement_relative < 0.5 * SENSOR_DISAGREEMENT, d_clean.disagreement_relative
    assert d_biased.disagreement_relative > 1.2 * SENSOR_DISAGREEMENT, d_biased.disagreement_relative
    assert d_biased.codes == ("sensor-disagreement",)
    message = d_biased.warnings[0][1]
    # between two sensors a bias is not told apart (docs/several_sensors.md): both named, and how to tell
    assert d_biased.disagreeing_sensor is None
    assert "'camera' and 'ir' disagree" in message and "next:" in message.lower()


def test_the_diagnosis_of_several_sensors_never_reads_the_state(biased_ir):
    log, kf = biased_ir
    stateless = Log(log.t, log.command, sensors=dict(log.readings))
    assert diagnose_sensors(kf, stateless).to_dict() == diagnose_sensors(kf, log).to_dict()
    text = str(diagnose(kf, log))
    assert "camera" in text and "ir" in text and "sensor-disagreement" in text


def test_the_threshold_is_a_field_of_thresholds(biased_ir):
    log, kf = biased_ir
    assert "sensor-disagreement" in WARNING_CODES
    assert diagnose(kf, log, thresholds=Thresholds(sensor_disagreement=1.0)).codes == ()
