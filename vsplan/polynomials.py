"""Univariate polynomials in the power basis: the one kernel behind every polynomial of §3.

Convention: a coefficient array holds increasing powers along `axis` (0 by default, as in
numpy.polynomial), c[k] multiplying a^k; every other axis indexes independent polynomials and
broadcasts. So (deg + 1,) is one polynomial, (deg + 1, 3) a vector polynomial such as t(a) of
eq. 16, and with axis=1 (N, deg + 1) a stack of N constraint polynomials h_i(a) of §3.2. The
abscissa is the normalized path parameter a (dimensionless); the minima are taken on [0, 1].
Where numpy.polynomial works on whole arrays it is used (evaluation, derivative); the product
and the changes of basis broadcast, which numpy.polynomial's 1-D routines do not.
"""

from __future__ import annotations

from functools import lru_cache
from math import comb

import numpy as np
from numpy.polynomial import polynomial as P

#: Leading coefficients below this fraction of a polynomial's largest one are treated as zero
#: when its roots are sought: on [0, 1] they change the value by less than that, and left in
#: they throw the companion-matrix roots far off.
NEGLIGIBLE = 1e-13


def _powers_first(c: np.ndarray, axis: int) -> np.ndarray:
    c = np.asarray(c, float)
    return c if axis == 0 else np.moveaxis(c, axis, 0)


def _powers_back(c: np.ndarray, axis: int) -> np.ndarray:
    return c if axis == 0 else np.moveaxis(c, 0, axis)


def product(a: np.ndarray, b: np.ndarray, axis: int = 0) -> np.ndarray:
    """Coefficients of a(x) b(x), element-wise over the other (broadcast) axes.

    Args:
        a: (da + 1, ...) coefficients (powers along `axis`).
        b: (db + 1, ...) coefficients, of as many dimensions as `a` when axis != 0.

    Returns:
        (da + db + 1, ...) coefficients, powers along `axis`.
    """
    A, B = _powers_first(a, axis), _powers_first(b, axis)
    out = np.zeros((A.shape[0] + B.shape[0] - 1, *np.broadcast_shapes(A.shape[1:], B.shape[1:])))
    for k in range(A.shape[0]):
        out[k:k + B.shape[0]] += A[k] * B
    return _powers_back(out, axis)


def difference(a: np.ndarray, b: np.ndarray, axis: int = 0) -> np.ndarray:
    """Coefficients of a(x) - b(x) for polynomials of any two degrees (the shorter is padded)."""
    A, B = _powers_first(a, axis), _powers_first(b, axis)
    n = max(A.shape[0], B.shape[0])
    return _powers_back(_padded(A, n) - _padded(B, n), axis)


def _padded(c: np.ndarray, length: int) -> np.ndarray:
    """c (powers first) with zero coefficients appended up to `length` powers (c itself when it
    has as many)."""
    if c.shape[0] == length:
        return c
    out = np.zeros((length, *c.shape[1:]))
    out[:c.shape[0]] = c
    return out


def derivative(c: np.ndarray, axis: int = 0) -> np.ndarray:
    """Coefficients of dc/dx (powers along `axis`); a constant gives one zero coefficient."""
    return P.polyder(np.asarray(c, float), axis=axis)


def evaluate(c: np.ndarray, x: float | np.ndarray, axis: int = 0) -> np.ndarray:
    """Every polynomial of c at every abscissa of x.

    Args:
        c: (deg + 1, *s) coefficients (powers along `axis`; s the other axes).
        x: abscissae of any shape X (a scalar: X = ()).

    Returns:
        (*X, *s): abscissae first, e.g. (N, 3) for t(a) at N abscissae, (3,) at a scalar.
    """
    C = _powers_first(c, axis)
    x = np.asarray(x, float)
    values = P.polyval(x, C)  # (*s, *X)
    return np.moveaxis(values, range(C.ndim - 1, values.ndim), range(x.ndim))


