"""The estimate the planner receives (paper §3.3) and its warning codes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vsplan.estimation.uncertainty import Linearization, Uncertainty
from vsplan.geometry import project

#: Warning codes of `Estimate.warnings` (each also explained in words in `assumptions`).
AMBIGUOUS_POSE = "ambiguous_pose"
POOR_FIT = "poor_fit"
ZERO_PARALLAX = "zero_parallax"
SCALE_UNUSED = "scale_unused"
#: Reprojection error (RMS, pixels) above which the estimate is flagged as a poor fit.
POOR_FIT_PX = 5.0


@dataclass(frozen=True)
class Estimate:
    """Estimated geometry of the two views, in F_des.

    Attributes:
        R_ini: (3, 3) initial camera axes in F_des.
        t_ini: (3,) initial camera center in F_des (problem units).
        points_D: (n, 3) object points in F_des (problem units).
        method: "essential", "homography", "rotation" (zero parallax) or "model" (PnP on the
            problem's model points).
        reason: why this method was chosen, one sentence.
        units: "m" when a scale (or a model) was given and used, else "normalized".
        reprojection_rms_px: RMS reprojection error of the estimate in both views, pixels.
        homography_rms_px: RMS symmetric transfer error of the best homography, pixels.
        assumptions: what had to be assumed and what to beware of, in words (zero parallax:
            unit depths, translation held; an ambiguous pose; a poor fit).
        warnings: codes for the same, for programs: AMBIGUOUS_POSE ("ambiguous_pose"),
            POOR_FIT ("poor_fit"), ZERO_PARALLAX ("zero_parallax"), SCALE_UNUSED
            ("scale_unused").
        ambiguity: None when the data single out one pose; else one sentence saying how the
            poses that explain the data within the noise differ (the planner's `ambiguous`
            verdict, docs/method.md).
        candidates: number of distinct refined pose hypotheses compared.
        uncertainty: the linearized 99 % uncertainty of the estimate (scale range, rotation,
            direction, image bound; vsplan.estimation.uncertainty).
        linearization: the error model it came from (None without parallax), for quantities
            that also depend on the plan (vsplan.path_deviation).
    """

    R_ini: np.ndarray
    t_ini: np.ndarray
    points_D: np.ndarray
    method: str
    reason: str
    units: str
    reprojection_rms_px: float
    homography_rms_px: float
    assumptions: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    ambiguity: str | None = None
    candidates: int = 1
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    linearization: Linearization | None = field(default=None, compare=False, repr=False)


def reprojection_rms(K: np.ndarray, R_ini: np.ndarray, t_ini: np.ndarray, points: np.ndarray,
                     p_ini: np.ndarray, p_des: np.ndarray) -> float:
    """RMS reprojection error of an estimate over both views, pixels."""
    e_ini = project(K, R_ini, t_ini, points)[0] - p_ini
    e_des = project(K, np.eye(3), np.zeros(3), points)[0] - p_des
    return float(np.sqrt(np.mean(np.concatenate([np.sum(e_ini ** 2, 1), np.sum(e_des ** 2, 1)]))))
