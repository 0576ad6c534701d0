"""Kalman-fused ASAMI with several sensors of one state (issue 27; the paper's Sections 1 and 6).

The paper's premise is that a robot's sensors and actions are redundant sources of information
about one world state, so each model can be learned from all the others. One filter estimates
the state W, one measurement model per sensor S_k and the action model A jointly, over

    x = [W, u_1, .., u_K, a],    S_k(obs) = [1, psi_k(obs)] . s_k,   A(c) = [1, phi(c)] . a,

with the process of :mod:`asami_prob.estimators.kalman` and, for a reading of sensor k, that
module's measurement with sensor k's model: the pseudo-measurement 0 = S_k(obs) - W + e_k, and
once the filter predicts the reading better than the reading's own noise, the reading itself,
obs = S_k^{-1}(W) + n_k. Each sensor has its own basis, its own domain (the range of its own
readings), its own reading noise sigma_o,k estimated from its own readings, its own switch and
gate. The gauge (the unit and origin of W) is fixed once for the state, by the first sensor
named: its model is pinned at two reference readings, S_1(o_1) = 0, S_1(o_2) = D; every other
sensor's coefficients are free and learned against the shared W. A sensor that stops reading (it
died, or it is out of its range: a sensor with a limited range gives no reading there) simply
stops contributing measurements: the state then goes on from the action model and the others.

The steps are :mod:`.kernels.several`, which route each event through the one-sensor filter's own
steps (:mod:`.kernels.kalman`: the prediction, :func:`~.kernels.kalman.measure`); this module is
the shell. Both engines run them (``engine="python"`` the readable, ``"auto"`` the compiled).
"""

from __future__ import annotations

import math
from typing import Mapping, NamedTuple

import numpy as np

from ..log import Events, SensorEvents
from ..models.gaussian import GaussianLinearModel
from ..models.spec import as_basis
from ..log.runs import run_starts_of
from ..screening import screen_for_fit
from .base import StreamingEstimator, data_domains, resolve_bases
from .gauge import pin_sensor, reference_readings, robust_reading_range, secant_slope
from .kernels import choose_engine, raise_status, steps_for
from .kernels import kalman as _one
from .kernels import several as _steps
from .kernels.jit import plain, view
from .kernels.linear import pack_basis
from .noise import FALLBACK_R, NoiseSettings
from .options import action_prior
from . import noise as _noise

__all__ = ["SeveralSensorKalman", "SeveralHistory"]


class SeveralHistory(NamedTuple):
    """What the filter recorded at each reading, arrays of shape (n,): which sensor read, and the state.

    ``sensor`` is the index into ``names``; the other columns are those of the one-sensor
    filter's history (:class:`~asami_prob.estimators.KalmanASAMI`), in the filter's units (D).
    """

    names: tuple
    t: np.ndarray
    sensor: np.ndarray
    state_from_action: np.ndarray
    state_from_sensor: np.ndarray
    state: np.ndarray
    state_std: np.ndarray
    innovation: np.ndarray
    innovation_variance: np.ndarray
    reading_update: np.ndarray
    rejected: np.ndarray


