<!--
  Grasp-and-lift scene (lift stage). The Barrett WAM (wam.xml) is attached at
  "arm_mount", on a pedestal 0.3 m above the floor (vrdemo sets the height); the BarrettHand
  (barrett_hand.xml) is attached to the WAM's flange by vrdemo (docs/envs.md).
  A table stands in front of the arm (+x); the cylinder's spawn area is a
  rectangle on its top, drawn as a thin red outline (no collisions).
  Collision bits as in the hand stage: robot geoms (2, 0), object (1, 3),
  table (1, 3): the object touches robot and table, the robot touches the
  table and the object but never itself.
-->
<mujoco model="grasp_and_lift">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="Euler" cone="elliptic" impratio="10"/>
  <size memory="4M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.22 0.24 0.27" rgb2="0.28 0.30 0.33" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="10 10"/>
    <material name="wood" rgba="0.62 0.5 0.38 1"/>
  </asset>
  <worldbody>
    <light pos="0.6 -0.6 1.6" dir="-0.3 0.3 -1" diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="1.5 1.5 0.01" material="grid" contype="0" conaffinity="0"/>
    <camera name="overview" pos="1.35 -0.95 1.15" xyaxes="0.6 0.8 0 -0.45 0.34 0.83"/>
    <camera name="side" pos="0.55 -1.1 0.45" xyaxes="1 0 0 0 0.12 1"/>
    <camera name="front" pos="1.45 0.0 0.5" xyaxes="0 1 0 -0.2 0 1"/>
    <geom name="pedestal" type="cylinder" size="0.14 0.15" pos="0 0 0.15" rgba="0.2 0.2 0.22 1" contype="0" conaffinity="0"/>
    <frame name="arm_mount" pos="0 0 0.3"/>
    <body name="table" pos="0.62 0 0">
      <geom name="table" type="box" size="0.3 0.45 0.02" pos="0 0 0.13" material="wood"
            contype="1" conaffinity="3" friction="0.8 0.005 0.0001"/>
      <geom type="box" size="0.02 0.02 0.055" pos="0.26 0.41 0.055" material="wood" contype="0" conaffinity="0"/>
      <geom type="box" size="0.02 0.02 0.055" pos="0.26 -0.41 0.055" material="wood" contype="0" conaffinity="0"/>
      <geom type="box" size="0.02 0.02 0.055" pos="-0.26 0.41 0.055" material="wood" contype="0" conaffinity="0"/>
      <geom type="box" size="0.02 0.02 0.055" pos="-0.26 -0.41 0.055" material="wood" contype="0" conaffinity="0"/>
    </body>
    <body name="object" pos="0.6 0 0.25">
      <freejoint name="object"/>
      <geom name="object" type="cylinder" size="0.03 0.05" rgba="0.25 0.55 0.85 1" mass="0.2"
            contype="1" conaffinity="3" condim="4" friction="0.8 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
