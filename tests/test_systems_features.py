"""Dot detection and association: centroids of drawn dots, gating, lost-feature signal."""

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.common.value import AbstractValue
from pydrake.systems.sensors import ImageRgba8U

from vsplan.systems.features import (
    DotFeatureTracker,
    associate_optimal,
    dark_blob_centroids,
    inter_frame_motion,
    window_around,
)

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
    features, ok = associate_optimal(centers, found, gate_px=3.0)
    assert ok.all()
    assert np.max(np.linalg.norm(features - centers, axis=1)) < 0.15


def test_large_dark_regions_and_slivers_are_not_dots():
    img = np.full((480, 640, 4), 240, np.uint8)
    img[100:300, 50:250] = 20          # a big shaded face
    img[350:353, 300:400] = 20         # a thin sliver
    assert len(dark_blob_centroids(img)) == 0


def test_a_dot_two_pixels_thin_is_a_dot():
    # The darkness of dot 8 in a 0.7-scale render of fig2_arm_obstacle_moved's run 1 (t = 5.23
    # s): 8 + 8 pixels above the contrast, elongation 4.37 as points (the 4.0 limit lost it for
    # a frame), 3.79 as unit pixels.
    darkness = np.array([[23, 126, 154, 178, 202, 202, 178, 154, 118],
                         [90, 154, 178, 202, 202, 178, 154, 126, 23]])
    img = np.full((480, 640, 4), 240, np.uint8)
    img[200:202, 300:309, :3] = (240 - darkness)[..., None]
    found = dark_blob_centroids(img)
    assert len(found) == 1
    mask = darkness > 50
    rows, cols = np.nonzero(mask)
    weights = darkness[mask].astype(float)
    expected = [300.5 + np.average(cols, weights=weights), 200.5 + np.average(rows, weights=weights)]
    np.testing.assert_allclose(found[0], expected, atol=0.05)


@settings(max_examples=30, deadline=None)
@given(st.permutations(list(range(5))), st.lists(st.floats(-3, 3), min_size=10, max_size=10))
def test_association_is_order_free_and_gated(perm, jitter):
    tracked = np.array([[100, 100], [200, 120], [300, 140], [400, 160], [500, 180]], float)
    moved = tracked + np.array(jitter).reshape(5, 2)
    features, ok = associate_optimal(tracked, moved[perm], gate_px=10.0)
    assert ok.all()
    np.testing.assert_allclose(features, moved)
    features, ok = associate_optimal(tracked, moved[perm][:3] + [50.0, 0.0], gate_px=10.0)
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
        tracker.GetInputPort("color_image").FixValue(context, AbstractValue.Make(image))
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


#: Nine dots like a die face pattern, pixels.
GRID = np.array([[u, v] for v in (150.0, 230.0, 310.0) for u in (200.0, 320.0, 440.0)])


def _moved(points):
    """A 3 % zoom about (320, 240) and a shift of (4, -2) px: one frame of an approach."""
    return (points - [320.0, 240.0]) * 1.03 + [320.0, 240.0] + [4.0, -2.0]


def test_optimal_association_beats_greedy_nearest():
    # Greedy nearest would give blob 0 (distance 1) to feature 1 and leave feature 0 (4 px from
    # blob 0, 12 px from blob 1) outside a 10 px gate; the assignment keeps both.
    predicted = np.array([[0.0, 0.0], [5.0, 0.0]])
    blobs = np.array([[4.0, 0.0], [12.0, 0.0]])
    features, ok = associate_optimal(predicted, blobs, gate_px=10.0)
    assert ok.all()
    np.testing.assert_allclose(features, blobs)


def test_a_swap_of_two_dots_is_inconsistent_with_the_motion_of_the_others():
    current = _moved(GRID)
    swapped = current.copy()
    swapped[[0, 1]] = swapped[[1, 0]]
    motion, bad = inter_frame_motion(GRID, swapped, np.ones(9, bool), tol_px=6.0)
    np.testing.assert_array_equal(np.flatnonzero(bad), [0, 1])
    # The motion of the seven others is the zoom and shift (exact: it is affine).
    np.testing.assert_allclose(GRID @ motion[:, :2].T + motion[:, 2], current, atol=1e-6)
    _, bad = inter_frame_motion(GRID, current, np.ones(9, bool), tol_px=6.0)
    assert not bad.any()


