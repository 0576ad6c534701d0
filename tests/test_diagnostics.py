"""diagnose(estimator, log): a fit judged without ground truth.

Thresholds were chosen on seeds 1000-1009 of each domain (``asami_prob/diagnostics.py``); the
clean-log checks here run on seeds 2000-2004, which were not used for choosing them. Ground truth
appears in this file only to check that a warning is a true finding (``evaluate``); ``diagnose``
itself is always handed a log without state or its events.
"""

from __future__ import annotations

import json
import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import asami_prob  # noqa: E402
from asami_prob import Diagnosis, Events, Log, diagnose  # noqa: E402
from asami_prob.diagnostics import (  # noqa: E402
    NIS_FACTOR,
    RATE_SLOPE_T,
    WARNING_CODES,
    default_horizon,
    invert_sensor_on_grid,
    segment_velocities,
)
from asami_prob.estimators import ClassicASAMI, History, KalmanASAMI  # noqa: E402
from asami_prob.evaluation import evaluate  # noqa: E402
from asami_prob.models import LinearModel, Polynomial  # noqa: E402
from asami_prob.plotting import (  # noqa: E402
    plot_diagnosis,
    plot_innovations,
    plot_learned_action,
    plot_learned_sensor,
    plot_state_estimates,
)
from asami_prob.sims import Aibo, Temperature, get_domain  # noqa: E402

ESTIMATORS = {"classic": ClassicASAMI, "kalman": KalmanASAMI}
CHECK_SEEDS = (2000, 2001, 2002, 2003, 2004)  # never used to choose a threshold


def without_state(log: Log) -> Log:
    """The same events with the state column dropped: what a real robot's log looks like."""
    return Log(t=log.t, command=log.command, observation=log.observation)


class EventsOnly:
    """A log-like object that refuses to hand out its state: reading it would raise."""

    def __init__(self, log: Log):
        self._log = log

    def events(self) -> Events:
        return self._log.events()

    @property
    def state(self):
        raise AssertionError("diagnose read the state")


@pytest.fixture(scope="module")
def aibo_log():
    return Aibo().simulate(60.0, seed=2005)


@pytest.fixture(scope="module")
def aibo_kalman(aibo_log):
    return KalmanASAMI(Polynomial(3), Polynomial(4)).fit(aibo_log)


# ---- a hand-made estimator with exact models: the prediction machinery itself ------------------


class Frozen:
    """An estimator stand-in with given models and a history of given states (the protocol's views only)."""

    def __init__(self, sensor_model, action_model, t, states, drift_model=None):
        self.sensor_model, self.action_model, self.drift_model = sensor_model, action_model, drift_model
        self.history = History()
        for ti, w in zip(t, states):
            self.history.record(t=ti, state_from_action=w, state_from_sensor=w, state=w)

    def get_params(self):
        return {"drift": None if self.drift_model is None else self.drift_model.basis}


