<?xml version="1.0"?>
<!--
  The four-bar parallel robot of the thesis (Table 2.1, SI units) as five subassemblies
  (section 3.1): base and housing welded by a fixed joint, links 1, 2, 3 joined by revolute
  joints. Planar motion in the horizontal x-y plane; gravity along the joint axes (z).

  Frame convention (docs/model.md): ground pivot of link 1 at O = (0, 0), of link 3 at
  P = (-l, 0); theta1 = joint1's position = absolute angle of link 1 from +x, counter-clockwise.
  Each link frame has its x axis along the link, so the centre of mass is at (Lc, 0, 0).

  The file's configuration (all joint positions zero) is the robot assembled at theta1 = 0 on
  the "up" branch (C above the ground line): joint2 and joint3 origins carry the absolute link
  angles there, phi2 = 2.6287897014942664 rad and theta3 = 0.6951930998290507 rad, so joint2's
  position is theta2 - phi2(0) and joint3's is theta3 - theta3(0). The links sit in three
  layers (z = 0, 6, 12 mm above the housing) as in the CAD assembly; only their projection on
  the plane matters.

  Two extensions beyond a plain URDF tree, ignored by other URDF tools:
  - <loop_closure>: the revolute pin C between link 2 and link 3 that closes the loop;
  - the standard <transmission> names the actuated joint and, as mechanicalReduction, the 1:4
    pulley (motor turns per link turn: tau_motor = tau_link / 4).
  Inertia: Izz about each centre of mass is Table 2.1's; Ixx, Iyy (not in the thesis, they do not
  enter the planar dynamics) are those of a bar and satisfy the triangle inequality.
-->
<robot name="fourbar_thesis">

  <link name="base">
    <inertial>
      <origin xyz="-0.07 0 -0.02" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="2.0e-3" ixy="0" ixz="0" iyy="3.0e-3" iyz="0" izz="4.5e-3"/>
    </inertial>
  </link>

  <link name="housing">
    <inertial>
      <origin xyz="-0.07 0 0.01" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="4.0e-4" ixy="0" ixz="0" iyy="9.0e-4" iyz="0" izz="1.1e-3"/>
    </inertial>
  </link>

  <joint name="base_to_housing" type="fixed">
    <parent link="base"/>
    <child link="housing"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>

  <!-- Link 1: d1 = 68.58 mm, Lc1 = 29.748 mm, m1 = 0.088 kg, I1 = 6.449e-5 kg m^2. -->
  <link name="link1">
    <inertial>
      <!-- The inertia is written in a frame turned 0.3 rad about z; Izz is unchanged. -->
      <origin xyz="0.029748 0 0" rpy="0 0 0.3"/>
      <mass value="0.088"/>
      <inertia ixx="6.449e-6" ixy="0" ixz="0" iyy="6.12655e-5" iyz="0" izz="6.449e-5"/>
    </inertial>
  </link>

  <!-- Link 2: d2 = 149.225 mm, Lc2 = d2/2, m2 = 0.166 kg, I2 = 4.63e-4 kg m^2. -->
  <link name="link2">
    <inertial>
      <origin xyz="0.0746125 0 0" rpy="0 0 0"/>
      <mass value="0.166"/>
      <inertia ixx="4.63e-5" ixy="0" ixz="0" iyy="4.3985e-4" iyz="0" izz="4.63e-4"/>
    </inertial>
  </link>

  <!-- Link 3: d3 = 114.3 mm, Lc3 = 53.54 mm, m3 = 0.138 kg, I3 = 2.265e-4 kg m^2. -->
  <link name="link3">
    <inertial>
      <!-- Written upside down (turned pi about x): z flips, Izz is unchanged. -->
      <origin xyz="0.05354 0 0" rpy="3.141592653589793 0 0"/>
      <mass value="0.138"/>
      <inertia ixx="2.265e-5" ixy="1.0e-6" ixz="0" iyy="2.15175e-4" iyz="0" izz="2.265e-4"/>
    </inertial>
  </link>

  <!-- Actuated joint at O, driven through the 1:4 pulley. -->
  <joint name="joint1" type="continuous">
    <parent link="housing"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>

  <!-- Joint B between link 1 and link 2, at the end of link 1. -->
  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.06858 0 0.006" rpy="0 0 2.6287897014942664"/>
    <axis xyz="0 0 1"/>
  </joint>

  <!-- Ground pivot P of link 3, at (-l, 0). -->
  <joint name="joint3" type="continuous">
    <parent link="housing"/>
    <child link="link3"/>
    <origin xyz="-0.149225 0 0.012" rpy="0 0 0.6951930998290507"/>
    <axis xyz="0 0 1"/>
  </joint>

  <!-- Pin C: end of link 2 on end of link 3 (extension: closes the loop). -->
  <loop_closure name="pin_c" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <parent_origin xyz="0.149225 0 0"/>
    <child_origin xyz="0.1143 0 0"/>
  </loop_closure>

  <!-- The 1:4 pulley: motor turns 4 times per turn of link 1. -->
  <transmission name="pulley">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor">
      <mechanicalReduction>4</mechanicalReduction>
    </actuator>
  </transmission>

</robot>
