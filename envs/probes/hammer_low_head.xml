<!-- Diagnostic object, not a test set (docs/results.md, "Where the hammer slips"): the novel hammer
     (envs/objects/hammer.xml) with one thing changed. The head 2.4 cm tall instead of 3.6, level with the handle, so the palm stops as close to the handle as to the head. Reported as a cube. -->
<mujoco model="hammer_low_head">
  <custom>
    <text name="vrdemo_type" data="cube"/>
    <numeric name="vrdemo_awkward_axis" data="-1 0 0"/>
  </custom>
  <worldbody>
    <body name="object">
      <geom name="handle" type="box" size="0.09 0.012 0.012" pos="-0.02 0 0" density="500" rgba="0.6 0.45 0.3 1"/>
      <geom name="head" type="box" size="0.015 0.05 0.012" pos="0.085 0 0" density="2000" rgba="0.5 0.5 0.55 1"/>
    </body>
  </worldbody>
</mujoco>
