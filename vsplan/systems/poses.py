"""Small pose plumbing systems: pick one body's pose out of a plant's body_poses."""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, LeafSystem


class BodyPoseSelector(LeafSystem):
    """Outputs X_WF, the pose in W of a frame F fixed on one body of a MultibodyPlant.

    .. pydrake_system::

        name: BodyPoseSelector
        input_ports:
        - body_poses
        output_ports:
        - X_WF

    Ports:
        body_poses: list of RigidTransform, the plant's body_poses output (X_WB per body index).
        X_WF: RigidTransform, X_WB * X_BF for the chosen body B.
    """

    def __init__(self, body_index: int, X_BF: RigidTransform = RigidTransform()):
        """Args: body_index: index of body B in the plant; X_BF: pose of F in B."""
        super().__init__()
        self._body_index = int(body_index)
        self._X_BF = RigidTransform(X_BF)
        self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareAbstractOutputPort("X_WF", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc)

    def _calc(self, context: Context, output: AbstractValue) -> None:
        X_WB = self.get_input_port().Eval(context)[self._body_index]
        output.set_value(X_WB.multiply(self._X_BF))
