<?xml version="1.0"?>
<!--
  UR5 (CB3) for dangermap, written from Universal Robots' published DH parameters
  (../../../shared/REFERENCE.md, "UR5"): d1 = 0.089159, a2 = -0.425, a3 = -0.39225,
  d4 = 0.10915, d5 = 0.09465, d6 = 0.0823 m; alpha = [pi/2, 0, 0, pi/2, -pi/2, 0].

  Frames. The DH joint transform is T_i(q) = Rz(q) Tz(d_i) Tx(a_i) Rx(alpha_i); URDF puts the
  fixed part first, so each link frame here is DH frame i-1 turned by joint i (origin on joint
  i's axis, z along it), and joint i+1's <origin> is joint i's fixed part Tz(d_i) Tx(a_i)
  Rx(alpha_i). base_link is DH frame 0 (z up, on the joint 1 axis at the mounting face) and
  tool0 is exactly the DH flange frame 6, so forward kinematics of this file equals the DH
  chain (tests/planners check it to 1e-9).

  Limits. Position +-2 pi on every joint, the elbow +-pi (as UR recommends for planning);
  velocity pi rad/s = 180 deg/s on every joint; effort 150 N m (base, shoulder, elbow) and
  28 N m (wrists). URDF has no acceleration limit and UR does not publish one: dangermap uses
  8 rad/s^2 (RobotModelConfig::acceleration_rad_s2): rest to 180 deg/s in 0.39 s over 0.62 rad,
  within UR's own joint acceleration maxima and well above URScript's movej default of
  1.4 rad/s^2; execution runs at 60 % of it.

  Collision. One cylinder per housing or tube with the published radii (shoulder 0.060,
  upper arm 0.054, elbow 0.060, forearm 0.040, wrist 0.045 m) and the lateral link offsets
  (shoulder 0.13585 m out, elbow 0.1197 m back, wrist 1 0.093 m out). RobotModel turns each
  into the enclosing capsule (same axis and radius). Visual geometry repeats the cylinders.

  wrist_camera_link is the wrist camera's mount frame: the optical frame (x right, y down,
  z forward, as kernels::CameraModel), looking along the tool z axis, 0.07 m off the flange
  axis and 0.03 m behind the flange face.
-->
<robot name="ur5">
  <material name="ur_grey"><color rgba="0.7 0.7 0.7 1"/></material>
  <material name="ur_blue"><color rgba="0.35 0.55 0.75 1"/></material>
  <material name="camera_black"><color rgba="0.1 0.1 0.1 1"/></material>
  <link name="base_link">
    <!-- joint 1 housing, base to shoulder height (shoulder radius) -->
    <visual>
      <origin xyz="0 0 0.0445795" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.089159"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0445795" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.089159"/></geometry>
    </collision>
  </link>
  <link name="shoulder_link">
    <!-- joint 2 housing along the shoulder axis, 0.13585 m out -->
    <visual>
      <origin xyz="0 -0.067925 0.089159" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13585"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 -0.067925 0.089159" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13585"/></geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <!-- upper arm tube, 0.425 m, 0.13585 m out along the joint axis -->
    <visual>
      <origin xyz="-0.2125 0 0.13585" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="-0.2125 0 0.13585" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.054" length="0.425"/></geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <!-- elbow housing along joint 3, from the upper arm 0.1197 m back -->
    <visual>
      <origin xyz="0 0 0.076" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1197"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.076" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1197"/></geometry>
    </collision>
    <!-- forearm tube, 0.39225 m -->
    <visual>
      <origin xyz="-0.196125 0 0.01615" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.39225"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="-0.196125 0 0.01615" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.39225"/></geometry>
    </collision>
  </link>
  <link name="wrist_1_link">
    <!-- wrist 1 housing along joint 4, 0.093 m out (net d4) -->
    <visual>
      <origin xyz="0 0 0.06265" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.093"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.06265" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.093"/></geometry>
    </collision>
  </link>
  <link name="wrist_2_link">
    <!-- wrist 2 housing along joint 5 (d5) -->
    <visual>
      <origin xyz="0 0 0.047325" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09465"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.047325" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.09465"/></geometry>
    </collision>
  </link>
  <link name="wrist_3_link">
    <!-- wrist 3 housing along joint 6 up to the flange (d6) -->
    <visual>
      <origin xyz="0 0 0.04115" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.0823"/></geometry>
      <material name="ur_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04115" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.0823"/></geometry>
    </collision>
  </link>
  <link name="tool0"/>
  <link name="wrist_camera_link">
    <!-- the camera body (F200-sized, 0.15 m wide) across the optical x axis, its front
         5 mm behind the optical centre so that the camera's rays start outside its own
         collision capsule (the ray-traced renderer and the self-filter both see it) -->
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.015" length="0.15"/></geometry>
      <material name="camera_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.02" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.015" length="0.15"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="150"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.089159" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="150"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.141592653589793" effort="150"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.10915" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.141592653589793" effort="28"/>
  </joint>
  <!-- the DH flange: wrist 3's fixed part Tz(d6) -->
  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.0823" rpy="0 0 0"/>
  </joint>
  <joint name="wrist_camera_joint" type="fixed">
    <parent link="tool0"/>
    <child link="wrist_camera_link"/>
    <origin xyz="0 -0.07 -0.03" rpy="0 0 0"/>
  </joint>
</robot>