def exact_plant(tau=None, duration=60.0, dt=0.1):
    """dW/dt = 0.5 c (- W / tau), integrated exactly; commands -1, 1, 0.5, ... held 2 s; o = 10 + 4 W, no noise."""
    t = np.round(np.arange(0.0, duration, dt), 10)
    levels = [-1.0, 1.0, 0.5, -0.5, 1.0, -1.0]
    command = np.full(t.size, np.nan)
    w, states, held = 1.0, [], math.nan
    for k, tk in enumerate(t):
        if k % 20 == 0:
            held = levels[(k // 20) % len(levels)]
            command[k] = held
        states.append(w)
        if tau is None:
            w += 0.5 * held * dt
        else:
            w_eq = 0.5 * held * tau
            w = w_eq + (w - w_eq) * math.exp(-dt / tau)
    states = np.array(states)
    return t, command, 10.0 + 4.0 * states, states


def exact_models(readings, tau=None):
    """S(o) = (o - 10) / 4, A(c) = 0.5 c, D(W) = -W / tau, written on Legendre bases."""
    low, high = float(readings.min()), float(readings.max())
    mid, half = 0.5 * (low + high), 0.5 * (high - low)
    sensor = LinearModel(Polynomial(1, domain=(low, high)), (mid - 10.0) / 4.0, np.array([half / 4.0]))
    action = LinearModel(Polynomial(1, domain=(-1.0, 1.0)), 0.0, np.array([0.5]))
    drift = None if tau is None else LinearModel(Polynomial(1, domain=(-10.0, 10.0)), 0.0, np.array([-10.0 / tau]))
    return sensor, action, drift


@pytest.mark.parametrize("tau", [None, 20.0])
def test_exact_models_predict_the_readings_exactly(tau):
    t, command, readings, states = exact_plant(tau)
    sensor, action, drift = exact_models(readings, tau)
    log = Log(t=t, command=command, observation=readings)
    d = diagnose(Frozen(sensor, action, t, states, drift), log, horizon=1.5)
    # exact without drift (the command is held between events); with drift Heun's rule on 20 substeps
    # of 0.075 s against tau = 20 s: relative error ~ (h / tau)**2 / 12 per step, far below 1e-4
    assert d.prediction_rmse < 1e-4 * d.persistence_rmse
    assert d.skill_ratio < 1e-4 and d.n_predictions > 250
    assert "not-monotone" not in d.codes and "single-command-level" not in d.codes


def test_a_sensor_model_that_turns_back_is_not_monotone():
    t, command, readings, states = exact_plant()
    low, high = float(readings.min()), float(readings.max())
    # S(o) = z + 1.5 z**2 - 1/2 (P_2 = (3 z**2 - 1) / 2) on z in [-1, 1]: S' = 1 + 3 z < 0 for z < -1/3,
    # a fall of 2/3 over a state range of 8/3: a reversal of 25 %, beyond the tolerance of 10 %
    bent = LinearModel(Polynomial(2, domain=(low, high)), 0.0, np.array([1.0, 1.0]))
    _, action, _ = exact_models(readings)
    d = diagnose(Frozen(bent, action, t, states), Log(t=t, command=command, observation=readings))
    assert "not-monotone" in d.codes
    assert d.sensor_reversal > 0.04  # it falls by 0.11 (z = -1 to -0.625) of its range of 2.11: 0.053
    assert np.isfinite(d.prediction_rmse)  # the inverse takes the crossing nearest the current reading


def test_the_grid_inverse_extrapolates_beyond_the_range():
    o = invert_sensor_on_grid(lambda x: 3.0 - 2.0 * x, 0.0, 1.0, [2.0, 5.0, -3.0], near=[0.5, 0.5, 0.5])
    np.testing.assert_allclose(o, [0.5, -1.0, 3.0], atol=1e-12)


# ---- each warning where it should fire ---------------------------------------------------------


def constant_command_log(second_level=None):
    """A robot driven by one command (or by two levels a hair apart): readings o = 10 + 2 W + noise."""
    rng = np.random.default_rng(7)
    t = np.round(np.arange(0.0, 60.0, 0.1), 10)
    command = np.full(t.size, np.nan)
    command[0] = 1.0
    if second_level is not None:
        command[300] = second_level
    return Log(t=t, command=command, observation=10.0 + 2.0 * (0.5 * t) + 0.1 * rng.standard_normal(t.size))


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_single_command_level(name):
    log = constant_command_log()
    # one command spans no interval: the action basis needs a domain of its own
    est = ESTIMATORS[name](Polynomial(3), Polynomial(2, domain=(-2.0, 2.0))).fit(log)
    d = diagnose(est, log)
    assert "single-command-level" in d.codes
    assert d.distinct_commands == 1 and d.rate_slope is None
    assert "outside-learned-range" in d.codes  # the domain (-2, 2) is wider than the one command used


def test_two_command_levels_a_hair_apart_are_one_level():
    log = constant_command_log(second_level=1.0 + 1e-7)
    d = diagnose(ClassicASAMI(Polynomial(3), Polynomial(2)).fit(log), log)
    assert d.distinct_commands == 2 and "single-command-level" in d.codes


def test_outside_learned_range(aibo_log, aibo_kalman):
    d = diagnose(aibo_kalman, aibo_log.events())
    assert "outside-learned-range" not in d.codes
    low, high = d.command_range
    inside = diagnose(aibo_kalman, aibo_log.events(), commands=[low, high], readings=list(d.reading_range))
    assert "outside-learned-range" not in inside.codes
    beyond = diagnose(aibo_kalman, aibo_log.events(), commands=[0.0, 2.0 * high], readings=[d.reading_range[1] + 5])
    messages = [m for code, m in beyond.warnings if code == "outside-learned-range"]
    assert len(messages) == 2 and "commands" in messages[0] and "readings" in messages[1]


def test_a_basis_domain_wider_than_the_data_is_outside_the_learned_range(aibo_log):
    est = ClassicASAMI(Polynomial(3, domain=(0.0, 160.0)), Polynomial(4)).fit(aibo_log)
    d = diagnose(est, aibo_log)
    assert any(code == "outside-learned-range" and "sensor basis" in m for code, m in d.warnings)


def test_noise_mismatch_when_the_measurement_noise_is_twenty_times_too_large(aibo_log, aibo_kalman):
    """20x the pseudo-measurement noise the filter tunes for itself (process noise held at its tuned value):
    the filter hardly trusts a reading and S is dominated by r**2.

    Measured (seeds 1000-1002 of every domain): mean NIS 1e-4 to 0.015 against 1.0-1.7 tuned. The other
    direction, 20x too small, does not fire: the reading update, whose noise is estimated from the
    readings themselves, replaces the pseudo-measurement once the state is known, and the NIS stays at
    1.0-1.5 (Aibo; 1.2-2.5 on the cart, 1.0-1.1 on the heater).
    """
    assert "noise-mismatch" not in diagnose(aibo_kalman, aibo_log).codes
    r, q = aibo_kalman.noise_.r, aibo_kalman.noise_.q
    loose = KalmanASAMI(Polynomial(3), Polynomial(4), measurement_noise=20.0 * r, process_noise=q).fit(aibo_log)
    d = diagnose(loose, aibo_log)
    assert "noise-mismatch" in d.codes
    assert d.nis_mean < 1.0 / NIS_FACTOR and d.nis_band[0] < 1.0 < d.nis_band[1]
    tight = KalmanASAMI(Polynomial(3), Polynomial(4), measurement_noise=r / 20.0, process_noise=q).fit(aibo_log)
    assert "noise-mismatch" not in diagnose(tight, aibo_log).codes


def test_the_fixed_noise_filter_on_the_heater_is_a_noise_mismatch():
    """A true finding: with the fixed settings measurement_noise=0.2, process_noise=0.01 (chosen on the
    Aibo at 20 Hz) the heater's mean NIS is 0.02-0.04 on seeds 1000-1009 and 2000-2004: the
    pseudo-measurement noise 0.2 D is far above the readings' scatter, and at 1 Hz the predicted reading
    never becomes precise enough for the reading update to take over (it is used for none of the readings)."""
    block = Temperature()
    log = block.simulate(block.trial_duration, seed=2005)
    est = KalmanASAMI(Polynomial(3), Polynomial(4), measurement_noise=0.2, process_noise=0.01).fit(log)
    d = diagnose(est, without_state(log))
    assert "noise-mismatch" in d.codes and d.nis_mean < 0.1
    assert not est.history.reading_update.any()
    assert "noise-mismatch" not in diagnose(KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log), log).codes


def test_the_classic_estimator_failing_on_the_heater_is_flagged_not_monotone():
    """Classic ASAMI with its per-observation gamma and t_start chosen at 20 Hz fails on the 1 Hz heater
    (4 of the 10 tuning seeds, this one among them, sensor reversal 0.95): a true finding. (t_start = 20 s,
    20 readings at 1 Hz, was the default until issue 23; the default is now stated in readings.)"""
    block = Temperature()
    log = block.simulate(block.trial_duration, seed=1004)
    est = ClassicASAMI(Polynomial(3), Polynomial(4), t_start=20.0).fit(log)
    d = diagnose(est, without_state(log))
    assert "not-monotone" in d.codes
    assert not evaluate(est.sensor_model, est.action_model, block.ground_truth()).success


@pytest.fixture(scope="module")
def cooling_log():
    block = Temperature(state_dependent=True)
    return block.simulate(block.trial_duration, seed=2000)


def test_state_dependent_rate_fires_without_drift(cooling_log):
    """Newton cooling (tau = 252.5 s) without the drift option. Measured on seeds 1000-1009 and
    2000-2004: t from -2.5 to -17 (this seed: -8.1), below the threshold of -5 on 13 of the 15; on
    seeds 1000-1004 and 2000-2004 -1/slope, the time constant the test sees, was 249-409 s (this seed:
    262 s; 226-304 s with the fixed-noise filter). Band 150-450 s: the slope's standard error is 1/|t|
    of it, 1/8 here, so 3 standard errors about 262 s span 190-420 s."""
    est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(cooling_log)
    d = diagnose(est, without_state(cooling_log))
    assert "state-dependent-rate" in d.codes
    assert d.rate_slope_t < -RATE_SLOPE_T
    assert 150.0 < -1.0 / d.rate_slope < 450.0
    assert any("drift" in m for code, m in d.warnings if code == "state-dependent-rate")


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_state_dependent_rate_is_silent_with_the_drift_option(cooling_log, name):
    est = ESTIMATORS[name](Polynomial(3), Polynomial(4), drift=Polynomial(1)).fit(cooling_log)
    d = diagnose(est, cooling_log.events())
    assert "state-dependent-rate" not in d.codes
    assert d.rate_slope is not None  # still measured (beyond the learned drift), only not warned about


# ---- silence on clean logs ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def clean_diagnoses():
    """Every domain x estimator on the check seeds: (diagnosis, fit succeeded by the ground truth)."""
    out = {}
    for domain_name in ("aibo", "temperature", "throttle"):
        domain = get_domain(domain_name)
        truth = domain.ground_truth()
        for seed in CHECK_SEEDS:
            log = domain.simulate(domain.trial_duration, seed=seed)
            for name, cls in ESTIMATORS.items():
                est = cls(Polynomial(3), Polynomial(4)).fit(log)
                success = evaluate(est.sensor_model, est.action_model, truth).success
                out[domain_name, name, seed] = (diagnose(est, without_state(log)), success)
    return out


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
@pytest.mark.parametrize("domain_name", ["aibo", "temperature", "throttle"])
def test_clean_logs_raise_no_false_warning(clean_diagnoses, domain_name, name):
    """Silent on clean logs, except for true findings: a sensor model that turns back may be flagged only
    on a fit the ground truth says failed (it is on classic Aibo 2003 and classic Temperature 2002; the
    classic estimator's per-observation gamma and t_start were chosen at 20 Hz and fail 4 of 10 tuning
    fits on the 1 Hz heater)."""
    for seed in CHECK_SEEDS:
        d, success = clean_diagnoses[domain_name, name, seed]
        for code, message in d.warnings:
            if code in ("not-monotone", "no-skill", "non-finite-prediction"):  # true findings on failed fits only
                assert not success, (seed, message)
            else:
                pytest.fail(f"{domain_name} {name} seed {seed}: [{code}] {message}")
        assert set(d.codes) <= set(WARNING_CODES)


@pytest.mark.parametrize("domain_name", ["aibo", "temperature", "throttle"])
def test_the_kalman_fit_beats_persistence_on_clean_logs(clean_diagnoses, domain_name):
    """Measured skill ratios on seeds 1000-1009 and 2000-2004: 0.24-0.54 (Aibo 0.24-0.41). < 1 with room."""
    for seed in CHECK_SEEDS:
        d, _ = clean_diagnoses[domain_name, "kalman", seed]
        assert d.skill_ratio < 1.0, seed


def test_the_skill_ratio_is_below_one_on_a_clean_aibo_kalman_fit():
    log = Aibo().simulate(150.0, seed=2006)
    d = diagnose(KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log), without_state(log))
    assert d.horizon == pytest.approx(1.5, rel=1e-3)  # 1 % of the 150 s log > 20 readings at 20 Hz
    assert d.skill_ratio < 1.0  # 0.24-0.41 on 15 seeds: the models predict 1.5 s ahead
    assert d.prediction_rmse < d.persistence_rmse


