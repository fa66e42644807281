<!-- Diagnostic object, not a test set (docs/results.md, "Where the hammer slips"): the hammer's handle alone,
     a square stick 18 cm long and 24 mm thick, lying flat. Reported as a cube. -->
<mujoco model="stick_24mm">
  <custom>
    <text name="vrdemo_type" data="cube"/>
  </custom>
  <worldbody>
    <body name="object">
      <geom name="stick" type="box" size="0.09 0.012 0.012" density="500" rgba="0.6 0.45 0.3 1"/>
    </body>
  </worldbody>
</mujoco>
