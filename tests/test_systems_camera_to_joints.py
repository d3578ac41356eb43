"""Differential IK: the commanded joints realise the camera twist and respect the joint limits."""

import numpy as np
from hypothesis import given, settings, strategies as st

from pydrake.multibody.tree import JacobianWrtVariable

from vsplan.examples import fig1_scene
from vsplan.sim.arm import CAMERA_FRAME, ArmConfig, camera_pose_W, make_arm_plant, solve_camera_ik
from vsplan.systems.camera_to_joints import CameraVelocityToJointCommand
from vsplan.systems.free_camera import se3_exp

_PLANT = make_arm_plant(ArmConfig().X_WBase())
_Q0 = solve_camera_ik(_PLANT, fig1_scene().X_WC_initial)


def _step(system, context, values, V):
    system.get_input_port().FixValue(context, V)
    system.CalcForcedDiscreteVariableUpdate(context, values)
    context.SetDiscreteState(values)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(-0.3, 0.3), min_size=6, max_size=6).map(np.array))
def test_commanded_joints_move_the_camera_by_the_twist(V):
    dt = 0.01
    system = CameraVelocityToJointCommand(_PLANT, CAMERA_FRAME, _Q0, period_s=dt)
    context = system.CreateDefaultContext()
    values = system.AllocateDiscreteVariables()
    _step(system, context, values, V)
    q1 = system.GetOutputPort("desired_state").Eval(context)[:6]
    assert system.GetOutputPort("diff_ik_status").Eval(context)[0] == 0
    expected = camera_pose_W(_PLANT, _Q0).multiply(se3_exp(V, dt))
    X1 = camera_pose_W(_PLANT, q1)
    # Euler integration in joint space: a second-order error in dt.
    assert np.linalg.norm(X1.translation() - expected.translation()) < 6e-5
    assert np.linalg.norm(X1.rotation().matrix() - expected.rotation().matrix()) < 6e-4


def test_joint_limit_is_never_crossed():
    lower, upper = _PLANT.GetPositionLowerLimits(), _PLANT.GetPositionUpperLimits()
    q = _Q0.copy()
    q[2] = upper[2] - 0.02                # elbow 0.02 rad below its limit
    system = CameraVelocityToJointCommand(_PLANT, CAMERA_FRAME, q, period_s=0.01)
    context = system.CreateDefaultContext()
    values = system.AllocateDiscreteVariables()
    # The twist that the elbow alone would produce, pushing toward the limit.
    ctx = _PLANT.CreateDefaultContext()
    _PLANT.SetPositions(ctx, q)
    frame = _PLANT.GetFrameByName(CAMERA_FRAME)
    J = _PLANT.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, frame, [0, 0, 0],
                                           _PLANT.world_frame(), frame)
    V = J[:, 2] * 1.0
    for _ in range(30):
        _step(system, context, values, V)
    q_cmd = system.GetOutputPort("desired_state").Eval(context)[:6]
    assert np.all(q_cmd <= upper + 1e-9) and np.all(q_cmd >= lower - 1e-9)
    assert q_cmd[2] > upper[2] - 0.021
