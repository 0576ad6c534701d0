import math

import numpy as np
import pytest

from asami_prob.estimators import ClassicASAMI, ScalarFusedASAMI
from asami_prob.estimators.fused import ratio_for_gain
from asami_prob.models import Polynomial
from asami_prob.sims import Aibo


def test_default_steady_state_gain_is_the_papers_pull():
    ratio = ratio_for_gain(1 / 30, 0.05)
    p = 0.0
    for _ in range(5000):  # iterate the scalar Riccati recursion at 20 Hz
        p += ratio * 0.05
        gain = p / (p + 1)
        p *= 1 - gain
    assert gain == pytest.approx(1 / 30, rel=1e-9)
    assert ScalarFusedASAMI(Polynomial(3), Polynomial(4)).variance_ratio == pytest.approx(ratio)
    with pytest.raises(ValueError):
        ratio_for_gain(1.0, 0.05)


def test_scalar_filter_recursion_and_shared_target():
    """Replays the history: W after each update is W + K (W_s - W) with the recursion for K."""
    log = Aibo().simulate(45.0, seed=8)
    est = ScalarFusedASAMI(Polynomial(3), Polynomial(4), variance_ratio=0.05).fit(log)
    h = est.history
    wa, ws, t = h.state_from_action, h.state_from_sensor, h.t
    p, prev_t, fused = 0.0, t[0], []
    command_times = log.t[~np.isnan(log.command)]
    for ti, w, s in zip(t, wa, ws):
        p += 0.05 * (ti - prev_t) if ti > command_times[0] else 0.0
        prev_t = ti
        if math.isnan(s):
            fused.append(w)
            continue
        k = p / (p + 1)
        fused.append(w + k * (s - w))
        p *= 1 - k
    fused = np.array(fused)
    # the sensor model is the gamma-weighted fit of (obs, fused W): check one coefficient against lstsq
    obs = log.observation[~np.isnan(log.observation)]
    basis = est.sensor_model.basis
    weights = np.sqrt(est.gamma ** np.arange(obs.size - 1, -1, -1.0))
    design = np.column_stack([np.ones(obs.size), basis.features(obs)]) * weights[:, None]
    coef, *_ = np.linalg.lstsq(design, fused * weights, rcond=None)
    np.testing.assert_allclose(est.sensor_model.coefficients, coef[1:], rtol=1e-7)


def test_differs_from_classic_only_after_t_start():
    log = Aibo().simulate(30.0, seed=9)
    a = ScalarFusedASAMI(Polynomial(3), Polynomial(4)).fit(log).history
    b = ClassicASAMI(Polynomial(3), Polynomial(4), t_start=20.0).fit(log).history  # the ablation's t_start
    early = a.t <= 20.0
    assert a.state_from_action[early].tobytes() == b.state_from_action[early].tobytes()
    assert not np.allclose(a.state_from_action[~early], b.state_from_action[~early])