# ---- no ground truth ---------------------------------------------------------------------------


def test_the_diagnosis_never_reads_the_state(aibo_log, aibo_kalman):
    with_state = diagnose(aibo_kalman, aibo_log).to_dict()
    assert diagnose(aibo_kalman, without_state(aibo_log)).to_dict() == with_state
    assert diagnose(aibo_kalman, aibo_log.events()).to_dict() == with_state
    assert diagnose(aibo_kalman, EventsOnly(aibo_log)).to_dict() == with_state


@pytest.mark.skipif("units" not in KalmanASAMI._param_names(), reason="the estimator has no units parameter")
def test_the_prediction_does_not_depend_on_the_state_units(aibo_log, aibo_kalman):
    """Models and history in a user's units (a + b W) predict the same readings as in the filter's own."""
    low, high = diagnose(aibo_kalman, aibo_log).reading_range
    units = ((low, 1000.0), (high, 4000.0))
    mapped = KalmanASAMI(Polynomial(3), Polynomial(4), units=units).fit(aibo_log)
    a, b = diagnose(aibo_kalman, aibo_log), diagnose(mapped, aibo_log)
    assert b.prediction_rmse == pytest.approx(a.prediction_rmse, rel=1e-6)
    assert b.disagreement_relative == pytest.approx(a.disagreement_relative, rel=1e-6)
    assert b.rate_slope == pytest.approx(a.rate_slope, rel=1e-6)  # 1/s: gauge-free
    assert b.codes == a.codes