def _tracker_frame(tracker, context, points):
    image = ImageRgba8U(640, 480)
    image.mutable_data[:] = _draw(points)
    tracker.GetInputPort("color_image").FixValue(context, AbstractValue.Make(image))
    values = context.get_mutable_discrete_state()
    tracker.CalcForcedDiscreteVariableUpdate(context, values)
    context.SetDiscreteState(values)


def test_tracker_refuses_a_swap_and_reacquires_the_dots():
    """A wrong velocity for dots 0 and 1 predicts each at the other's place: the assignment takes
    the swapped blobs, the consistency check refuses them (lost, not tracked), and they are
    re-acquired at their true places in the next frame."""
    tracker = DotFeatureTracker(GRID, (640, 480), period_s=0.1, gate_px=60.0)
    context = tracker.CreateDefaultContext()
    previous = GRID.copy()
    previous[0] -= GRID[1] - GRID[0]      # velocity of dot 0 toward dot 1, and back
    previous[1] -= GRID[0] - GRID[1]
    tracker.set_features(context, GRID, previous)
    current = _moved(GRID)
    _tracker_frame(tracker, context, current)
    valid = tracker.GetOutputPort("valid").Eval(context)
    np.testing.assert_array_equal(valid, [0, 0, 1, 1, 1, 1, 1, 1, 1])
    got = tracker.GetOutputPort("features").Eval(context).reshape(-1, 2)
    # Refused features follow the others' motion: where they really are, not swapped.
    np.testing.assert_allclose(got, current, atol=0.2)
    _tracker_frame(tracker, context, _moved(current))
    np.testing.assert_array_equal(tracker.GetOutputPort("valid").Eval(context), np.ones(9))
    got = tracker.GetOutputPort("features").Eval(context).reshape(-1, 2)
    np.testing.assert_allclose(got, _moved(current), atol=0.2)
    np.testing.assert_array_equal(tracker.GetOutputPort("ever_lost").Eval(context),
                                  [1, 1, 0, 0, 0, 0, 0, 0, 0])


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 69), st.integers(0, 69), st.integers(0, 30), st.integers(0, 30))
def test_a_part_of_the_image_gives_the_whole_image_centroids(left, top, right, bottom):
    """A crop holding the window, with its origin, finds the same blobs at the same centroids
    (in the whole image's pixels) as the whole image: WindowedColorCamera's contract."""
    centers = np.array([[100.0, 100.0], [140.5, 110.25], [500.0, 400.0]])
    image = _draw(centers)
    window = window_around(centers[:2], 30.0)                # (70, 70, 170.5, 140.25)
    x0, y0 = left, top                                       # the crop starts at or before it
    part = image[y0:171 + bottom, x0:171 + right]
    whole = dark_blob_centroids(image, window_px=window)
    found = dark_blob_centroids(part, window_px=window, origin_px=(x0, y0))
    np.testing.assert_array_equal(found, whole)
    np.testing.assert_allclose(found, centers[:2], atol=0.15)


def test_only_the_window_around_the_predictions_is_searched():
    centers = np.array([[100.0, 100.0], [140.0, 110.0], [500.0, 400.0]])
    image = _draw(centers)
    window = window_around(centers[:2], 30.0)
    assert window == (70.0, 70.0, 170.0, 140.0)
    found = dark_blob_centroids(image, window_px=window)
    np.testing.assert_allclose(found, centers[:2], atol=0.15)   # the third dot is outside


def test_a_lost_dot_is_not_reacquired_on_another_blob():
    """Dot 0 disappears (lost, it moves with the others); in the next frame it is still missing
    and a stray blob lies 12 px from where it should be, inside the gate: the re-acquisition does
    not follow the others' motion and is refused."""
    tracker = DotFeatureTracker(GRID, (640, 480), period_s=0.1, gate_px=25.0)
    context = tracker.CreateDefaultContext()
    first = _moved(GRID)
    _tracker_frame(tracker, context, first[1:])
    np.testing.assert_array_equal(tracker.GetOutputPort("valid").Eval(context)[:2], [0, 1])
    second = _moved(first)
    stray = second[0] + [12.0, 0.0]
    _tracker_frame(tracker, context, np.vstack([stray, second[1:]]))
    valid = tracker.GetOutputPort("valid").Eval(context)
    np.testing.assert_array_equal(valid, [0, 1, 1, 1, 1, 1, 1, 1, 1])
    got = tracker.GetOutputPort("features").Eval(context).reshape(-1, 2)
    assert np.linalg.norm(got[0] - second[0]) < 1.0      # where the dot is, not the stray blob
    _tracker_frame(tracker, context, _moved(second))     # the dot is back: re-acquired
    np.testing.assert_array_equal(tracker.GetOutputPort("valid").Eval(context), np.ones(9))


