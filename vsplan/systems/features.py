"""Point features from color images: dark-dot centroids (OpenCV) and frame-to-frame association.

Pixel convention: Drake's, the same as the planner's: (u, v) = (column, row) with the center of
pixel (i, j) at (i + 0.5, j + 0.5), so that a point projected with d p = K X_C lands where the
renderer draws it. OpenCV's centroids (pixel centers at integers) are shifted by +0.5.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem
from pydrake.systems.sensors import ImageRgba8U
from scipy.optimize import linear_sum_assignment

#: Offset from OpenCV pixel indices to Drake/planner pixel coordinates, pixels.
PIXEL_CENTER_OFFSET = 0.5
#: Default camera frame rate of the feature sources (DotFeatureTracker, PinholeFeatureSensor), Hz.
FRAME_RATE_HZ = 30.0
#: Standard deviation of a full-resolution rendered dot's centroid about its true projection,
#: pixels: measured around fig2's desired pose, 0.12 px on average and 0.30 px at most
#: (docs/simulation.md). The simulator tells the planner this noise for taught rendered views.
RENDERED_CENTROID_NOISE_PX = 0.15
#: Default association gate of the tracker, pixels.
GATE_PX = 25.0
#: Default largest distance of a feature from the motion of the others, pixels (a swap of two
#: dots is farther: their distance apart).
CONSISTENCY_PX = 4.0
#: Cost of a pair outside the gate, in gates beyond its distance (such pairs are dropped).
GATE_COST_FACTOR = 1e3


@dataclass(frozen=True)
class BlobParams:
    """Parameters of the dark-dot detector.

    Attributes:
        contrast: minimum darkness of a dot below its local background (black-hat), grey levels.
        kernel_px: size of the black-hat structuring element, pixels; must exceed a dot's diameter.
        min_area_px: smallest accepted blob, pixels.
        max_area_px: largest accepted blob, pixels.
        max_elongation: largest accepted ratio of the blob's principal axes (rejects slivers).
        min_fill: smallest accepted ratio of blob area to its bounding-box area.
        max_chroma: largest accepted chroma of a blob (max - min of R, G, B, averaged over the
            blob weighted by darkness), grey levels: the dots are black (about 6 in the
            rendered images), the shaded limb of a colored obstacle is not (35 to 65).
    """

    contrast: float = 50.0
    kernel_px: int = 41
    min_area_px: int = 6
    max_area_px: int = 4000
    max_elongation: float = 4.0
    min_fill: float = 0.4
    max_chroma: float = 20.0


def window_around(points_px: np.ndarray, margin_px: float) -> tuple[float, float, float, float]:
    """(u_min, v_min, u_max, v_max): the bounding box of (n, 2) points grown by margin_px,
    pixels."""
    points_px = np.asarray(points_px, float).reshape(-1, 2)
    low, high = points_px.min(axis=0) - margin_px, points_px.max(axis=0) + margin_px
    return float(low[0]), float(low[1]), float(high[0]), float(high[1])


def dark_blob_centroids(rgb: np.ndarray, params: BlobParams = BlobParams(),
                        window_px: tuple[float, float, float, float] | None = None,
                        origin_px: tuple[int, int] = (0, 0)) -> np.ndarray:
    """Centroids of small dark blobs on a brighter background (the dice's dots).

    A blob is a dot when its area is within bounds, it fills enough of its bounding box, it is
    black rather than colored, it is not elongated and its centroid lies on it (a ring, such as
    the dark limb of a rendered sphere, or a crescent does not).

    Args:
        rgb: (h, w, 3 or 4) uint8 color image: the whole camera image, or the part of it whose
            first pixel is the whole image's pixel `origin_px` (WindowedColorCamera).
        params: detector parameters, pixels.
        window_px: (u_min, v_min, u_max, v_max) in the whole image's pixels: only this part is
            searched (window_around the predicted features), or None for all of `rgb`.
        origin_px: (u, v), integers: the whole image's pixel at rgb's first pixel.

    Returns:
        (m, 2) blob centroids (u, v) in the whole image's pixels, Drake's pixel convention,
        weighted by darkness (the image moments of cv2.moments; their second moments reject
        elongated blobs). The same blobs and centroids whether `rgb` is the whole image or a
        part holding the window.
    """
    ox, oy = (int(c) for c in origin_px)
    x0, y0, x1, y1 = 0, 0, rgb.shape[1], rgb.shape[0]
    if window_px is not None:
        x0, y0 = max(0, int(np.floor(window_px[0])) - ox), max(0, int(np.floor(window_px[1])) - oy)
        x1, y1 = min(x1, int(np.ceil(window_px[2])) - ox), min(y1, int(np.ceil(window_px[3])) - oy)
        if x1 <= x0 or y1 <= y0:
            return np.zeros((0, 2))
    code = cv2.COLOR_RGBA2GRAY if rgb.shape[2] == 4 else cv2.COLOR_RGB2GRAY
    crop = rgb[y0:y1, x0:x1]
    grey = cv2.cvtColor(crop, code)
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (params.kernel_px, params.kernel_px))
    darkness = cv2.morphologyEx(grey, cv2.MORPH_BLACKHAT, kernel)
    mask = (darkness > params.contrast).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    centroids = [c for k in range(1, count) if (c := _blob_centroid(
        darkness, crop, labels, stats[k], k, params)) is not None]
    return np.array(centroids, float).reshape(-1, 2) + [x0 + ox, y0 + oy]


def _blob_centroid(darkness: np.ndarray, rgb: np.ndarray, labels: np.ndarray, stat: np.ndarray,
                   k: int, params: BlobParams) -> np.ndarray | None:
    x, y, w, h, area = (int(v) for v in stat)
    if not params.min_area_px <= area <= params.max_area_px or area < params.min_fill * w * h:
        return None
    weights = np.where(labels[y:y + h, x:x + w] == k, darkness[y:y + h, x:x + w], 0).astype(float)
    m = cv2.moments(weights)
    box = rgb[y:y + h, x:x + w, :3].astype(int)
    chroma = box.max(axis=2) - box.min(axis=2)
    if np.sum(weights * chroma) > params.max_chroma * m["m00"]:
        return None  # dark but colored: an obstacle's shading, not a black dot
    mu = np.array([x + m["m10"] / m["m00"], y + m["m01"] / m["m00"]])
    # Second moments of the blob as unit pixels, not points (each adds 1/12 px^2 per axis): a
    # small dot seen obliquely is two pixels thin, and as points it looks a sliver.
    cov = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / m["m00"] + np.eye(2) / 12.0
    eig = np.linalg.eigvalsh(cov)
    if eig[0] <= 0 or np.sqrt(eig[1] / eig[0]) > params.max_elongation:
        return None
    if labels[int(round(mu[1])), int(round(mu[0]))] != k:
        return None  # a ring (the dark limb of a sphere) or a crescent: not a dot
    return mu + PIXEL_CENTER_OFFSET


def associate_optimal(predicted_px: np.ndarray, candidates_px: np.ndarray,
                      gate_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Optimal association of blobs to tracked features, with a gate.

    The assignment minimizes the sum of distances between the predictions and their blobs
    (scipy.optimize.linear_sum_assignment) over the pairs closer than `gate_px`; each blob
    serves at most one feature, and a feature with no blob inside its gate is not associated.

    Args:
        predicted_px: (n, 2) predicted feature positions, pixels.
        candidates_px: (m, 2) detected blob centroids, pixels.
        gate_px: largest accepted distance, pixels.

    Returns:
        features (n, 2): the associated centroid, or the prediction for a lost feature;
        found (n,) bool: whether feature i was associated.
    """
    n = len(predicted_px)
    features = np.array(predicted_px, float).reshape(n, 2)
    found = np.zeros(n, bool)
    candidates_px = np.asarray(candidates_px, float).reshape(-1, 2)
    if len(candidates_px) == 0 or n == 0:
        return features, found
    dist = np.linalg.norm(features[:, None, :] - candidates_px[None, :, :], axis=2)
    outside = dist > gate_px
    rows, cols = linear_sum_assignment(np.where(outside, GATE_COST_FACTOR * gate_px + dist, dist))
    keep = ~outside[rows, cols]
    features[rows[keep]] = candidates_px[cols[keep]]
    found[rows[keep]] = True
    return features, found


def inter_frame_motion(previous_px: np.ndarray, current_px: np.ndarray, found: np.ndarray,
                       tol_px: float) -> tuple[np.ndarray | None, np.ndarray]:
    """The image motion between two frames and the features that do not follow it.

    Fits a 2D similarity (rotation, uniform scale, translation) previous -> current to the
    associated features by least median of squares (cv2.estimateAffinePartial2D, LMEDS: right
    while fewer than half of them are wrong). Between two frames at 30 Hz the dots move nearly
    by a similarity (0.65 px at most off it on the Fig. 2 arm run); a feature whose association
    is more than tol_px off the motion of the others (two dots swapped, a blob of another dot or
    of an occluding sphere's limb taken) is *inconsistent*. A full affine map has too many
    degrees of freedom for this: with four dots on one diagonal of a rectangle of dots (its
    ends, its center, one near it), a wrong corner off that diagonal is explained exactly by an
    affine map that moves the error to the opposite corner.

    Args:
        previous_px: (n, 2) feature positions of the previous frame, pixels.
        current_px: (n, 2) associated positions in this frame, pixels.
        found: (n,) bool, the features associated in both frames.
        tol_px: largest accepted residual, pixels.

    Returns:
        The (2, 3) map (None with fewer than 4 associated features: nothing to check) and
        (n,) bool, the inconsistent features.
    """
    bad = np.zeros(len(found), bool)
    if int(np.sum(found)) < 4:
        return None, bad
    src = np.asarray(previous_px, np.float64)[found]
    dst = np.asarray(current_px, np.float64)[found]
    A, _ = cv2.estimateAffinePartial2D(src, dst, method=cv2.LMEDS)
    if A is None:
        return None, bad
    residual = np.linalg.norm(src @ A[:, :2].T + A[:, 2] - dst, axis=1)
    bad[np.flatnonzero(found)] = residual > tol_px
    return A, bad


def label_blobs(candidates_px: np.ndarray, expected_px: np.ndarray,
                gate_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Gives each expected point its blob (optimal assignment within the gate): the correspondence of a taught view.

    The paper assumes the correspondences between the views are known; the simulator labels the
    blobs of a taught image with the nearest (true) projection, then uses only the measured
    centroids. Same semantics as associate_optimal.
    """
    return associate_optimal(expected_px, candidates_px, gate_px)


class DotFeatureTracker(LeafSystem):
    """Tracks n dark dots in a color image at a fixed frame rate.

    Every `period` seconds the color image is read (this is when a connected RgbdSensor or
    WindowedColorCamera renders), dark blobs are detected (dark_blob_centroids, in the
    `search_window`: the window_around the predictions grown by the gate and the detector's
    kernel; the rest of the image is not searched, so a WindowedColorCamera fed that window
    renders only it, grown if need be to hold the principal point) and
    associated to the tracked features optimally around a constant-velocity prediction, with a
    gate (associate_optimal). The associations, re-acquisitions included, are then checked for
    geometric consistency (inter_frame_motion): a feature
    whose blob does not follow the motion of the others by `consistency_px` (two dots
    swapped, a neighbor's blob taken) is refused, not tracked. A feature with no blob inside the
    gate, or a refused one, is *lost*: its valid flag drops to 0 for that frame and its position
    moves with the others (the fitted motion; the prediction when there is none), so that it is
    re-acquired when its blob comes back inside the gate.
    Outputs depend only on the state (no direct feedthrough), so the tracker closes loops. A
    forced discrete update (CalcForcedDiscreteVariableUpdate) processes one frame on demand.

    .. pydrake_system::

        name: DotFeatureTracker
        input_ports:
        - color_image
        - image_origin
        output_ports:
        - features
        - valid
        - num_lost
        - ever_lost
        - search_window

    Ports:
        color_image: ImageRgba8U: the whole camera image, or a part of it holding the
            search window (WindowedColorCamera's color_image).
        image_origin: (2,) the whole image's pixel (u, v) at color_image's first pixel
            (WindowedColorCamera's origin); unconnected: (0, 0), a whole image.
        features: (2n,) tracked positions (u1, v1, u2, v2, ...), pixels.
        valid: (n,) 1.0 where feature i was found in the latest frame, else 0.0.
        num_lost: (1,) number of features not found in the latest frame.
        ever_lost: (n,) 1.0 for every feature that has been lost at least once (sticky).
        search_window: (4,) (u_min, v_min, u_max, v_max), pixels: where the next frame's dots
            are searched (from the state: the constant-velocity prediction).
    """

    def __init__(self, initial_features_px: np.ndarray, image_size: tuple[int, int],
                 period_s: float = 1.0 / FRAME_RATE_HZ, gate_px: float = GATE_PX,
                 blob_params: BlobParams = BlobParams(),
                 consistency_px: float = CONSISTENCY_PX):
        """Args:
            initial_features_px: (n, 2) features of the first view, pixels (the taught initial
                image), which fix the order of the features.
            image_size: (width, height) of the camera's whole image (the features' pixels).
            period_s: frame period, seconds (first frame at t = 0).
            gate_px: association gate, pixels.
            blob_params: dot detector parameters.
            consistency_px: largest distance of an association from the motion of the
                others, pixels (inter_frame_motion).
        """
        super().__init__()
        p0 = np.asarray(initial_features_px, float).reshape(-1, 2)
        self._n = len(p0)
        self._gate = float(gate_px)
        self._consistency = float(consistency_px)
        self._blob = blob_params
        width, height = self._image_size = tuple(image_size)
        self._image = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(width, height)))
        self._origin = self.DeclareVectorInputPort("image_origin", 2)
        self._features = self.DeclareDiscreteState(p0.ravel())
        self._previous = self.DeclareDiscreteState(p0.ravel())
        self._valid = self.DeclareDiscreteState(np.ones(self._n))
        self._ever_lost = self.DeclareDiscreteState(np.zeros(self._n))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)  # a frame on demand
        self.DeclareStateOutputPort("features", self._features)
        self.DeclareStateOutputPort("valid", self._valid)
        self.DeclareVectorOutputPort("num_lost", 1, self._calc_num_lost,
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("ever_lost", self._ever_lost)
        self.DeclareVectorOutputPort("search_window", 4, self._calc_search_window,
                                     prerequisites_of_calc={self.xd_ticket()})

    @property
    def num_features(self) -> int:
        """Number of tracked features n."""
        return self._n

    def set_features(self, context: Context, features_px: np.ndarray,
                     previous_px: np.ndarray | None = None) -> None:
        """Resets the tracked features to (n, 2) pixels, all valid; the velocity prediction is
        features - previous_px (zero by default)."""
        flat = np.asarray(features_px, float).ravel()
        context.SetDiscreteState(self._features, flat)
        context.SetDiscreteState(self._previous, flat if previous_px is None
                                 else np.asarray(previous_px, float).ravel())
        context.SetDiscreteState(self._valid, np.ones(self._n))
        context.SetDiscreteState(self._ever_lost, np.zeros(self._n))

    def _prediction(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(current, predicted) (n, 2) features, pixels: the state's features and their
        constant-velocity prediction for the next frame (the valid ones; the others stay)."""
        current = context.get_discrete_state(self._features).value().reshape(-1, 2)
        previous = context.get_discrete_state(self._previous).value().reshape(-1, 2)
        valid = context.get_discrete_state(self._valid).value() > 0.5
        return current, current + np.where(valid[:, None], current - previous, 0.0)

    def _search_window(self, predicted: np.ndarray) -> tuple[float, float, float, float]:
        return window_around(predicted, self._gate + self._blob.kernel_px)

    def _calc_search_window(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._search_window(self._prediction(context)[1]))

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        current, predicted = self._prediction(context)
        image = self._image.Eval(context)
        origin = self._origin.Eval(context) if self._origin.HasValue(context) else (0, 0)
        blobs = dark_blob_centroids(image.data, self._blob, self._search_window(predicted),
                                    tuple(int(round(c)) for c in origin))
        features, found = associate_optimal(predicted, blobs, self._gate)
        motion, inconsistent = inter_frame_motion(current, features, found, self._consistency)
        found &= ~inconsistent
        if motion is not None:  # the features not measured move with the others
            moved = current @ motion[:, :2].T + motion[:, 2]
            features = np.where(found[:, None], features, moved)
        else:
            features = np.where(found[:, None], features, predicted)
        ever = np.maximum(context.get_discrete_state(self._ever_lost).value(), ~found)
        discrete_state.set_value(self._previous, current.ravel())
        discrete_state.set_value(self._features, features.ravel())
        discrete_state.set_value(self._valid, found.astype(float))
        discrete_state.set_value(self._ever_lost, ever.astype(float))

    def _calc_num_lost(self, context: Context, output: BasicVector) -> None:
        valid = context.get_discrete_state(self._valid).value()
        output.SetFromVector([float(self._n - np.sum(valid > 0.5))])
