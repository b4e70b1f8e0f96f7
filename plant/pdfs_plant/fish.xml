<!--
  PD-FS reference plant: the paper's 25 cm, 1.4839 kg, 3-joint robotic fish (appendix D),
  planar (x, y, yaw), in water, with MuJoCo's ellipsoid fluid model.

  Frames: world z up; the head frame has x forward (towards the nose), y left, z up.
  The root joints are slide x, slide y, hinge z in the world, so pose (0,0,0) is the head
  at the origin facing +x. Gravity is off: the fish is neutrally buoyant (paper: 1483.9 g,
  trimmed to float level), so weight and buoyancy cancel and the vertical is constrained.

  Segment lengths (nose to trailing edge = 0.250 m):
    head  +0.055 .. -0.045 (0.100 m; holds battery, MCU, IMU, servo 1)
    link1 0.050 m (servo 2), link2 0.050 m (servo 3), link3 0.050 m (peduncle + caudal fin)
  Masses sum to 1.4839 kg (0.800 + 0.330 + 0.240 + 0.1139).
  Servo gains, limits, damping and armature below are the defaults of PlantParams and are
  overwritten from PlantParams when the plant loads this file (params.py is the one source).
  Units: SI (m, kg, s, rad, N, N m).
-->
<mujoco model="pdfs_fish">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 0" density="1000" viscosity="0.00089"
          integrator="implicitfast" wind="0 0 0">
    <flag contact="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" fluidshape="ellipsoid" rgba="0.3 0.5 0.8 1"/>
    <joint armature="0.0003" damping="0.2807"/>
    <position kp="22.5" forcerange="-1.96 1.96" ctrlrange="-0.7854 0.7854"/>
  </default>
  <worldbody>
    <!-- geom sizes are the fluid model's ellipsoids (semi-axes x, y, z: half length, half
         width, half height); the links are flat plates, the lateral "keel" of each segment,
         thin so that the axial flow sees little of them (they sit in the head's wake). -->
    <body name="head" pos="0 0 0">
      <joint name="root_x" type="slide" axis="1 0 0" armature="0" damping="0"/>
      <joint name="root_y" type="slide" axis="0 1 0" armature="0" damping="0"/>
      <joint name="root_yaw" type="hinge" axis="0 0 1" armature="0" damping="0"/>
      <inertial pos="0 0 0" mass="0.800" diaginertia="0.0012 0.0012 0.0009"/>
      <geom name="head" type="ellipsoid" size="0.055 0.030 0.050" fluidcoef="0.1 0.02 1.5 1.0 0"/>
      <site name="imu" pos="0 0 0" size="0.005"/>
      <body name="link1" pos="-0.045 0 0">
        <joint name="j1" type="hinge" axis="0 0 1"/>
        <inertial pos="-0.025 0 0" mass="0.330" diaginertia="0.00025 0.00025 0.00012"/>
        <geom name="link1" type="ellipsoid" pos="-0.025 0 0" size="0.030 0.004 0.045" fluidcoef="0.3 0.01 1.5 1.0 0"/>
        <site name="c1" pos="-0.025 0 0" size="0.003"/>
        <body name="link2" pos="-0.050 0 0">
          <joint name="j2" type="hinge" axis="0 0 1"/>
          <inertial pos="-0.025 0 0" mass="0.240" diaginertia="0.00014 0.00014 0.00006"/>
          <geom name="link2" type="ellipsoid" pos="-0.025 0 0" size="0.030 0.004 0.038" fluidcoef="0.3 0.01 1.5 1.0 0"/>
          <site name="c2" pos="-0.025 0 0" size="0.003"/>
          <body name="link3" pos="-0.050 0 0">
            <joint name="j3" type="hinge" axis="0 0 1"/>
            <inertial pos="-0.020 0 0" mass="0.1139" diaginertia="0.00005 0.00005 0.00002"/>
            <geom name="peduncle" type="ellipsoid" pos="-0.010 0 0" size="0.012 0.004 0.022" fluidcoef="0.3 0.01 1.5 1.0 0"/>
            <geom name="fin" type="ellipsoid" pos="-0.035 0 0" size="0.015 0.002 0.045" fluidcoef="0.2 0.01 1.5 0 0" rgba="0.9 0.5 0.2 1"/>
            <site name="c3" pos="-0.020 0 0" size="0.003"/>
            <site name="te" pos="-0.050 0 0" size="0.004"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="s1" joint="j1"/>
    <position name="s2" joint="j2"/>
    <position name="s3" joint="j3"/>
  </actuator>
  <sensor>
    <actuatorfrc name="tau1" actuator="s1"/>
    <actuatorfrc name="tau2" actuator="s2"/>
    <actuatorfrc name="tau3" actuator="s3"/>
    <jointvel name="w1" joint="j1"/>
    <jointvel name="w2" joint="j2"/>
    <jointvel name="w3" joint="j3"/>
    <accelerometer name="acc" site="imu"/>
    <gyro name="gyro" site="imu"/>
    <velocimeter name="head_vel" site="imu"/>
    <velocimeter name="te_vel" site="te"/>
    <accelerometer name="acc1" site="c1"/>
    <accelerometer name="acc2" site="c2"/>
    <accelerometer name="acc3" site="c3"/>
    <velocimeter name="vel1" site="c1"/>
    <velocimeter name="vel2" site="c2"/>
    <velocimeter name="vel3" site="c3"/>
  </sensor>
</mujoco>