def test_tracker_follows_a_2_5x_approach_with_a_roll():
    """Six dots (a rectangle, its center and one more) grow 2.5 times and turn 20 deg about a
    point off the image center in 40 frames; the tracker keeps each dot's identity in every
    frame and ends on the last frame's dots."""
    board = np.array([[-30, -22], [30, -22], [30, 22], [-30, 22], [0, 0], [15, -10]], float)

    def frame(k):
        s = 1.0 + 1.5 * k / 40
        a = np.deg2rad(20.0) * k / 40
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        return s * board @ R.T + [330.0, 235.0]

    tracker = DotFeatureTracker(frame(0), (640, 480), period_s=0.1)
    context = tracker.CreateDefaultContext()
    for k in range(1, 41):
        radius = 3.0 * (1.0 + 1.5 * k / 40)
        image = ImageRgba8U(640, 480)
        image.mutable_data[:] = _draw(frame(k), radius)
        tracker.GetInputPort("color_image").FixValue(context, AbstractValue.Make(image))
        values = context.get_mutable_discrete_state()
        tracker.CalcForcedDiscreteVariableUpdate(context, values)
        context.SetDiscreteState(values)
        got = tracker.GetOutputPort("features").Eval(context).reshape(-1, 2)
        assert np.max(np.linalg.norm(got - frame(k), axis=1)) < 0.2, k
    np.testing.assert_array_equal(tracker.GetOutputPort("ever_lost").Eval(context), np.zeros(6))


def test_a_tracker_fed_only_its_search_window_tracks_as_on_whole_images():
    """Two trackers follow the same 2.5x approach: one sees whole images, the other only the
    part render_bounds gives for its `search_window` (what WindowedColorCamera renders), with
    its origin. Their features agree exactly in every frame; the window is the prediction's
    window_around, grown by the gate and the black-hat kernel."""
    from vsplan.systems.window_camera import render_bounds

    board = np.array([[-30, -22], [30, -22], [30, 22], [-30, 22], [0, 0], [15, -10]], float)

    def frame(k):
        return (1.0 + 1.5 * k / 40) * board + [330.0 + 2.0 * k, 235.0 - k]

    trackers = [DotFeatureTracker(frame(0), (640, 480), period_s=0.1) for _ in range(2)]
    contexts = [t.CreateDefaultContext() for t in trackers]
    trackers[1].set_features(contexts[1], frame(0), previous_px=frame(0) - [2.0, -1.0])
    window = trackers[1].GetOutputPort("search_window").Eval(contexts[1])
    np.testing.assert_allclose(window, window_around(frame(0) + [2.0, -1.0], 25.0 + 41))
    trackers[0].set_features(contexts[0], frame(0), previous_px=frame(0) - [2.0, -1.0])
    for k in range(1, 41):
        image = _draw(frame(k), 3.0 * (1.0 + 1.5 * k / 40))
        x0, y0, x1, y1 = render_bounds(trackers[1].GetOutputPort("search_window").Eval(contexts[1]),
                                       (640, 480), np.array([320.0, 240.0]))
        assert (x1 - x0) * (y1 - y0) < 0.6 * 640 * 480
        for tracker, context, data, origin in ((trackers[0], contexts[0], image, None),
                                               (trackers[1], contexts[1], image[y0:y1, x0:x1], (x0, y0))):
            rendered = ImageRgba8U(data.shape[1], data.shape[0])
            rendered.mutable_data[:] = data
            tracker.GetInputPort("color_image").FixValue(context, AbstractValue.Make(rendered))
            if origin is not None:
                tracker.GetInputPort("image_origin").FixValue(context, np.array(origin, float))
            values = context.get_mutable_discrete_state()
            tracker.CalcForcedDiscreteVariableUpdate(context, values)
            context.SetDiscreteState(values)
        whole, part = (t.GetOutputPort("features").Eval(c) for t, c in zip(trackers, contexts))
        np.testing.assert_array_equal(part, whole)
        assert np.max(np.abs(part.reshape(-1, 2) - frame(k))) < 0.2, k