def test_the_log_must_be_the_one_fitted(aibo_kalman):
    other = Aibo().simulate(20.0, seed=1)
    with pytest.raises(ValueError, match="history has"):
        diagnose(aibo_kalman, other)


# ---- the report --------------------------------------------------------------------------------


def test_the_report_is_frozen_serialisable_and_printable(aibo_log, aibo_kalman):
    d = diagnose(aibo_kalman, aibo_log, commands=[1e4])
    assert isinstance(d, Diagnosis) and asami_prob.diagnose is diagnose
    with pytest.raises(AttributeError):
        d.skill_ratio = 0.0
    data = json.loads(json.dumps(d.to_dict()))
    assert data["warnings"][0][0] == "outside-learned-range"
    assert data["nis_band"][0] < 1.0 < data["nis_band"][1]
    # 20 readings at 20 Hz (1 s) > 1 % of 60 s
    assert data["horizon"] == default_horizon(aibo_log) == pytest.approx(1.0, rel=0.01)
    text = str(d)
    assert "skill ratio" in text and "NIS" in text and "[outside-learned-range]" in text
    classic = diagnose(ClassicASAMI(Polynomial(3), Polynomial(4)).fit(aibo_log), aibo_log)
    assert classic.nis_mean is None and classic.disagreement_rms > 0 and "W_a vs W_s" in str(classic)
    assert 0 < classic.disagreement_relative < 0.2  # 0.03-0.05 on clean Aibo seeds


