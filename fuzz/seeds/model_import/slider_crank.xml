<!--
  The offset slider-crank of slider_crank.urdf in MJCF (crank r = 50 mm, rod L = 150 mm, slider
  line y = e = 10 mm), closed at the wrist pin by <connect>. Angles in degrees here (MuJoCo's
  default) to exercise the unit: psi0 = asin(e / L) = 3.822553729274344 deg. No actuator: the input is
  the first joint on the ground (crank), ratio 1.
-->
<mujoco model="slider_crank">
  <compiler angle="degree"/>
  <worldbody>
    <body name="frame" pos="0 0 0">
      <inertial pos="0.1 0 0" mass="2.0" diaginertia="1e-3 1e-2 1e-2"/>
      <body name="crank">
        <joint name="crank" type="hinge" axis="0 0 1"/>
        <inertial pos="0.02 0 0" mass="0.1" diaginertia="3e-6 2.8e-5 3e-5"/>
        <body name="rod" pos="0.05 0 0.005" euler="0 0 3.822553729274344">
          <joint name="rod_pin" type="hinge" axis="0 0 1"/>
          <inertial pos="0.07 0 0" mass="0.12" diaginertia="2.5e-5 2.4e-4 2.5e-4"/>
          <site name="rod_end" pos="0.15 0 0"/>
        </body>
      </body>
      <body name="slider" pos="0.19966629547095766 0.01 0.005">
        <joint name="slide" type="slide" axis="1 0 0" range="-0.2 0.2"/>
        <inertial pos="0 0 0" mass="0.2" diaginertia="2e-5 3e-5 3e-5"/>
        <site name="wrist" pos="0 0 0"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect name="wrist_pin" site1="rod_end" site2="wrist"/>
  </equality>
</mujoco>
