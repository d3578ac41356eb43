"""Two-view pose hypotheses and their refinement by bundle adjustment (paper §3.3).

Every pose is (R, t) with x_ini = R x_des + t, ||t|| = 1, in the desired camera frame. The
starts are every physically distinct solution the data suggest: all essential matrices of
OpenCV's normalized eight-point, five-point RANSAC (three thresholds) and LMedS estimators (the
five-point solver returns up to ten per sample; LMedS except with 6 to 9 points) and, with 6 to 9
points, the best-fitting solutions of every five-point subset, each with its four decompositions (so the twisted-pair
partner too), every homography decomposition, and, for the best refined poses,
their bas-relief partners (the relief reflected about its median depth) and depth-stretched
variants (relief x 0.5 and x 2, whole depth x 0.5 and x 2), posed by PnP. Each start is refined
by minimizing the pixel reprojection error of all points in both views; refined poses that keep
every point in front of both cameras are kept, the same minimum reached twice only once.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import leastsq

from vsplan.estimation.bundle import BlockArrow, levenberg_marquardt

#: Refined poses closer than this (rotation and translation direction, degrees) and with depths
#: within DUPLICATE_DEPTH (relative) are the same minimum.
DUPLICATE_DEG = 0.05
DUPLICATE_DEPTH = 1e-3
#: Eight-point estimate taken as the data's only essential matrix (essential_matrices): Sampson
#: distance (normalized units: 1e-6 is 1e-3 px at a focal length of 1000) and the ratio of the
#: eight-point system's ninth singular value to its eighth.
EXACT_EPIPOLAR = 1e-6
EXACT_NULL_SPACE = 1e-6
#: Up to this many points, every five-point subset is solved (essential_matrices) and the
#: SUBSET_STARTS distinct solutions that fit every point best are started from too (nine points:
#: 126 subsets, about 19 ms). Solutions (unit Frobenius norm, either sign) closer than
#: SUBSET_DISTINCT are one start: the same solution from other subsets differs by round-off
#: (noise-free) or by the noise, about 1e-3 (a few hundredths of a degree of pose).
SUBSET_MAX_POINTS = 9
SUBSET_STARTS = 4
SUBSET_DISTINCT = 1e-2
#: Relief and whole-depth factors of the partner starts built from a refined pose.
RELIEF_FACTORS = (-1.0, 0.5, 2.0)
DEPTH_FACTORS = (0.5, 2.0)
#: Number of best refined poses whose partners are tried.
PARTNER_SOURCES = 2
#: Residual evaluations allowed per refinement.
MAX_EVALUATIONS = 200
#: Relative tolerance of the refinement's stopping tests (MINPACK's ftol, xtol and gtol).
TOLERANCE = 1e-12
#: From this many points on, refinements use the Schur-complement Levenberg-Marquardt
#: (vsplan.estimation.bundle, O(n) per step) instead of MINPACK's dense lmder (O(n^3) per step),
#: which is faster below it (median estimate() on random scenes, lmder against Schur: 25 against
#: 32 ms at 16 points, 31 against 33 ms at 20, 71 against 60 ms at 24).
SCHUR_MIN_POINTS = 20
#: Log depths are clipped to +-LOG_DEPTH_MAX (depth e^12 = 1.6e5 times the baseline): beyond the
#: clip the residuals no longer depend on that depth, so an accepted iterate there has lost the
#: point to infinity. Such a refinement stops at once and gives no candidate: run to the end it
#: would be refused all the same (a depth above 1e5), since nothing in the cost draws the point
#: back from where the cost is flat in it (the saved sweep of scripts/benchmark_estimation.py
#: gives the same verdicts either way).
LOG_DEPTH_MAX = 12.0


@dataclass(frozen=True)
class Candidate:
    """A refined pose: x_ini = R x_des + t (||t|| = 1), depths along the desired rays.

    Attributes:
        R: (3, 3) rotation from the desired to the initial camera frame.
        t: (3,) unit translation, desired to initial camera frame.
        X: (n, 3) object points in the desired camera frame F_des (normalized unit).
        cost: sum of squared pixel reprojection errors in both views, px^2.
        jacobian: (4n, 3n + 5) Jacobian of the residuals (px) with respect to (rotation,
            translation-direction offsets (plane orthogonal to t, basis `t_basis`), log depths,
            ray offsets) at the refined pose, for the covariance.
        t_basis: (3, 2) orthonormal basis of the plane orthogonal to t.
        source: where the start came from ("essential", "homography", "partner").
    """

    R: np.ndarray
    t: np.ndarray
    X: np.ndarray
    cost: float
    jacobian: np.ndarray
    source: str
    t_basis: np.ndarray

    @property
    def depths(self) -> np.ndarray:
        """(n,) depths of the points along the desired optical axis."""
        return self.X[:, 2]


@dataclass(frozen=True)
class LostPoint:
    """A refinement stopped because it sent a point to infinity (LOG_DEPTH_MAX).

    Attributes:
        cost: sum of squared pixel reprojection errors of both views at that iterate, px^2.
        point: the index of the point sent farthest.
    """

    cost: float
    point: int


def refined_candidates(x_des: np.ndarray, x_ini: np.ndarray, K: np.ndarray,
                       sources: tuple[str, ...], H_norm: np.ndarray | None,
                       lost: list[LostPoint] | None = None, noise_free: bool = False) -> list[Candidate]:
    """All distinct refined poses, best (smallest cost) first.

    With noise-free data (`noise_free`: the problem states noise_px = 0) whose essential matrix
    is unique and fits every point to round-off (unique_exact_essential), only its four
    decompositions are refined. At zero noise the ambiguity test keeps a rival only if it fits
    within about 1 + chi^2 / dof times the exact pose's round-off cost, so its essential matrix
    would nearly solve the eight-point system; but every unit vector at a distance e from that
    system's null vector leaves an algebraic residual of at least s_8 e, and s_9 < 1e-6 s_8 puts
    that far beyond round-off for any pose the tolerances call distinct (docs/method.md). When
    none of the four keeps every point in front, every start is refined as usual.

    Args:
        x_des, x_ini: (n, 2) normalized image coordinates K_hat^-1 p of both views.
        K: (3, 3) K_hat (its focal lengths turn normalized residuals into pixels).
        sources: "essential" and/or "homography": which starts to use.
        H_norm: (3, 3) homography x_ini ~ H x_des in normalized coordinates, or None.
        lost: where the refinements that send a point to infinity are recorded, when given.
        noise_free: whether the problem states noise-free points (noise_px = 0).
    """
    if noise_free and "essential" in sources:
        E = unique_exact_essential(x_des, x_ini)
        found = [] if E is None else _refine_all([(R, t, "essential") for R, t in decompositions(E)],
                                                 x_des, x_ini, K, [], None)
        if found:  # else the whole search below refines these four again and records their losses
            return found
    starts = []
    if "essential" in sources:
        starts += [(R, t, "essential") for R, t in essential_starts(x_des, x_ini)]
    if "homography" in sources and H_norm is not None:
        starts += [(R, t, "homography") for R, t in homography_starts(H_norm)]
    found = _refine_all(starts, x_des, x_ini, K, [], lost)
    for c in list(found[:PARTNER_SOURCES]):
        _refine_all([(R, t, "partner") for R, t in partner_starts(c, x_des, x_ini)],
                    x_des, x_ini, K, found, lost)
    return sorted(found, key=lambda c: c.cost)


def _refine_all(starts, x_des, x_ini, K, found: list[Candidate], lost: list[LostPoint] | None) -> list[Candidate]:
    tried: list[tuple[np.ndarray, np.ndarray]] = []
    for R, t, source in starts:
        if any(_same_pose(R, t, R2, t2, 1e-3) for R2, t2 in tried):
            continue
        tried.append((R, t))
        c = bundle_adjust(R, t, x_des, x_ini, K, source, known=found, lost=lost)
        if c is not None and not any(_same_minimum(c, other) for other in found):
            found.append(c)
        found.sort(key=lambda c: c.cost)
    return found


def _same_pose(R1, t1, R2, t2, tol_deg: float) -> bool:
    cos_tol = np.cos(np.radians(tol_deg))  # angles below tol_deg: cosines above cos_tol
    return float(t1 @ t2) > cos_tol and (float(np.sum(R1 * R2)) - 1) / 2 > cos_tol


def _same_minimum(a: Candidate, b: Candidate) -> bool:
    return _near_minimum(a.R, a.t, a.depths, b)


def _near_minimum(R, t, depths, c: Candidate) -> bool:
    """Whether the pose (R, t) and depths are within the duplicate tolerances of candidate c."""
    return (_same_pose(R, t, c.R, c.t, DUPLICATE_DEG)
            and np.max(np.abs(np.log(depths / c.depths))) < DUPLICATE_DEPTH)


def essential_starts(x_des: np.ndarray, x_ini: np.ndarray):
    """(R, t) of every essential-matrix solution and each of its four decompositions."""
    for E in essential_matrices(x_des, x_ini):
        yield from decompositions(E)


def decompositions(E: np.ndarray):
    """The four (R, t) of an essential matrix (OpenCV's decomposition; unit t)."""
    R1, R2, t = cv2.decomposeEssentialMat(E)
    t = t.ravel() / np.linalg.norm(t)
    for R in (R1, R2):
        for sign in (1.0, -1.0):
            yield R, sign * t


def essential_matrices(x_des: np.ndarray, x_ini: np.ndarray) -> list[np.ndarray]:
    """Essential matrices of the normalized eight-point estimate (n >= 8), five-point RANSAC
    (thresholds 1, 4 and 10 px at unit focal length 1/1000) and LMedS (not with 6 to
    SUBSET_MAX_POINTS points), every solution of each.

    The widest consensus is for K_hat's error, not the noise: focal lengths 5 % off move the
    epipolar lines of widely separated views by pixels, and the tighter thresholds then keep a
    wrong consensus of most points. Seen on a random 12-point scene (tests/test_estimation_refusals.py):
    every tighter start was 88-101 deg off and no pose kept every point in front, while the
    10 px consensus starts 10 deg from the truth.

    OpenCV's RANSAC and LMedS draw their samples from a generator of their own with a fixed seed
    (not the global one that cv2.setRNGSeed sets): the same points in the same order give the
    same matrices in any process. Another order draws other samples
    (scripts/check_sampling_seeds.py measures what that changes).

    When the eight-point estimate is the only essential matrix of the data (every point on its
    epipolar lines to round-off, EXACT_EPIPOLAR, and the linear system of n >= 9 points has a
    null space of dimension one to round-off, EXACT_NULL_SPACE) the sampling estimators are not
    run: every sample's solutions include that matrix and every point is its inlier, so each
    would return it again (or a matrix within round-off of it), whose starts are skipped as the
    same start or refine to the same minima.

    With 6 to SUBSET_MAX_POINTS points the samplers cannot tell a sample's solutions apart:
    LMedS's median error is that of a point of the sample itself (five of at most nine), which
    every solution of the sample fits exactly, and RANSAC's consensus ties between the solutions
    that fit the few other points within the threshold. So the best-fitting solutions of every
    five-point subset (subset_essentials) are added: on random_scene(6, 1032), noise-free, the
    samplers' four matrices all missed the truth and the estimate kept a pose 147 deg off that
    fits at 0.003 px RMS (tests/test_estimation.py); on the nine points of the paper's Fig. 2
    (fig2_montecarlo_paper, 1000 noise seeds) the subsets put 7 more estimates on the right
    branch and none on the wrong one (docs/batch.md). LMedS is then not run: its pick is one
    solution of one subset, chosen by round-off (without it the same 1000 seeds, and the 1000
    of fig2_montecarlo_low_noise, give the same outcomes and depth ratios; docs/benchmarks.md).
    """
    found = []
    if len(x_des) >= 8:
        E = eight_point_essential(x_des, x_ini)
        if E is not None:
            found.append(E)
            if _unique_and_exact(E, x_des, x_ini):
                return found
    subsets = 5 < len(x_des) <= SUBSET_MAX_POINTS
    if subsets:
        found += subset_essentials(x_des, x_ini, SUBSET_STARTS)
    for method, threshold in ((cv2.RANSAC, 1e-3), (cv2.RANSAC, 4e-3), (cv2.RANSAC, 1e-2), (cv2.LMEDS, 1e-3)):
        if method == cv2.LMEDS and subsets:  # its pick is one sample's solution, chosen by round-off
            continue
        E, _ = cv2.findEssentialMat(x_des, x_ini, np.eye(3), method=method, prob=0.999,
                                    threshold=threshold, maxIters=1000)
        if E is None:
            continue
        found += [E[k:k + 3] for k in range(0, E.shape[0] - 2, 3) if np.all(np.isfinite(E[k:k + 3]))]
    return found


def subset_essentials(x_des: np.ndarray, x_ini: np.ndarray, count: int) -> list[np.ndarray]:
    """The `count` distinct essential matrices (unit Frobenius norm; SUBSET_DISTINCT apart) that
    fit every point best (sum of squared Sampson distances) among every solution of every
    five-point subset (OpenCV's five-point solver, which returns every solution of a minimal
    sample)."""
    solutions = []
    for subset in itertools.combinations(range(len(x_des)), 5):
        rows = list(subset)
        E, _ = cv2.findEssentialMat(x_des[rows], x_ini[rows], np.eye(3), method=cv2.RANSAC, threshold=1e-3)
        if E is not None:
            solutions.append(E.reshape(-1, 3, 3))
    if not solutions:
        return []
    E = np.concatenate(solutions)
    E = E[np.all(np.isfinite(E), axis=(1, 2))]
    E /= np.linalg.norm(E, axis=(1, 2))[:, None, None]
    kept: list[np.ndarray] = []
    for k in np.argsort(np.sum(sampson_distances(E, x_des, x_ini), axis=-1)):
        if not any(min(np.linalg.norm(E[k] - F), np.linalg.norm(E[k] + F)) < SUBSET_DISTINCT for F in kept):
            kept.append(E[k])
        if len(kept) == count:
            break
    return kept


def sampson_distances(E: np.ndarray, x_des: np.ndarray, x_ini: np.ndarray) -> np.ndarray:
    """(..., n) squared Sampson distances of the correspondences x_ini ~ E x_des (normalized
    units) for each essential matrix of E (..., 3, 3)."""
    a = np.column_stack([x_des, np.ones(len(x_des))])
    b = np.column_stack([x_ini, np.ones(len(x_ini))])
    Ea, Etb = a @ np.swapaxes(E, -1, -2), b @ E  # (..., n, 3): rows E a_k and E' b_k
    return (np.sum(b * Ea, axis=-1) ** 2
            / (Ea[..., 0] ** 2 + Ea[..., 1] ** 2 + Etb[..., 0] ** 2 + Etb[..., 1] ** 2))


def eight_point_essential(x_des: np.ndarray, x_ini: np.ndarray) -> np.ndarray | None:
    """OpenCV's normalized eight-point estimate (n >= 8) projected onto the essential matrices
    (singular values 1, 1, 0), or None."""
    F, _ = cv2.findFundamentalMat(x_des, x_ini, cv2.FM_8POINT)
    if F is None or F.shape != (3, 3) or not np.all(np.isfinite(F)):
        return None
    U, _, Vt = np.linalg.svd(F)
    return U @ np.diag([1.0, 1.0, 0.0]) @ Vt


def unique_exact_essential(x_des: np.ndarray, x_ini: np.ndarray) -> np.ndarray | None:
    """The data's essential matrix when it is unique and exact (_unique_and_exact), else None."""
    if len(x_des) < 9:
        return None
    E = eight_point_essential(x_des, x_ini)
    return E if E is not None and _unique_and_exact(E, x_des, x_ini) else None


def _unique_and_exact(E: np.ndarray, x_des: np.ndarray, x_ini: np.ndarray) -> bool:
    """Whether E fits every correspondence (Sampson distance below EXACT_EPIPOLAR, normalized
    units) and no other matrix does (n >= 9, the eight-point system's ninth singular value
    below EXACT_NULL_SPACE times its eighth)."""
    if len(x_des) < 9:
        return False
    a = np.column_stack([x_des, np.ones(len(x_des))])
    b = np.column_stack([x_ini, np.ones(len(x_ini))])
    A = (b[:, :, None] * a[:, None, :]).reshape(len(a), 9)
    s = np.linalg.svd(A, compute_uv=False)
    sampson = sampson_distances(E, x_des, x_ini)
    return bool(s[8] < EXACT_NULL_SPACE * s[7] and np.all(np.sqrt(sampson) < EXACT_EPIPOLAR))


def homography_starts(H_norm: np.ndarray):
    """(R, t) of every decomposition of the normalized homography with a non-zero translation."""
    _, rotations, translations, _ = cv2.decomposeHomographyMat(H_norm, np.eye(3))
    for R, t in zip(rotations, translations):
        t = t.ravel()
        if np.linalg.norm(t) > 1e-9:
            yield R, t / np.linalg.norm(t)


def partner_starts(c: Candidate, x_des: np.ndarray, x_ini: np.ndarray):
    """Poses, by PnP, of the candidate's structure with its relief reflected (bas-relief
    partner) or stretched, and with its whole depth scaled."""
    X = c.X
    mid = np.median(c.depths)
    variants = [mid + f * (c.depths - mid) for f in RELIEF_FACTORS] + [f * c.depths for f in DEPTH_FACTORS]
    for depths in variants:
        if np.any(depths <= 1e-6 * mid):
            continue
        pose = pnp(X / c.depths[:, None] * depths[:, None], x_ini)
        if pose is not None and np.linalg.norm(pose[1]) > 1e-9:
            yield pose[0], pose[1] / np.linalg.norm(pose[1])


def pnp(X: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(R, t) with x ~ R X + t (normalized coordinates) by OpenCV's SQPnP, or None."""
    if len(X) < 3:
        return None
    ok, rvec, tvec = cv2.solvePnP(np.ascontiguousarray(X, float), np.ascontiguousarray(x, float),
                                  np.eye(3), None, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        return None
    return cv2.Rodrigues(rvec)[0], tvec.ravel()


def bundle_adjust(R: np.ndarray, t: np.ndarray, x_des: np.ndarray, x_ini: np.ndarray,
                  K: np.ndarray, source: str, known: list[Candidate] = (),
                  lost: list[LostPoint] | None = None) -> Candidate | None:
    """Refine (R, t, depths) by least squares on the pixel reprojection error of both views.

    Args:
        known: minima already found. A refinement whose accepted iterate comes within the
            duplicate tolerances (DUPLICATE_DEG, DUPLICATE_DEPTH) of one of them stops there:
            it has entered that converged minimum's neighborhood, where the descent ends in the
            minimum itself, which would then be dropped as the same minimum.
        lost: where a refinement that loses a point to infinity (LOG_DEPTH_MAX) records its cost
            there and the point (LostPoint), when given.

    Returns:
        The refined Candidate, or None when a point ends behind a camera (or at infinity) or the
        refinement reaches a known minimum.
    """
    depths = _depths(R, t, x_des, x_ini)
    if depths is None:
        return None

    n = len(x_des)
    model = _TwoViewResiduals(x_des, x_ini, np.array([K[0, 0], K[1, 1]]), t, known)
    x0 = np.concatenate([cv2.Rodrigues(R)[0].ravel(), np.zeros(2), np.log(depths), np.zeros(2 * n)])
    try:
        x, r = _least_squares(model, x0)
    except _KnownMinimum:
        return None
    except _AtInfinity as stop:
        if lost is not None:
            lost.append(LostPoint(float(np.sum(model.residuals(stop.params) ** 2)),
                                  int(np.argmax(stop.params[5:5 + n]))))
        return None
    Rk, tk, X = model.unpack(x)
    depth_ini = (X @ Rk.T + tk)[:, 2]
    if np.any(depth_ini <= 0) or not np.all(np.isfinite(x)) or np.any(X[:, 2] > 1e5):
        return None
    return Candidate(Rk, tk, X, float(r @ r), model.jacobian(x, left=True), source,
                     np.linalg.svd(tk.reshape(1, 3))[2][1:].T)


def _least_squares(model: _TwoViewResiduals, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, residuals) minimizing the model's residuals from x0: MINPACK's dense lmder below
    SCHUR_MIN_POINTS points, the Schur-complement Levenberg-Marquardt from there on."""
    if model.n < SCHUR_MIN_POINTS:  # lmder as scipy's least_squares(method="lm") calls it
        x, _, info, _, _ = leastsq(model.residuals, x0, Dfun=model.jacobian, full_output=True,
                                   ftol=TOLERANCE, xtol=TOLERANCE, gtol=TOLERANCE, maxfev=MAX_EVALUATIONS)
        return x, info["fvec"]
    return levenberg_marquardt(model.residuals, model.jacobian, x0, model.structure(), ftol=TOLERANCE,
                               xtol=TOLERANCE, gtol=TOLERANCE, max_evaluations=MAX_EVALUATIONS)


class _AtInfinity(Exception):
    """An accepted iterate put a point beyond the largest depth (log depth above LOG_DEPTH_MAX).

    Attributes:
        params: that iterate's parameters.
    """

    def __init__(self, params: np.ndarray):
        super().__init__()
        self.params = np.array(params, float)


class _KnownMinimum(Exception):
    """An accepted iterate came within the duplicate tolerances of a minimum already found."""


class _TwoViewResiduals:
    """Pixel residuals of both views and their Jacobian, parameters (rotation vector of R,
    translation offset from t0 in the plane orthogonal to it (then normalized to unit length),
    log depths, desired-ray offsets): 3n + 5, as many as the problem has unknowns.

    The pose and points of the last parameters are kept: least squares asks for the Jacobian
    at the point whose residuals it has just evaluated. Only the Jacobian's non-zeros are
    computed (per initial-view row: three rotation, two translation columns, the point's log
    depth and its two ray offsets; the ray-offset rows are constant), in one product per call,
    since MINPACK calls it once per iteration and its cost is numpy's per-call overhead."""

    def __init__(self, x_des: np.ndarray, x_ini: np.ndarray, f: np.ndarray, t0: np.ndarray,
                 known: list[Candidate] = ()):
        self.x_des, self.x_ini, self.f, self.t0, self.n = x_des, x_ini, f, t0, len(x_des)
        self.known = known
        if known:  # stacked for one vectorized duplicate test per Jacobian
            self._known_R = np.array([c.R for c in known]).reshape(len(known), 9)
            self._known_t = np.array([c.t for c in known])
            self._known_log_depths = np.log(np.array([c.depths for c in known]))
        self.basis = np.linalg.svd(t0.reshape(1, 3))[2][1:].T  # (3, 2), orthogonal to t0
        n = self.n
        k = np.arange(n)
        self._rays = np.ones((n, 3))
        self._f_rows = np.tile(f, n)  # (2n,) focal length of each residual row
        self._template = np.zeros((4 * n, 3 * n + 5))  # the ray-offset rows are constant
        self._template[2 * n + 2 * k, 5 + n + 2 * k] = f[0]
        self._template[2 * n + 2 * k + 1, 6 + n + 2 * k] = f[1]
        columns = np.empty((n, 8), int)  # the non-zero columns of point k's initial-view rows
        columns[:, :5] = np.arange(5)
        columns[:, 5], columns[:, 6], columns[:, 7] = 5 + k, 5 + n + 2 * k, 6 + n + 2 * k
        rows = 2 * k[:, None] + np.arange(2)  # (n, 2)
        self._nonzero = (rows[:, :, None], columns[:, None, :])
        self._factors = np.empty((n, 3, 8))  # dY/d(parameter) of the non-zeros, per point
        self._key, self._state = None, None
        self._jacobian_key, self._jacobian = None, None  # least squares asks for x0's twice

    def _evaluate(self, params):
        """(R, dR/dw arranged so that X dR is (n, 9) with entries (k, 3j + i) = (dR/dw_i X_k)_j,
        unnormalized t, unit t, X) at the parameters (cached)."""
        key = params.tobytes()
        if key != self._key:
            n = self.n
            R, dR = cv2.Rodrigues(params[:3])
            tt = self.t0 + self.basis @ params[3:5]
            d = np.exp(np.minimum(np.maximum(params[5:5 + n], -LOG_DEPTH_MAX), LOG_DEPTH_MAX))
            X = self._rays.copy()
            X[:, :2] = self.x_des + params[5 + n:].reshape(n, 2)
            X *= d[:, None]
            self._key, self._state = key, (R, dR.reshape(9, 3).T, tt, tt / np.sqrt(tt @ tt), X)
        return self._state

    def structure(self) -> BlockArrow:
        """Each point's rows (initial-view pixels, ray offsets) and columns (log depth, ray
        offsets) of the Jacobian after the five pose columns."""
        n, k = self.n, np.arange(self.n)
        rows = np.column_stack([2 * k, 2 * k + 1, 2 * n + 2 * k, 2 * n + 2 * k + 1])
        return BlockArrow(5, rows, np.column_stack([5 + k, 5 + n + 2 * k, 6 + n + 2 * k]))

    def unpack(self, params):
        R, _, _, t, X = self._evaluate(params)
        return R, t, X

    def residuals(self, params):
        R, _, _, t, X = self._evaluate(params)
        Y = X @ R.T + t
        r = np.empty(4 * self.n)
        with np.errstate(divide="ignore", invalid="ignore"):
            r[:2 * self.n] = ((Y[:, :2] / Y[:, 2:3] - self.x_ini) * self.f).ravel()
        r[2 * self.n:] = params[5 + self.n:] * self._f_rows
        return np.where(np.isfinite(r), r, 1e6)

    def jacobian(self, params, left: bool = False):
        """(4n, 3n + 5) Jacobian; with `left`, the rotation columns are with respect to a left
        perturbation exp([w]x) R (radians in the initial camera frame) instead."""
        n, f = self.n, self.f
        if not left and params[5:5 + n].max() > LOG_DEPTH_MAX:
            raise _AtInfinity(params)  # least squares asks for the Jacobian at accepted iterates only
        R, dR, tt, t, X = self._evaluate(params)
        if not left and self.known and self._near_known(R, t, X[:, 2]):
            raise _KnownMinimum
        if not left and self._jacobian_key == self._key:
            return self._jacobian.copy()
        RX = X @ R.T
        Y = RX + t
        z = np.where(np.abs(Y[:, 2]) > 1e-12, Y[:, 2], 1e-12)
        inverse = 1.0 / z
        dproj = np.zeros((n, 2, 3))  # d(pixel residual)/dY
        dproj[:, 0, 0], dproj[:, 1, 1] = f[0] * inverse, f[1] * inverse
        dproj[:, :, 2] = -f * Y[:, :2] * (inverse * inverse)[:, None]
        G = self._factors
        if left:  # -[RX]x
            G[:, :, :3] = 0.0
            G[:, 0, 1], G[:, 0, 2], G[:, 1, 2] = RX[:, 2], -RX[:, 1], RX[:, 0]
            G[:, 1, 0], G[:, 2, 0], G[:, 2, 1] = -RX[:, 2], RX[:, 1], -RX[:, 0]
        else:  # column i: (dR/dw_i) X
            G[:, :, :3] = (X @ dR).reshape(n, 3, 3).transpose(0, 2, 1)
        G[:, :, 3:5] = (self.basis - np.outer(t, t @ self.basis)) / np.sqrt(tt @ tt)
        G[:, :, 5] = RX
        G[:, :, 6:] = R[:, :2] * X[:, 2, None, None]
        J = self._template.copy()
        J[self._nonzero] = dproj @ G
        if not left:
            self._jacobian_key, self._jacobian = self._key, J
            return J.copy()
        return J

    def _near_known(self, R, t, depths) -> bool:
        """Whether (R, t, depths) is within the duplicate tolerances of a known minimum
        (_near_minimum of each, vectorized)."""
        cos_tol = np.cos(np.radians(DUPLICATE_DEG))
        near = (self._known_t @ t > cos_tol) & ((self._known_R @ R.ravel() - 1) / 2 > cos_tol)
        if not near.any():
            return False
        gap = np.max(np.abs(np.log(depths) - self._known_log_depths[near]), axis=1)
        return bool(np.any(gap < DUPLICATE_DEPTH))


def _depths(R, t, x_des, x_ini) -> np.ndarray | None:
    """Depths along the desired rays by linear triangulation; those behind replaced by the
    median depth magnitude (a start only). None when fewer than half of the points lie in
    front of both cameras (a start no refinement would rescue)."""
    X = cv2.triangulatePoints(np.hstack([np.eye(3), np.zeros((3, 1))]), np.hstack([R, t.reshape(3, 1)]),
                              x_des.T.astype(float), x_ini.T.astype(float))
    with np.errstate(divide="ignore", invalid="ignore"):
        depths = X[2] / X[3]
    if not np.all(np.isfinite(depths)):
        return None
    scale = np.median(np.abs(depths))
    depth_ini = (np.column_stack([x_des, np.ones(len(x_des))]) * depths[:, None]) @ R.T + t
    if scale <= 0 or np.mean((depths > 0) & (depth_ini[:, 2] > 0)) < 0.5:
        return None
    return np.where(depths > 1e-3 * scale, depths, scale)
