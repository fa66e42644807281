<!-- Novel test object (never used in training): a donut (torus) lying flat, built from 16 capsules
     round a circle of radius 2.8 cm, tube radius 1.6 cm (outer diameter 8.8 cm). Reported as a cylinder. -->
<mujoco model="donut">
  <custom><text name="vrdemo_type" data="cylinder"/></custom>
  <worldbody>
    <body name="object">
      <geom type="capsule" size="0.016" fromto="0.02800 0.00000 0 0.02587 0.01072 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="0.02587 0.01072 0 0.01980 0.01980 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="0.01980 0.01980 0 0.01072 0.02587 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="0.01072 0.02587 0 0.00000 0.02800 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="0.00000 0.02800 0 -0.01072 0.02587 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="-0.01072 0.02587 0 -0.01980 0.01980 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="-0.01980 0.01980 0 -0.02587 0.01072 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="-0.02587 0.01072 0 -0.02800 0.00000 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="-0.02800 0.00000 0 -0.02587 -0.01072 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="-0.02587 -0.01072 0 -0.01980 -0.01980 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="-0.01980 -0.01980 0 -0.01072 -0.02587 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="-0.01072 -0.02587 0 -0.00000 -0.02800 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="-0.00000 -0.02800 0 0.01072 -0.02587 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="0.01072 -0.02587 0 0.01980 -0.01980 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="0.01980 -0.01980 0 0.02587 -0.01072 0" density="400" rgba="0.85 0.6 0.35 1"/>
      <geom type="capsule" size="0.016" fromto="0.02587 -0.01072 0 0.02800 -0.00000 0" density="400" rgba="0.85 0.6 0.35 1"/>
    </body>
  </worldbody>
</mujoco>
