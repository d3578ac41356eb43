"""A color camera that renders only the window of its image that a tracker searches.

RenderEngineVtk renders through software OpenGL on a CPU-only machine, and a frame costs about
in proportion to its pixels. A dot tracker reads only the window around its predicted dots
(DotFeatureTracker's `search_window`), so this camera renders that window, grown if need be
to hold the principal point (render_bounds; a window in a corner of the image costs more), at
the full resolution: the same intrinsics with the principal point moved by the window's integer
origin.
The pixels are the whole image's there but for a few on the edges of shapes, which the
rasterizer rounds the other way (the viewport's shift by whole pixels is not exact in floating
point): 153 of the 3,927,957 pixels of 61 windows along fig2's arm run, moving the dot
centroids by at most
0.08 px (docs/simulation.md, "Performance"; tests/test_sim_station.py).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    FrameId,
    QueryObject,
    RenderCameraCore,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageRgba8U


def render_bounds(window_px: np.ndarray, image_size: tuple[int, int],
                  principal_point_px: np.ndarray) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1): the pixel columns x0..x1-1 and rows y0..y1-1 to render for a window.

    The window's pixels as dark_blob_centroids reads them (floor of its low corner, ceiling of
    its high one), clipped to the image, then grown to hold the principal point strictly inside
    (Drake's CameraInfo requires 0 < c_x < width and 0 < c_y < height).

    Args:
        window_px: (u_min, v_min, u_max, v_max) in the image's pixels.
        image_size: (width, height) of the whole image, pixels.
        principal_point_px: (c_x, c_y) of the whole image's intrinsics, pixels.
    """
    bounds = []
    for low, high, size, center in zip(window_px[:2], window_px[2:], image_size,
                                       principal_point_px):
        start = min(max(0, math.floor(low)), math.ceil(center) - 1)
        stop = max(min(size, math.ceil(high)), math.floor(center) + 1)
        bounds.append((max(0, start), min(size, stop)))
    (x0, x1), (y0, y1) = bounds
    return x0, y0, x1, y1


class WindowedColorCamera(LeafSystem):
    """Renders the part of a pinhole camera's color image inside a requested window.

    .. pydrake_system::

        name: WindowedColorCamera
        input_ports:
        - query_object
        - window
        output_ports:
        - color_image
        - origin

    Ports:
        query_object: SceneGraph's QueryObject (the scene to render).
        window: (4,) (u_min, v_min, u_max, v_max), pixels of the whole image: the part wanted.
        color_image: ImageRgba8U of the pixels render_bounds(window) gives, rendered by the
            named render engine with the camera's intrinsics K, the principal point moved by
            the origin: pixel (i, j) of it is pixel (origin_u + i, origin_v + j) of the whole
            image.
        origin: (2,) the whole image's pixel (u, v) at the rendered image's first pixel.
    """

    def __init__(self, renderer: str, parent_frame: FrameId, X_PC: RigidTransform,
                 K: np.ndarray, image_size: tuple[int, int], clipping_m: tuple[float, float]):
        """Args:
            renderer: name of a render engine registered with the SceneGraph.
            parent_frame: the geometry frame the camera is fixed to (a body's frame).
            X_PC: the camera's pose in that frame (z forward, x right, y down).
            K: (3, 3) intrinsics of the whole image, pixels.
            image_size: (width, height) of the whole image, pixels.
            clipping_m: (near, far) clipping planes, meters.
        """
        super().__init__()
        self._renderer = renderer
        self._parent = parent_frame
        self._X_PC = X_PC
        self._K = np.asarray(K, float)
        self._image_size = tuple(int(n) for n in image_size)
        self._clipping = ClippingRange(*clipping_m)
        self._query = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self._window = self.DeclareVectorInputPort("window", 4)
        self.DeclareAbstractOutputPort("color_image", lambda: AbstractValue.Make(ImageRgba8U(1, 1)),
                                       self._calc_image)
        self.DeclareVectorOutputPort("origin", 2, self._calc_origin,
                                     prerequisites_of_calc={self._window.ticket()})

    def bounds(self, context: Context) -> tuple[int, int, int, int]:
        """render_bounds of the window input."""
        return render_bounds(self._window.Eval(context), self._image_size, self._K[:2, 2])

    def _calc_origin(self, context: Context, output: BasicVector) -> None:
        x0, y0, _, _ = self.bounds(context)
        output.SetFromVector([float(x0), float(y0)])

    def _calc_image(self, context: Context, output: AbstractValue) -> None:
        x0, y0, x1, y1 = self.bounds(context)
        info = CameraInfo(width=x1 - x0, height=y1 - y0, focal_x=self._K[0, 0],
                          focal_y=self._K[1, 1], center_x=self._K[0, 2] - x0,
                          center_y=self._K[1, 2] - y0)
        camera = ColorRenderCamera(RenderCameraCore(self._renderer, info, self._clipping,
                                                    RigidTransform()), False)
        query = self._query.Eval(context)
        output.set_value(query.RenderColorImage(camera, self._parent, self._X_PC))
