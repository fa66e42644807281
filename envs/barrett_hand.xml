<!--
  BarrettHand BH8-282, written for vrdemo from the published kinematic facts
  (docs/envs.md lists them). Primitives only; no third-party files.

  Hand frame ("palm" body): origin at the centre of the palm face, +z is the palm
  normal (the approach direction, towards the object), +x points from F3 towards
  F1/F2. At spread 0, F1 and F2 sit side by side opposite F3 (cylindrical grasp);
  spread rotates F1 and F2 symmetrically about the palm normal up to 180 deg.
  At proximal angle 0 a finger lies flat in the palm plane, pointing outwards;
  increasing the proximal and distal angles curls it over the palm.

  Links: Aw = 25 mm spread offset (F1/F2 pivots at y = +-Aw), A1 = 50 mm from the
  pivot to the proximal joint, A2 = 70 mm inner link, A3 = 50 mm fingertip with a
  fixed 42 deg bend towards the palm. All 8 joints are driven independently by
  position actuators (the paper does so); the real hand's 1/3 fingertip coupling
  is available as an option of the environment config, not in this file.
-->
<mujoco model="barrett_hand">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="bh">
      <joint damping="0.05" armature="0.002" frictionloss="0.001"/>
      <geom contype="2" conaffinity="0" condim="3" friction="0.3 0.005 0.0001"
            solref="0.008 1" solimp="0.95 0.99 0.001" rgba="0.82 0.82 0.85 1"/>
      <site group="4" rgba="1 0.2 0.2 0.3"/>
      <default class="bh_spread">
        <joint axis="0 0 1" range="0 3.1416"/>
        <position kp="6" kv="0.15" forcerange="-1.5 1.5" ctrlrange="0 3.1416"/>
      </default>
      <default class="bh_prox">
        <joint axis="0 -1 0" range="0 2.44"/>
        <position kp="8" kv="0.2" forcerange="-2.5 2.5" ctrlrange="0 2.44"/>
      </default>
      <default class="bh_dist">
        <joint axis="0 -1 0" range="0 0.84"/>
        <position kp="4" kv="0.1" forcerange="-1.2 1.2" ctrlrange="0 0.84"/>
      </default>
      <default class="bh_link">
        <geom type="capsule" size="0.011" mass="0.06"/>
      </default>
      <default class="bh_tip">
        <geom type="capsule" size="0.010" mass="0.04" rgba="0.35 0.35 0.38 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="palm" childclass="bh">
      <!-- 1.2 kg palm housing; its face is the plane z = 0 of the hand frame -->
      <geom name="palm" type="box" size="0.045 0.045 0.03" pos="0 0 -0.03" mass="1.2"
            rgba="0.25 0.25 0.28 1"/>
      <geom name="palm_pad" type="cylinder" size="0.042 0.002" pos="0 0 -0.002" mass="0.01"
            rgba="0.15 0.15 0.15 1"/>
      <site name="palm_center" pos="0 0 0" size="0.005"/>

      <!-- F1: spread pivot at +y; spread turns it towards +y -->
      <body name="f1_spread" pos="0 0.025 0">
        <joint name="f1_spread" class="bh_spread"/>
        <geom class="bh_link" type="cylinder" size="0.014 0.008" pos="0 0 0.002" mass="0.05"/>
        <body name="f1_prox" pos="0.05 0 0.004">
          <joint name="f1_prox" class="bh_prox"/>
          <geom name="f1_prox" class="bh_link" fromto="0 0 0 0.07 0 0"/>
          <body name="f1_dist" pos="0.07 0 0">
            <joint name="f1_dist" class="bh_dist"/>
            <geom name="f1_tip" class="bh_tip" fromto="0 0 0 0.0372 0 0.0335"/>
            <site name="f1_bumper" type="capsule" fromto="0 0 0 0.0372 0 0.0335" size="0.0125"/>
          </body>
        </body>
      </body>

      <!-- F2: spread pivot at -y; spread turns it towards -y (mirror of F1) -->
      <body name="f2_spread" pos="0 -0.025 0">
        <joint name="f2_spread" class="bh_spread" axis="0 0 -1"/>
        <geom class="bh_link" type="cylinder" size="0.014 0.008" pos="0 0 0.002" mass="0.05"/>
        <body name="f2_prox" pos="0.05 0 0.004">
          <joint name="f2_prox" class="bh_prox"/>
          <geom name="f2_prox" class="bh_link" fromto="0 0 0 0.07 0 0"/>
          <body name="f2_dist" pos="0.07 0 0">
            <joint name="f2_dist" class="bh_dist"/>
            <geom name="f2_tip" class="bh_tip" fromto="0 0 0 0.0372 0 0.0335"/>
            <site name="f2_bumper" type="capsule" fromto="0 0 0 0.0372 0 0.0335" size="0.0125"/>
          </body>
        </body>
      </body>

      <!-- F3: fixed (no spread), opposite F1/F2, pointing -x -->
      <body name="f3_base" pos="0 0 0" quat="0 0 0 1">
        <body name="f3_prox" pos="0.05 0 0.004">
          <joint name="f3_prox" class="bh_prox"/>
          <geom name="f3_prox" class="bh_link" fromto="0 0 0 0.07 0 0"/>
          <body name="f3_dist" pos="0.07 0 0">
            <joint name="f3_dist" class="bh_dist"/>
            <geom name="f3_tip" class="bh_tip" fromto="0 0 0 0.0372 0 0.0335"/>
            <site name="f3_bumper" type="capsule" fromto="0 0 0 0.0372 0 0.0335" size="0.0125"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Order = action branch order: F1 spread, F2 spread, F1/F2/F3 proximal, F1/F2/F3 distal -->
    <position name="f1_spread" joint="f1_spread" class="bh_spread"/>
    <position name="f2_spread" joint="f2_spread" class="bh_spread"/>
    <position name="f1_prox" joint="f1_prox" class="bh_prox"/>
    <position name="f2_prox" joint="f2_prox" class="bh_prox"/>
    <position name="f3_prox" joint="f3_prox" class="bh_prox"/>
    <position name="f1_dist" joint="f1_dist" class="bh_dist"/>
    <position name="f2_dist" joint="f2_dist" class="bh_dist"/>
    <position name="f3_dist" joint="f3_dist" class="bh_dist"/>
  </actuator>

  <sensor>
    <touch name="f1_bumper" site="f1_bumper"/>
    <touch name="f2_bumper" site="f2_bumper"/>
    <touch name="f3_bumper" site="f3_bumper"/>
    <actuatorfrc name="f1_spread_frc" actuator="f1_spread"/>
    <actuatorfrc name="f2_spread_frc" actuator="f2_spread"/>
    <actuatorfrc name="f1_prox_frc" actuator="f1_prox"/>
    <actuatorfrc name="f2_prox_frc" actuator="f2_prox"/>
    <actuatorfrc name="f3_prox_frc" actuator="f3_prox"/>
    <actuatorfrc name="f1_dist_frc" actuator="f1_dist"/>
    <actuatorfrc name="f2_dist_frc" actuator="f2_dist"/>
    <actuatorfrc name="f3_dist_frc" actuator="f3_dist"/>
  </sensor>
</mujoco>
