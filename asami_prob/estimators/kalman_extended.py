"""The Kalman estimator's extended object path: what its steps do not cover.

A drift basis (the extended prediction by exponential-Euler substeps), degree selection (side
regressions and the filter resized when a selected degree changes) and subclasses that change a
step run here, on filterpy's ``KalmanFilter`` and the measurement and noise objects of
:mod:`~asami_prob.estimators.measurements` and :mod:`~asami_prob.estimators.noise`. Everything
else runs on the steps of :mod:`asami_prob.estimators.kernels.kalman` (both engines). The two
agree to rounding where both apply (``tests/test_kernels.py``).
"""

from __future__ import annotations

import math

import numpy as np

from ..models.bases import Basis
from ..models.regressions import constant_and_features
from ..models.regressions import feature_row as _row
from .base import finite
from .gauge import secant_slope
from .layout import resize_posterior
from .measurements import Measurement, PseudoMeasurement, ReadingMeasurement
from .noise import NoiseSettings

__all__ = ["KalmanObjectPath", "MAX_DRIFT_SUBSTEPS", "DRIFT_PRIOR_AFTER", "DRIFT_PRIOR_READINGS", "drift_prior_std"]

#: Most substeps of the drift prediction over one interval between events.
MAX_DRIFT_SUBSTEPS = 200
#: The drift coefficients d are held at 0 for this many readings; then their prior is given.
DRIFT_PRIOR_AFTER = 10
#: A priori the drift's slope D' is about 1 / (this many mean reading intervals): a time constant of
#: ~100 readings or more (a round value, not swept; measured with it on tank tuning seeds 5000-5019,
#: ``docs/structure.md``, "Drift that converges").
DRIFT_PRIOR_READINGS = 100.0


def drift_prior_std(drift: Basis, interval: float) -> np.ndarray:
    """Prior standard deviation of each drift coefficient d_j, shape (n_d,).

    The prior keeps D at zero until the data say otherwise: coefficient j's standard deviation is
    1 / (``DRIFT_PRIOR_READINGS`` ``interval`` max |psi_j'(W)|), the largest slope of its feature over
    the drift basis's domain (on 201 points), so that each term alone gives a slope D' of about
    1 / (``DRIFT_PRIOR_READINGS`` readings) a priori. For ``Polynomial(1)`` on a domain of
    half-width h: h / (``DRIFT_PRIOR_READINGS`` ``interval``). Time-equivariant: a log whose times are
    multiplied by k gets a slope prior divided by k.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> drift_prior_std(Polynomial(1, domain=(-1.0, 3.0)), interval=1.0).round(6)
    array([0.02])
    """
    low, high = drift.domain
    grid = np.linspace(low, high, 201)
    slopes = np.abs(np.gradient(np.atleast_2d(drift.features(grid)).reshape(grid.size, -1), grid, axis=0)).max(axis=0)
    return 1.0 / (DRIFT_PRIOR_READINGS * interval * np.maximum(slopes, 1e-300))


