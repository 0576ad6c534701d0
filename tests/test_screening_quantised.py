"""The stuck-sensor check on coarse readings: a sensor flat over part of its range is not stuck, a frozen one is."""

import numpy as np
import pytest

from asami_prob.screening import Screening, screen_events
from asami_prob.sims import DOMAINS, Aibo
from asami_prob.sims.faults import FAULTS


def test_the_aibo_read_4_x_coarser_is_not_taken_for_a_stuck_sensor():
    # tuning seed 5001: the Aibo's camera in steps of 4 px holds one level for 127 and 146 readings while the
    # machine moves through it, 1.3 and 2.1 median holds after a command change
    domain = Aibo()
    log = FAULTS["4 x coarser readings"](domain.simulate(domain.trial_duration, 5001), 0)
    assert screen_events(log.events())[1].counts().get("stuck sensor", 0) == 0
    assert screen_events(log.events(), Screening(stuck_holds=1.0))[1].counts()["stuck sensor"] == 271


@pytest.mark.parametrize("name", ["aibo", "temperature", "throttle"])
def test_a_frozen_sensor_read_coarsely_is_still_stuck(name):
    domain = DOMAINS[name]()
    coarse = FAULTS["4 x coarser readings"](domain.simulate(domain.trial_duration, 5002), 0)
    frozen = FAULTS["frozen sensor"](coarse, 5002)
    readings = frozen.observation[~np.isnan(frozen.observation)]
    same_to_the_end = int(np.argmax(readings[::-1] != readings[-1]))  # the frozen run's length
    skipped = screen_events(frozen.events())[1].counts().get("stuck sensor", 0)
    assert same_to_the_end - 1 - 5 <= skipped <= same_to_the_end - 1  # all but its first (a few may start it)
