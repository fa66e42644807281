<!--
  Barrett WAM 7-DoF arm, written for vrdemo from its published Denavit-Hartenberg
  parameters (standard DH, a, alpha, d):
    1 (0, -pi/2, 0)   2 (0, pi/2, 0)   3 (0.045, -pi/2, 0.55)   4 (-0.045, pi/2, 0)
    5 (0, -pi/2, 0.3) 6 (0, pi/2, 0)   7 (0, 0, 0.06)
  shoulder 0.346 m above the base. Joint i turns about z of frame i-1, so body
  "wam/link_i" has frame i-1 and its child sits at Tz(d_i) Tx(a_i) Rx(alpha_i).
  "wam/flange" is frame 7, where the BarrettHand is mounted (palm normal = +z).
  J6 is the wrist pitch and J7 the wrist yaw of the lift stage's action branches.
  Primitives only; no third-party files. Joints are position-controlled.
-->
<mujoco model="wam">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="wam">
      <joint axis="0 0 1" damping="2" armature="0.05"/>
      <geom type="capsule" contype="2" conaffinity="0" rgba="0.78 0.78 0.8 1" size="0.045"/>
      <position kp="400" kv="40" forcerange="-150 150"/>
      <default class="wam_wrist">
        <joint damping="0.5" armature="0.01"/>
        <geom size="0.035"/>
        <position kp="60" kv="4" forcerange="-30 30"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="base" childclass="wam">
      <geom name="base" type="cylinder" size="0.12 0.173" pos="0 0 0.173" rgba="0.3 0.3 0.32 1"/>
      <body name="link_1" pos="0 0 0.346">
        <joint name="j1" range="-2.6 2.6"/>
        <geom fromto="0 0 -0.06 0 0 0.06" size="0.08"/>
        <inertial pos="0 0 0" mass="8" diaginertia="0.1 0.1 0.1"/>
        <body name="link_2" quat="0.707107 -0.707107 0 0">
          <joint name="j2" range="-2.0 2.0"/>
          <geom fromto="0 0 -0.07 0 0 0.07" size="0.07"/>
          <inertial pos="0 0 0" mass="3" diaginertia="0.03 0.03 0.03"/>
          <body name="link_3" quat="0.707107 0.707107 0 0">
            <joint name="j3" range="-2.8 2.8"/>
            <geom name="upper_arm" fromto="0 0 0 0 0 0.5" size="0.05"/>
            <inertial pos="0 0 0.25" mass="3" diaginertia="0.06 0.06 0.01"/>
            <body name="link_4" pos="0.045 0 0.55" quat="0.707107 -0.707107 0 0">
              <joint name="j4" range="-0.9 3.1"/>
              <geom fromto="0 0 -0.05 0 0 0.05" size="0.05"/>
              <inertial pos="0 0 0" mass="1.2" diaginertia="0.01 0.01 0.01"/>
              <body name="link_5" pos="-0.045 0 0" quat="0.707107 0.707107 0 0">
                <joint name="j5" range="-4.76 1.24" class="wam_wrist"/>
                <geom name="forearm" fromto="0 0 0.02 0 0 0.26" size="0.04"/>
                <inertial pos="0 0 0.15" mass="1.2" diaginertia="0.02 0.02 0.005"/>
                <body name="link_6" pos="0 0 0.3" quat="0.707107 -0.707107 0 0">
                  <joint name="j6" range="-1.6 1.6" class="wam_wrist"/>
                  <geom fromto="0 0 -0.035 0 0 0.035" size="0.035"/>
                  <inertial pos="0 0 0" mass="0.5" diaginertia="0.002 0.002 0.002"/>
                  <body name="link_7" quat="0.707107 0.707107 0 0">
                    <joint name="j7" range="-3.0 3.0" class="wam_wrist"/>
                    <geom fromto="0 0 0 0 0 0.045" size="0.03" class="wam_wrist"/>
                    <inertial pos="0 0 0.03" mass="0.1" diaginertia="0.0005 0.0005 0.0005"/>
                    <body name="flange" pos="0 0 0.06">
                      <site name="flange" size="0.01"/>
                      <camera name="wrist" pos="0 0.075 0.03" xyaxes="1 0 0 0 -1 -0.3" fovy="70"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="j1" joint="j1" class="wam" ctrlrange="-2.6 2.6"/>
    <position name="j2" joint="j2" class="wam" ctrlrange="-2.0 2.0"/>
    <position name="j3" joint="j3" class="wam" ctrlrange="-2.8 2.8"/>
    <position name="j4" joint="j4" class="wam" ctrlrange="-0.9 3.1"/>
    <position name="j5" joint="j5" class="wam_wrist" ctrlrange="-4.76 1.24"/>
    <position name="j6" joint="j6" class="wam_wrist" ctrlrange="-1.6 1.6"/>
    <position name="j7" joint="j7" class="wam_wrist" ctrlrange="-3.0 3.0"/>
  </actuator>
</mujoco>