class KalmanObjectPath:
    """The object path's methods of :class:`~asami_prob.estimators.KalmanASAMI` (a mixin: they read its state)."""

    def _make_measurement(self, sensor: Basis) -> Measurement:
        pseudo = PseudoMeasurement(self.noise_, gate=self.gate if self.robust else None)
        if self.measurement == "state":
            return pseudo
        width = sensor.domain[1] - sensor.domain[0]
        return ReadingMeasurement(
            pseudo,
            self.switch_ratio,
            self.gate,
            secant=secant_slope(self.references_, self.span),
            eps=1e-6 * width,
            reject_gated=self.robust,
        )

    # ---- the extended object path: drift, degree selection, divergence ----------------------
    def _start_objects(self, sensor: Basis, x: np.ndarray, p: np.ndarray) -> None:
        """filterpy's filter and the noise and measurement objects, for what the steps do not cover."""
        from filterpy.kalman import KalmanFilter  # only here: importing filterpy costs a second

        kf = KalmanFilter(dim_x=self._layout.dim, dim_z=1)
        kf.x = x.reshape(-1, 1)
        kf.P = p
        self.filter_ = kf
        self.noise_ = NoiseSettings(
            self._noise.measurement, self._noise.process, self._noise.reading, secant_slope(self.references_, self.span),
            robust=self.robust,
        )
        self._measurement = self._make_measurement(sensor)
        self._eye = np.eye(self._layout.dim)
        self._integrand = None  # [1, phi(c)] of the held command, in the filter's action basis
        self._command = math.nan
        self._steps = None
        self._drift_readings = []  # times of the first readings, until the drift prior is given
        if self.divergence is not None:  # the option's history columns and detector
            self._start_watch()

    def _command_objects(self, t: float, command: float) -> None:
        command = finite(command, "command")
        self._predict(t)
        self.noise_.new_command()
        self._command = command
        self._integrand = constant_and_features(self._layout.action, command)
        if self._adaptive:
            before = self._action_side.selection.n_active
            self._action_side.set_command(command, t=self._t - self._t0)
            if self._action_side.selection.n_active != before:
                self._resize()

    def _observation_objects(self, t: float, observation: float) -> None:
        observation = finite(observation, "observation")
        self._predict(t)
        if self._drift is not None and self._drift_readings is not None:
            self._give_drift_prior(t)
        kf, layout = self.filter_, self._layout
        rel = t - self._t0
        w_pred = float(kf.x[0, 0])
        w_pred_std = math.sqrt(max(kf.P[0, 0], 0.0))
        s = layout.sensor_coefficients(kf.x[layout.iu, 0])
        row = constant_and_features(layout.sensor, observation)
        s_pred = float(row @ s)  # S(obs) before the update
        self.noise_.observe(rel, observation)
        used_reading = self._measurement.update(kf, layout, rel, observation, row, s)
        rejected = self._measurement.rejected
        self.noise_.after_reading(rejected is not None)
        innovation, variance = rejected if rejected is not None else (float(kf.y[0, 0]), float(kf.S[0, 0]))
        if self.divergence is not None:  # may restart from the prior (this reading stays recorded as it was)
            self._watch_divergence(t, innovation**2 / variance)
        self.history_.record(
            t=rel,
            state_from_action=w_pred,
            state_from_sensor=s_pred,
            state=float(kf.x[0, 0]),
            state_std=math.sqrt(max(kf.P[0, 0], 0.0)),
            innovation=innovation,
            innovation_variance=variance,
            reading_update=used_reading,
            rejected=rejected is not None,
        )
        if rejected is None:
            self.noise_.match(innovation**2 / variance, used_reading)
        if self._adaptive and w_pred_std < self.noise_.r:
            # only once the state is predicted better than one measurement tells: before that
            # the predictions carry the prior, not the data, and would swamp the test
            self._select_degrees(rel, observation, w_pred, s_pred)
        self._snapshot(rel)

    def _give_drift_prior(self, t: float) -> None:
        """At the ``DRIFT_PRIOR_AFTER``-th reading: d (held at 0 so far) gets its prior (:func:`drift_prior_std`).

        d has had zero variance and no correlation with the rest, so adding its prior variance now is
        the prior it would have had from the start, less what the first readings said about it.
        """
        times = self._drift_readings
        times.append(t)
        if len(times) < DRIFT_PRIOR_AFTER or times[-1] <= times[0]:
            return
        interval = (times[-1] - times[0]) / (len(times) - 1)
        i_d = self._layout.id
        self.filter_.P[i_d, i_d] += np.diag(drift_prior_std(self._layout.drift, interval) ** 2)
        self._drift_readings = None

    # ---- degree selection ------------------------------------------------
    def _select_degrees(self, rel: float, observation: float, w_pred: float, s_pred: float) -> None:
        """Feed the side regressions; resize the filter if a degree changed.

        As in classic ASAMI each model is judged by the other's information:
        the sensor side regression takes the state predicted before this
        reading (action-based), the action side regression the sensor model's
        reading of it.
        """
        sensor, action = self._sensor_side, self._action_side
        before = (sensor.selection.n_active, action.selection.n_active)
        sensor.update(observation, w_pred, t=rel)
        action.update(s_pred, t=rel)
        if (sensor.selection.n_active, action.selection.n_active) != before:
            self._resize()

    def _resize(self) -> None:
        """Carry the posterior over to the selected bases (:func:`~asami_prob.estimators.layout.resize_posterior`)."""
        old = self._layout
        new = self._make_layout(self._sensor_side.selection.model_basis, self._action_side.selection.model_basis)
        x, p = resize_posterior(self.filter_.x[:, 0], self.filter_.P, old, new, self.prior_std)
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=new.dim, dim_z=1)
        kf.x = x.reshape(-1, 1)
        kf.P = p
        self.filter_ = kf
        self._layout = new
        self._eye = np.eye(new.dim)
        if not math.isnan(self._command):
            self._integrand = constant_and_features(new.action, self._command)

    # ---- the prediction --------------------------------------------------
    def _predict(self, t: float) -> None:
        """Propagate the state from the previous event to ``t`` under the held command."""
        _, dt = self._clock(t)
        if dt == 0.0:
            return
        kf = self.filter_
        if self._adaptive and self._action_side.holding_command:
            self._action_side.advance(dt)
        if self._drift is not None:
            self._predict_with_drift(dt)
            return
        f = self._eye.copy()
        if self._integrand is not None:
            f[0, self._layout.ia] = dt * self._integrand  # W += dt [1, phi(c)] . a   (exact, c held)
        q = np.zeros_like(f)
        q[0, 0] = self.noise_.q**2 * dt  # q_W dt
        if self.coefficient_noise > 0:
            idx = np.arange(1, kf.dim_x)
            q[idx, idx] = self.coefficient_noise**2 * dt  # q_c dt I
        kf.predict(F=f, Q=q)

    def _predict_with_drift(self, dt: float) -> None:
        """The extended prediction for dW/dt = A(c) + D(W), by exponential-Euler substeps.

        Over a substep h, with k = D'(W) and r = A(c) + D(W) at its start,
        W <- W + h phi(k h) r, phi(z) = (e^z - 1) / z: exact for a linear D and
        a held command. The Jacobian rows: dW'/dW = e^{k h} (= 1 + h k to first
        order), dW'/da = h phi [1, phi(c)], dW'/dd = h phi psi(W). Substeps of
        at most 0.05 in h |D'| keep the linearisation of a curved D accurate.
        """
        kf, layout = self.filter_, self._layout
        ia, i_d = layout.ia, layout.id
        x, p = kf.x[:, 0].copy(), kf.P
        d = x[i_d]
        width = layout.drift.domain[1] - layout.drift.domain[0]
        eps = 1e-6 * width
        # at most MAX_DRIFT_SUBSTEPS: the step count must not grow with a gap's length (exponential
        # Euler is exact for a linear D over any step; a curved D over a huge gap is approximate)
        steps = max(1, min(MAX_DRIFT_SUBSTEPS, math.ceil(abs(dt * self._drift_slope(x[0], d, eps)) / 0.05)))
        h = dt / steps
        q = np.zeros((layout.dim, layout.dim))
        q[0, 0] = self.noise_.q**2 * h  # q_W h
        if self.coefficient_noise > 0:
            idx = np.arange(1, layout.dim)
            q[idx, idx] = self.coefficient_noise**2 * h  # q_c h I
        for _ in range(steps):
            psi = np.asarray(_row(layout.drift, x[0]))
            kh = h * self._drift_slope(x[0], d, eps)
            gain = h * (math.expm1(kh) / kh if kh != 0.0 else 1.0)  # h phi(k h)
            f = self._eye.copy()
            rate = psi @ d  # D(W)
            if self._integrand is not None:
                rate += self._integrand @ x[ia]  # + A(c)
                f[0, ia] = gain * self._integrand  # dW'/da
            f[0, 0] = math.exp(kh)  # dW'/dW
            f[0, i_d] = gain * psi  # dW'/dd
            x[0] += gain * rate  # W <- W + h phi(k h) (A(c) + D(W))
            p = f @ p @ f.T + q
        kf.x = x.reshape(-1, 1)
        kf.P = 0.5 * (p + p.T)

    def _drift_slope(self, w: float, d: np.ndarray, eps: float) -> float:
        """D'(W) by a central difference."""
        drift = self._layout.drift
        return float((np.asarray(_row(drift, w + eps)) - np.asarray(_row(drift, w - eps))) @ d) / (2.0 * eps)
