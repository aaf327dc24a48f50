<?xml version="1.0"?>
<!--
  Fetch mobile manipulator, the project's model (gtsam-ip, BSD-3-Clause).

  Kinematics (joint origins, axes, limits, velocities) and masses: the public Fetch description
  (fetch_ros, fetch_description/robots/fetch.urdf, BSD), as restated in the project's kinematic
  facts. Geometry: one box or cylinder per link, sized like the real links; see README.md in this
  folder for every size and where each number comes from. Inertias are those of the primitives
  with the link's mass; frames without geometry carry a 1 g inertial (pybullet would give a link
  without one 1 kg).

  No <safety_controller> tags: TRAC-IK reads limits as ~0 when they are present.
  Continuous joints (upperarm_roll, forearm_roll, wrist_roll) stay continuous here;
  gtsam_ip.robot.model bounds them to [-pi, pi] for inverse kinematics.
-->
<robot name="fetch">
  <material name="base"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="white"><color rgba="0.85 0.85 0.82 1"/></material>
  <material name="blue"><color rgba="0.15 0.3 0.6 1"/></material>
  <material name="dark"><color rgba="0.2 0.2 0.22 1"/></material>
  <material name="grey"><color rgba="0.55 0.55 0.58 1"/></material>
  <!-- Mobile base: a 0.56 m diameter, 0.36 m tall cylinder from z = 0.015 to 0.375. -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.195" rpy="0 0 0"/>
      <mass value="70.1"/>
      <inertia ixx="2.13104" ixy="0" ixz="0" iyy="2.13104" iyz="0" izz="2.74792"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.195" rpy="0 0 0"/>
      <geometry><cylinder radius="0.28" length="0.36"/></geometry>
      <material name="base"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.195" rpy="0 0 0"/>
      <geometry><cylinder radius="0.28" length="0.36"/></geometry>
    </collision>
  </link>
  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <origin xyz="-0.086875 0 0.37743" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.38615" effort="450" velocity="0.1"/>
  </joint>
  <!-- Torso column, reaching down into the base (its lower part is the lift's travel). -->
  <link name="torso_lift_link">
    <inertial>
      <origin xyz="-0.03 0 0.14" rpy="0 0 0"/>
      <mass value="10.8"/>
      <inertia ixx="0.7578" ixy="0" ixz="0" iyy="0.72612" iyz="0" izz="0.09"/>
    </inertial>
    <visual>
      <origin xyz="-0.03 0 0.14" rpy="0 0 0"/>
      <geometry><box size="0.18 0.26 0.88"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="-0.03 0 0.14" rpy="0 0 0"/>
      <geometry><box size="0.18 0.26 0.88"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="shoulder_pan_link"/>
    <origin xyz="0.119525 0 0.34858" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6056" upper="1.6056" effort="33.82" velocity="1.256"/>
  </joint>
  <link name="shoulder_pan_link">
    <inertial>
      <origin xyz="0.06 0 0.045" rpy="0 0 0"/>
      <mass value="2.56"/>
      <inertia ixx="0.00721067" ixy="0" ixz="0" iyy="0.0139307" iyz="0" izz="0.0139307"/>
    </inertial>
    <visual>
      <origin xyz="0.06 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.22 0.13 0.13"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0.06 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.22 0.13 0.13"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_pan_link"/>
    <child link="shoulder_lift_link"/>
    <origin xyz="0.117 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.221" upper="1.518" effort="131.76" velocity="1.454"/>
  </joint>
  <link name="shoulder_lift_link">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="2.66"/>
      <inertia ixx="0.004788" ixy="0" ixz="0" iyy="0.0112607" iyz="0" izz="0.0112607"/>
    </inertial>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.1 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="upperarm_roll_joint" type="continuous">
    <parent link="shoulder_lift_link"/>
    <child link="upperarm_roll_link"/>
    <origin xyz="0.219 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="76.94" velocity="1.571"/>
  </joint>
  <link name="upperarm_roll_link">
    <inertial>
      <origin xyz="0.0665 0 0" rpy="0 0 0"/>
      <mass value="2.33"/>
      <inertia ixx="0.00352413" ixy="0" ixz="0" iyy="0.00519668" iyz="0" izz="0.00519668"/>
    </inertial>
    <visual>
      <origin xyz="0.0665 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.133"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0.0665 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.133"/></geometry>
    </collision>
  </link>
  <joint name="elbow_flex_joint" type="revolute">
    <parent link="upperarm_roll_link"/>
    <child link="elbow_flex_link"/>
    <origin xyz="0.133 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.251" upper="2.251" effort="66.18" velocity="1.521"/>
  </joint>
  <link name="elbow_flex_link">
    <inertial>
      <origin xyz="0.0985 0 0" rpy="0 0 0"/>
      <mass value="2.13"/>
      <inertia ixx="0.00322162" ixy="0" ixz="0" iyy="0.00849941" iyz="0" izz="0.00849941"/>
    </inertial>
    <visual>
      <origin xyz="0.0985 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.197"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.0985 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.197"/></geometry>
    </collision>
  </link>
  <joint name="forearm_roll_joint" type="continuous">
    <parent link="elbow_flex_link"/>
    <child link="forearm_roll_link"/>
    <origin xyz="0.197 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="29.35" velocity="1.571"/>
  </joint>
  <link name="forearm_roll_link">
    <inertial>
      <origin xyz="0.06225 0 0" rpy="0 0 0"/>
      <mass value="1.66"/>
      <inertia ixx="0.002075" ixy="0" ixz="0" iyy="0.0031817" iyz="0" izz="0.0031817"/>
    </inertial>
    <visual>
      <origin xyz="0.06225 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.1245"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0.06225 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.1245"/></geometry>
    </collision>
  </link>
  <joint name="wrist_flex_joint" type="revolute">
    <parent link="forearm_roll_link"/>
    <child link="wrist_flex_link"/>
    <origin xyz="0.1245 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.16" upper="2.16" effort="25.7" velocity="2.268"/>
  </joint>
  <link name="wrist_flex_link">
    <inertial>
      <origin xyz="0.06925 0 0" rpy="0 0 0"/>
      <mass value="1.73"/>
      <inertia ixx="0.00175162" ixy="0" ixz="0" iyy="0.00364125" iyz="0" izz="0.00364125"/>
    </inertial>
    <visual>
      <origin xyz="0.06925 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.1385"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.06925 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.1385"/></geometry>
    </collision>
  </link>
  <joint name="wrist_roll_joint" type="continuous">
    <parent link="wrist_flex_link"/>
    <child link="wrist_roll_link"/>
    <origin xyz="0.1385 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="7.36" velocity="2.268"/>
  </joint>
  <link name="wrist_roll_link">
    <inertial>
      <origin xyz="0.015 0 0" rpy="0 0 0"/>
      <mass value="0.135"/>
      <inertia ixx="0.000136688" ixy="0" ixz="0" iyy="7.84688e-05" iyz="0" izz="7.84688e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.015 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0.015 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="gripper_axis" type="fixed">
    <parent link="wrist_roll_link"/>
    <child link="gripper_link"/>
    <origin xyz="0.16645 0 0" rpy="0 0 0"/>
  </joint>
  <!-- Gripper body (palm) behind the frame's origin; the frame's x axis is the approach direction. -->
  <link name="gripper_link">
    <inertial>
      <origin xyz="-0.085 0 0" rpy="0 0 0"/>
      <mass value="1.52"/>
      <inertia ixx="0.00276133" ixy="0" ixz="0" iyy="0.00188733" iyz="0" izz="0.00340733"/>
    </inertial>
    <visual>
      <origin xyz="-0.085 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.13 0.07"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="-0.085 0 0" rpy="0 0 0"/>
      <geometry><box size="0.1 0.13 0.07"/></geometry>
    </collision>
  </link>
  <joint name="r_gripper_finger_joint" type="prismatic">
    <parent link="gripper_link"/>
    <child link="r_gripper_finger_link"/>
    <origin xyz="0 0.015425 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.05" effort="60" velocity="0.05"/>
  </joint>
  <link name="r_gripper_finger_link">
    <inertial>
      <origin xyz="-0.005 -0.0045 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="8.66667e-06" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="2.66667e-05"/>
    </inertial>
    <visual>
      <origin xyz="-0.005 -0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.02 0.03"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.005 -0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.02 0.03"/></geometry>
    </collision>
  </link>
  <joint name="l_gripper_finger_joint" type="prismatic">
    <parent link="gripper_link"/>
    <child link="l_gripper_finger_link"/>
    <origin xyz="0 -0.015425 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.05" effort="60" velocity="0.05"/>
  </joint>
  <link name="l_gripper_finger_link">
    <inertial>
      <origin xyz="-0.005 0.0045 0" rpy="0 0 0"/>
      <mass value="0.08"/>
      <inertia ixx="8.66667e-06" ixy="0" ixz="0" iyy="3e-05" iyz="0" izz="2.66667e-05"/>
    </inertial>
    <visual>
      <origin xyz="-0.005 0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.02 0.03"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="-0.005 0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.02 0.03"/></geometry>
    </collision>
  </link>
  <joint name="head_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="head_pan_link"/>
    <origin xyz="0.053125 0 0.603001" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.57" upper="1.57" effort="0.32" velocity="1.57"/>
  </joint>
  <link name="head_pan_link">
    <inertial>
      <origin xyz="0.06 0 0.025" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00212083" ixy="0" ixz="0" iyy="0.00145417" iyz="0" izz="0.00336667"/>
    </inertial>
    <visual>
      <origin xyz="0.06 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.18 0.22 0.05"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="0.06 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.18 0.22 0.05"/></geometry>
    </collision>
  </link>
  <joint name="head_tilt_joint" type="revolute">
    <parent link="head_pan_link"/>
    <child link="head_tilt_link"/>
    <origin xyz="0.14253 0 0.057999" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.76" upper="1.45" effort="0.68" velocity="1.57"/>
  </joint>
  <!-- Head: its front face 12.5 mm behind the camera frame, so the camera sees nothing of it. -->
  <link name="head_tilt_link">
    <inertial>
      <origin xyz="-0.0125 0 0.02" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00368333" ixy="0" ixz="0" iyy="0.000920833" iyz="0" izz="0.00377083"/>
    </inertial>
    <visual>
      <origin xyz="-0.0125 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.11 0.28 0.1"/></geometry>
      <material name="white"/>
    </visual>
    <collision>
      <origin xyz="-0.0125 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.11 0.28 0.1"/></geometry>
    </collision>
  </link>
  <joint name="head_camera_joint" type="fixed">
    <parent link="head_tilt_link"/>
    <child link="head_camera_link"/>
    <origin xyz="0.055 0 0.0225" rpy="0 0 0"/>
  </joint>
  <link name="head_camera_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="head_camera_rgb_joint" type="fixed">
    <parent link="head_camera_link"/>
    <child link="head_camera_rgb_frame"/>
    <origin xyz="0 0.02 0" rpy="0 0 0"/>
  </joint>
  <link name="head_camera_rgb_frame">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="head_camera_rgb_optical_joint" type="fixed">
    <parent link="head_camera_rgb_frame"/>
    <child link="head_camera_rgb_optical_frame"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <link name="head_camera_rgb_optical_frame">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="head_camera_depth_joint" type="fixed">
    <parent link="head_camera_link"/>
    <child link="head_camera_depth_frame"/>
    <origin xyz="0 0.045 0" rpy="0 0 0"/>
  </joint>
  <link name="head_camera_depth_frame">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="head_camera_depth_optical_joint" type="fixed">
    <parent link="head_camera_depth_frame"/>
    <child link="head_camera_depth_optical_frame"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <link name="head_camera_depth_optical_frame">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
</robot>