# ---- plots -------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_the_diagnostic_plots_need_no_truth(tmp_path, aibo_log, name):
    est = ESTIMATORS[name](Polynomial(3), Polynomial(4)).fit(aibo_log)
    log = without_state(aibo_log)
    fig = plot_diagnosis(est, log)
    path = tmp_path / f"diagnosis_{name}.png"
    fig.savefig(path)
    assert path.stat().st_size > 10_000 and len(fig.axes) >= 4
    plt.close(fig)
    fig, axes = plt.subplots(1, 4)
    for plot, ax in zip((plot_learned_sensor, plot_learned_action, plot_state_estimates, plot_innovations), axes):
        assert plot(est, log, ax=ax) is ax  # every helper that takes ax returns it
    bands = len(axes[0].collections)  # a band only where the model has a std: the Kalman one
    assert bands == (1 if name == "kalman" else 0)
    commands, velocities = segment_velocities(est, log)
    assert commands.size > 10 and commands.shape == velocities.shape
    plt.close(fig)


# ---- issue 20: held levels, one-level logs, time units, the new codes ------------------------------


def _one_step_log(first_row: bool = True):
    """Heater 0 -> 50 % at t = 0, then held 800 s (1 Hz, the setting in every row, quantised readings)."""
    rng = np.random.default_rng(6040)
    t = np.arange(0.0, 800.0)
    w = 20.0 + 15.0 * (1.0 - np.exp(-t / 150.0))
    obs = np.round((1643.9 + (w - 15.0) * 39.13 + rng.normal(0.0, 3.0, t.size)) / 12.5) * 12.5
    command = np.full(t.size, 50.0)
    if first_row:
        t, command, obs = np.r_[0.0, t], np.r_[0.0, command], np.r_[np.nan, obs]
    return Log(t=t, command=command, observation=obs)


@pytest.mark.parametrize("first_row", [True, False])
def test_a_one_step_log_is_one_level_and_fits(first_row):
    from asami_prob.diagnostics import command_levels

    log = _one_step_log(first_row)
    assert command_levels(log) == 1
    est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)  # deleting the 0 % row used to make this raise
    d = diagnose(est, log)
    assert "single-command-level" in d.codes and "outside-learned-range" not in d.codes
    assert "next:" in dict(d.warnings)["single-command-level"]


def test_messages_speak_in_the_logs_time_unit():
    log = constant_command_log(second_level=-1.0)
    est = ClassicASAMI(Polynomial(3), Polynomial(2)).fit(log)
    text = str(diagnose(est, log, time_unit="min"))
    assert " min ahead" in text and "per min" in text and " s ahead" not in text
    assert " time units ahead" in str(diagnose(est, log, time_unit=None))


def test_no_skill_and_non_finite_prediction_fire_on_broken_models(monkeypatch):
    from asami_prob.models import LinearModel

    log = Aibo().simulate(duration=60.0, seed=6041)
    est = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)
    a = est.action_model
    backwards = LinearModel(a.basis, -a.intercept, -np.asarray(a.coefficients))
    monkeypatch.setattr(type(est), "action_model", property(lambda self: backwards))
    d = diagnose(est, log)
    assert "no-skill" in d.codes and d.skill_ratio > 1 and "Next:" in dict(d.warnings)["no-skill"]
    huge = LinearModel(a.basis, 1e308, np.asarray(a.coefficients))
    monkeypatch.setattr(type(est), "action_model", property(lambda self: huge))
    d = diagnose(est, log)
    assert "non-finite-prediction" in d.codes and "no-skill" not in d.codes


