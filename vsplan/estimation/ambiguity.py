"""Whether the data single out one pose: the ambiguity test at the measurement noise.

With pixel noise of standard deviation sigma (the problem's `noise_px`) on every coordinate of
both views, the bundle-adjustment cost C (sum of squared pixel residuals over the 4n residuals
of n points; 3n + 5 unknowns: the points and the pose up to scale) of the true pose's minimum
follows sigma^2 chi^2 with n - 5 degrees of freedom (at least 1 is used). A hypothesis j is
rejected only when C_j - C_best > sigma_eff^2 chi^2_{0.99}(n - 5): were j the truth, C_j would
exceed that with probability 1 %, so a true pose is wrongly rejected at most 1 % of the time.
sigma_eff^2 = max(sigma^2, C_best / (n - 5)): a best fit worse than the stated noise (a coarse
K_hat) widens the test instead of trusting it.

For the two-view estimate three kinds of second pose count: a distinct local minimum that passes
the test; a minimum that passes it, is not distinct but lies beyond the best minimum's
confidence region (below), which is the error model the certificate's margins use (five
coplanar noise-free points fit exactly at poses 4.4 deg apart); and a pose of the best
minimum's own confidence region (linearized covariance sigma_eff^2 (J'J)^+ of the
refinement; each quantity's own 99 % interval, chi-square with one degree of freedom) that lies
far from it. Poses are distinct when their
rotations differ by more than ROTATION_DEG, their translation directions by more than
DIRECTION_DEG, or their depths (median ratio, problem units) by more than DEPTH_RATIO.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

#: Confidence level of the test.
CONFIDENCE = 0.99
#: Poses closer than these are not distinct for planning purposes.
ROTATION_DEG = 5.0
DIRECTION_DEG = 10.0
DEPTH_RATIO = 0.10


@dataclass(frozen=True)
class PoseDifference:
    """How a pose differs from the best one: rotation angle and translation-direction angle,
    degrees, and the median ratio of its point depths to the best one's."""

    rotation_deg: float
    direction_deg: float
    depth_ratio: float

    def distinct(self) -> bool:
        """Whether the difference matters (beyond the tolerances of this module)."""
        return (self.rotation_deg > ROTATION_DEG or self.direction_deg > DIRECTION_DEG
                or abs(np.log(self.depth_ratio)) > np.log1p(DEPTH_RATIO))

    def beyond(self, region: PoseDifference) -> bool:
        """Whether this difference leaves a confidence region's half-widths (region: a
        confidence_difference) in rotation, translation direction or depth."""
        return (self.rotation_deg > region.rotation_deg or self.direction_deg > region.direction_deg
                or abs(np.log(self.depth_ratio)) > np.log(region.depth_ratio))

    def describe(self) -> str:
        """The difference in words."""
        return (f"rotation {self.rotation_deg:.1f} deg apart, translation direction "
                f"{self.direction_deg:.1f} deg apart, depth ratio {self.depth_ratio:.2f}")


def degrees_of_freedom(n: int) -> int:
    """Residual degrees of freedom of two-view bundle adjustment of n points (at least 1)."""
    return max(n - 5, 1)


def model_degrees_of_freedom(n: int, unknown: int) -> int:
    """Residual degrees of freedom of the model-based refinement (at least 1): 4n pixel
    residuals of n points in two views; 12 pose unknowns and 3 per point not modeled."""
    return max(4 * n - 12 - 3 * unknown, 1)


def rms_px(cost: float, n: int) -> float:
    """RMS pixel residual of a cost C (sum of squares over the 4n residuals of n points in two
    views)."""
    return float(np.sqrt(cost / (4 * n)))


def effective_variance(noise_px: float, best_cost: float, n: int, dof: int | None = None) -> float:
    """sigma_eff^2 = max(noise_px^2, C_best / dof), px^2 (a tiny floor for exact data); dof is
    the two-view n - 5 unless given."""
    return max(noise_px ** 2, best_cost / (dof or degrees_of_freedom(n)), 1e-12)


def rejection_threshold_px2(noise_px: float, best_cost: float, n: int, dof: int | None = None) -> float:
    """Largest cost excess over the best (px^2) at which a hypothesis is not rejected; dof is
    the two-view n - 5 unless given (model_degrees_of_freedom for the model-based estimate)."""
    dof = dof or degrees_of_freedom(n)
    return float(effective_variance(noise_px, best_cost, n, dof) * chi2.ppf(CONFIDENCE, dof))


