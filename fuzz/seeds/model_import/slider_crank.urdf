<?xml version="1.0"?>
<!--
  An offset slider-crank: a mechanism the hand-derived four-bar model cannot describe (one
  prismatic joint). Crank r = 50 mm turning about O = (0, 0); connecting rod L = 150 mm; the
  slider moves along the line y = e = 10 mm. Motion in the x-y plane.

  The file's configuration is the mechanism assembled at crank angle 0: the slider's joint
  origin is at x0 = r + sqrt(L^2 - e^2) = 0.19966629547095766 m, the rod is turned by
  psi0 = asin(e / L) = 0.06671614841022526 rad. So slide's position is x_slider - x0 and
  rod_pin's is psi - theta - psi0.

  No <transmission>: the input is the first movable joint on the ground ("crank"), with
  transmission ratio 1.
-->
<robot name="slider_crank">
  <link name="frame">
    <inertial>
      <origin xyz="0.1 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-2" iyz="0" izz="1e-2"/>
    </inertial>
  </link>

  <!-- Crank: m = 0.1 kg, centre of mass 20 mm from O, Izz = 3e-5 kg m^2. -->
  <link name="crank">
    <inertial>
      <origin xyz="0.02 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="3e-6" ixy="0" ixz="0" iyy="2.8e-5" iyz="0" izz="3e-5"/>
    </inertial>
  </link>

  <!-- Rod: m = 0.12 kg, centre of mass 70 mm from the crank pin, Izz = 2.5e-4 kg m^2. -->
  <link name="rod">
    <inertial>
      <origin xyz="0.07 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="2.5e-5" ixy="0" ixz="0" iyy="2.4e-4" iyz="0" izz="2.5e-4"/>
    </inertial>
  </link>

  <!-- Slider: m = 0.2 kg (it does not turn; its inertia does not enter). -->
  <link name="slider">
    <inertial>
      <origin xyz="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="2e-5" ixy="0" ixz="0" iyy="3e-5" iyz="0" izz="3e-5"/>
    </inertial>
  </link>

  <joint name="crank" type="continuous">
    <parent link="frame"/>
    <child link="crank"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>

  <joint name="rod_pin" type="continuous">
    <parent link="crank"/>
    <child link="rod"/>
    <origin xyz="0.05 0 0.005" rpy="0 0 0.06671614841022526"/>
    <axis xyz="0 0 1"/>
  </joint>

  <joint name="slide" type="prismatic">
    <parent link="frame"/>
    <child link="slider"/>
    <origin xyz="0.19966629547095766 0.01 0.01"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.2" upper="0.2" effort="100" velocity="10"/>
  </joint>

  <!-- Wrist pin: end of the rod on the slider. -->
  <loop_closure name="wrist_pin" type="revolute">
    <parent link="rod"/>
    <child link="slider"/>
    <parent_origin xyz="0.15 0 0"/>
    <child_origin xyz="0 0 0"/>
  </loop_closure>
</robot>