class SeveralSensorKalman(StreamingEstimator):
    """Joint Kalman estimation of one state, one sensor model per sensor, and the action model.

    ``KalmanASAMI(sensors={...}, action=...)`` builds this estimator.

    Parameters
    ----------
    sensors : mapping of str to Basis
        Each sensor's name (as the log names it) and the basis of its model, e.g.
        ``{"camera": Polynomial(3), "ir": Polynomial(3)}``. The first is pinned (the gauge).
    action : Basis
        Basis of the action model.
    references : (float, float) or None
        The first sensor's reference readings (S_1(o_1) = 0, S_1(o_2) = D); default, under
        ``fit``, the 25 % and 75 % points of the robust range of its readings, else of its domain.
    span, prior_std, a0, measurement, gate, coefficient_noise :
        As :class:`~asami_prob.estimators.KalmanASAMI`'s; the noise levels are self-tuned.
    switch_ratio : float or mapping of str to float
        As :class:`~asami_prob.estimators.KalmanASAMI`'s (a sensor switches to the reading
        measurement once its predicted reading's std is below ``switch_ratio`` times its own reading
        noise), one for every sensor, or each sensor's own: ``{"ir": 4.0}`` (a sensor not named
        takes 1.0).
    engine : {"auto", "compiled", "python"}
        ``"python"``: the readable steps; ``"auto"`` and ``"compiled"``: the same steps compiled
        (numba, cached on disk; the first use compiles, about a minute). The same models to the bit
        (tested).

    Attributes
    ----------
    sensor_models : dict of str to GaussianLinearModel
        Each sensor's model, S_k(obs) in units of D (the first sensor's span).
    sensor_model : GaussianLinearModel
        The one sensor's model, for a filter of one sensor.
    action_model : GaussianLinearModel
    history_ : SeveralHistory
    references_ : (float, float)
    fit_report_ : dict of str to FitReport
        Each sensor's screening report (``fit``).

    Examples
    --------
    >>> from asami_prob.estimators import KalmanASAMI
    >>> from asami_prob.models import Polynomial
    >>> from asami_prob.sims import TwoSensorAibo
    >>> log = TwoSensorAibo().simulate(duration=30.0, seed=1)
    >>> kf = KalmanASAMI(sensors={"camera": Polynomial(3), "ir": Polynomial(3)}, action=Polynomial(4)).fit(log)
    >>> sorted(kf.sensor_models), kf.history_.sensor.size == log.n_observations
    (['camera', 'ir'], True)
    """

    def __init__(
        self,
        sensors: Mapping,
        action,
        references=None,
        span: float = 1.0,
        prior_std: float = 10.0,
        a0=None,
        measurement: str = "reading",
        switch_ratio: float = 1.0,
        gate: float = 4.0,
        coefficient_noise: float = 0.0,
        engine: str = "auto",
    ):
        self.sensors = sensors
        self.action = action
        self.references = references
        self.span = span
        self.prior_std = prior_std
        self.a0 = a0
        self.measurement = measurement
        self.switch_ratio = switch_ratio
        self.gate = gate
        self.coefficient_noise = coefficient_noise
        self.engine = engine

    _STEP_MODULE = _steps
    _fit_range = None

    def _bind_events(self) -> None:  # the event methods are the class's own (no per-run binding)
        pass

    # ---- configuration -----------------------------------------------------
    def _names(self) -> tuple:
        if not isinstance(self.sensors, Mapping) or not self.sensors:
            raise TypeError(f"sensors must be a non-empty mapping of sensor names to bases, got {self.sensors!r}")
        return tuple(self.sensors)

    def _switch_ratios(self, names) -> dict:
        """Each sensor's switch ratio (``switch_ratio`` a number, or a mapping of some sensors to theirs)."""
        given = self.switch_ratio
        if isinstance(given, Mapping):
            unknown = [name for name in given if name not in names]
            if unknown:
                raise ValueError(f"switch_ratio names no sensor(s) {unknown}; the sensors are {list(names)}")
            ratios = {name: given.get(name, 1.0) for name in names}
        else:
            ratios = {name: given for name in names}
        for name, ratio in ratios.items():
            if isinstance(ratio, bool) or not isinstance(ratio, (int, float)) or not ratio > 0 or not math.isfinite(ratio):
                raise ValueError(f"switch_ratio for {name!r} must be a positive finite number, got {ratio!r}")
        return {name: float(ratio) for name, ratio in ratios.items()}

    def reset(self, observation_domains=None, command_domain=None) -> None:
        """Start a new run from the prior; ``observation_domains``: each sensor's (name to (low, high))."""
        names = self._names()
        engine = choose_engine(self.engine, None)  # "compiled" for "auto": the steps cover every configuration
        if self.measurement not in ("reading", "state"):
            raise ValueError(f"measurement must be 'reading' or 'state', got {self.measurement!r}")
        domains = dict(observation_domains or {})
        bases = {}
        action = None
        for name in names:
            basis, action = resolve_bases(as_basis(self.sensors[name], f"sensors[{name!r}]"), self.action,
                                          domains.get(name), command_domain)
            bases[name] = basis
        first = bases[names[0]]
        self.references_ = reference_readings(self.references, self._fit_range, first.domain)
        # the gauge once: the first sensor pinned, s_1 = s_p + N u_1; the others free, s_k = u_k
        pieces = [pin_sensor(first, self.references_, self.span)]
        pieces += [(np.zeros(bases[n].n_features + 1), np.eye(bases[n].n_features + 1)) for n in names[1:]]
        n_u = sum(null.shape[1] for _, null in pieces)
        n_a = action.n_features + 1
        dim = 1 + n_u + n_a
        self._blocks, start = {}, 1
        for name, (offset, null) in zip(names, pieces):
            self._blocks[name] = (bases[name], offset, null, slice(start, start + null.shape[1]))
            start += null.shape[1]
        self._ia = slice(1 + n_u, dim)
        self._action = action
        x = np.zeros(dim)
        x[self._ia], a_std = action_prior(self.a0, action, self.prior_std)
        variances = np.full(dim, self.prior_std**2)
        variances[self._ia] = a_std**2
        secant = secant_slope(self.references_, self.span)
        ratios = self._switch_ratios(names)
        states = []
        for k, name in enumerate(names):
            basis, offset, null, block = self._blocks[name]
            embedded = np.zeros((null.shape[0], n_u))  # N_k at u_k's columns of the joint u
            embedded[:, block.start - 1 : block.stop - 1] = null
            fixed = NoiseSettings(None, None, None, secant if k == 0 else 0.0)
            low, high = basis.domain
            states.append(_one.new_state(
                x, np.diag(variances), pack_basis(basis), pack_basis(action), plain(offset), plain(embedded),
                fixed.r if k == 0 else FALLBACK_R, fixed.q if k == 0 else 0.0, fixed.tuned if k == 0 else True, False,
                READING_MODE=self.measurement == "reading", FIXED_R=None if k == 0 else FALLBACK_R,
                FIXED_Q=None if k == 0 else 0.0, READING_NOISE=None, SECANT=secant if k == 0 else 0.0,
                SWITCH_RATIO=ratios[name], GATE=self.gate, ROBUST=False, EPS=1e-6 * (high - low), LOW=low,
                HIGH=high, COEFFICIENT_NOISE=self.coefficient_noise, MINIMUM_TRIPLES=fixed.readings.minimum,
                CLIP=fixed.readings.clip, SNAPSHOT_INTERVAL=math.inf, R_RATIO=_noise.R_RATIO, Q_RATIO=_noise.Q_RATIO,
                ADAPT_RATE=_noise.ADAPT_RATE, NIS_CLIP=_noise.NIS_CLIP, MAX_REJECTIONS=_noise.MAX_REJECTIONS,
            ))
        self._states = tuple(states)
        self._steps = steps_for(_steps, engine)
        self._rows, self._row_sensor = [], []
        self._index = {name: k for k, name in enumerate(names)}
        self._started = True

    # ---- events ------------------------------------------------------------
    def on_command(self, t: float, command: float) -> None:
        """The robot issues ``command`` at ``t``."""
        if not self._started:
            self.reset()
        status = self._steps.command(self._states, float(t), float(command))
        if status:
            raise_status(status, t, command, "command", self._states[0][_one.T])

    def on_observation(self, t: float, observation: float, sensor: str | None = None) -> None:
        """Sensor ``sensor`` (default: the only one) reads ``observation`` at ``t``."""
        if not self._started:
            self.reset()
        if sensor is None:
            if len(self._index) > 1:
                raise ValueError(f"name the sensor that read: sensor= one of {list(self._index)}")
            sensor = next(iter(self._index))
        k = self._index.get(sensor)
        if k is None:
            raise ValueError(f"no sensor {sensor!r}; the sensors are {list(self._index)}")
        row = np.full((1, _one.HISTORY_WIDTH), np.nan)
        status = self._steps.observation(self._states, k, row, 0, float(t), float(observation))
        if status != _one.OK and status != _one.DUE:
            raise_status(status, t, observation, "observation", self._states[0][_one.T])
        self._rows.append(row[0])
        self._row_sensor.append(k)

    def predict(self, t: float) -> float:
        """Advance the filter to ``t`` under the held command, with no reading; returns the state W then.

        What the filter knows of the state between readings (a sensor out of its range, or dead):
        the action model's prediction. Later events must not be before ``t``.
        """
        if not self._started:
            self.reset()
        status = self._steps.predict(self._states, float(t))
        if status != _one.OK:
            raise_status(status, t, math.nan, "prediction", self._states[0][_one.T])
        return self.state_

    def fit(self, log, progress=None, screening=None):
        """Consume a whole log of several sensors (a :class:`~asami_prob.Log` or its :class:`~asami_prob.SensorEvents`).

        Each sensor's readings are screened apart (:func:`~asami_prob.screening.screen_for_fit`; its
        report in ``fit_report_[name]``); each sensor's basis without a domain takes the range of its
        own readings. Sensors of the log the estimator does not name are left out.
        """
        if run_starts_of(log, None, len(log.t)).size > 1:
            raise ValueError("the log has several runs (its segment column): the filter of several sensors does not "
                             "restart its state between runs; fit one run, or one sensor with KalmanASAMI")
        events = log.sensor_events() if hasattr(log, "sensor_events") else log
        if not isinstance(events, SensorEvents):
            raise TypeError(f"expected a Log or its SensorEvents, got {type(log).__name__}")
        names = self._names()
        missing = [name for name in names if name not in events.names]
        if missing:
            raise ValueError(f"the log has no sensor(s) {missing}; its sensors are {list(events.names)}")
        observation = np.full(events.t.size, np.nan)
        sensor = np.full(events.t.size, -1, dtype=np.int64)
        domains, self.fit_report_ = {}, {}
        command, command_domain = None, None
        for k, name in enumerate(names):
            own = events.of(name)
            screened, self.fit_report_[name] = screen_for_fit(own, screening)
            read = ~np.isnan(screened.observation)
            observation[read], sensor[read] = screened.observation[read], k
            domains[name], commands_range = data_domains(screened)
            if k == 0:
                command, command_domain = screened.command, commands_range
                self._fit_range = robust_reading_range(screened.observation)
        try:
            self.reset(domains, command_domain)
        finally:
            self._fit_range = None
        on_command, on_observation = self.on_command, self.on_observation
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            for i, (t, c, o, k) in enumerate(zip(events.t.tolist(), command.tolist(), observation.tolist(),
                                                 sensor.tolist())):
                try:
                    if not math.isnan(c):
                        on_command(t, c)
                    if k >= 0:
                        on_observation(t, o, names[k])
                except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                    raise ValueError(f"event {i} at t = {t!r} s: {exc}") from exc
        if progress is not None:
            progress(1.0)
        return self

    # ---- what it learned ----------------------------------------------------
    def _require(self):
        if not self._started:
            raise ValueError("the estimator has not been started: call fit(log) or reset()")
        return view(self._states[0], _one.X), view(self._states[0], _one.P)

    @property
    def sensor_models(self) -> dict:
        """Each sensor's posterior model, S_k(obs) = [1, psi_k(obs)] . (s_p,k + N_k u_k), units of D."""
        x, p = self._require()
        models = {}
        for name, (basis, offset, null, block) in self._blocks.items():
            s = offset + null @ x[block]
            models[name] = GaussianLinearModel(basis, s[0], s[1:], covariance=null @ p[block, block] @ null.T)
        return models

    @property
    def sensor_model(self) -> GaussianLinearModel:
        """The sensor model of a filter of one sensor (with several: ``sensor_models[name]``)."""
        models = self.sensor_models
        if len(models) != 1:
            raise AttributeError(f"a filter of several sensors has sensor_models[name], for {sorted(models)}")
        return next(iter(models.values()))

    @property
    def action_model(self) -> GaussianLinearModel:
        """The posterior action model A(c) = [1, phi(c)] . a, units of D per second."""
        x, p = self._require()
        a = x[self._ia]
        return GaussianLinearModel(self._action, a[0], a[1:], covariance=p[self._ia, self._ia])

    @property
    def history_(self) -> SeveralHistory:
        self._require()
        rows = np.array(self._rows).reshape(-1, _one.HISTORY_WIDTH)
        return SeveralHistory(tuple(self._index), rows[:, 0], np.array(self._row_sensor, dtype=np.int64),
                              *(rows[:, j] for j in range(1, 7)), rows[:, 7] != 0, rows[:, 8] != 0)

    @property
    def history(self) -> SeveralHistory:
        return self.history_

    @property
    def state_(self) -> float:
        """The current state estimate W (units of D)."""
        return float(self._require()[0][0])
