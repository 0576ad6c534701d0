"""The screening before a fit: each kind of bad event raises, or is skipped and counted with a warning."""

import warnings

import numpy as np
import pytest

from asami_prob import Events
from asami_prob.estimators import ClassicASAMI, KalmanASAMI
from asami_prob.models import Polynomial
from asami_prob.screening import FitReport, FitWarning, Screening, screen_events, screen_for_fit
from asami_prob.sims import DOMAINS
from asami_prob.sims.faults import FAULTS


def events(t, command, observation):
    return Events(np.asarray(t, float), np.asarray(command, float), np.asarray(observation, float))


def base(n=300):
    """A clean ramp: readings 0..n-1 at 20 Hz, a command every 20 events."""
    t = 0.05 * np.arange(n)
    command = np.full(n, np.nan)
    command[::20] = np.where(np.arange(0, n, 20) % 40 == 0, 1.0, -1.0)
    observation = np.sin(t) * 50 + 60
    return t, command, observation


@pytest.mark.parametrize("name", sorted(DOMAINS))
def test_a_clean_simulated_log_passes_unchanged_and_silently(name):
    domain = DOMAINS[name]()
    for seed in (1, 2, 3):
        e = domain.simulate(domain.trial_duration, seed).events()
        out, report = screen_events(e)
        assert out is e and report.clean and report.summary() == "nothing skipped or flagged"


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_time_raises_naming_the_event(bad):
    t, c, o = base()
    t[7] = bad
    with pytest.raises(ValueError, match="event 7: time must be finite"):
        screen_events(events(t, c, o))


def test_time_going_backwards_raises_naming_both_events():
    t, c, o = base()
    t[9] = t[8] - 1.0
    with pytest.raises(ValueError, match=r"event 9 at t = -0.6.* s: time goes backwards from 0.4 s \(event 8\)"):
        screen_events(events(t, c, o))


def test_infinite_values_are_skipped():
    t, c, o = base()
    o[5], c[20] = np.inf, -np.inf
    out, report = screen_events(events(t, c, o))
    assert report.counts() == {"infinite reading": 1, "infinite command": 1}
    assert list(report.skipped["infinite reading"]) == [5] and list(report.skipped["infinite command"]) == [20]
    assert np.isnan(out.observation[5]) and np.isnan(out.command[20])
    assert np.array_equal(np.delete(out.observation, 5), np.delete(o, 5))


def test_readings_and_commands_far_outside_the_range_are_skipped():
    t, c, o = base()
    o[[40, 41]] = [110.0 + 0.6 * 100, 10.0 - 0.6 * 100]  # 0.6 spans beyond the 1-99 % range (about 10..110)
    o[42] = 140.0  # 0.3 span beyond: kept
    c[100] = 6.0  # commands +-1: span 2, beyond 1 + 2 * 2
    out, report = screen_events(events(t, c, o))
    assert list(report.skipped["reading out of range"]) == [40, 41]
    assert list(report.skipped["command out of range"]) == [100]
    assert out.observation[42] == 140.0 and np.isnan(out.command[100])


def test_readings_at_a_repeated_time_are_skipped_the_first_kept():
    t, c, o = base()
    t[11] = t[10]
    t[12] = t[10]
    out, report = screen_events(events(t, c, o))
    assert list(report.skipped["reading at a repeated time"]) == [11, 12]
    assert out.observation[10] == o[10] and np.isnan(out.observation[11:13]).all()
    # a command at a repeated time is kept
    c[11] = 0.5
    out, report = screen_events(events(t, c, o))
    assert out.command[11] == 0.5


def test_a_stuck_sensor_is_skipped_but_its_first_reading():
    t, c, o = base(600)
    o[200:350] = o[200]
    out, report = screen_events(events(t, c, o))
    assert list(report.skipped["stuck sensor"]) == list(range(201, 350))
    assert out.observation[200] == o[200]
    shorter = base(600)[2]
    shorter[200:299] = shorter[200]  # 99 identical readings: below the threshold of 100
    assert screen_events(events(t, c, shorter))[1].clean


def test_a_gap_is_flagged_and_kept():
    t, c, o = base()
    t[150:] += 100.0  # 2000 median intervals
    out, report = screen_events(events(t, c, o))
    assert list(report.flagged["gap"]) == [150] and report.n_skipped == 0
    assert out is not None and np.array_equal(out.t, t)


def test_thresholds_set_to_none_turn_checks_off():
    t, c, o = base(600)
    o[200:350] = o[200]
    o[5] = 1e6
    t[500:] += 100.0
    off = Screening(reading_margin=None, stuck_readings=None, gap=None)
    assert screen_events(events(t, c, o), off)[1].clean


def test_every_reading_skipped_raises():
    t, c, o = base()
    o[:] = np.inf
    with pytest.raises(ValueError, match="skipped every reading"):
        screen_events(events(t, c, o))


def test_screen_for_fit_warns_and_can_be_turned_off():
    t, c, o = base()
    o[5] = np.inf
    e = events(t, c, o)
    with pytest.warns(FitWarning, match=r"skipped 1 value: 1 infinite reading \(first: event 5 at t = 0.25 s\)"):
        screen_for_fit(e)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert screen_for_fit(e, False) == (e, None)
    with pytest.raises(TypeError, match="screening"):
        screen_for_fit(e, "strict")


