"""Positivity of univariate polynomials on [0, 1]: certificates and exact minima.

Certificate (paper eq. 34-36, Markov-Lukacs, exact on [0, 1]): for even D = deg h,
h = s1 + a (1 - a) s2 with Gram sizes D/2 + 1 and D/2; for odd D the smaller equivalent form
h = a s1 + (1 - a) s2 (eq. 34 with v = a^2 s1 + (1 - a)^2 s2, u = s1 + s2), both Gram sizes
(D + 1)/2. So for a fixed trajectory the certificate is necessary and sufficient.

The program is assembled in bulk: one sparse equality block matching all coefficients of all
members of a family, then one PSD constraint per Gram matrix (a rotated Lorentz cone for 2 x 2,
a bound for 1 x 1). Every member is divided by its largest coefficient first (docs/method.md: scaling).
Constraints far from active can instead carry an explicit Bernstein certificate of the same form
(`bernstein_certified`, `bernstein_gram_matrices`). The exact minima and the Bernstein basis
live in vsplan.polynomials.
"""

from __future__ import annotations

from functools import lru_cache
from math import comb

import numpy as np
import scipy.sparse as sp
from numpy.polynomial import polynomial as P
from pydrake.solvers import MathematicalProgram, PositiveSemidefiniteConstraint

from vsplan.constraints import PolynomialFamily
from vsplan.polynomials import bernstein_coefficients, minima


