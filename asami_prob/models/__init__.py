"""Linear-in-parameters function approximators: bases, the incremental learner, the two regressions.

Public names: :class:`Basis` (the protocol), :class:`Polynomial`, :class:`RBF`, :class:`AutoPolynomial`,
:class:`WeightedLeastSquares`, :class:`DirectRegression`,
:class:`IntegratedRegression`, :class:`LinearModel`, :func:`integrated_features`, and the shape
constraints :class:`Monotone`, :class:`FixedValue`, :class:`Bounds` (:mod:`asami_prob.models.constraints`).
"""

from .bases import RBF, Basis, Polynomial, check_domain, resolve_domain
from .constraints import Bounds, Constraint, FixedValue, LinearConstraints, Monotone
from .gaussian import GaussianLinearModel
from .least_squares import WeightedLeastSquares
from .regressions import DirectRegression, IntegratedRegression, LinearModel, integrated_features
from .selection import AutoPolynomial, DegreeSelector, SelectsDegree

__all__ = [
    "Basis",
    "Polynomial",
    "RBF",
    "AutoPolynomial",
    "DegreeSelector",
    "WeightedLeastSquares",
    "DirectRegression",
    "IntegratedRegression",
    "LinearModel",
    "GaussianLinearModel",
    "SelectsDegree",
    "integrated_features",
    "Constraint",
    "Monotone",
    "FixedValue",
    "Bounds",
    "LinearConstraints",
    "check_domain",
    "resolve_domain",
]