@pytest.mark.parametrize("make", [
    lambda: ClassicASAMI(Polynomial(3), Polynomial(4)),
    lambda: KalmanASAMI(Polynomial(3), Polynomial(4)),
], ids=["classic", "kalman"])
def test_every_fit_attaches_the_report_and_warns(make):
    domain = DOMAINS["aibo"]()
    log = domain.simulate(60.0, seed=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean log: no warning at all
        clean = make().fit(log)
    assert isinstance(clean.fit_report_, FitReport) and clean.fit_report_.clean
    frozen = FAULTS["frozen sensor"](log, 1)
    with pytest.warns(FitWarning, match="stuck sensor"):
        fitted = make().fit(frozen)
    assert fitted.fit_report_.counts()["stuck sensor"] > 100
    # the skipped readings are not replayed: the history has only the others
    assert len(fitted.history) == frozen.n_observations - fitted.fit_report_.n_skipped
    assert make().fit(frozen, screening=False).fit_report_ is None
    assert len(make().fit(frozen, screening=False).history) == frozen.n_observations


def test_out_of_range_faults_are_skipped_in_a_fit():
    domain = DOMAINS["aibo"]()
    log = domain.simulate(60.0, seed=4)
    for name, kind in (("0.5 % out of range", "reading out of range"), ("out-of-range command", "command out of range")):
        faulty = FAULTS[name](log, 2)
        with pytest.warns(FitWarning):
            est = ClassicASAMI(Polynomial(3), Polynomial(4)).fit(faulty)
        before, after = (log.observation, faulty.observation) if "reading" in kind else (log.command, faulty.command)
        hit = np.flatnonzero(~np.isnan(before) & (after != before))
        assert list(est.fit_report_.skipped[kind]) == list(hit)


# ---- the stuck-run boundary, quantised readings, repeated commands ---------------------------------


def _noisy_events(n=600, seed=6030):
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    command = np.full(n, np.nan)
    command[::50] = rng.uniform(-1, 1, size=command[::50].size)
    return t, command, 100.0 + np.cumsum(rng.normal(size=n)) + rng.normal(size=n)


@pytest.mark.parametrize("run, skipped", [(100, 99), (99, 0)])
def test_a_stuck_run_of_exactly_the_limit_is_skipped(run, skipped):
    from asami_prob.screening import screen_events as screen

    t, command, obs = _noisy_events()
    obs[200 : 200 + run] = obs[200]
    _, report = screen(Events(t, command, obs))
    assert report.counts().get("stuck sensor", 0) == skipped


def _heater_like(frozen_from=None, n=1200, step=0.32, seed=6031):
    """A slow first-order plant read through a quantiser of ``step`` with noise well below it."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    command = np.where(t < 600, 50.0, 20.0)  # the setting in every row, one change
    w = np.empty(n)
    w[0] = 20.0
    for i in range(1, n):
        w[i] = w[i - 1] + (20.0 + 0.2 * command[i - 1] - w[i - 1]) / 150.0
    obs = np.round((w + 0.02 * rng.normal(size=n)) / step) * step
    if frozen_from is not None:
        obs[frozen_from:] = obs[frozen_from]
    return Events(t, command, obs)


def test_a_quantised_steady_state_is_not_stuck_but_a_frozen_sensor_is():
    from asami_prob.screening import screen_events as screen

    events = _heater_like()
    values = events.observation
    runs = np.diff(np.flatnonzero(np.r_[True, values[1:] != values[:-1], True]))
    assert runs.max() >= 100  # the steady state holds one level for 100 readings or more
    _, report = screen(events)
    assert report.counts().get("stuck sensor", 0) == 0
    _, frozen = screen(_heater_like(frozen_from=650))  # frozen through the cooling after the change
    assert frozen.counts()["stuck sensor"] >= 1200 - 650 - 1  # the run may start a few readings before


def test_a_setting_repeated_in_every_row_is_one_command_held():
    from asami_prob.screening import screen_events as screen

    events = _heater_like()
    screened, report = screen(events)
    assert report.n_merged == 1198 and report.clean  # 1200 rows, 2 real commands; merging warns of nothing
    kept = screened.command[~np.isnan(screened.command)]
    assert list(kept) == [50.0, 20.0]
    assert "merged 1198 repeated commands" in report.summary()
    from asami_prob.screening import Screening

    _, off = screen(events, Screening(merge_repeated_commands=False))
    assert off.n_merged == 0


def test_screening_from_text():
    from asami_prob.screening import Screening

    s = Screening.from_text("stuck_readings=50, gap=none, merge_repeated_commands=no, reading_margin=1")
    assert (s.stuck_readings, s.gap, s.merge_repeated_commands, s.reading_margin) == (50, None, False, 1.0)
    for bad in ("nonsense=1", "gap", "stuck_steps=abc", "repeated_times=maybe"):
        with pytest.raises(ValueError, match="screening"):
            Screening.from_text(bad)


def test_fit_report_and_a_fitted_estimator_pickle():
    """A FitReport's read-only mappings are rebuilt on unpickling, so a fitted estimator pickles."""
    import pickle

    from asami_prob.estimators import KalmanASAMI
    from asami_prob.models import Polynomial
    from asami_prob.sims import Aibo

    events = Events(np.arange(4.0), np.array([1.0, np.nan, np.nan, np.nan]), np.array([3.0, np.inf, 4.0, 5.0]))
    _, report = screen_events(events)
    back = pickle.loads(pickle.dumps(report))
    assert back.summary() == report.summary() and back.counts() == report.counts()
    with pytest.raises(TypeError):
        back.skipped["infinite reading"] = np.zeros(0, dtype=int)  # still read-only
    fitted = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(Aibo().simulate(20.0, seed=3))
    again = pickle.loads(pickle.dumps(fitted))
    o = np.array([20.0, 40.0, 60.0])
    np.testing.assert_array_equal(again.sensor_model(o), fitted.sensor_model(o))
