"""The screening's replayed-reading check: a stretch of readings logged twice is found, its later copy skipped."""

import warnings

import numpy as np
import pytest

from asami_prob import Events
from asami_prob.estimators import KalmanASAMI
from asami_prob.models import Polynomial
from asami_prob.screening import FitWarning, Screening, replayed_stretches, screen_events
from asami_prob.sims import DOMAINS, Aibo, RandomMachine
from asami_prob.sims.faults import FAULTS
from asami_prob.warnings_rules import replayed_stretch


#: Integer readings of a moving machine with noise (a noiseless coarse sequence is not searched for replays).
W = np.arange(400.0) + np.tile([0.0, 2.0, -1.0, 3.0, -2.0, 1.0, -3.0], 58)[:400]


def _readings(events):
    return np.flatnonzero(~np.isnan(events.observation))


def test_a_replayed_stretch_of_a_simulated_log_is_found_exactly():
    clean = Aibo().simulate(120.0, seed=4).events()
    rows = _readings(clean)
    o = clean.observation[rows]
    j0, k0, n = 900, 1400, 300  # readings 1400-1699 logged again as 900-1199 were
    # the ends are where the copy differs from what it replaced: nothing there to extend the match by chance
    assert o[j0 - 1] != o[k0 - 1] and o[j0 + n] != o[k0 + n]
    observation = clean.observation.copy()
    observation[rows[k0 : k0 + n]] = o[j0 : j0 + n]
    faulty = Events(clean.t, clean.command, observation)
    screened, report = screen_events(faulty)
    assert list(report.skipped["replayed reading"]) == list(rows[k0 : k0 + n])
    assert report.counts() == {"replayed reading": n}
    assert np.isnan(screened.observation[rows[k0 : k0 + n]]).all()
    kept = np.setdiff1d(np.arange(clean.t.size), rows[k0 : k0 + n])
    np.testing.assert_array_equal(screened.observation[kept], observation[kept])  # the original copy is kept
    # the replay warning's figure is the same detection, in time
    assert replayed_stretch(faulty) == (n, float(clean.t[rows[j0]]), float(clean.t[rows[k0]]))


@pytest.mark.parametrize("name", sorted(DOMAINS))
def test_the_replay_fault_is_skipped_on_every_domain(name):
    domain = DOMAINS[name]()
    for seed in (1, 2):
        log = domain.simulate(domain.trial_duration, seed)
        faulty = FAULTS["30 s replayed"](log, seed).events()
        rows = _readings(faulty)
        changed = np.flatnonzero(faulty.observation[rows] != log.events().observation[rows])
        _, report = screen_events(faulty)
        skipped = np.searchsorted(rows, report.skipped["replayed reading"])  # as positions among the readings
        assert set(changed) <= set(skipped)  # every reading the replay changed is skipped
        # and at most a few more at the ends, where the repeat happens to equal what it replaced
        assert skipped.min() >= changed.min() - 5 and skipped.max() <= changed.max() + 5
        assert skipped.size == skipped.max() - skipped.min() + 1  # one stretch


@pytest.mark.parametrize("name", sorted(DOMAINS))
def test_nothing_is_skipped_as_replayed_on_clean_logs(name):
    domain = DOMAINS[name]()
    for seed in range(1, 31):
        events = domain.simulate(domain.trial_duration, seed).events()
        assert replayed_stretches(events.observation[_readings(events)]) == [], seed


def test_a_sensor_at_rest_and_the_check_turned_off():
    # one value repeated (a sensor at rest, or three values: fewer than replayed_distinct) is no replay
    assert replayed_stretches(np.r_[np.zeros(60), np.ones(60), np.zeros(60)]) == []
    assert replayed_stretches(np.tile([0.0, 1.0, 2.0], 40)) == []
    values = np.r_[W[:100], W[40:70], W[130:200]]
    assert replayed_stretches(values) == [(40, 100, 30)]
    assert replayed_stretches(values, min_readings=31) == []
    assert replayed_stretches(values[:49], min_readings=25) == []  # shorter than two windows
    t = np.arange(values.size, dtype=float)
    e = Events(t, np.r_[1.0, np.full(values.size - 1, np.nan)], values)
    assert list(screen_events(e)[1].skipped["replayed reading"]) == list(range(100, 130))
    assert screen_events(e, Screening(replayed_readings=None))[1].clean
    assert screen_events(e, Screening(replayed_readings=31))[1].clean
    assert Screening.from_text("replayed_readings=40,replayed_distinct=6").replayed_readings == 40
    with pytest.raises(ValueError, match="replayed_distinct must be an integer"):
        Screening.from_text("replayed_distinct=2.5")


def test_two_replays_are_both_skipped():
    values = np.r_[W[:100], W[40:70], W[130:200], W[150:180], W[300:330]]
    assert replayed_stretches(values) == [(40, 100, 30), (150, 200, 30)]


def test_a_fit_of_a_replayed_log_warns_and_skips_the_copy():
    log = Aibo().simulate(120.0, seed=2)
    faulty = FAULTS["30 s replayed"](log, 5)
    with pytest.warns(FitWarning, match="replayed reading"):
        fitted = KalmanASAMI(Polynomial(3), Polynomial(4)).fit(faulty)
    assert fitted.fit_report_.counts()["replayed reading"] >= 400  # 20 s at 25 Hz: the stretch is a sixth of 120 s
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        KalmanASAMI(Polynomial(3), Polynomial(4)).fit(log)  # the clean log: nothing skipped, no warning


def test_a_machine_that_moves_the_same_way_twice_is_no_replay():
    """Random machines whose clean logs were taken for replays (tuning seeds): 5000 (a noiseless sensor read in
    steps of 20 counts: 11510 of 17108 readings skipped) and 5042 / 5059 (noise of one count: repeats of 25-31
    readings, 1-2 counts off at their ends). Now nothing is skipped; a replay still is."""
    coarse = np.tile(np.repeat(np.arange(0.0, 200.0, 20.0), 6), 5)  # noiseless, in steps of 20, done 5 times
    assert replayed_stretches(coarse) == []
    for seed in (5000, 5042, 5059):
        machine = RandomMachine(seed)
        log = machine.simulate(machine.trial_duration, seed=[seed, 1])
        assert screen_events(log.events())[1].skipped["replayed reading"].size == 0, seed
