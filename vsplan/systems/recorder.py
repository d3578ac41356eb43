"""Recording of a servo run: camera pose, measured features and validity at every frame."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, EventStatus, LeafSystem


class ServoRecorder(LeafSystem):
    """Samples the loop every `period_s` (a periodic publish event) into Python lists.

    .. pydrake_system::

        name: ServoRecorder
        input_ports:
        - X_WC
        - features
        - valid
        - V_WC_C

    Ports:
        X_WC: RigidTransform, true camera pose in W.
        features: (2n,) measured features, pixels.
        valid: (n,) validity flags.
        V_WC_C: (6,) commanded camera twist [omega; v].

    Call arrays() after the simulation for t (N,), X_WC (N, 4, 4), features_px (N, n, 2),
    valid (N, n) and V_WC_C (N, 6).
    """

    def __init__(self, num_features: int, period_s: float = 1.0 / 30.0):
        """Args: num_features: n; period_s: sampling period, seconds (first sample at t = 0)."""
        super().__init__()
        n = int(num_features)
        self._x_port = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._f_port = self.DeclareVectorInputPort("features", 2 * n)
        self._v_port = self.DeclareVectorInputPort("valid", n)
        self._u_port = self.DeclareVectorInputPort("V_WC_C", 6)
        self.DeclarePeriodicPublishEvent(period_s, 0.0, self._record)
        self.clear()

    def clear(self) -> None:
        """Forgets the recorded samples."""
        self._rows: dict[str, list] = {"t": [], "X_WC": [], "features_px": [], "valid": [],
                                       "V_WC_C": []}

    def _record(self, context: Context) -> EventStatus:
        self._rows["t"].append(context.get_time())
        self._rows["X_WC"].append(self._x_port.Eval(context).GetAsMatrix4())
        self._rows["features_px"].append(self._f_port.Eval(context).reshape(-1, 2).copy())
        self._rows["valid"].append(self._v_port.Eval(context).copy())
        self._rows["V_WC_C"].append(self._u_port.Eval(context).copy())
        return EventStatus.Succeeded()

    def arrays(self) -> dict[str, np.ndarray]:
        """The samples as arrays (see the class docstring)."""
        return {key: np.array(value) for key, value in self._rows.items()}
