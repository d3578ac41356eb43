"""A camera image that is coarse while the camera moves and fine from a given time on.

Rendering costs about in proportion to the pixels (RenderEngineVtk through software OpenGL), and
a tracker following a smooth reference does not need the full resolution to associate its dots;
the final regulation, whose end point is the taught (full-resolution) image, does. Only the image
that is passed on is evaluated, so only that camera renders.
"""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem
from pydrake.systems.sensors import ImageRgba8U


class CoarseThenFineImage(LeafSystem):
    """Passes on the coarse image before `switch_time_s`, the fine one from then on.

    .. pydrake_system::

        name: CoarseThenFineImage
        input_ports:
        - coarse_image
        - fine_image
        output_ports:
        - color_image

    Ports:
        coarse_image: ImageRgba8U of a camera rendering fewer pixels (the same view with
            scaled intrinsics, station.make_camera_sensor).
        fine_image: ImageRgba8U at the nominal resolution.
        color_image: the coarse image for t < switch_time_s, else the fine one. Its size varies;
            dark_blob_centroids measures either in the nominal image's pixels.
    """

    def __init__(self, image_size: tuple[int, int], switch_time_s: float):
        """Args:
            image_size: (width, height) of the fine image, pixels.
            switch_time_s: time from which the fine image is passed on, seconds.
        """
        super().__init__()
        self._switch = float(switch_time_s)
        model = AbstractValue.Make(ImageRgba8U(*image_size))
        self._coarse = self.DeclareAbstractInputPort("coarse_image", model)
        self._fine = self.DeclareAbstractInputPort("fine_image", model)
        self.DeclareAbstractOutputPort("color_image", lambda: model.Clone(), self._calc)

    def _calc(self, context: Context, output: AbstractValue) -> None:
        port = self._coarse if context.get_time() < self._switch else self._fine
        output.set_value(port.Eval(context))
