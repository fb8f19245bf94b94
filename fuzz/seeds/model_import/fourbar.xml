<!--
  The thesis four-bar robot (Table 2.1, SI) in MJCF, the same mechanism as fourbar.urdf: five
  subassemblies (base and housing welded: bodies without a joint; links 1-3 on hinges), the
  loop closed at pin C by <equality><connect>, the 1:4 pulley as the motor's gear.

  Frames (docs/model.md): O = (0, 0) for link 1, P = (-l, 0) for link 3, motion in the x-y
  plane; joint1's position is theta1, the absolute angle of link 1 from +x. The file's
  configuration is the robot assembled at theta1 = 0 on the "up" branch: link 2 is turned by
  phi2(0) = 2.6287897014942664 rad, link 3 by theta3(0) = 0.6951930998290507 rad. MuJoCo's
  connect anchor is in body1's (link2's) frame, at the end of link 2; body2's point is where the
  anchor lies in this configuration, the end of link 3.

  Izz about each centre of mass is Table 2.1's; Ixx, Iyy (outside the planar dynamics) are those
  of a bar.
-->
<mujoco model="fourbar_thesis">
  <compiler angle="radian" eulerseq="xyz"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="base">
      <inertial pos="-0.07 0 -0.02" mass="1.2" diaginertia="2.0e-3 3.0e-3 4.5e-3"/>
      <geom type="box" size="0.12 0.05 0.01" pos="-0.07 0 -0.02" contype="0" conaffinity="0"/>
      <body name="housing" pos="0 0 0.05">
        <inertial pos="-0.07 0 0.01" mass="0.45" diaginertia="4.0e-4 9.0e-4 1.1e-3"/>
        <!-- Link 1: d1 = 68.58 mm, Lc1 = 29.748 mm, m1 = 0.088 kg, I1 = 6.449e-5 kg m^2. -->
        <body name="link1" pos="0 0 0">
          <joint name="joint1" type="hinge" pos="0 0 0" axis="0 0 1"/>
          <inertial pos="0.029748 0 0" mass="0.088" diaginertia="6.449e-6 6.12655e-5 6.449e-5"/>
          <geom type="capsule" fromto="0 0 0 0.06858 0 0" size="0.005" contype="0" conaffinity="0"/>
          <!-- Link 2: d2 = 149.225 mm, Lc2 = d2/2, m2 = 0.166 kg, I2 = 4.63e-4 kg m^2. -->
          <body name="link2" pos="0.06858 0 0.006" euler="0 0 2.6287897014942664">
            <joint name="joint2" type="hinge" axis="0 0 1"/>
            <inertial pos="0.0746125 0 0" mass="0.166" diaginertia="4.63e-5 4.3985e-4 4.63e-4"/>
            <geom type="capsule" fromto="0 0 0 0.149225 0 0" size="0.005" contype="0" conaffinity="0"/>
          </body>
        </body>
        <!-- Link 3: d3 = 114.3 mm, Lc3 = 53.54 mm, m3 = 0.138 kg, I3 = 2.265e-4 kg m^2. -->
        <body name="link3" pos="-0.149225 0 0.012" euler="0 0 0.6951930998290507">
          <joint name="joint3" type="hinge" axis="0 0 1"/>
          <inertial pos="0.05354 0 0" mass="0.138" fullinertia="2.265e-5 2.15175e-4 2.265e-4 1.0e-6 0 0"/>
          <geom type="capsule" fromto="0 0 0 0.1143 0 0" size="0.005" contype="0" conaffinity="0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <!-- Pin C: end of link 2 (anchor, link2's frame) on the end of link 3. -->
    <connect name="pin_c" body1="link2" body2="link3" anchor="0.149225 0 0"/>
  </equality>
  <actuator>
    <!-- The 1:4 pulley: joint torque = 4 x motor torque. -->
    <motor name="motor" joint="joint1" gear="4"/>
  </actuator>
</mujoco>
