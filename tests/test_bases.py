import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import Legendre

from asami_prob.models import RBF, Polynomial, check_domain, resolve_domain
from asami_prob.models.regressions import _feature_row

BASES = [Polynomial(1, (-2.0, 3.0)), Polynomial(4, (-300.0, 300.0)), RBF(5, (10.0, 60.0)), RBF(3, (0.0, 1.0), width=0.2)]


@pytest.mark.parametrize("basis", BASES, ids=repr)
def test_shapes_and_fast_path(basis):
    x = np.linspace(*basis.domain, 7)
    features = basis.features(x)
    assert features.shape == (7, basis.n_features)
    for xi, row in zip(x, features):
        np.testing.assert_allclose(_feature_row(basis, float(xi)), row, rtol=1e-13, atol=1e-13)


def test_polynomial_is_legendre_of_scaled_input():
    basis = Polynomial(3, domain=(10.0, 20.0))
    x = np.array([10.0, 12.5, 17.0, 20.0, 25.0])
    z = (x - 15.0) / 5.0
    for j in range(1, 4):
        np.testing.assert_allclose(basis.features(x)[:, j - 1], Legendre.basis(j)(z), rtol=1e-13, atol=1e-14)


def test_rbf_default_width_is_centre_spacing():
    basis = RBF(5, domain=(0.0, 8.0))
    assert basis.resolved_width == 2.0
    np.testing.assert_allclose(basis.centers, [0, 2, 4, 6, 8])
    np.testing.assert_allclose(basis.features(np.array([2.0]))[0], np.exp(-0.5 * np.array([1, 0, 1, 4, 9])))


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Polynomial(0), "at least 1"),
        (lambda: Polynomial(-2), "at least 1"),
        (lambda: Polynomial(2.5), "integer"),
        (lambda: Polynomial(True), "integer"),
        (lambda: Polynomial(2, domain=(1.0, 1.0)), "empty"),
        (lambda: Polynomial(2, domain=(2.0, 1.0)), "empty"),
        (lambda: Polynomial(2, domain=(0.0, np.inf)), "finite"),
        (lambda: Polynomial(2, domain=(0.0,)), "pair"),
        (lambda: RBF(1), "at least 2"),
        (lambda: RBF(0, width=1.0), "at least 1"),
        (lambda: RBF(3, width=0.0), "positive"),
        (lambda: RBF(3, width=-1.0), "positive"),
        (lambda: RBF(3, width=np.nan), "positive"),
        (lambda: RBF(3, domain=(5.0, 5.0)), "empty"),
    ],
)
def test_bad_arguments_raise(make, message):
    with pytest.raises((ValueError, TypeError), match=message):
        make()


@pytest.mark.parametrize("basis", [Polynomial(2), RBF(4)], ids=repr)
def test_unresolved_basis_refuses_features(basis):
    with pytest.raises(ValueError, match="no domain"):
        basis.features(np.array([1.0]))


def test_resolve_domain_rule():
    basis = resolve_domain(Polynomial(2), np.array([3.0, np.nan, -1.0, 2.0]), "observation")
    assert basis.domain == (-1.0, 3.0)
    kept = Polynomial(2, domain=(0.0, 1.0))
    assert resolve_domain(kept, np.array([5.0, 6.0]), "observation") is kept
    with pytest.raises(ValueError, match="span no interval"):
        resolve_domain(Polynomial(2), np.array([4.0, 4.0]), "command")
    assert check_domain(None) is None


@settings(max_examples=40, deadline=None)
@given(
    degree=st.integers(1, 6),
    coefficients=st.lists(st.floats(-10, 10), min_size=7, max_size=7),
    low=st.floats(-100, 100),
    width=st.floats(0.5, 500),
)
def test_polynomial_span_contains_every_degree_d_polynomial(degree, coefficients, low, width):
    """A degree-d polynomial in x is reproduced exactly by intercept + Legendre features."""
    basis = Polynomial(degree, domain=(low, low + width))
    x = np.linspace(low, low + width, 3 * degree + 3)
    z = basis.scale(x)
    y = np.polynomial.polynomial.polyval(z, coefficients[: degree + 1])
    design = np.column_stack([np.ones_like(x), basis.features(x)])
    coef, *_ = np.linalg.lstsq(design, y, rcond=None)
    np.testing.assert_allclose(design @ coef, y, atol=1e-9 * (1 + np.abs(y).max()))