def test_every_warning_names_a_next_step():
    import asami_prob.diagnostics as dg

    f = dict(unit="s", levels=1, distinct=1, spread=0.0, single_level=True, command_range=(0.0, 0.0),
             reading_range=(0.0, 1.0), nis_mean=0.01, nis_band=(0.9, 1.1), reversal=0.5, rate_slope=-0.01,
             rate_slope_t=-9.0, drift=None, skill=2.0, prediction_rmse=2.0, persistence_rmse=1.0, horizon=1.0,
             n_nonfinite=3, n_predictions=100)
    th = dg.Thresholds()
    faults = dict(replay=None, timing=dict(tau=0.0, rho=0.02, rho_gain=0.5, tau_gain=1.0), step=(30.0, 5.0))
    # a sensor change on models that invert and predict (beside not-monotone or no-skill it is not raised)
    changed = {**f, **faults, "timing": dict(tau=0.0, rho=0.0, rho_gain=1.0, tau_gain=1.0), "reversal": 0.0,
               "skill": 0.5}
    assert dg._sensor_change({**changed, "reversal": 0.5}, th) == []
    assert dg._sensor_change({**changed, "skill": 2.0, "n_nonfinite": 0}, th) == []
    found = (dg._single_command_level(f, th) + dg._noise_mismatch(f, th) + dg._not_monotone(f, th)
             + dg._state_dependent_rate(f, th) + dg._no_skill({**f, "n_nonfinite": 0}, th) + dg._non_finite_prediction(f, th)
             + dg._noise_mismatch({**f, "nis_mean": 9.0}, th) + dg._clock_drift({**f, **faults}, th)
             + dg._sensor_change(changed, th) + dg._replay({**f, "replay": (40, 1.0, 3.0)}, th))
    from asami_prob.disagreement import Disagreement

    two = {"camera": None, "ir": None}
    named = dg._sensor_disagreement({**f, "disagreement": Disagreement(two, 1.0, "ir", 0.1, 80.0, "ir")}, th)
    pair = dg._sensor_disagreement({**f, "disagreement": Disagreement(two, 1.0, None, 0.1, 80.0, "ir")}, th)
    assert "'ir' disagrees with 'camera'" in named[0][1] and "'camera' and 'ir' disagree" in pair[0][1]
    assert dg._sensor_disagreement({**f, "disagreement": Disagreement(two, 1.0, "ir", 0.01, 80.0, "ir")}, th) == []
    found += named + pair
    assert {code for code, _ in found} == set(dg.WARNING_CODES) - {"outside-learned-range"}
    assert dg._sensor_change({**f, **faults}, th) == []  # a drifting clock leaves steps at command changes
    for code, message in found:
        assert "next:" in message.lower(), code
    with pytest.raises(Exception):
        th.nis_factor = 2.0  # frozen


def test_a_tolerated_nis_outside_its_band_is_said_so():
    d = Diagnosis(estimator="X", n_readings=10, horizon=1.0, evaluated_from=0.5, n_predictions=3,
                  prediction_rmse=1.0, persistence_rmse=2.0, skill_ratio=0.5, nis_mean=1.9,
                  nis_band=(0.9, 1.1), disagreement_rms=None, disagreement_relative=None,
                  command_range=(-1.0, 1.0), reading_range=(0.0, 9.0), state_range=(0.0, 1.0),
                  velocity_range=(-1.0, 1.0), distinct_commands=2, sensor_reversal=0.0,
                  rate_slope=None, rate_slope_t=None)
    text = str(d)
    assert "tolerated" in text and "no warnings" in text


def test_no_skill_is_not_judged_on_a_handful_of_predictions():
    import asami_prob.diagnostics as dg

    f = dict(unit="s", skill=2.0, prediction_rmse=2.0, persistence_rmse=1.0, horizon=1.0, n_nonfinite=0,
             n_predictions=dg.MIN_SKILL_PREDICTIONS - 1)
    assert dg._no_skill(f, dg.Thresholds()) == []
    assert dg._no_skill({**f, "n_predictions": dg.MIN_SKILL_PREDICTIONS}, dg.Thresholds())[0][0] == "no-skill"


# ---- the faults real logs have (issue 25): replay, clock-drift, sensor-change ---------------------
# Thresholds chosen on the warning corpus's tuning seeds 5000-5002 (benchmarks/warning_corpus.py); the
# logs here use seed 2006, not among them. Each margin below is the measured one: a rule that breaks
# (a threshold moved past the clean logs' figures, or a detector that no longer sees the fault) fails.


