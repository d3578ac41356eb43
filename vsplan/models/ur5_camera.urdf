<?xml version="1.0"?>
<!--
  A UR5-like 6-DOF arm with an eye-in-hand camera, for vsplan's closed-loop simulation.

  Kinematics: Universal Robots UR5 (d1 = 0.089159, a2 = 0.425, a3 = 0.39225, d4 = 0.10915,
  d5 = 0.09465, d6 = 0.0823 m), joint origins as in the ROS ur_description package; masses from
  the UR5 data sheet split over the links, inertias of the primitive shapes (approximate).
  Geometry: primitive cylinders, boxes and spheres only (illustration and proximity).
  Joint limits: +-2 pi for all joints except the elbow (+-pi), velocity limits 3.15 rad/s.

  Frames:
    base_link    robot base, z up, on the mounting surface.
    tool0        flange: z out of the flange.
    camera_link  camera optical frame C (Drake camera convention: x right, y down, z forward,
                 i.e. along tool0's z), 0.05 m in front of the flange. The camera housing lies
                 behind the optical centre so that it never appears in the image.
-->
<robot name="ur5_camera">
  <material name="grey"><color rgba="0.55 0.58 0.62 1"/></material>
  <material name="blue"><color rgba="0.25 0.4 0.65 1"/></material>
  <material name="black"><color rgba="0.15 0.15 0.15 1"/></material>

  <link name="base_link">
    <inertial><mass value="4.0"/><origin xyz="0 0 0.04"/>
      <inertia ixx="0.00443" ixy="0" ixz="0" iyy="0.00443" iyz="0" izz="0.0072"/></inertial>
    <visual><origin xyz="0 0 0.04"/><geometry><cylinder radius="0.075" length="0.08"/></geometry>
      <material name="grey"/></visual>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="150" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="shoulder_link">
    <inertial><mass value="3.7"/><origin xyz="0 0 0"/>
      <inertia ixx="0.0103" ixy="0" ixz="0" iyy="0.0103" iyz="0" izz="0.00666"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="blue"/></visual>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0.13585 0" rpy="0 1.570796327 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.283185" upper="6.283185" effort="150" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="upper_arm_link">
    <inertial><mass value="8.393"/><origin xyz="0 0 0.28"/>
      <inertia ixx="0.2269" ixy="0" ixz="0" iyy="0.2269" iyz="0" izz="0.0151"/></inertial>
    <visual><origin xyz="0 -0.0 0.2125"/><geometry><cylinder radius="0.05" length="0.425"/></geometry>
      <material name="grey"/></visual>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="blue"/></visual>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="0 -0.1197 0.425" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.141593" upper="3.141593" effort="150" velocity="3.15"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="forearm_link">
    <inertial><mass value="2.275"/><origin xyz="0 0 0.25"/>
      <inertia ixx="0.0312" ixy="0" ixz="0" iyy="0.0312" iyz="0" izz="0.004095"/></inertial>
    <visual><origin xyz="0 0 0.196"/><geometry><cylinder radius="0.04" length="0.39225"/></geometry>
      <material name="grey"/></visual>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="blue"/></visual>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="0 0 0.39225" rpy="0 1.570796327 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.283185" upper="6.283185" effort="28" velocity="3.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="wrist_1_link">
    <inertial><mass value="1.219"/><origin xyz="0 0.093 0"/>
      <inertia ixx="0.0022" ixy="0" ixz="0" iyy="0.0022" iyz="0" izz="0.0022"/></inertial>
    <visual><origin xyz="0 0.05 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.04" length="0.1"/></geometry>
      <material name="blue"/></visual>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="28" velocity="3.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="wrist_2_link">
    <inertial><mass value="1.219"/><origin xyz="0 0 0.09465"/>
      <inertia ixx="0.0022" ixy="0" ixz="0" iyy="0.0022" iyz="0" izz="0.0022"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.04" length="0.1"/></geometry>
      <material name="grey"/></visual>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.283185" upper="6.283185" effort="28" velocity="3.2"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="wrist_3_link">
    <inertial><mass value="0.1879"/><origin xyz="0 0.0771 0"/>
      <inertia ixx="0.000132" ixy="0" ixz="0" iyy="0.000132" iyz="0" izz="0.00018"/></inertial>
    <visual><origin xyz="0 0.06 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.035" length="0.04"/></geometry>
      <material name="blue"/></visual>
  </link>

  <joint name="tool0_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/><child link="tool0"/>
    <origin xyz="0 0.0823 0" rpy="-1.570796327 0 0"/>
  </joint>
  <link name="tool0">
    <inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>

  <joint name="camera_fixed_joint" type="fixed">
    <parent link="tool0"/><child link="camera_link"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
  <link name="camera_link">
    <inertial><mass value="0.2"/><origin xyz="0 0 -0.025"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
    <visual><origin xyz="0 0 -0.027"/><geometry><box size="0.06 0.04 0.046"/></geometry>
      <material name="black"/></visual>
  </link>

  <transmission type="SimpleTransmission" name="shoulder_pan_trans">
    <actuator name="shoulder_pan_motor"/><joint name="shoulder_pan_joint"/></transmission>
  <transmission type="SimpleTransmission" name="shoulder_lift_trans">
    <actuator name="shoulder_lift_motor"/><joint name="shoulder_lift_joint"/></transmission>
  <transmission type="SimpleTransmission" name="elbow_trans">
    <actuator name="elbow_motor"/><joint name="elbow_joint"/></transmission>
  <transmission type="SimpleTransmission" name="wrist_1_trans">
    <actuator name="wrist_1_motor"/><joint name="wrist_1_joint"/></transmission>
  <transmission type="SimpleTransmission" name="wrist_2_trans">
    <actuator name="wrist_2_motor"/><joint name="wrist_2_joint"/></transmission>
  <transmission type="SimpleTransmission" name="wrist_3_trans">
    <actuator name="wrist_3_motor"/><joint name="wrist_3_joint"/></transmission>
</robot>
