import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as P
from pydrake.solvers import ClarabelSolver, MathematicalProgram

from vsplan.certificates import (add_nonnegative_on_unit_interval, bernstein_certified,
                                 bernstein_gram_matrices, certificate_layout, normalize,
                                 polynomial_minima)
from vsplan.constraints import PolynomialFamily
from vsplan.polynomials import minima


def certify(coefficients) -> bool:
    """Solve the SOS feasibility program of one fixed polynomial on [0, 1]."""
    c = np.asarray(coefficients, float)[None]
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(0)
    add_nonnegative_on_unit_interval(prog, x, normalize(PolynomialFamily(c, np.zeros((1, c.shape[1], 0)), ["h"], "test")))
    result = ClarabelSolver().Solve(prog)
    return result.is_success() and result.get_solver_details().status == "Solved"


@pytest.mark.parametrize("coefficients, expected", [
    (P.polyfromroots([0.5, 0.5]), True),                      # (a - 1/2)^2
    (P.polysub(P.polyfromroots([0.5, 0.5]), [0.01]), False),  # dips below zero at 1/2
    ([0.0, 1.0, -1.0], True),                                  # a (1 - a): zero at both ends
    (P.polyfromroots([1.2]) * -1, True),                       # 1.2 - a: odd degree, positive
    (P.polyfromroots([0.9]), False),                           # a - 0.9: negative on [0, 0.9)
    (P.polymul(P.polyfromroots([0.3, 0.3]), [1, 1, 1]), True),  # degree 4 with a double root
    (P.polyfromroots([-0.1, 1.1, 0.5]), False),               # odd degree, sign change at 1/2
])
def test_known_answers(coefficients, expected):
    assert certify(coefficients) is expected


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1, 1, allow_nan=False), min_size=2, max_size=8))
def test_certificate_agrees_with_exact_minimum(coefficients):
    """Markov-Lukacs: the certificate exists exactly when h >= 0 on [0, 1] (away from the border)."""
    c = np.array(coefficients)
    minimum = float(minima(c)[0])
    assume(abs(minimum) > 1e-3 * max(1.0, np.abs(c).max()))
    assert certify(c) is (minimum > 0)


@pytest.mark.parametrize("degree", range(0, 9))
def test_layout_sizes_follow_lukacs(degree):
    A, sizes = certificate_layout(degree)
    assert A.shape[0] == degree + 1
    assert sum(s * (s + 1) // 2 for s in sizes) == A.shape[1]
    assert max(sizes) == degree // 2 + 1


@settings(max_examples=40)
@given(st.lists(st.floats(-1, 1, allow_nan=False), min_size=1, max_size=7), st.sampled_from([8, 12, 16]))
def test_bernstein_certificate_is_a_valid_sos_decomposition(coefficients, degree):
    c = np.array(coefficients)
    if not bernstein_certified(c[None], degree)[0]:
        return
    assert minima(c)[0] >= -1e-12  # sufficient condition: h >= 0 on [0, 1]
    S1, S2 = bernstein_gram_matrices(c, degree)
    assert np.linalg.eigvalsh(S1).min() >= -1e-12 and np.linalg.eigvalsh(S2).min() >= -1e-12
    z = lambda a, n: a ** np.arange(n)
    for a in np.linspace(-0.5, 1.5, 9):  # the identity holds for every a, not only on [0, 1]
        rebuilt = z(a, len(S1)) @ S1 @ z(a, len(S1)) + a * (1 - a) * (z(a, len(S2)) @ S2 @ z(a, len(S2)))
        assert np.isclose(rebuilt, P.polyval(a, c), atol=1e-9 * (1 + abs(a)) ** degree)


def test_bernstein_known_answers():
    assert bernstein_certified(np.array([[1.0, -1.0, 0.5]]), 8)[0]        # min 0.5 at a = 1
    assert not bernstein_certified(np.array([[0.1, -1.0, 1.0]]), 8)[0]    # negative at a = 1/2
    assert not bernstein_certified(np.array([[0.26, -1.0, 1.0]]), 2)[0]   # positive, too coarse at degree 2
    assert bernstein_certified(np.array([[0.26, -1.0, 1.0]]), 200)[0]     # ... and tight enough at 200


def test_family_minima_are_the_row_minima():
    # rows: (a - 1/2)^2 + 1 (min 1 at 1/2), 2 - a (min 1 at 1), a^3 (min 0 at 0)
    rows = np.array([[1.25, -1.0, 1.0, 0.0], [2.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    values, at = polynomial_minima(rows)
    np.testing.assert_allclose(values, [1.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(at, [0.5, 1.0, 0.0], atol=1e-9)
