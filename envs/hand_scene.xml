<!--
  Proximity-grasp scene (hand stage). The BarrettHand (barrett_hand.xml) is
  attached at the frame "hand_mount", palm facing down, 0.30 m above the floor.
  The object rests on "support", a mocap pedestal under it; the support plays the
  role of the lift stage's table (the hand collides with it too) and is moved away when the force test begins.
  The object body carries one child body per object kind; vrdemo activates one
  kind per episode (docs/envs.md).
-->
<mujoco model="proximity_grasp">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="Euler" cone="elliptic" impratio="10"/>
  <size memory="2M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.22 0.24 0.27" rgb2="0.28 0.30 0.33" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0.3 -0.3 0.8" dir="-0.3 0.3 -0.8" diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="0.6 0.6 0.01" material="grid" contype="0" conaffinity="0"/>
    <camera name="side" pos="0.0 -0.34 0.30" xyaxes="1 0 0 0 0.15 1"/>
    <camera name="front" pos="0.34 0.0 0.30" xyaxes="0 1 0 -0.15 0 1"/>
    <frame name="hand_mount" pos="0 0 0.30" quat="0 1 0 0"/>
    <body name="support" mocap="true" pos="0 0 0.2">
      <!-- A narrow pedestal: the fingers can reach round the object but not through it -->
      <geom name="support" type="cylinder" size="0.015 0.03" pos="0 0 -0.03" contype="1" conaffinity="3"
            friction="0.8 0.005 0.0001" rgba="0.55 0.45 0.35 1"/>
    </body>
    <body name="object" pos="0 0 0.25">
      <freejoint name="object"/>
      <inertial pos="0 0 0" mass="0.0001" diaginertia="1e-9 1e-9 1e-9"/>
    </body>
  </worldbody>
</mujoco>
