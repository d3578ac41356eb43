"""Dot detection and association: centroids of drawn dots, gating, lost-feature signal."""

import cv2
import numpy as np
from hypothesis import given, settings, strategies as st
from pydrake.common.value import AbstractValue
from pydrake.systems.sensors import ImageRgba8U

from vsplan.systems.features import DotFeatureTracker, associate_nearest, dark_blob_centroids

SHIFT = 4  # cv2 sub-pixel drawing: coordinates in 1/16 px


def _draw(centers_px, radius_px=6.0, size=(640, 480)):
    """White image with dark anti-aliased discs centered at Drake-convention pixel coordinates."""
    w, h = size
    img = np.full((h, w, 4), 245, np.uint8)
    for u, v in centers_px:
        # Drake's pixel (i, j) has its center at (i + 0.5, j + 0.5); cv2's at (i, j).
        c = (int(round((u - 0.5) * 2 ** SHIFT)), int(round((v - 0.5) * 2 ** SHIFT)))
        cv2.circle(img, c, int(round(radius_px * 2 ** SHIFT)), (15, 15, 15, 255), -1,
                   cv2.LINE_AA, SHIFT)
    return img


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(30, 610), st.floats(30, 450)), min_size=1, max_size=6),
       st.floats(3.0, 12.0))
def test_centroids_of_drawn_discs(centers, radius):
    centers = np.array(centers)
    spread = np.linalg.norm(centers[:, None] - centers[None], axis=2) + 1e3 * np.eye(len(centers))
    if spread.min() < 4 * radius + 10:
        return  # overlapping discs are one blob by design
    found = dark_blob_centroids(_draw(centers, radius))
    assert len(found) == len(centers)
    features, ok = associate_nearest(centers, found, gate_px=3.0)
    assert ok.all()
    assert np.max(np.linalg.norm(features - centers, axis=1)) < 0.15


def test_large_dark_regions_and_slivers_are_not_dots():
    img = np.full((480, 640, 4), 240, np.uint8)
    img[100:300, 50:250] = 20          # a big shaded face
    img[350:353, 300:400] = 20         # a thin sliver
    assert len(dark_blob_centroids(img)) == 0


@settings(max_examples=30, deadline=None)
@given(st.permutations(list(range(5))), st.lists(st.floats(-3, 3), min_size=10, max_size=10))
def test_association_is_order_free_and_gated(perm, jitter):
    tracked = np.array([[100, 100], [200, 120], [300, 140], [400, 160], [500, 180]], float)
    moved = tracked + np.array(jitter).reshape(5, 2)
    features, ok = associate_nearest(tracked, moved[perm], gate_px=10.0)
    assert ok.all()
    np.testing.assert_allclose(features, moved)
    features, ok = associate_nearest(tracked, moved[perm][:3] + [50.0, 0.0], gate_px=10.0)
    assert not ok.any()
    np.testing.assert_allclose(features, tracked)


def test_tracker_follows_dots_and_signals_a_lost_one():
    centers = np.array([[100.5, 100.5], [300.25, 200.75], [500.0, 400.0]])
    tracker = DotFeatureTracker(centers, (640, 480), period_s=0.1, gate_px=15.0)
    context = tracker.CreateDefaultContext()
    values = context.get_mutable_discrete_state()

    def frame(points):
        image = ImageRgba8U(640, 480)
        image.mutable_data[:] = _draw(points)
        tracker.get_input_port().FixValue(context, AbstractValue.Make(image))
        tracker.CalcForcedDiscreteVariableUpdate(context, values)
        context.SetDiscreteState(values)

    moved = centers + [[4.0, -3.0], [-5.0, 2.0], [3.0, 3.0]]
    frame(moved)
    got = tracker.GetOutputPort("features").Eval(context).reshape(-1, 2)
    assert np.max(np.abs(got - moved)) < 0.15
    assert tracker.GetOutputPort("num_lost").Eval(context)[0] == 0
    frame(moved[:2] + [4.0, -3.0])   # the third dot disappears
    valid = tracker.GetOutputPort("valid").Eval(context)
    np.testing.assert_array_equal(valid, [1.0, 1.0, 0.0])
    assert tracker.GetOutputPort("num_lost").Eval(context)[0] == 1
    frame(moved + [8.0, -6.0])       # and comes back: re-acquired, still recorded as lost once
    np.testing.assert_array_equal(tracker.GetOutputPort("valid").Eval(context), [1, 1, 1])
    np.testing.assert_array_equal(tracker.GetOutputPort("ever_lost").Eval(context), [0, 0, 1])
