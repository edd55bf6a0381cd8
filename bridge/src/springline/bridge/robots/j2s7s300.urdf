<?xml version="1.0"?>
<!--
  Kinova Jaco2 7-DOF spherical wrist, 3 fingers (j2s7s300): kinematic model written by the
  Springline project from Kinova's published kinematics (joint frames of kinova-ros'
  j2s7s300.xacro; lateral offset e2 = 0.0098 m from Kinova's DH parameters, which is what the
  robot itself uses to report its tool position).

  Every arm joint is a plain revolute joint, so the configuration is exactly 7 numbers
  (Kinova's continuous joints 1, 3, 5, 7 get wide limits of +-2 pi). Angles equal the Kinova SDK
  angles in radians (all joints at pi is the straight-up "candle" pose, tool at z = 1.2603 m).
  Velocity limits: 36 deg/s (big actuators, joints 1-4), 48 deg/s (small actuators, 5-7).
  Kinematics only: no meshes, no inertias (the bridge needs none).
-->
<robot name="j2s7s300">
  <link name="root"/>
  <joint name="j2s7s300_joint_base" type="fixed">
    <parent link="root"/>
    <child link="j2s7s300_link_base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="j2s7s300_link_base"/>
  <link name="j2s7s300_link_1"/>
  <!-- continuous in Kinova's URDF -->
  <joint name="j2s7s300_joint_1" type="revolute">
    <parent link="j2s7s300_link_base"/>
    <child link="j2s7s300_link_1"/>
    <origin xyz="0 0 0.15675" rpy="0 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="0.6283" effort="40"/>
  </joint>
  <link name="j2s7s300_link_2"/>
  <!-- 47..313 deg -->
  <joint name="j2s7s300_joint_2" type="revolute">
    <parent link="j2s7s300_link_1"/>
    <child link="j2s7s300_link_2"/>
    <origin xyz="0 0 -0.11875" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.8203047484373349" upper="5.462880558742252" velocity="0.6283" effort="80"/>
  </joint>
  <link name="j2s7s300_link_3"/>
  <!-- continuous in Kinova's URDF -->
  <joint name="j2s7s300_joint_3" type="revolute">
    <parent link="j2s7s300_link_2"/>
    <child link="j2s7s300_link_3"/>
    <origin xyz="0 -0.205 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="0.6283" effort="40"/>
  </joint>
  <link name="j2s7s300_link_4"/>
  <!-- 30..330 deg -->
  <joint name="j2s7s300_joint_4" type="revolute">
    <parent link="j2s7s300_link_3"/>
    <child link="j2s7s300_link_4"/>
    <origin xyz="0 0 -0.205" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.5235987755982988" upper="5.759586531581287" velocity="0.6283" effort="40"/>
  </joint>
  <link name="j2s7s300_link_5"/>
  <!-- continuous in Kinova's URDF; z = -e2 (Kinova DH lateral offset) -->
  <joint name="j2s7s300_joint_5" type="revolute">
    <parent link="j2s7s300_link_4"/>
    <child link="j2s7s300_link_5"/>
    <origin xyz="0 0.2073 -0.0098" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="0.8378" effort="20"/>
  </joint>
  <link name="j2s7s300_link_6"/>
  <!-- 65..295 deg -->
  <joint name="j2s7s300_joint_6" type="revolute">
    <parent link="j2s7s300_link_5"/>
    <child link="j2s7s300_link_6"/>
    <origin xyz="0 0 -0.10375" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="1.1344640137963142" upper="5.148721293383272" velocity="0.8378" effort="20"/>
  </joint>
  <link name="j2s7s300_link_7"/>
  <!-- continuous in Kinova's URDF -->
  <joint name="j2s7s300_joint_7" type="revolute">
    <parent link="j2s7s300_link_6"/>
    <child link="j2s7s300_link_7"/>
    <origin xyz="0 0.10375 0" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="0.8378" effort="20"/>
  </joint>
  <link name="j2s7s300_end_effector"/>
  <joint name="j2s7s300_joint_end_effector" type="fixed">
    <parent link="j2s7s300_link_7"/>
    <child link="j2s7s300_end_effector"/>
    <origin xyz="0 0 -0.16" rpy="3.141592653589793 0 1.5707963267948966"/>
  </joint>
</robot>
