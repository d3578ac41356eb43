"""Build your own closed servo loop from vsplan's public systems and run it briefly.

Plans the paper's Fig. 1 problem, then wires a Drake diagram by hand:

    PlannedReference ---s*, ds*/dt, Z*---> ImageTrackingController --V_WC_C--> FreeFlyingCamera
                                              ^ features, valid                    | X_WC
                                              +------------ PinholeFeatureSensor <-+

AddPlannedServoLoop adds the reference and the controller; the free-flying camera and its
analytic sensor are added by hand here (vsplan.sim.servo.AddFreeFlyingCamera does the same).
The plan is metric (the problem has a CAD scale), so its twist in plan units/s is already in
m/s. The loop closes through the sensor and the camera, whose outputs depend on their state
only (the controller has direct feedthrough). Frames: the world W is F_des, the frame of the
desired camera, so that the plan's and the world's coordinates agree.

Run: python examples/compose_servo_loop.py [SECONDS]
"""

from __future__ import annotations

import sys

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from vsplan import plan as make_plan
from vsplan.examples import fig1_scene
from vsplan.problem import problem_from_dict
from vsplan.sim.servo import AddPlannedServoLoop
from vsplan.systems import ControllerGains, FreeFlyingCamera, PinholeFeatureSensor


def build_and_run(seconds: float = 2.0) -> dict:
    """Plans Fig. 1, builds the loop, simulates `seconds` and returns what it measured.

    Returns:
        {"t": (N,) sample times, "features_px": (N, n, 2) measured features, "reference_px":
        (n, 2) the reference at the last sample, "plan_units": the plan's units,
        "camera_moved_m": distance travelled, meters}.
    """
    scene = fig1_scene()
    plan = make_plan(problem_from_dict(scene.to_problem()))
    assert plan.units == "m", "fig1 has a CAD scale: the plan is metric"
    points_D = scene.points_D()                 # true object points; W = F_des here
    X_DC0 = scene.X_DC_initial()
    period = 1.0 / 30.0

    builder = DiagramBuilder()
    camera = builder.AddSystem(FreeFlyingCamera(X_DC0, period))
    sensor = builder.AddSystem(PinholeFeatureSensor(points_D, scene.K, scene.image_size, period))
    builder.Connect(camera.GetOutputPort("X_WC"), sensor.GetInputPort("X_WC"))
    servo = AddPlannedServoLoop(builder, plan, sensor.GetOutputPort("features"),
                                sensor.GetOutputPort("valid"), plan.K_hat, ControllerGains(),
                                tracking_time_s=8.0, control_period_s=period,
                                meters_per_plan_unit=1.0)  # a metric plan: units/s are m/s
    builder.Connect(servo.V_WC_C, camera.GetInputPort("V_WC_C"))
    features_log = LogVectorOutput(sensor.GetOutputPort("features"), builder, period)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    simulator.AdvanceTo(seconds)
    context = simulator.get_context()
    log = features_log.FindLog(context)
    X_end = camera.pose(camera.GetMyContextFromRoot(context))
    reference = servo.reference.reference(log.sample_times()[-1])[0].reshape(-1, 2)
    return {"t": log.sample_times(), "features_px": log.data().T.reshape(log.num_samples(), -1, 2),
            "reference_px": reference, "plan_units": plan.units,
            "camera_moved_m": float(np.linalg.norm(X_end.translation() - X_DC0.translation()))}


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
    result = build_and_run(seconds)
    error = np.abs(result["features_px"][-1] - result["reference_px"]).max()
    print(f"simulated {seconds:.1f} s ({len(result['t'])} frames), plan in {result['plan_units']}; "
          f"camera moved {1e3 * result['camera_moved_m']:.1f} mm; "
          f"largest feature error to the plan {error:.2f} px")


if __name__ == "__main__":
    main()
