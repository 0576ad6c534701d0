"""Sandwich (heteroscedasticity-consistent) covariance of a weighted least-squares fit.

For the weighted least-squares estimate b = (X^T D X)^{-1} X^T D y with residuals e = y - X b,

    Cov(b) = (X^T D X)^{-1} [sum_g s_g s_g^T] (X^T D X)^{-1},   s_g = sum_{k in g} D_kk e_k x_k,

White's HC0 estimator when every point is its own group g, and a block (cluster-robust) form when
the groups are runs of consecutive points, which allows for residuals correlated within a run. It
assumes nothing about the residuals' variance (no noise model), only that the groups are
independent and the design X fixed: for a regression on another estimate (classic ASAMI's two
regressions train on each other's state estimates) it is the uncertainty *given* those targets'
design, not of the gauge or of the other model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["sandwich_covariance", "Sandwich"]


def sandwich_covariance(design, target, weights, coefficients, blocks: int | None = None) -> np.ndarray:
    """The sandwich covariance of a weighted least-squares fit.

    Parameters
    ----------
    design : array_like, shape (n, p)
        X, the rows (with the intercept's column of ones, if any).
    target : array_like, shape (n,)
        y.
    weights : array_like, shape (n,)
        D_kk >= 0.
    coefficients : array_like, shape (p,)
        b, the fit's coefficients (the residuals are taken at them).
    blocks : int or None
        None: HC0, every point its own group. An integer: that many groups of consecutive rows
        (of nearly equal size).

    Returns
    -------
    ndarray, shape (p, p)
        Symmetric. The pseudo-inverse of X^T D X is used where it is singular.

    Examples
    --------
    >>> x = np.column_stack([np.ones(4), [0.0, 1.0, 2.0, 3.0]])
    >>> y = np.array([0.1, 0.9, 2.1, 2.9])
    >>> b = np.linalg.lstsq(x, y, rcond=None)[0]
    >>> sandwich_covariance(x, y, np.ones(4), b).shape
    (2, 2)
    """
    x = np.asarray(design, dtype=float)
    y = np.asarray(target, dtype=float)
    d = np.asarray(weights, dtype=float)
    b = np.asarray(coefficients, dtype=float)
    if x.ndim != 2 or y.shape != (x.shape[0],) or d.shape != y.shape or b.shape != (x.shape[1],):
        raise ValueError(f"shapes do not match: design {x.shape}, target {y.shape}, weights {d.shape}, "
                         f"coefficients {b.shape}")
    scores = (d * (y - x @ b))[:, None] * x  # D_kk e_k x_k, shape (n, p)
    if blocks is not None:
        if blocks < 1:
            raise ValueError(f"blocks must be a positive integer, got {blocks}")
        scores = np.array([part.sum(axis=0) for part in np.array_split(scores, min(blocks, len(scores)))])
    bread = np.linalg.pinv((x * d[:, None]).T @ x)
    cov = bread @ (scores.T @ scores) @ bread
    return 0.5 * (cov + cov.T)


@dataclass(frozen=True)
class Sandwich:
    """Sandwich intervals for classic ASAMI's two regressions (the ``bands`` option of ``ClassicASAMI``).

    After ``fit``, both regressions are rebuilt from the log and the run's history (their rows,
    targets and forgetting weights), and :func:`sandwich_covariance` of each at the reported
    coefficients becomes the models' ``covariance``: ``std(x)`` as on the Kalman estimator's
    models. They are least-squares intervals *conditional on the targets* (the other model's
    state estimates): they carry neither the gauge nor the error of the state estimates the
    regression was trained on.

    Parameters
    ----------
    blocks : int or None
        Groups of consecutive rows of the block form (residuals correlated within a group);
        None: HC0, every row its own group.

    Examples
    --------
    >>> Sandwich().blocks, Sandwich(blocks=None).blocks
    (20, None)
    """

    blocks: int | None = 20

    def __post_init__(self):
        if self.blocks is not None and (isinstance(self.blocks, bool) or not isinstance(self.blocks, (int, np.integer))
                                        or self.blocks < 1):
            raise ValueError(f"blocks must be None or a positive integer, got {self.blocks!r}")