@pytest.fixture(scope="module")
def cart_fault_diagnoses():
    from asami_prob.sims import Throttle
    from asami_prob.sims.faults import FAULTS

    cart = Throttle()
    base = cart.simulate(cart.trial_duration, seed=2006)
    out = {}
    for name in ("clean", "30 s replayed", "reading clock 2 % fast", "10 % bias jump"):
        log = base if name == "clean" else FAULTS[name](base, seed=2006)
        out[name] = diagnose(KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log), without_state(log))
    return out


def test_a_clean_log_raises_no_fault_warning(cart_fault_diagnoses):
    d = cart_fault_diagnoses["clean"]
    assert not {"replay", "clock-drift", "sensor-change"} & set(d.codes), d.codes


@pytest.mark.parametrize("fault, code", [("30 s replayed", "replay"), ("reading clock 2 % fast", "clock-drift"),
                                         ("10 % bias jump", "sensor-change")])
def test_each_fault_raises_its_warning(cart_fault_diagnoses, fault, code):
    d = cart_fault_diagnoses[fault]
    assert code in d.codes, (fault, d.codes)
    assert "next:" in dict(d.warnings)[code].lower()
    others = {"replay", "clock-drift", "sensor-change"} - {code}
    assert not others & set(d.codes), (fault, d.codes)  # the replay's two jumps are not a sensor change


def test_the_replayed_stretch_is_found_where_it_was_put():
    from asami_prob.diagnostics import replayed_stretch
    from asami_prob.sims.faults import replayed_segment

    log = Aibo().simulate(60.0, seed=2006)
    n, first, again = replayed_stretch(replayed_segment(log, seed=3, duration=5.0))
    assert again - first == pytest.approx(5.0, abs=0.1) and n >= 90  # 5 s at 20 Hz, less the frames dropped
    assert replayed_stretch(log) is None
    # a sensor at rest repeats its reading: a constant stretch is no replay
    o = np.r_[np.arange(50.0), np.full(100, 50.0), np.arange(50.0, 100.0)]
    assert replayed_stretch(Events(np.arange(o.size, dtype=float), np.r_[1.0, np.full(o.size - 1, np.nan)], o)) is None


def test_the_clock_rate_is_recovered():
    from asami_prob.diagnostics import timing_fit
    from asami_prob.sims import Throttle
    from asami_prob.sims.faults import reading_clock_drift

    cart = Throttle()
    log = cart.simulate(cart.trial_duration, seed=2006)
    for rate in (0.0, 0.02):
        faulty = reading_clock_drift(log, seed=0, rate=rate)
        timing = timing_fit(KalmanASAMI(Polynomial(3), Polynomial(4)).fit(faulty), faulty.events())
        # the grid's step is 0.25 %; the learned action model absorbs part of the rate (measured 1.5-2 % for 2 %)
        assert abs(timing["rho"] - rate) <= 0.0075, (rate, timing)


# ---- issue 20's second pass: the rules' figures where the warning corpus's tuning seeds missed -----------


def test_the_clock_rates_half_percent_counts_on_both_sides():
    """The search grid's +0.5 % is 0.0049999999999999975: it counts as the 0.5 % threshold, as -0.5 % does."""
    import asami_prob.diagnostics as dg

    from asami_prob.warnings_rules import CLOCK_SEARCH

    grid = np.linspace(-CLOCK_SEARCH, CLOCK_SEARCH, 41)  # as timing_fit searches
    plus, minus = grid[np.argmin(np.abs(grid - 0.005))], grid[np.argmin(np.abs(grid + 0.005))]
    assert plus < 0.005  # the float the grid holds
    th = dg.Thresholds()
    for rho in (plus, minus):
        f = dict(unit="s", replay=None, timing=dict(tau=0.0, rho=rho, rho_gain=0.8, tau_gain=1.0))
        assert dg._clock_drift(f, th)[0][0] == "clock-drift", rho
    f = dict(unit="s", replay=None, timing=dict(tau=0.0, rho=0.0025, rho_gain=0.8, tau_gain=1.0))
    assert dg._clock_drift(f, th) == []