def test_a_window_across_the_image_border_and_off_center_gives_the_whole_image_centroids():
    """Dots in the top-left corner: the window leaves the image and lies far from the principal
    point, so render_bounds clips it and grows it to the center; the part it gives still finds
    the whole image's blobs at the same centroids."""
    from vsplan.systems.window_camera import render_bounds

    centers = np.array([[12.0, 9.5], [60.25, 30.0], [35.0, 70.75], [500.0, 400.0]])
    image = _draw(centers, radius_px=4.0)
    window = window_around(centers[:3], 66.0)
    assert window[0] < 0 and window[1] < 0
    x0, y0, x1, y1 = render_bounds(np.array(window), (640, 480), np.array([320.0, 240.0]))
    assert (x0, y0, x1, y1) == (0, 0, 321, 241)
    found = dark_blob_centroids(image[y0:y1, x0:x1], window_px=window, origin_px=(x0, y0))
    np.testing.assert_array_equal(found, dark_blob_centroids(image, window_px=window))
    np.testing.assert_allclose(np.sort(found, axis=0), np.sort(centers[:3], axis=0), atol=0.15)


def test_render_bounds_hold_the_window_and_the_principal_point():
    from vsplan.systems.window_camera import render_bounds

    # A window around the center: its pixels, floor and ceiling.
    assert render_bounds(np.array([100.2, 50.7, 400.5, 300.0]), (640, 480), [320.0, 240.0]) == (100, 50, 401, 300)
    # Clipped to the image.
    assert render_bounds(np.array([-30.0, -5.0, 700.0, 600.0]), (640, 480), [320.0, 240.0]) == (0, 0, 640, 480)
    # A window left of and above the principal point is grown to hold it strictly inside.
    assert render_bounds(np.array([10.0, 20.0, 100.0, 90.0]), (640, 480), [320.0, 240.0]) == (10, 20, 321, 241)
    assert render_bounds(np.array([330.0, 250.0, 400.0, 300.0]), (640, 480), [320.5, 240.5]) == (320, 240, 400, 300)
    # Nothing of the window in the image: from the principal point to the nearest corner.
    assert render_bounds(np.array([700.0, 500.0, 800.0, 600.0]), (640, 480), [320.0, 240.0]) == (319, 239, 640, 480)


def test_a_ring_or_a_dark_colored_disc_is_not_a_dot():
    # The dark limb of a small rendered sphere is a ring: its centroid is in the hole.
    img = _draw([[200.0, 200.0]])
    cv2.circle(img, (400, 200), 11, (50, 50, 50, 255), 5, cv2.LINE_AA)
    # A dark disc of the obstacle's color (a shaded part of a light red sphere) is not black.
    cv2.circle(img, (300, 300), 6, (110, 70, 65, 255), -1, cv2.LINE_AA)
    np.testing.assert_allclose(dark_blob_centroids(img), [[200.0, 200.0]], atol=0.15)


def test_a_wrong_corner_is_not_blamed_on_the_opposite_one():
    """A rectangle of dots, its center and a dot near the diagonal through corners 1 and 3:
    corner 2 taken 9 px off. An affine map through 1, 2 and 3 fits five of the six (the error
    moves to corner 0); the similarity refuses corner 2."""
    board = np.array([[391, 353], [391, 220], [249, 220], [249, 353], [320, 286.5], [344, 265]])
    current = _moved(board)
    wrong = current.copy()
    wrong[2, 1] += 9.0
    _, bad = inter_frame_motion(board, wrong, np.ones(6, bool), tol_px=6.0)
    np.testing.assert_array_equal(np.flatnonzero(bad), [2])


@settings(max_examples=200, deadline=None)
@given(st.integers(2, 1000), st.integers(2, 800), st.floats(0.01, 0.99), st.floats(0.01, 0.99),
       st.floats(-500, 1500), st.floats(-500, 1500), st.floats(0, 900), st.floats(0, 900))
def test_render_bounds_stay_in_the_image_hold_the_window_and_the_principal_point(
        width, height, cx_frac, cy_frac, u_min, v_min, du, dv):
    from vsplan.systems.window_camera import render_bounds

    cx, cy = cx_frac * width, cy_frac * height
    window = np.array([u_min, v_min, u_min + du, v_min + dv])
    x0, y0, x1, y1 = render_bounds(window, (width, height), np.array([cx, cy]))
    assert 0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height
    assert x0 < cx < x1 and y0 < cy < y1                      # Drake's CameraInfo needs this
    # Every pixel dark_blob_centroids reads of the window (clipped to the image) is rendered.
    for low, high, start, stop, size in ((u_min, u_min + du, x0, x1, width),
                                         (v_min, v_min + dv, y0, y1, height)):
        first, last = max(0, int(np.floor(low))), min(size, int(np.ceil(high)))
        if first < last:
            assert start <= first and last <= stop
