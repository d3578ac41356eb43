"""The polynomial kernel: known answers and properties against numpy.polynomial and dense samples."""

from math import comb

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as P

from vsplan.polynomials import (bernstein_coefficients, derivative, difference, evaluate, minima,
                                product, rational_minima, reparametrize)

coefficients = st.lists(st.floats(-5, 5, allow_nan=False), min_size=1, max_size=8).map(np.array)
unit = st.floats(0.0, 1.0)
DENSE = np.linspace(0.0, 1.0, 4001)


def test_known_answers():
    np.testing.assert_allclose(product([1.0, 1.0], [-1.0, 1.0]), [-1.0, 0.0, 1.0])  # (1 + a)(a - 1)
    np.testing.assert_allclose(difference([1.0, 2.0, 3.0], [1.0]), [0.0, 2.0, 3.0])
    np.testing.assert_allclose(derivative([5.0, 0.0, 0.0, 2.0]), [0.0, 0.0, 6.0])
    np.testing.assert_allclose(derivative([7.0]), [0.0])  # a constant has a zero derivative
    np.testing.assert_allclose(reparametrize([0.0, 1.0], 0.25, 0.75), [0.25, 0.5])
    np.testing.assert_allclose(bernstein_coefficients([0.0, 1.0, -1.0]), [0.0, 0.5, 0.0])  # a (1 - a)
    assert evaluate([1.0, 2.0, 3.0], 2.0) == 17.0


@given(coefficients, coefficients, st.lists(st.floats(-2, 2), min_size=1, max_size=5))
def test_product_degree_and_values(a, b, x):
    c = product(a, b)
    assert c.shape == (len(a) + len(b) - 1,)
    np.testing.assert_allclose(c, np.convolve(a, b))
    x = np.array(x)
    scale = P.polyval(np.abs(x), np.abs(a)) * P.polyval(np.abs(x), np.abs(b))
    np.testing.assert_allclose(P.polyval(x, c), P.polyval(x, a) * P.polyval(x, b), rtol=0, atol=1e-12 * (1 + scale.max()))


def test_product_broadcasts_along_other_axes():
    t = np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 0.0]])  # (2, 3): a vector polynomial of degree 1
    s = np.array([2.0, 0.0, 1.0])  # a scalar polynomial of degree 2
    c = product(t, s[:, None])
    assert c.shape == (4, 3)
    for axis in range(3):
        np.testing.assert_allclose(c[:, axis], np.convolve(t[:, axis], s))
    rows = product(t.T, s[None], axis=1)  # the same with powers along the rows
    np.testing.assert_allclose(rows, c.T)


@given(st.lists(st.lists(st.floats(-5, 5), min_size=4, max_size=4), min_size=1, max_size=5))
def test_derivative_matches_numpy(rows):
    c = np.array(rows)  # (N, 4): powers along axis 1
    np.testing.assert_allclose(derivative(c, axis=1), np.array([P.polyder(r) for r in c]))
    np.testing.assert_allclose(derivative(c.T), P.polyder(c.T, axis=0))


@given(st.lists(st.lists(st.floats(-5, 5), min_size=3, max_size=3), min_size=1, max_size=4),
       st.lists(unit, min_size=1, max_size=6))
def test_batched_evaluation_equals_looped(rows, x):
    c = np.array(rows).T  # (3 powers, N polynomials)
    x = np.array(x)
    values = evaluate(c, x)
    assert values.shape == (x.size, c.shape[1])
    looped = np.array([[P.polyval(xi, c[:, j]) for j in range(c.shape[1])] for xi in x])
    np.testing.assert_allclose(values, looped, atol=1e-12)
    np.testing.assert_allclose(evaluate(c.T, x, axis=1), looped, atol=1e-12)
    np.testing.assert_allclose(evaluate(c, x[0]), looped[0], atol=1e-12)  # a scalar: (N,)


@given(coefficients, unit, unit, st.lists(unit, min_size=1, max_size=6))
def test_reparametrization_identity(c, lo, hi, s):
    s = np.array(s)
    np.testing.assert_allclose(P.polyval(s, reparametrize(c, lo, hi)), P.polyval(lo + (hi - lo) * s, c),
                               atol=1e-10 * (1 + np.abs(c).sum()))


