<!-- Diagnostic object, not a test set (docs/results.md, "Where the hammer slips"): the novel hammer
     (envs/objects/hammer.xml) with one thing changed. The head as light as the handle (density 500, not 2000), so its centre of mass is 3.4 cm from the hammer's origin (under the palm's centre) instead of 6.5; the total mass is drawn from the spawn range as for every object. Reported as a cube. -->
<mujoco model="hammer_light_head">
  <custom>
    <text name="vrdemo_type" data="cube"/>
    <numeric name="vrdemo_awkward_axis" data="-1 0 0"/>
  </custom>
  <worldbody>
    <body name="object">
      <geom name="handle" type="box" size="0.09 0.012 0.012" pos="-0.02 0 0" density="500" rgba="0.6 0.45 0.3 1"/>
      <geom name="head" type="box" size="0.015 0.05 0.018" pos="0.085 0 0.006" density="500" rgba="0.5 0.5 0.55 1"/>
    </body>
  </worldbody>
</mujoco>
