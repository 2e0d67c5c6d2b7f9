<?xml version="1.0"?>
<!-- MARIS-like UVMS: R2 ROV (vehicle) + UMA-like 7-DOF electric arm + 3-finger gripper.
     Generated numbers, documented in docs/robot.md. SI units. The vehicle and arm base
     frames are SNAME body frames (x forward, y starboard, z down); `cam` is the left
     camera's OpenCV optical frame (x right, y down, z forward). Collision geometry is
     the visual geometry inflated by 5 mm (boxes, cylinders, spheres only). -->
<robot name="maris_uvms">
  <material name="hull_white"><color rgba="0.85 0.85 0.82 1"/></material>
  <material name="frame_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="arm_grey"><color rgba="0.55 0.57 0.60 1"/></material>
  <material name="arm_dark"><color rgba="0.20 0.20 0.22 1"/></material>
  <material name="gripper_black"><color rgba="0.08 0.08 0.08 1"/></material>
  <material name="finger_white"><color rgba="0.92 0.92 0.90 1"/></material>
  <!-- R2 ROV, 1.3 x 0.9 x 1.0 m, 400 kg; inertia from the RexROV-scaled numbers -->
  <link name="vehicle">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="400"/>
      <inertia ixx="40" ixy="0" ixz="0" iyy="61" iyz="0" izz="53"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><box size="1.3 0.9 0.8"/></geometry>
      <material name="hull_white"/>
    </visual>
    <visual>
      <origin xyz="0 0.39 0.4" rpy="0 0 0"/>
      <geometry><box size="1.3 0.12 0.2"/></geometry>
      <material name="frame_grey"/>
    </visual>
    <visual>
      <origin xyz="0 -0.39 0.4" rpy="0 0 0"/>
      <geometry><box size="1.3 0.12 0.2"/></geometry>
      <material name="frame_grey"/>
    </visual>
    <visual>
      <origin xyz="0.85 0 0.37" rpy="0 0 0"/>
      <geometry><box size="0.4 0.5 0.06"/></geometry>
      <material name="frame_grey"/>
    </visual>
    <visual>
      <origin xyz="0.985721239 -0.14 0.3733955557" rpy="0.6981317008 0 1.5707963268"/>
      <geometry><cylinder radius="0.05" length="0.16"/></geometry>
      <material name="arm_dark"/>
    </visual>
    <visual>
      <origin xyz="0.985721239 0.14 0.3733955557" rpy="0.6981317008 0 1.5707963268"/>
      <geometry><cylinder radius="0.05" length="0.16"/></geometry>
      <material name="arm_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><box size="1.3 0.9 0.8"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.39 0.4" rpy="0 0 0"/>
      <geometry><box size="1.3 0.12 0.2"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.39 0.4" rpy="0 0 0"/>
      <geometry><box size="1.3 0.12 0.2"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.85 0 0.37" rpy="0 0 0"/>
      <geometry><box size="0.4 0.5 0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.985721239 -0.14 0.3733955557" rpy="0.6981317008 0 1.5707963268"/>
      <geometry><cylinder radius="0.05" length="0.16"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.985721239 0.14 0.3733955557" rpy="0.6981317008 0 1.5707963268"/>
      <geometry><cylinder radius="0.05" length="0.16"/></geometry>
    </collision>
  </link>
  <!-- arm mounting flange; z down like the vehicle, x backward -->
  <link name="arm_base">
  </link>
  <joint name="vehicle_to_arm_base" type="fixed">
    <parent link="vehicle"/>
    <child link="arm_base"/>
    <origin xyz="0.85 0 0.4" rpy="0 0 3.1415926536"/>
  </joint>
  <!-- LEFT camera optical frame (x right, y down, z forward) -->
  <link name="cam">
  </link>
  <!-- optical z pitched 50 deg below vehicle x; optical x = vehicle y -->
  <joint name="vehicle_to_cam" type="fixed">
    <parent link="vehicle"/>
    <child link="cam"/>
    <origin xyz="1.05 -0.14 0.45" rpy="0.6981317008 0 1.5707963268"/>
  </joint>
  <!-- shoulder turret (yaw) carrying the shoulder pitch motor -->
  <link name="arm_link_1">
    <inertial>
      <origin xyz="0 0 0.0890544413" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.0146509" ixy="0" ixz="0" iyy="0.013065" iyz="0" izz="0.01148"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.12"/></geometry>
      <material name="arm_dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.12" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.065" length="0.15"/></geometry>
      <material name="arm_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.13"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.12" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.07" length="0.16"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_1" type="revolute">
    <parent link="arm_base"/>
    <child link="arm_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.75" upper="1.75" velocity="0.4" effort="80"/>
    <dynamics damping="5.0" friction="1.0"/>
  </joint>
  <!-- upper arm with the elbow motor housing -->
  <link name="arm_link_2">
    <inertial>
      <origin xyz="0 0 0.2696449704" rpy="0 0 0"/>
      <mass value="6"/>
      <inertia ixx="0.124523" ixy="0" ixz="0" iyy="0.123273" iyz="0" izz="0.0108146"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.21" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.42"/></geometry>
      <material name="arm_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.42" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
      <material name="arm_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.21" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.43"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.42" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.065" length="0.15"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_2" type="revolute">
    <parent link="arm_link_1"/>
    <child link="arm_link_2"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.75" velocity="0.3" effort="120"/>
    <dynamics damping="5.0" friction="1.0"/>
  </joint>
  <!-- T-shaped link: stem from the elbow, cross-bar offsetting the forearm 0.15 m -->
  <link name="arm_link_3">
    <inertial>
      <origin xyz="-0.0603666992 0 0.0612200195" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.00557124" ixy="0" ixz="0.00212007" iyy="0.0259805" iyz="0" izz="0.0267508"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.05"/></geometry>
      <material name="arm_dark"/>
    </visual>
    <visual>
      <origin xyz="-0.075 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.27 0.1 0.06"/></geometry>
      <material name="arm_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.075 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.28 0.11 0.07"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_3" type="revolute">
    <parent link="arm_link_2"/>
    <child link="arm_link_3"/>
    <origin xyz="0 0 0.42" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.4" upper="1.6" velocity="0.35" effort="80"/>
    <dynamics damping="5.0" friction="1.0"/>
  </joint>
  <!-- forearm (roll) with the wrist pitch housing -->
  <link name="arm_link_4">
    <inertial>
      <origin xyz="0 0 0.2182677165" rpy="0 0 0"/>
      <mass value="4.5"/>
      <inertia ixx="0.0665216" ixy="0" ixz="0" iyy="0.0658579" iyz="0" izz="0.00606149"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.36"/></geometry>
      <material name="arm_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.36" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.045" length="0.12"/></geometry>
      <material name="arm_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.18" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.37"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.36" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.05" length="0.13"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_4" type="revolute">
    <parent link="arm_link_3"/>
    <child link="arm_link_4"/>
    <origin xyz="-0.15 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="0.5" effort="40"/>
    <dynamics damping="5.0" friction="1.0"/>
  </joint>
  <!-- wrist pitch link with the wrist yaw housing -->
  <link name="arm_link_5">
    <inertial>
      <origin xyz="0 0 0.04875" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.00146016" ixy="0" ixz="0" iyy="0.00186641" iyz="0" izz="0.00160625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.06"/></geometry>
      <material name="arm_dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.06" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.04" length="0.1"/></geometry>
      <material name="arm_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.06" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_5" type="revolute">
    <parent link="arm_link_4"/>
    <child link="arm_link_5"/>
    <origin xyz="0 0 0.36" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.9" upper="1.9" velocity="0.5" effort="30"/>
    <dynamics damping="5.0" friction="1.0"/>
  </joint>
  <!-- wrist yaw link -->
  <link name="arm_link_6">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00073" ixy="0" ixz="0" iyy="0.00073" iyz="0" izz="0.00096"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.05"/></geometry>
      <material name="arm_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_6" type="revolute">
    <parent link="arm_link_5"/>
    <child link="arm_link_6"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.3" upper="1.3" velocity="0.5" effort="25"/>
    <dynamics damping="5.0" friction="1.0"/>
  </joint>
  <!-- wrist roll flange with the F/T sensor -->
  <link name="arm_link_7">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.000833333" ixy="0" ixz="0" iyy="0.000833333" iyz="0" izz="0.00125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.05"/></geometry>
      <material name="arm_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="arm_joint_7" type="revolute">
    <parent link="arm_link_6"/>
    <child link="arm_link_7"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="0.6" effort="15"/>
    <dynamics damping="5.0" friction="1.0"/>
  </joint>
  <!-- gripper palm (actuation module, palm camera, LEDs) -->
  <link name="palm">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.00604375" ixy="0" ixz="0" iyy="0.00604375" iyz="0" izz="0.0108375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.085" length="0.05"/></geometry>
      <material name="gripper_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="arm_link_7_to_palm" type="fixed">
    <parent link="arm_link_7"/>
    <child link="palm"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
  <!-- end-effector: centre of the grasp between the fingers, z = approach -->
  <link name="ee">
  </link>
  <joint name="palm_to_ee" type="fixed">
    <parent link="palm"/>
    <child link="ee"/>
    <origin xyz="0 0 0.11" rpy="0 0 0"/>
  </joint>
  <!-- thumb, azimuth 180 deg (palm -x): proximal + distal segment as one rigid link -->
  <link name="finger_link_1">
    <inertial>
      <origin xyz="-0.0069093681 0 0.0832357487" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000568966" ixy="0" ixz="9.82552e-05" iyy="0.000584472" iyz="0" izz="5.30059e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.02 0.03 0.1"/></geometry>
      <material name="finger_white"/>
    </visual>
    <visual>
      <origin xyz="-0.0167798939 0 0.1307153897" rpy="0 -0.5 0"/>
      <geometry><box size="0.02 0.03 0.07"/></geometry>
      <material name="finger_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.03 0.04 0.11"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.0167798939 0 0.1307153897" rpy="0 -0.5 0"/>
      <geometry><box size="0.03 0.04 0.08"/></geometry>
    </collision>
  </link>
  <!-- tangential axis; 0 = open, ~1.2 = closed -->
  <joint name="finger_1" type="revolute">
    <parent link="palm"/>
    <child link="finger_link_1"/>
    <origin xyz="-0.065 0 0.05" rpy="0 1.0519841083 3.1415926536"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="1.25" velocity="0.5" effort="10"/>
    <dynamics damping="5.0" friction="1.0"/>
  </joint>
  <!-- finger, azimuth +60 deg (palm +y side): proximal + distal segment as one rigid link -->
  <link name="finger_link_2">
    <inertial>
      <origin xyz="-0.0069093681 0 0.0832357487" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000568966" ixy="0" ixz="9.82552e-05" iyy="0.000584472" iyz="0" izz="5.30059e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.02 0.03 0.1"/></geometry>
      <material name="finger_white"/>
    </visual>
    <visual>
      <origin xyz="-0.0167798939 0 0.1307153897" rpy="0 -0.5 0"/>
      <geometry><box size="0.02 0.03 0.07"/></geometry>
      <material name="finger_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.03 0.04 0.11"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.0167798939 0 0.1307153897" rpy="0 -0.5 0"/>
      <geometry><box size="0.03 0.04 0.08"/></geometry>
    </collision>
  </link>
  <!-- tangential axis; 0 = open, ~1.2 = closed -->
  <joint name="finger_2" type="revolute">
    <parent link="palm"/>
    <child link="finger_link_2"/>
    <origin xyz="0.0325 0.0562916512 0.05" rpy="0 1.0519841083 1.0471975512"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="1.25" velocity="0.5" effort="10"/>
    <dynamics damping="5.0" friction="1.0"/>
  </joint>
  <!-- finger, azimuth -60 deg (palm -y side): proximal + distal segment as one rigid link -->
  <link name="finger_link_3">
    <inertial>
      <origin xyz="-0.0069093681 0 0.0832357487" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000568966" ixy="0" ixz="9.82552e-05" iyy="0.000584472" iyz="0" izz="5.30059e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.02 0.03 0.1"/></geometry>
      <material name="finger_white"/>
    </visual>
    <visual>
      <origin xyz="-0.0167798939 0 0.1307153897" rpy="0 -0.5 0"/>
      <geometry><box size="0.02 0.03 0.07"/></geometry>
      <material name="finger_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.03 0.04 0.11"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.0167798939 0 0.1307153897" rpy="0 -0.5 0"/>
      <geometry><box size="0.03 0.04 0.08"/></geometry>
    </collision>
  </link>
  <!-- tangential axis; 0 = open, ~1.2 = closed -->
  <joint name="finger_3" type="revolute">
    <parent link="palm"/>
    <child link="finger_link_3"/>
    <origin xyz="0.0325 -0.0562916512 0.05" rpy="0 1.0519841083 -1.0471975512"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="1.25" velocity="0.5" effort="10"/>
    <dynamics damping="5.0" friction="1.0"/>
  </joint>
</robot>
