"""The Add... helpers of vsplan.sim.servo: wiring and the plan-unit conversion of the twist."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vsplan.examples import K_PAPER
from vsplan.geometry import project
from vsplan.sim.servo import AddPlannedServoLoop
from vsplan.systems import ControllerGains
from vsplan.systems.reference import FixedImageGoal


def _twist(meters_per_plan_unit: float) -> np.ndarray:
    q = np.array([[x, y, 0.5] for x in (-0.1, 0.1) for y in (-0.1, 0.1)])
    goal, depths = project(K_PAPER, np.eye(3), np.zeros(3), q)
    builder = DiagramBuilder()
    features = builder.AddSystem(ConstantVectorSource((goal + [5.0, -3.0]).ravel()))
    valid = builder.AddSystem(ConstantVectorSource(np.ones(4)))
    servo = AddPlannedServoLoop(builder, FixedImageGoal(goal, depths), features.get_output_port(),
                                valid.get_output_port(), K_PAPER,
                                ControllerGains(max_linear_speed=10.0, max_angular_speed=10.0),
                                tracking_time_s=1.0, meters_per_plan_unit=meters_per_plan_unit)
    builder.ExportOutput(servo.V_WC_C, "V_WC_C")
    diagram = builder.Build()
    return diagram.GetOutputPort("V_WC_C").Eval(diagram.CreateDefaultContext())


@pytest.mark.parametrize("scale", [0.25, 3.0])
def test_plan_units_are_converted_to_meters_on_the_linear_part_only(scale):
    base, scaled = _twist(1.0), _twist(scale)
    assert np.linalg.norm(base[3:]) > 1e-3
    np.testing.assert_allclose(scaled[:3], base[:3], rtol=1e-12)
    np.testing.assert_allclose(scaled[3:], scale * base[3:], rtol=1e-12)
