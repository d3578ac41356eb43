"""Camera twist -> arm joint commands through Drake's differential inverse kinematics."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsParameters,
    DifferentialInverseKinematicsStatus,
    DoDifferentialInverseKinematics,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

#: Default period of the differential-IK joint commands, seconds (100 Hz).
DIFF_IK_PERIOD_S = 0.01


def camera_twist_in_world(X_WC: RigidTransform, V_WC_C: np.ndarray) -> np.ndarray:
    """Re-expresses a camera spatial velocity from the camera frame C in the world frame W.

    Args:
        X_WC: camera pose in W.
        V_WC_C: (6,) [omega; v] of C in W, expressed in C (Drake's SpatialVelocity order), rad/s
            and m/s.

    Returns:
        (6,) V_WC_W = [R_WC omega; R_WC v].
    """
    R = X_WC.rotation().matrix()
    return np.concatenate([R @ V_WC_C[:3], R @ V_WC_C[3:]])


def make_diff_ik_parameters(plant: MultibodyPlant, time_step_s: float,
                            velocity_scale: float = 1.0) -> DifferentialInverseKinematicsParameters:
    """Differential-IK parameters with the plant's joint position and velocity limits.

    Args:
        plant: the arm plant (all positions are arm joints).
        time_step_s: integration period of the commands, seconds.
        velocity_scale: fraction of the URDF velocity limits that may be used.
    """
    params = DifferentialInverseKinematicsParameters(plant.num_positions(), plant.num_velocities())
    params.set_time_step(time_step_s)
    params.set_joint_position_limits((plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()))
    params.set_joint_velocity_limits((velocity_scale * plant.GetVelocityLowerLimits(),
                                      velocity_scale * plant.GetVelocityUpperLimits()))
    params.set_joint_centering_gain(np.zeros((plant.num_velocities(), plant.num_positions())))
    return params


class CameraVelocityToJointCommand(LeafSystem):
    """Turns a commanded camera twist into joint position/velocity commands for the arm.

    Every `period_s` the system solves Drake's differential inverse kinematics
    (DoDifferentialInverseKinematics: a QP that matches the twist's direction, scales it down when
    needed, and keeps q + v dt inside the joint position and velocity limits) at the *commanded*
    joint positions, then integrates q_cmd <- q_cmd + v dt. When the QP has no solution or is
    stuck, the command holds still (v = 0). Outputs depend only on the state, so the block
    breaks the algebraic loop controller -> arm -> camera -> features -> controller.

    .. pydrake_system::

        name: CameraVelocityToJointCommand
        input_ports:
        - V_WC_C
        output_ports:
        - desired_state
        - diff_ik_status

    Ports:
        V_WC_C: (6,) commanded camera spatial velocity [omega; v] (rad/s, m/s), of the camera
            frame C in W, expressed in C.
        desired_state: (2 n_q,) [q_cmd; v_cmd], radians and rad/s, for a joint-level controller.
        diff_ik_status: (1,) 0 solution found, 1 no solution, 2 stuck (of the latest update).
    """

    def __init__(self, arm_plant: MultibodyPlant, camera_frame_name: str, q0: np.ndarray,
                 period_s: float = DIFF_IK_PERIOD_S, velocity_scale: float = 1.0):
        """Args:
            arm_plant: finalized plant of the arm alone (scenes.arm.make_arm_plant).
            camera_frame_name: name of the camera frame C in arm_plant.
            q0: (n_q,) initial joint positions, radians.
            period_s: update period, seconds.
            velocity_scale: fraction of the joint velocity limits used (0, 1].
        """
        super().__init__()
        self._plant = arm_plant
        self._plant_context = arm_plant.CreateDefaultContext()
        self._frame_C = arm_plant.GetFrameByName(camera_frame_name)
        self._params = make_diff_ik_parameters(arm_plant, period_s, velocity_scale)
        self._dt = float(period_s)
        nq = arm_plant.num_positions()
        self.DeclareVectorInputPort("V_WC_C", 6)
        self._state = self.DeclareDiscreteState(np.concatenate([np.asarray(q0, float), np.zeros(nq)]))
        self._status = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)  # one step on demand
        self.DeclareStateOutputPort("desired_state", self._state)
        self.DeclareStateOutputPort("diff_ik_status", self._status)

    def set_joint_positions(self, context: Context, q: np.ndarray) -> None:
        """Resets the commanded joint positions (radians) and zeroes the commanded velocity."""
        q = np.asarray(q, float)
        context.SetDiscreteState(self._state, np.concatenate([q, np.zeros_like(q)]))

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        nq = self._plant.num_positions()
        q = context.get_discrete_state(self._state).value()[:nq].copy()
        V_C = self.get_input_port().Eval(context)
        v, status = self.joint_velocities(q, V_C)
        discrete_state.set_value(self._state, np.concatenate([q + self._dt * v, v]))
        discrete_state.set_value(self._status, [float(status)])

    def joint_velocities(self, q: np.ndarray, V_WC_C: np.ndarray) -> tuple[np.ndarray, int]:
        """Joint velocities (rad/s) realising the camera twist V_WC_C at q, and the QP status."""
        self._plant.SetPositions(self._plant_context, q)
        X_WC = self._frame_C.CalcPoseInWorld(self._plant_context)
        V_W = camera_twist_in_world(X_WC, np.asarray(V_WC_C, float))
        if not np.any(V_W):
            return np.zeros(len(q)), 0
        result = DoDifferentialInverseKinematics(self._plant, self._plant_context, V_W,
                                                 self._frame_C, self._params)
        if result.status != DifferentialInverseKinematicsStatus.kSolutionFound:
            code = 1 if result.status == DifferentialInverseKinematicsStatus.kNoSolutionFound else 2
            return np.zeros(len(q)), code
        return np.asarray(result.joint_velocities, float).ravel(), 0
