<!-- Novel test object (never used in training): a hammer lying flat, handle along x,
     head across it at +x. Handle 18 x 2.4 x 2.4 cm, head 3 x 10 x 3.6 cm. Reported as a cube. -->
<mujoco model="hammer">
  <custom>
    <text name="vrdemo_type" data="cube"/>
    <!-- the handle, from the head: pointing at the palm, it is the paper's "awkward" pose (section IV-A) -->
    <numeric name="vrdemo_awkward_axis" data="-1 0 0"/>
  </custom>
  <worldbody>
    <body name="object">
      <geom name="handle" type="box" size="0.09 0.012 0.012" pos="-0.02 0 0" density="500" rgba="0.6 0.45 0.3 1"/>
      <geom name="head" type="box" size="0.015 0.05 0.018" pos="0.085 0 0.006" density="2000" rgba="0.5 0.5 0.55 1"/>
    </body>
  </worldbody>
</mujoco>
