"""Polynomial camera trajectories of paper §3.1 (eq. 16-25) and their affine parametrization.

t(a) = sum_k c_k a^k (eq. 16) with c_0 = t_ini and sum_k c_k = t_des (eq. 24); the free vectors
c_1..c_{delta-1} form the decision vector x (eq. 25). r(a) is the straight line gamma = 1 between
xi(R_ini) and xi(R_des) in the Euler-parameter domain (eq. 23, 26), or, freed, the family
`RotationFamily` of degree gamma with r(0) = xi_ini and r(1) = xi_des (eq. 24-25) whose free
vectors r_1..r_{gamma-1} form the rotation decision vector y. Coefficient arrays are in the
power basis, lowest degree first, one row per coefficient (vsplan.polynomials' convention, whose
`evaluate` and `derivative` apply to them directly).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import simpson

from vsplan.polynomials import derivative, evaluate  # evaluate stays importable from here (planner)


@dataclass(frozen=True)
class TranslationFamily:
    """The affine family t(a; x) of degree delta with exact boundary values (eq. 25).

    Attributes:
        t_ini: (3,) camera center at a = 0, F_des.
        t_des: (3,) camera center at a = 1, F_des.
        degree: delta >= 1.
    """

    t_ini: np.ndarray
    t_des: np.ndarray
    degree: int

    @property
    def n_free(self) -> int:
        """Number of scalar decision variables, 3 (delta - 1) (dim (degree - 1) in general)."""
        return self.t_ini.size * (self.degree - 1)

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        """Coefficients as an affine map of x: C(x) = C0 + (M @ x).reshape(delta + 1, 3).

        Returns:
            C0 of shape (delta + 1, 3) (the straight line) and M of shape (3 (delta + 1), n_free).
        """
        d, dim = self.degree, self.t_ini.size
        C0 = np.zeros((d + 1, dim))
        C0[0] = self.t_ini
        C0[d] = self.t_des - self.t_ini
        M = np.zeros((d + 1, dim, max(self.n_free, 0)))
        for k in range(1, d):
            for axis in range(dim):
                column = dim * (k - 1) + axis
                M[k, axis, column] = 1.0
                M[d, axis, column] = -1.0
        return C0, M.reshape(dim * (d + 1), -1)

    def coefficients(self, x: np.ndarray | None = None) -> np.ndarray:
        """(delta + 1, 3) coefficients of t(a) for the decision vector x (None: straight line)."""
        C0, M = self.basis()
        if x is None or self.n_free == 0:
            return C0
        return C0 + (M @ np.asarray(x, float)).reshape(C0.shape)


class RotationFamily(TranslationFamily):
    """The affine family r(a; y) of degree gamma in Euler parameters with r(0) = xi_ini and
    r(1) = xi_des exactly (eq. 23-25): the same construction as the translation in 4 dimensions.

    Attributes:
        t_ini: (4,) xi(R_ini), r4 scalar.
        t_des: (4,) xi(R_des), its sign chosen so that xi_ini . xi_des >= 0
            (geometry.aligned_euler_parameters).
        degree: gamma >= 1; y has 4 (gamma - 1) entries, y = 0 the straight line's top
            coefficient only (`line_decision_vector` gives the straight line itself).
    """


def line_decision_vector(family: TranslationFamily) -> np.ndarray:
    """The decision vector of the straight line start + a (end - start) in a family of any
    degree (c_1 = end - start, the higher coefficients zero)."""
    C0, M = family.basis()
    if family.n_free == 0:
        return np.zeros(0)
    line = np.zeros_like(C0)
    line[0], line[1] = family.t_ini, family.t_des - family.t_ini
    return np.linalg.lstsq(M, (line - C0).reshape(-1), rcond=None)[0]


def linear_rotation_coefficients(xi_ini: np.ndarray, xi_des: np.ndarray) -> np.ndarray:
    """(2, 4) coefficients of r(a) = xi_ini + a (xi_des - xi_ini) (eq. 25 with gamma = 1)."""
    return np.vstack([xi_ini, np.asarray(xi_des) - np.asarray(xi_ini)])


def path_energy_matrix(degree: int) -> np.ndarray:
    """G with int_0^1 ||t'(a)||^2 da = sum_kl G_kl c_k . c_l for t(a) = sum_k c_k a^k (and the
    same for r(a) of any dimension).

    G_kl = k l / (k + l - 1) for k, l >= 1 and zero otherwise.
    """
    k = np.arange(degree + 1, dtype=float)
    G = np.outer(k, k) / np.maximum(k[:, None] + k[None, :] - 1.0, 1.0)
    G[0, :] = 0.0
    G[:, 0] = 0.0
    return G


def path_energy_factor(degree: int, dim: int = 3) -> np.ndarray:
    """L with ||L c||^2 = int_0^1 ||c'(a)||^2 da for the stacked coefficients c ((degree + 1) dim,
    row-major) of a curve in `dim` dimensions: the square root of `path_energy_matrix`."""
    w, V = np.linalg.eigh(np.kron(path_energy_matrix(degree), np.eye(dim)))
    keep = w > 1e-12 * w.max()
    return (V[:, keep] * np.sqrt(w[keep])).T


def path_length(coefficients: np.ndarray, samples: int = 2001) -> float:
    """Arc length of t(a) over [0, 1], units of t (composite Simpson rule on ||t'(a)||)."""
    a = np.linspace(0.0, 1.0, samples)
    return float(simpson(np.linalg.norm(evaluate(derivative(coefficients), a), axis=1), x=a))
