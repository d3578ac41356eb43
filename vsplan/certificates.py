"""Positivity of univariate polynomials on [0, 1]: SOS certificates and independent verification.

Certificate (paper eq. 34-36): h(a) = v(a) + a (1 - a) u(a) with v, u sums of squares, written
with Gram matrices v = z' V z, u = y' U y and V, U positive semidefinite. With D = deg h we take
deg v = 2 ceil(D / 2) and deg u = deg v - 2. By the Markov-Lukacs theorem this is exact on [0, 1]
for univariate polynomials (for odd D because a s1 + (1 - a) s2 = a^2 s1 + (1 - a)^2 s2 +
a (1 - a)(s1 + s2)), so for a fixed trajectory the certificate is necessary and sufficient.

The program is assembled in bulk: one sparse equality block matching all coefficients of all
members of a family, then one PSD constraint per Gram matrix (a rotated Lorentz cone for 2 x 2,
a bound for 1 x 1). Every member is divided by its largest coefficient first (DESIGN.md: scaling).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.polynomial import polynomial as P
from pydrake.solvers import MathematicalProgram

from vsplan.constraints import PolynomialFamily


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


def normalise(family: PolynomialFamily) -> PolynomialFamily:
    """Divide every member by the largest absolute coefficient of its offset and gain."""
    if len(family) == 0:
        return family
    scale = np.maximum(np.abs(family.offset).max(axis=1),
                       np.abs(family.gain).max(axis=(1, 2), initial=0.0))
    scale = np.where(scale > 0, scale, 1.0)
    return PolynomialFamily(family.offset / scale[:, None], family.gain / scale[:, None, None],
                            family.labels, family.kind, family.meta)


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
        family: the polynomials (already normalised).

    Returns:
        Number of Gram matrices added.
    """
    N = len(family)
    if N == 0:
        return 0
    A, sizes = certificate_layout(family.degree)
    n_coef, n_gram = A.shape
    gram = prog.NewContinuousVariables(N * n_gram, "gram")
    block = sp.kron(sp.identity(N, format="csr"), sp.csr_matrix(A), format="csr")
    lhs = sp.hstack([sp.csr_matrix(-family.gain.reshape(N * n_coef, x.size)), block], format="csc")
    prog.AddLinearEqualityConstraint(lhs, family.offset.reshape(-1), np.concatenate([x, gram]))
    gram = gram.reshape(N, n_gram)
    for i in range(N):
        start = 0
        for size in sizes:
            count = size * (size + 1) // 2
            _add_psd(prog, gram[i, start:start + count], size)
            start += count
    return N * len(sizes)


def _add_psd(prog: MathematicalProgram, upper: np.ndarray, size: int) -> None:
    """Constrain the symmetric matrix with the given upper triangle (row-major) to be PSD."""
    if size == 1:
        prog.AddBoundingBoxConstraint(0.0, np.inf, upper[0])
    elif size == 2:
        # [[a, b], [b, c]] >= 0  <=>  a c >= b^2, a, c >= 0 (rotated Lorentz cone).
        prog.AddRotatedLorentzConeConstraint(np.array([upper[0], upper[2], upper[1]]))
    else:
        rows, cols = _triangle(size)
        S = np.empty((size, size), dtype=object)
        S[rows, cols] = upper
        S[cols, rows] = upper
        prog.AddPositiveSemidefiniteConstraint(S)


@dataclass(frozen=True)
class Minimum:
    """The minimum of a function on [0, 1]: value and where it is attained."""

    value: float
    at: float


def polynomial_minimum(coefficients: np.ndarray) -> Minimum:
    """Exact minimum of a polynomial on [0, 1]: end points and the real roots of h' inside.

    Args:
        coefficients: power-basis coefficients, lowest degree first.
    """
    c = _trimmed(coefficients)
    if c.size <= 1:
        return Minimum(float(c[0]) if c.size else 0.0, 0.0)
    candidates = [0.0, 1.0, *_real_roots_in_unit_interval(P.polyder(c))]
    values = P.polyval(np.array(candidates), c)
    k = int(np.argmin(values))
    return Minimum(float(values[k]), float(candidates[k]))


def rational_minimum(numerator: np.ndarray, denominator: np.ndarray) -> Minimum:
    """Exact minimum on [0, 1] of n(a) / d(a) for d > 0 on [0, 1]: roots of n' d - n d'."""
    n = np.asarray(numerator, float)
    d = np.asarray(denominator, float)
    stationary = P.polysub(P.polymul(P.polyder(n), d), P.polymul(n, P.polyder(d)))
    candidates = np.array([0.0, 1.0, *_real_roots_in_unit_interval(stationary)])
    values = P.polyval(candidates, n) / P.polyval(candidates, d)
    k = int(np.argmin(values))
    return Minimum(float(values[k]), float(candidates[k]))


def _trimmed(coefficients: np.ndarray, rtol: float = 1e-13) -> np.ndarray:
    """Drop leading coefficients below rtol times the largest: on [0, 1] they change the value
    by less than that, and left in they throw the companion-matrix roots far off."""
    c = np.asarray(coefficients, float)
    big = np.abs(c).max(initial=0.0)
    keep = np.flatnonzero(np.abs(c) > rtol * big)
    return c[:keep[-1] + 1] if keep.size else c[:1]


def _real_roots_in_unit_interval(coefficients: np.ndarray) -> list[float]:
    """Real parts in [0, 1] of all roots. Complex pairs are kept as candidates too: a double
    root perturbed off the real axis by rounding must not hide a minimum, and an extra candidate
    can only be evaluated, never lower the minimum below its true value."""
    c = _trimmed(coefficients)
    if c.size <= 1:
        return []
    real = P.polyroots(c).real
    return [float(r) for r in real if 0.0 <= r <= 1.0]
