<!-- Novel test object (never used in training): a bottle lying on its side, neck along +x.
     Body r 3 cm x 10 cm, shoulder, neck r 1.2 cm, cap. Reported as a cylinder. -->
<mujoco model="bottle">
  <custom>
    <text name="vrdemo_type" data="cylinder"/>
    <!-- the neck: pointing at the palm, it is the paper's "awkward" pose (section IV-A) -->
    <numeric name="vrdemo_awkward_axis" data="1 0 0"/>
  </custom>
  <worldbody>
    <body name="object">
      <geom name="body" type="cylinder" size="0.03 0.05" euler="0 1.5708 0" density="300" rgba="0.35 0.6 0.4 1"/>
      <geom name="shoulder" type="cylinder" size="0.02 0.01" pos="0.058 0 0" euler="0 1.5708 0" density="300" rgba="0.35 0.6 0.4 1"/>
      <geom name="neck" type="cylinder" size="0.012 0.02" pos="0.085 0 0" euler="0 1.5708 0" density="300" rgba="0.35 0.6 0.4 1"/>
      <geom name="cap" type="cylinder" size="0.014 0.006" pos="0.108 0 0" euler="0 1.5708 0" density="300" rgba="0.8 0.8 0.8 1"/>
    </body>
  </worldbody>
</mujoco>