def _evaluate_each(rows: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(N, K): polynomial i of rows (N, deg + 1) at its own abscissae x[i] (x: (N, K))."""
    return P.polyval(x.T, rows.T, tensor=False).T


@lru_cache(maxsize=4096)
def reparametrization_matrix(degree: int, start: float, stop: float) -> np.ndarray:
    """(deg + 1, deg + 1) T with T @ c the coefficients in s of p(start + (stop - start) s).

    Column k holds the coefficients of (start + (stop - start) s)^k (binomial expansion).
    """
    span = stop - start
    T = np.zeros((degree + 1, degree + 1))
    for k in range(degree + 1):
        for m in range(k + 1):
            T[m, k] = comb(k, m) * start ** (k - m) * span ** m
    return T


def reparametrize(c: np.ndarray, start: float, stop: float, axis: int = 0) -> np.ndarray:
    """Coefficients in s of p(start + (stop - start) s): the sub-interval [start, stop] of a
    mapped onto s in [0, 1] (e.g. the obstacle pieces of §3.2). Shape as c."""
    C = _powers_first(c, axis)
    T = reparametrization_matrix(C.shape[0] - 1, float(start), float(stop))
    return _powers_back(np.tensordot(T, C, axes=(1, 0)), axis)


@lru_cache(maxsize=None)
def bernstein_matrix(degree: int) -> np.ndarray:
    """(n + 1, n + 1) T with b = T c: Bernstein coefficients on [0, 1] of a degree-n polynomial
    from its power-basis coefficients, b_k = sum_{j <= k} C(k, j) / C(n, j) c_j, so that
    p(a) = sum_k b_k C(n, k) a^k (1 - a)^(n - k)."""
    n = degree
    T = np.zeros((n + 1, n + 1))
    for k in range(n + 1):
        for j in range(k + 1):
            T[k, j] = comb(k, j) / comb(n, j)
    return T


def bernstein_coefficients(c: np.ndarray, degree: int | None = None, axis: int = 0) -> np.ndarray:
    """Bernstein coefficients on [0, 1] in degree `degree` (default: the array's own degree).

    The polynomial lies between the smallest and largest of them on [0, 1] (convex hull), and
    they tighten towards its range as `degree` grows (degree elevation).

    Args:
        c: (deg + 1, ...) power-basis coefficients (powers along `axis`).
        degree: Bernstein degree n >= deg.

    Returns:
        (n + 1, ...) Bernstein coefficients along `axis`.
    """
    C = _powers_first(c, axis)
    n = C.shape[0] - 1 if degree is None else degree
    if n < C.shape[0] - 1:
        raise ValueError(f"Bernstein degree {n} is below the polynomial's degree {C.shape[0] - 1}")
    return _powers_back(np.tensordot(bernstein_matrix(n), _padded(C, n + 1), axes=(1, 0)), axis)


def minima(c: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Exact minima on [0, 1] of many polynomials: end points and the real roots of c' inside.

    Args:
        c: (deg + 1, *s) coefficients (powers along `axis`).

    Returns:
        values (*s) and abscissae (*s) where they are attained (numpy scalars for one polynomial).
    """
    C = _powers_first(c, axis)
    rows = C.reshape(C.shape[0], -1).T
    candidates = _candidate_abscissae(derivative(rows, axis=1))
    values, at = _smallest(_evaluate_each(rows, candidates), candidates)
    return values.reshape(C.shape[1:])[()], at.reshape(C.shape[1:])[()]


def rational_minima(numerators: np.ndarray, denominators: np.ndarray,
                    axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Exact minima on [0, 1] of n(a) / d(a), d > 0 there: end points and the real roots of
    n' d - n d' inside.

    Args:
        numerators: (deg_n + 1, *s) coefficients (powers along `axis`).
        denominators: (deg_d + 1, *s') coefficients, s' broadcasting with s.

    Returns:
        values and abscissae, each of the broadcast shape of s and s'.
    """
    n, d = _powers_first(numerators, axis), _powers_first(denominators, axis)
    shape = np.broadcast_shapes(n.shape[1:], d.shape[1:])
    n = np.broadcast_to(n, (n.shape[0], *shape)).reshape(n.shape[0], -1).T
    d = np.broadcast_to(d, (d.shape[0], *shape)).reshape(d.shape[0], -1).T
    stationary = difference(product(derivative(n, axis=1), d, axis=1),
                            product(n, derivative(d, axis=1), axis=1), axis=1)
    candidates = _candidate_abscissae(stationary)
    values, at = _smallest(_evaluate_each(n, candidates) / _evaluate_each(d, candidates), candidates)
    return values.reshape(shape)[()], at.reshape(shape)[()]


def _smallest(values: np.ndarray, candidates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the smallest value (NaN candidates ignored) and its abscissa."""
    values = np.where(np.isnan(values), np.inf, values)
    k = np.argmin(values, axis=1)
    rows = np.arange(values.shape[0])
    return values[rows, k], candidates[rows, k]


def _candidate_abscissae(c: np.ndarray) -> np.ndarray:
    """(N, 2 + deg) candidates per row of c (N, deg + 1): 0, 1 and the real parts in [0, 1] of
    the roots of row i (NaN elsewhere), from batched companion matrices.

    Complex pairs are kept as candidates too: a double root perturbed off the real axis by
    rounding must not hide a minimum, and an extra candidate can only be evaluated, never
    lower the minimum below its true value. Rows whose leading coefficient is negligible
    (NEGLIGIBLE of their largest) are handled again, as a batch, one degree lower.
    """
    N, k = c.shape[0], c.shape[1] - 1
    out = np.full((N, 2 + max(k, 0)), np.nan)
    out[:, 0], out[:, 1] = 0.0, 1.0
    if k < 1 or N == 0:
        return out
    lead = c[:, -1]
    regular = np.abs(lead) > NEGLIGIBLE * np.abs(c).max(axis=1)
    if regular.any():
        companion = np.zeros((int(regular.sum()), k, k))
        companion[:, np.arange(1, k), np.arange(k - 1)] = 1.0
        companion[:, :, -1] = -c[regular, :-1] / lead[regular, None]
        roots = np.linalg.eigvals(companion).real
        roots[(roots < 0) | (roots > 1)] = np.nan
        out[regular, 2:] = roots
    if not regular.all():
        out[~regular, :k + 1] = _candidate_abscissae(c[~regular, :-1])
    return out
