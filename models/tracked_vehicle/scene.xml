<!-- The tracked vehicle on a flat floor with a light: `python -m mujoco.viewer --mjcf scene.xml`. -->
<mujoco model="tracked_vehicle_scene">
  <option timestep="0.005" integrator="implicitfast" cone="elliptic" jacobian="sparse"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>
  <asset>
    <model name="vehicle" file="vehicle.xml"/>
    <texture type="2d" name="grid" builtin="checker" rgb1="0.35 0.4 0.3" rgb2="0.3 0.35 0.25"
             width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="20 20"/>
  </asset>
  <worldbody>
    <light pos="0 0 20" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="50 50 0.1" material="grid" contype="1" conaffinity="1"
          friction="0.57735 0.005 0.0001"/>
    <body name="vehicle" pos="0 0 0.4">
      <freejoint/>
      <attach model="vehicle" body="hull" prefix="vehicle/"/>
    </body>
  </worldbody>
</mujoco>