def _bernstein_form(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    n = len(b) - 1
    return sum(b[k] * comb(n, k) * a ** k * (1 - a) ** (n - k) for k in range(n + 1))


@given(coefficients, st.integers(0, 12))
def test_bernstein_round_trip_and_convex_hull(c, elevation):
    degree = len(c) - 1 + elevation
    b = bernstein_coefficients(c, degree)
    assert b.shape == (degree + 1,)
    scale = 1e-9 * (1 + np.abs(c).sum())
    a = np.linspace(0, 1, 201)
    np.testing.assert_allclose(_bernstein_form(b, a), P.polyval(a, c), atol=scale)  # same polynomial
    values = P.polyval(DENSE, c)
    assert b.min() <= values.min() + scale and b.max() >= values.max() - scale  # convex hull
    assert b[0] == pytest.approx(c[0]) and b[-1] == pytest.approx(c.sum())  # end points interpolated


def test_bernstein_refuses_a_lower_degree():
    with pytest.raises(ValueError, match="below"):
        bernstein_coefficients([1.0, 2.0, 3.0], 1)


@given(coefficients)
def test_exact_minimum_is_a_tight_lower_bound_of_dense_samples(c):
    value, at = minima(c)
    samples = P.polyval(DENSE, c)
    scale = 1 + np.abs(c).sum()
    assert value <= samples.min() + 1e-9 * scale
    assert value >= samples.min() - 1e-3 * scale
    assert 0.0 <= at <= 1.0 and np.isclose(P.polyval(at, c), value)


def test_minimum_known_answers():
    value, at = minima(P.polyfromroots([0.3, 0.3]))  # (a - 0.3)^2: a double root inside
    assert abs(value) < 1e-12 and at == pytest.approx(0.3, abs=1e-6)
    value, at = minima(np.array([1.0, -2.0, 1.0, 1e-20]))  # negligible leading coefficient
    assert value == pytest.approx(0.0, abs=1e-12) and at == pytest.approx(1.0)
    assert minima(np.array([3.0])) == (3.0, 0.0)


@settings(max_examples=30)
@given(st.lists(st.lists(st.floats(-5, 5), min_size=5, max_size=5), min_size=1, max_size=6))
def test_batched_minima_equal_looped(rows):
    c = np.array(rows)  # (N, 5), powers along axis 1
    values, at = minima(c, axis=1)
    assert values.shape == at.shape == (len(rows),)
    for i, row in enumerate(c):
        v, a = minima(row)
        assert values[i] == pytest.approx(v, abs=1e-12) and at[i] == pytest.approx(a, abs=1e-12)
    values_t, _ = minima(c.T)
    np.testing.assert_allclose(values_t, values)


def test_rational_minimum_known_answer():
    # (a^2 + 1) / (a + 1) has its minimum 2 (sqrt 2 - 1) at a = sqrt 2 - 1.
    values, at = rational_minima(np.array([[1.0, 0.0, 1.0]]), np.array([[1.0, 1.0]]), axis=1)
    assert np.isclose(at[0], np.sqrt(2) - 1)
    assert np.isclose(values[0], 2 * (np.sqrt(2) - 1))


@settings(max_examples=30)
@given(st.lists(st.lists(st.floats(-5, 5), min_size=4, max_size=4), min_size=1, max_size=6),
       st.lists(st.floats(0.1, 3), min_size=3, max_size=3))
def test_batched_rational_minima_match_dense_samples_and_loop(rows, positive):
    c = np.array(rows)
    d = np.array(positive)  # positive coefficients: d > 0 on [0, 1]
    values, at = rational_minima(c, d[None], axis=1)  # one denominator broadcast over the rows
    for i, row in enumerate(c):
        samples = P.polyval(DENSE, row) / P.polyval(DENSE, d)
        scale = 1 + np.abs(row).sum()
        assert samples.min() - 1e-3 * scale <= values[i] <= samples.min() + 1e-9 * scale
        assert np.isclose(P.polyval(at[i], row) / P.polyval(at[i], d), values[i])
        assert values[i] == pytest.approx(float(rational_minima(row, d)[0]), abs=1e-12)
