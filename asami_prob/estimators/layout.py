"""The Kalman estimator's augmented state, and carrying its posterior to new bases.

The state is x = [W, u, a (, d) (, r) (, L) (, log tau_a) (, log tau_s)]: the state W, the
free sensor coefficients u (s = s_p + N u, see :mod:`asami_prob.estimators.gauge`), the action
coefficients a (A(c) = [1, phi(c)] . a), the drift coefficients d, and with the lags of
:class:`~asami_prob.estimators.options.Lag` the lagged rate r, the lagged (sensed) state L and
the logs of the learned time constants. Its explicit form is z = [W, s, a, ...] = M x + m; the
gauge (s_p, N) is the same with or without lags. :func:`resize_posterior` moves a Gaussian posterior from one pair
of bases to another (degree selection), as a pure function.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..models.bases import Basis
from ..models.gaussian import GaussianLinearModel
from .gauge import pin_sensor

__all__ = ["StateLayout", "resize_posterior"]


@dataclass(frozen=True, eq=False)
class StateLayout:
    """Where each part of x = [W, u, a] lives, and the sensor's map s = offset + null @ u.

    Parameters
    ----------
    sensor, action : Basis
        Resolved bases of the two models.
    offset : ndarray, shape (1 + p_s,)
        s_p.
    null : ndarray, shape (1 + p_s, n_u)
        N.

    Examples
    --------
    >>> from asami_prob.models import Polynomial
    >>> layout = StateLayout.pinned(Polynomial(3, (0.0, 1.0)), Polynomial(4, (-1.0, 1.0)), (0.25, 0.75), 1.0)
    >>> layout.dim, layout.n_u, layout.n_a
    (8, 2, 5)
    """

    sensor: Basis
    action: Basis
    offset: np.ndarray
    null: np.ndarray
    drift: Basis | None = None
    lag: object = None  # a Lag (options.py) or None

    @classmethod
    def pinned(cls, sensor: Basis, action: Basis, references, span: float, drift: Basis | None = None,
               lag=None) -> "StateLayout":
        """The gauge pinned at the references: S(o_1) = 0, S(o_2) = span."""
        offset, null = pin_sensor(sensor, references, span)
        return cls(sensor, action, offset, null, drift, lag)

    @classmethod
    def free(cls, sensor: Basis, action: Basis, drift: Basis | None = None, lag=None) -> "StateLayout":
        """Every sensor coefficient free (s = u): the gauge is left to the prior."""
        n_s = sensor.n_features + 1
        return cls(sensor, action, np.zeros(n_s), np.eye(n_s), drift, lag)

    @property
    def n_s(self) -> int:
        return self.sensor.n_features + 1

    @property
    def n_u(self) -> int:
        return self.null.shape[1]

    @property
    def n_a(self) -> int:
        return self.action.n_features + 1

    @property
    def n_d(self) -> int:
        """Drift coefficients d (D(W) = psi(W) . d), after a; 0 without a drift basis."""
        return 0 if self.drift is None else self.drift.n_features

    @property
    def n_lag(self) -> int:
        """The lag slots after d: r, L, log tau_a, log tau_s (those present)."""
        return sum(index is not None for index in (self.ir, self.il, self.ita, self.its))

    def _lag_slot(self, k: int):
        """The index of lag slot k (0: r, 1: L, 2: log tau_a, 3: log tau_s), None where absent."""
        lag = self.lag
        present = (lag is not None and lag.actuation is not None, lag is not None and lag.sensing is not None,
                   lag is not None and lag.actuation == "learn", lag is not None and lag.sensing == "learn")
        if not present[k]:
            return None
        return 1 + self.n_u + self.n_a + self.n_d + sum(present[:k])

    @property
    def ir(self):
        """The lagged rate r (actuation lag), or None."""
        return self._lag_slot(0)

    @property
    def il(self):
        """The lagged state L the sensor reads (sensing lag), or None."""
        return self._lag_slot(1)

    @property
    def ita(self):
        """log tau_a (a learned actuation lag), or None."""
        return self._lag_slot(2)

    @property
    def its(self):
        """log tau_s (a learned sensing lag), or None."""
        return self._lag_slot(3)

    @property
    def measured(self) -> int:
        """The slot the sensor reads: L with a sensing lag, else W (0)."""
        return 0 if self.il is None else self.il

    @property
    def dim(self) -> int:
        return 1 + self.n_u + self.n_a + self.n_d + self.n_lag

    @property
    def id(self) -> slice:
        start = 1 + self.n_u + self.n_a
        return slice(start, start + self.n_d)

    @property
    def iu(self) -> slice:
        return slice(1, 1 + self.n_u)

    @property
    def ia(self) -> slice:
        return slice(1 + self.n_u, 1 + self.n_u + self.n_a)

    def sensor_coefficients(self, u: np.ndarray) -> np.ndarray:
        """s = s_p + N u."""
        return self.offset + self.null @ u

    def models(self, x: np.ndarray, p: np.ndarray) -> tuple[GaussianLinearModel, GaussianLinearModel]:
        """The sensor and action models of N(x, P): S = [1, psi] . (s_p + N u), A = [1, phi] . a, with their covariances."""
        s = self.sensor_coefficients(x[self.iu])
        sensor = GaussianLinearModel(self.sensor, s[0], s[1:], covariance=self.null @ p[self.iu, self.iu] @ self.null.T)
        a = x[self.ia]
        return sensor, GaussianLinearModel(self.action, a[0], a[1:], covariance=p[self.ia, self.ia])

    def explicit(self, x: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """N(x, P) over x = [W, u, a, ...] as the Gaussian over z = [W, s, a, ...] = M x + m (s = s_p + N u).

        Every slot after u carries over as it is. Shapes (x.size - n_u + n_s,) and its square; the
        covariance is singular along the directions the gauge pins.
        """
        n_s = self.n_s
        m = np.zeros((x.size - self.n_u + n_s, x.size))  # [W, u, a, ...] -> [W, s, a, ...]
        m[0, 0] = 1.0
        m[1 : 1 + n_s, self.iu] = self.null
        m[1 + n_s :, self.iu.stop :] = np.eye(x.size - self.iu.stop)
        mean = m @ x
        mean[1 : 1 + n_s] += self.offset  # z = M x + m
        return mean, m @ p @ m.T


def resize_posterior(
    x: np.ndarray, p: np.ndarray, old: StateLayout, new: StateLayout, prior_std: float
) -> tuple[np.ndarray, np.ndarray]:
    """Carry the posterior N(x, P) over to new sensor and action bases (nested polynomials).

    With z = [W, s, a] = M x + m the explicit coefficients, kept entries carry
    over (the leading coefficients of each model), new coefficients get the
    broad prior N(0, prior_std**2) independent of the rest, dropped ones are
    marginalised out, and the sensor coefficients are projected onto the new
    layout's constraints: u' = N'^T (s' - s_p').

    Layouts with a drift basis are not resized (degree selection is not
    offered with one).

    Parameters
    ----------
    x : ndarray, shape (old.dim,)
    p : ndarray, shape (old.dim, old.dim)
    old, new : StateLayout
    prior_std : float

    Returns
    -------
    x, P : ndarray, shapes (new.dim,) and (new.dim, new.dim)
    """
    if old.n_d or new.n_d or old.n_lag or new.n_lag:
        raise ValueError("a posterior with drift coefficients or lag states is not resized")
    old_ns, old_na = old.n_s, old.n_a
    z_mean, z_cov = old.explicit(x, p)  # z = [W, s, a] = M x + m
    new_ns, new_na = new.n_s, new.n_a
    ks, ka = min(old_ns, new_ns), min(old_na, new_na)
    keep = [0] + [1 + i for i in range(ks)] + [1 + old_ns + i for i in range(ka)]
    slots = [0] + [1 + i for i in range(ks)] + [1 + new_ns + i for i in range(ka)]
    n_z = 1 + new_ns + new_na
    mean = np.zeros(n_z)
    cov = np.eye(n_z) * prior_std**2  # new coefficients: the broad prior
    mean[slots] = z_mean[keep]
    cov[np.ix_(slots, slots)] = z_cov[np.ix_(keep, keep)]
    g = np.zeros((new.dim, n_z))
    g[0, 0] = 1.0
    g[new.iu, 1 : 1 + new_ns] = new.null.T
    g[new.ia, 1 + new_ns :] = np.eye(new_na)
    mean[1 : 1 + new_ns] -= new.offset  # u' = N'^T (s' - s_p')
    return g @ mean, g @ cov @ g.T