def level_in_words(noise_px: float) -> str:
    """The test in words, for the ambiguity sentences."""
    return f"{CONFIDENCE:.0%} chi-square test at noise_px = {noise_px:g}"


def competing_poses_sentence(count: int, noise_px: float, other_rms: float, best_rms: float,
                             diff: PoseDifference) -> str:
    """The ambiguity sentence for `count` other minima within the test, the nearest distinct
    one at other_rms (px RMS) differing by diff."""
    return (f"ambiguous pose: {count} other pose(s) explain the points within the noise "
            f"({level_in_words(noise_px)}; {other_rms:.2f} vs {best_rms:.2f} px RMS), the nearest "
            f"with {diff.describe()}")


def uncovered_minimum_sentence(noise_px: float, other_rms: float, best_rms: float, diff: PoseDifference,
                               region: PoseDifference) -> str:
    """The ambiguity sentence for a minimum within the test that is not distinct but lies beyond
    the best minimum's confidence region (which the uncertainty of the certificate is)."""
    return (f"ambiguous pose: another pose explains the points within the noise ({level_in_words(noise_px)}; "
            f"{other_rms:.2g} vs {best_rms:.2g} px RMS) with {diff.describe()}, beyond the best pose's "
            f"linearized confidence region (half-widths: rotation {region.rotation_deg:.2g} deg, translation "
            f"direction {region.direction_deg:.2g} deg, depth {100 * (region.depth_ratio - 1):.2g} %), so the "
            "error model of the certificate would not cover it")


def difference(R1: np.ndarray, t1: np.ndarray, z1: np.ndarray, R2: np.ndarray, t2: np.ndarray,
               z2: np.ndarray) -> PoseDifference:
    """How pose 2 (initial camera axes R2, center t2 in F_des, point depths z2) differs from
    pose 1."""
    angle = np.degrees(np.arccos(np.clip((np.trace(R1.T @ R2) - 1) / 2, -1.0, 1.0)))
    u1, u2 = t1 / np.linalg.norm(t1), t2 / np.linalg.norm(t2)
    direction = np.degrees(np.arccos(np.clip(u1 @ u2, -1.0, 1.0)))
    return PoseDifference(float(angle), float(direction), float(np.median(z2 / z1)))


def confidence_difference(jacobian: np.ndarray, t_basis: np.ndarray, X: np.ndarray, variance_px2: float,
                          scale_pair: tuple[int, int] | None) -> PoseDifference:
    """Largest difference from the refined pose within its linearized confidence region.

    Args:
        jacobian: (4n, 3n + 5) Jacobian of the pixel residuals with respect to (rotation,
            translation-direction offsets, log depths, ray offsets) at the refined pose
            (hypotheses.bundle_adjust).
        t_basis: (3, 2) orthonormal basis of the plane orthogonal to the unit translation.
        X: (n, 3) points in F_des (normalized unit).
        variance_px2: sigma_eff^2 (effective_variance); each half-width is that of the
            quantity's own CONFIDENCE interval (chi-square with one degree of freedom).
        scale_pair: the problem's scale points (the depth is then relative to their distance).

    Returns:
        The half-widths of the region as a PoseDifference (depth ratio exp of the half-width).
    """
    n = len(X)
    cov = variance_px2 * chi2.ppf(CONFIDENCE, 1) * np.linalg.pinv(jacobian.T @ jacobian, rcond=1e-10)
    rotation = np.sqrt(max(np.linalg.eigvalsh(cov[:3, :3])[-1], 0.0))
    direction = np.sqrt(max(np.linalg.eigvalsh(cov[3:5, 3:5])[-1], 0.0))
    g = np.zeros(3 * n + 5)
    g[5:5 + n] = 1.0 / n
    if scale_pair is not None:
        i, j = scale_pair
        delta = X[i] - X[j]
        norm2 = delta @ delta
        g[5 + i] -= X[i] @ delta / norm2
        g[5 + j] += X[j] @ delta / norm2
        g[5 + n + 2 * i:7 + n + 2 * i] -= X[i, 2] * delta[:2] / norm2
        g[5 + n + 2 * j:7 + n + 2 * j] += X[j, 2] * delta[:2] / norm2
    depth = np.sqrt(max(g @ cov @ g, 0.0))
    return PoseDifference(float(np.degrees(min(rotation, np.pi))), float(np.degrees(min(direction, np.pi))),
                          float(np.exp(depth)))
