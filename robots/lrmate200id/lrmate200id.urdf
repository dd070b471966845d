<?xml version="1.0"?>
<!--
  FANUC LR Mate 200iD-like arm for the cubecal digital twin.

  Kinematics: the ROS-Industrial fanuc_lrmate200id_support joint origins, axes
  and limits (lrmate200id_macro.xacro); all joint rpy are 0.
  Geometry: boxes and cylinders sized after the link dimensions in
  shared/reference/method.md. Units: metres, radians, kilograms.

  Added frames (fixed joints):
    base            FANUC world frame: base_link + 0.330 m along z.
    flange, tool0   ROS-Industrial end frames; tool0 z points out of the flange.
    torch, torch_tip, tcp
                    a welding-torch-like pointed tool on tool0; tcp is the tip.
    camera_mount    bracket on the top side of the J3 casing (link_3).
    camera_optical  the camera's optical frame: x right, y down, z forward (RDF).

  Joint angles are URDF angles. A FANUC controller couples J2/J3:
  joint_3(URDF) = J3(controller) + J2(controller); see robots/_kinematics.py.
-->
<robot name="lrmate200id">
  <material name="fanuc_yellow"><color rgba="0.96 0.76 0.05 1"/></material>
  <material name="fanuc_grey"><color rgba="0.25 0.25 0.25 1"/></material>
  <material name="copper"><color rgba="0.72 0.45 0.20 1"/></material>
  <material name="camera_black"><color rgba="0.08 0.08 0.08 1"/></material>

  <link name="base_link">
    <inertial><origin xyz="0 0 0.1"/><mass value="10"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <visual><origin xyz="0 0 0.10"/><geometry><cylinder radius="0.11" length="0.20"/></geometry><material name="fanuc_grey"/></visual>
    <collision><origin xyz="0 0 0.10"/><geometry><cylinder radius="0.11" length="0.20"/></geometry></collision>
  </link>

  <link name="base">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
  <joint name="base_link-base" type="fixed">
    <parent link="base_link"/><child link="base"/>
    <origin xyz="0 0 0.330" rpy="0 0 0"/>
  </joint>

  <link name="link_1">
    <inertial><origin xyz="0 0 -0.05"/><mass value="6"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial>
    <visual><origin xyz="0.02 0 -0.05"/><geometry><box size="0.20 0.18 0.16"/></geometry><material name="fanuc_yellow"/></visual>
    <collision><origin xyz="0.02 0 -0.05"/><geometry><box size="0.20 0.18 0.16"/></geometry></collision>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/><child link="link_1"/>
    <origin xyz="0 0 0.330" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" effort="0" velocity="7.8540"/>
  </joint>

  <link name="link_2">
    <inertial><origin xyz="0 0 0.165"/><mass value="5"/><inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.02"/></inertial>
    <visual><origin xyz="0 0 0.165"/><geometry><box size="0.14 0.235 0.45"/></geometry><material name="fanuc_yellow"/></visual>
    <collision><origin xyz="0 0 0.165"/><geometry><box size="0.14 0.235 0.45"/></geometry></collision>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0.050 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.7453" upper="2.5307" effort="0" velocity="6.6323"/>
  </joint>

  <link name="link_3">
    <inertial><mass value="3"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.16 0.14 0.14"/></geometry><material name="fanuc_yellow"/></visual>
    <collision><geometry><box size="0.16 0.14 0.14"/></geometry></collision>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0 0 0.330" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-1.2217" upper="3.5779" effort="0" velocity="9.0757"/>
  </joint>

  <link name="link_4">
    <inertial><origin xyz="0.235 0 0"/><mass value="2"/><inertia ixx="0.005" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
    <visual><origin xyz="0.185 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.05" length="0.19"/></geometry><material name="fanuc_yellow"/></visual>
    <collision><origin xyz="0.185 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.05" length="0.19"/></geometry></collision>
  </link>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0 0 0.035" rpy="0 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="-3.3161" upper="3.3161" effort="0" velocity="9.5993"/>
  </joint>

  <link name="link_5">
    <inertial><mass value="1"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/></inertial>
    <visual><geometry><box size="0.12 0.075 0.085"/></geometry><material name="fanuc_yellow"/></visual>
    <collision><geometry><box size="0.12 0.075 0.085"/></geometry></collision>
  </link>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0.335 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2.1817" upper="2.1817" effort="0" velocity="9.5120"/>
  </joint>

  <link name="link_6">
    <inertial><origin xyz="0.07 0 0"/><mass value="0.3"/><inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0003"/></inertial>
    <visual><origin xyz="-0.0075 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.03" length="0.015"/></geometry><material name="fanuc_grey"/></visual>
    <collision><origin xyz="-0.0075 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.03" length="0.015"/></geometry></collision>
  </link>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0.080 0 0" rpy="0 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="-6.2832" upper="6.2832" effort="0" velocity="17.4533"/>
  </joint>

  <link name="flange">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
  <joint name="joint_6-flange" type="fixed">
    <parent link="link_6"/><child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool0">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/><child link="tool0"/>
    <origin xyz="0 0 0" rpy="3.141592653589793 -1.5707963267948966 0"/>
  </joint>

  <!-- Welding-torch-like tool on tool0: a straight body along tool0 z (r 22 mm,
       0-120 mm), then a neck bent 35 deg toward tool0 +x (r 9 mm, 60 mm long) and a
       pointed contact tip (r 1.5 mm, 25 mm). The bend keeps the wrist (J5) bent
       when the tip points down, away from the wrist singularity, as real torch
       necks do. tcp: the tip, z along the neck. Only torch_tip may touch the piece. -->
  <link name="torch">
    <inertial><origin xyz="0 0 0.08"/><mass value="0.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0002"/></inertial>
    <visual><origin xyz="0 0 0.06"/><geometry><cylinder radius="0.022" length="0.12"/></geometry><material name="fanuc_grey"/></visual>
    <visual><origin xyz="0.017207 0.000000 0.144575" rpy="0 0.610865 0"/><geometry><cylinder radius="0.009" length="0.06"/></geometry><material name="copper"/></visual>
    <collision><origin xyz="0 0 0.06"/><geometry><cylinder radius="0.022" length="0.12"/></geometry></collision>
    <collision><origin xyz="0.017207 0.000000 0.144575" rpy="0 0.610865 0"/><geometry><cylinder radius="0.009" length="0.06"/></geometry></collision>
  </link>
  <joint name="tool0-torch" type="fixed">
    <parent link="tool0"/><child link="torch"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="torch_tip">
    <inertial><origin xyz="0.041584 0.000000 0.179389"/><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-7"/></inertial>
    <visual><origin xyz="0.041584 0.000000 0.179389" rpy="0 0.610865 0"/><geometry><cylinder radius="0.0015" length="0.025"/></geometry><material name="copper"/></visual>
    <collision><origin xyz="0.041584 0.000000 0.179389" rpy="0 0.610865 0"/><geometry><cylinder radius="0.0015" length="0.025"/></geometry></collision>
  </link>
  <joint name="torch-torch_tip" type="fixed">
    <parent link="torch"/><child link="torch_tip"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tcp">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
  <joint name="torch_tip-tcp" type="fixed">
    <parent link="torch_tip"/><child link="tcp"/>
    <origin xyz="0.048754 0.000000 0.189628" rpy="0 0.610865 0"/>
  </joint>

  <!-- Forearm camera bracket on the top side of the J3 casing (link_3), cantilevered
       to the arm's left (+y) so that the camera looks down past the casing and the
       forearm. camera_mount is the camera body frame (x forward along the view,
       y left, z up); with the default capture joints (deg: J1 -9, J2 -32,
       joint_3 -32, J4 0, J5 10, J6 0) it sees the target from about 0.92 m,
       pitched 47.5 deg down. camera_optical: x right, y down, z forward. -->
  <link name="camera_mount">
    <inertial><mass value="0.75"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
    <visual><origin xyz="-0.04 0 0"/><geometry><box size="0.06 0.20 0.06"/></geometry><material name="camera_black"/></visual>
    <collision><origin xyz="-0.04 0 0"/><geometry><box size="0.06 0.20 0.06"/></geometry></collision>
  </link>
  <joint name="link_3-camera_mount" type="fixed">
    <parent link="link_3"/><child link="camera_mount"/>
    <origin xyz="0.03 0.125 0.13" rpy="0 0.829031 -0.235619"/>
  </joint>
  <link name="camera_bracket">
    <inertial><mass value="0.1"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <visual><origin xyz="0.0 0.07 0.10"/><geometry><box size="0.05 0.14 0.012"/></geometry><material name="fanuc_grey"/></visual>
  </link>
  <joint name="link_3-camera_bracket" type="fixed">
    <parent link="link_3"/><child link="camera_bracket"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="camera_optical">
    <inertial><mass value="0.001"/><inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-7" iyz="0" izz="1e-7"/></inertial>
  </link>
  <joint name="camera_mount-camera_optical" type="fixed">
    <parent link="camera_mount"/><child link="camera_optical"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
</robot>