def test_no_skill_beside_clock_drift_only_where_the_corrected_clock_restores_the_skill():
    import asami_prob.diagnostics as dg

    th = dg.Thresholds()
    f = dict(unit="s", skill=1.3, prediction_rmse=1.3, persistence_rmse=1.0, horizon=1.0, n_nonfinite=0,
             n_predictions=100, replay=None, timing=dict(tau=0.0, rho=0.02, rho_gain=0.5, tau_gain=1.0))
    explained = {**f, "clock_skill": 0.6}
    assert dg._no_skill(explained, th) == []
    assert "corrected (0.6)" in dg._clock_drift(explained, th)[0][1]
    broken = {**f, "clock_skill": 1.4}  # e.g. a backwards action model: timing_fit finds a rate, nothing predicts
    assert dg._no_skill(broken, th)[0][0] == "no-skill"
    assert "corrected" not in dg._clock_drift(broken, th)[0][1]


def test_a_reversal_among_the_last_readings_at_an_end_is_not_judged():
    from asami_prob.diagnostics import REVERSAL_END_READINGS, _sensor_reversal

    def sensor(o):  # rises to 100, falls beyond
        o = np.asarray(o, dtype=float)
        return np.where(o <= 100.0, o, 200.0 - o)

    bulk = np.linspace(0.0, 100.0, 1000)
    few = np.r_[bulk, np.full(REVERSAL_END_READINGS // 2, 150.0)]
    many = np.r_[bulk, np.full(2 * REVERSAL_END_READINGS, 150.0)]
    assert _sensor_reversal(sensor, few, 100.0) == 0.0  # the 5 readings at 150 are left out with 5 more
    assert _sensor_reversal(sensor, many, 100.0) == pytest.approx(0.5, rel=1e-2)  # 20 readings there: judged


def test_the_timing_residual_takes_the_drift_off():
    from asami_prob.timing import _timing_residuals

    t = np.arange(10.0)
    cumulative, states, drift = 2.0 * t, 5.0 * t, 3.0 * t  # int A, S(o), int D(W)
    _, r = _timing_residuals((t, cumulative, t, states, drift), 0.0, 0.0)
    assert np.allclose(r, 0.0)
    _, without = _timing_residuals((t, cumulative, t, states, None), 0.0, 0.0)
    assert np.allclose(without, 3.0 * t)


class _Identity:
    """Models for reading_step_change on constructed readings: S(o) = o, A(c) = 0, no drift."""

    sensor_model = staticmethod(lambda o: np.asarray(o, dtype=float))
    action_model = staticmethod(lambda c: np.zeros(np.shape(c)))

    @staticmethod
    def get_params():
        return {}


def test_jumps_at_command_changes_are_judged_among_themselves():
    """A plant's response the models miss steps the residual at every command change; a sensor's jump
    between command changes is told from them (with ``apart``), and the steps alone are not a sensor change."""
    from asami_prob.timing import reading_step_change

    rng = np.random.default_rng(11)
    n, hold = 3000, 150
    t = np.arange(n, dtype=float)
    changes = np.arange(hold, n, hold)
    command = np.full(n, np.nan)
    command[0] = 0.0
    command[changes] = np.arange(1, changes.size + 1) % 2
    steps = np.zeros(n)
    for k in changes:  # a step of 5-8 (10-18 of the statistic's sigmas), up or down, at each command change
        steps[k:] += rng.choice([-1.0, 1.0]) * rng.uniform(5.0, 8.0)
    obs = steps + rng.normal(0.0, 1.0, n)
    events = Events(t, command, obs)
    pooled, _ = reading_step_change(_Identity(), events, apart=False)
    judged, _ = reading_step_change(_Identity(), events)
    assert pooled > 13.0 > judged, (pooled, judged)
    jumped = obs + np.where(t >= 1220.0, 8.0, 0.0)  # a sensor's jump between two command changes
    z, at = reading_step_change(_Identity(), Events(t, command, jumped))
    assert z > 13.0 and abs(at - 1220.0) <= 10.0, (z, at)


def test_the_typical_skill_is_defined_on_readings_coarser_than_the_state_moves():
    """An Aibo log with its readings 4 times coarser (seed 5000): 54 % of the readings equal the one a horizon
    earlier, so persistence's median error is 0 and the ratio of medians was undefined (None), leaving the fit
    no exemption from no-skill. The fractions off the reading's level: the Kalman fit's 0.55 of persistence's."""
    log = Aibo().simulate(150.0, 5000)
    coarse = Log(t=log.t, command=log.command, observation=4.0 * np.round(log.observation / 4.0))
    d = diagnose(KalmanASAMI(Polynomial(3), Polynomial(4)).fit(coarse), coarse)
    assert d.median_skill_ratio is not None and 0.3 < d.median_skill_ratio < 0.8, d.median_skill_ratio
    d1 = diagnose(KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log), log)  # fine readings: the ratio of medians
    assert abs(d1.median_skill_ratio - 0.325) < 0.01, d1.median_skill_ratio