@lru_cache(maxsize=None)
def _triangle(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the upper triangle of a size x size matrix, row-major."""
    return np.triu_indices(size)


def gram_matching_matrix(size: int, n_coefficients: int,
                         multiplier: tuple[float, ...] | None) -> np.ndarray:
    """Linear map from the upper triangle of a Gram matrix to polynomial coefficients.

    Args:
        size: Gram matrix size (monomials 1, a, ..., a^(size - 1)).
        n_coefficients: number of output coefficients (powers 0 .. n - 1).
        multiplier: coefficients of a polynomial multiplying z' S z (None: 1), e.g. (0, 1, -1)
            for a (1 - a).

    Returns:
        (n_coefficients, size (size + 1) / 2) matrix.
    """
    rows, cols = _triangle(size)
    A = np.zeros((n_coefficients, rows.size))
    weight = 2.0 - (rows == cols)
    for e, (j, k) in enumerate(zip(rows, cols)):
        for shift, c in enumerate(multiplier or (1.0,)):
            A[j + k + shift, e] += c * weight[e]
    return A


def normalize(family: PolynomialFamily) -> PolynomialFamily:
    """Divide every member by the largest absolute coefficient of its offset and gain."""
    if len(family) == 0:
        return family
    scale = np.maximum(np.abs(family.offset).max(axis=1),
                       np.abs(family.gain).max(axis=(1, 2), initial=0.0))
    scale = np.where(scale > 0, scale, 1.0)
    return PolynomialFamily(family.offset / scale[:, None], family.gain / scale[:, None, None],
                            family.labels, family.kind)


def certificate_layout(degree: int) -> tuple[np.ndarray, list[int]]:
    """The Markov-Lukacs certificate of a degree-D polynomial on [0, 1] as a linear map.

    Even D = 2m: h = s1 + a (1 - a) s2 with Gram sizes m + 1 and m (eq. 34-36).
    Odd D = 2m + 1: h = a s1 + (1 - a) s2 with both Gram sizes m + 1 (equivalent to eq. 34 with
    v = a^2 s1 + (1 - a)^2 s2 and u = s1 + s2, and smaller).

    Returns:
        A (D + 1, total Gram triangle entries) matrix mapping the stacked upper triangles of the
        Gram matrices to the coefficients of h, and the list of Gram sizes.
    """
    n = degree + 1
    m = degree // 2
    if degree % 2 == 0:
        sizes = [m + 1, m]
        blocks = [gram_matching_matrix(m + 1, n, None), gram_matching_matrix(m, n, (0.0, 1.0, -1.0))]
    else:
        sizes = [m + 1, m + 1]
        blocks = [gram_matching_matrix(m + 1, n, (0.0, 1.0)), gram_matching_matrix(m + 1, n, (1.0, -1.0))]
    keep = [k for k, size in enumerate(sizes) if size > 0]
    return np.hstack([blocks[k] for k in keep]), [sizes[k] for k in keep]


def add_nonnegative_on_unit_interval(prog: MathematicalProgram, x: np.ndarray,
                                     family: PolynomialFamily) -> int:
    """Add h_i(a; x) >= 0 for all a in [0, 1] and every member i, by SOS certificates.

    Args:
        prog: the program to extend.
        x: (n_x,) decision variables the family is affine in.
        family: the polynomials (already normalized).

    Returns:
        Number of Gram matrices added.
    """
    N = len(family)
    if N == 0:
        return 0
    A, sizes = certificate_layout(family.degree)
    n_gram = A.shape[1]
    gram = prog.NewContinuousVariables(N * n_gram, "gram")
    prog.AddLinearEqualityConstraint(_matching_matrix(A, family.gain), family.offset.reshape(-1),
                                     np.concatenate([x, gram]))
    gram = gram.reshape(N, n_gram)
    start = 0
    for size in sizes:
        count = size * (size + 1) // 2
        _add_psd(prog, gram[:, start:start + count], size)
        start += count
    return N * len(sizes)


def _matching_matrix(A: np.ndarray, gain: np.ndarray) -> sp.csc_matrix:
    """[-gain | blockdiag(A, ..., A)]: one row per coefficient of every member; columns are x,
    then each member's Gram entries."""
    N, n_coef, n_x = gain.shape
    n_gram = A.shape[1]
    a_rows, a_cols = np.nonzero(A)
    member = np.repeat(np.arange(N), a_rows.size)
    rows = np.concatenate([np.repeat(np.arange(N * n_coef), n_x), member * n_coef + np.tile(a_rows, N)])
    cols = np.concatenate([np.tile(np.arange(n_x), N * n_coef),
                           n_x + member * n_gram + np.tile(a_cols, N)])
    data = np.concatenate([-gain.reshape(-1), np.tile(A[a_rows, a_cols], N)])
    return sp.csc_matrix((data, (rows, cols)), shape=(N * n_coef, n_x + N * n_gram))


@lru_cache(maxsize=None)
def _full_matrix_index(size: int) -> np.ndarray:
    """For each entry of a size x size symmetric matrix (column-major), its position in the
    row-major upper triangle."""
    rows, cols = _triangle(size)
    index = np.zeros((size, size), dtype=int)
    index[rows, cols] = np.arange(rows.size)
    index[cols, rows] = np.arange(rows.size)
    return index.T.reshape(-1)


def _add_psd(prog: MathematicalProgram, upper: np.ndarray, size: int) -> None:
    """Constrain each row's symmetric matrix (its upper triangle, row-major) to be PSD.

    Size 1 is a bound, size 2 a rotated Lorentz cone (a c >= b^2, a, c >= 0); larger sizes share
    one PositiveSemidefiniteConstraint bound to each member's variables.
    """
    if size == 1:
        prog.AddBoundingBoxConstraint(0.0, np.inf, upper[:, 0])
    elif size == 2:
        for row in upper:
            prog.AddRotatedLorentzConeConstraint(row[[0, 2, 1]])
    else:
        constraint = PositiveSemidefiniteConstraint(size)
        for variables in upper[:, _full_matrix_index(size)]:
            prog.AddConstraint(constraint, variables)


def polynomial_minima(coefficients: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact minima on [0, 1] of the rows (N, deg + 1) of a family's coefficients: values (N,)
    and abscissae (N,) (`polynomials.minima` with powers along the rows)."""
    return minima(np.atleast_2d(coefficients), axis=1)


def bernstein_certified(coefficients: np.ndarray, degree: int) -> np.ndarray:
    """Which rows have non-negative Bernstein coefficients once written in degree `degree`.

    Non-negative Bernstein coefficients b_k give an explicit Lukacs certificate: with D' even,
    h = sum_k b_k C(D', k) a^k (1 - a)^(D' - k), where each even-k term is the square
    (a^(k/2) (1 - a)^((D'-k)/2))^2 (part of s1) and each odd-k term is a (1 - a) times a square
    (part of s2), so s1 and s2 are sums of squares with rank-one Gram terms of weight
    b_k C(D', k) >= 0 (`bernstein_gram_matrices` builds them). A sufficient condition; it
    tightens as `degree` grows.

    Args:
        coefficients: (N, D + 1) power-basis coefficients, D <= degree.
        degree: the Bernstein degree D' used for the test (even).
    """
    return np.all(bernstein_coefficients(np.atleast_2d(coefficients), degree, axis=1) >= 0.0, axis=1)


def bernstein_gram_matrices(coefficients: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """The explicit certificate h = z'S1 z + a (1 - a) y'S2 y of a row that passes
    `bernstein_certified` (z, y monomial bases of degrees D'/2 and D'/2 - 1).

    Returns:
        S1 ((D'/2 + 1) square) and S2 (D'/2 square), both PSD by construction.
    """
    if degree % 2:
        raise ValueError("the Bernstein degree must be even")
    b = bernstein_coefficients(coefficients, degree)
    half = degree // 2
    S1 = np.zeros((half + 1, half + 1))
    S2 = np.zeros((half, half))
    for k in range(degree + 1):
        weight = b[k] * comb(degree, k)
        if k % 2 == 0:
            v = P.polymul([0.0] * (k // 2) + [1.0], P.polypow([1.0, -1.0], (degree - k) // 2))
            v = np.pad(v, (0, half + 1 - len(v)))
            S1 += weight * np.outer(v, v)
        else:
            v = P.polymul([0.0] * ((k - 1) // 2) + [1.0], P.polypow([1.0, -1.0], (degree - k - 1) // 2))
            v = np.pad(v, (0, half - len(v)))
            S2 += weight * np.outer(v, v)
    return S1, S2
