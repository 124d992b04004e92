<!--
  M113-class tracked armoured carrier (about 11 t, 4.86 x 2.69 m) for mjtestbed.

  Every parameter, its unit, the reason for its value and its provenance is in README.md.
  The values below are the defaults of mjtestbed.physics.VehicleConfig (slope_max_deg = 30,
  traction_margin_deg = 2): mjtestbed.physics rewrites the friction
  (mu = tan(slope_max_deg + traction_margin_deg) = tan 32 deg), the hull mass and the
  actuator gains and limits from the config when it builds a scene, so one config value
  changes the platform. This file also loads alone through scene.xml.

  Frame: x forward, y left, z up; the origin is on the centre line at road-wheel axle height.
  Tracks are modelled as 7 sphere wheels a side (sprocket, 5 sprung road wheels, idler)
  whose hinges are coupled by joint equalities and driven by one velocity actuator a side
  through a fixed tendon whose length rate is the track surface speed in m/s.
-->
<mujoco model="tracked_vehicle">
  <default>
    <default class="track_wheel">
      <!-- Round wheels: friction, not prism side walls, sets the climb limit (FACTS.md). -->
      <geom type="sphere" size="0.305" mass="80" friction="0.624869 0.005 0.0001" condim="3"
            contype="2" conaffinity="1" priority="0" rgba="0.15 0.15 0.15 1"/>
      <joint type="hinge" axis="0 1 0" damping="5" armature="5"/>
    </default>
    <default class="suspension">
      <!-- Torsion-bar road-wheel station: vertical travel +-0.15 m, 1.6 Hz, damping ratio ~0.4.
           springref preloads the spring so that the static load leaves q = 0. -->
      <joint type="slide" axis="0 0 1" stiffness="105000" springref="-0.0953" damping="8500"
             range="-0.15 0.15" armature="10"/>
    </default>
    <default class="hull">
      <geom type="box" contype="4" conaffinity="5" condim="3" friction="0.624869 0.005 0.0001"
            rgba="0.33 0.38 0.26 1"/>
    </default>
  </default>

  <worldbody>
    <body name="hull">
      <!-- 11000 kg total: 9880 kg sprung hull + 14 x 80 kg wheels. CoM 0.9 m above ground. -->
      <inertial pos="0 0 0.595" mass="9880" diaginertia="5230 16000 17700"/>
      <geom name="hull" class="hull" size="2.43 1.345 0.7" pos="0 0 0.845" mass="0"/>
      <site name="imu" pos="0 0 0.595" size="0.05"/>

      <!-- left track (y > 0) -->
      <body name="left_sprocket" pos="2.125 1.155 0.2">
        <joint name="left_sprocket" class="track_wheel"/>
        <geom name="left_sprocket" class="track_wheel"/>
      </body>
      <body name="left_wheel_1" pos="1.4 1.155 0">
        <joint name="left_susp_1" class="suspension"/>
        <joint name="left_wheel_1" class="track_wheel"/>
        <geom name="left_wheel_1" class="track_wheel"/>
      </body>
      <body name="left_wheel_2" pos="0.7 1.155 0">
        <joint name="left_susp_2" class="suspension"/>
        <joint name="left_wheel_2" class="track_wheel"/>
        <geom name="left_wheel_2" class="track_wheel"/>
      </body>
      <body name="left_wheel_3" pos="0 1.155 0">
        <joint name="left_susp_3" class="suspension"/>
        <joint name="left_wheel_3" class="track_wheel"/>
        <geom name="left_wheel_3" class="track_wheel"/>
      </body>
      <body name="left_wheel_4" pos="-0.7 1.155 0">
        <joint name="left_susp_4" class="suspension"/>
        <joint name="left_wheel_4" class="track_wheel"/>
        <geom name="left_wheel_4" class="track_wheel"/>
      </body>
      <body name="left_wheel_5" pos="-1.4 1.155 0">
        <joint name="left_susp_5" class="suspension"/>
        <joint name="left_wheel_5" class="track_wheel"/>
        <geom name="left_wheel_5" class="track_wheel"/>
      </body>
      <body name="left_idler" pos="-2.125 1.155 0.2">
        <joint name="left_idler" class="track_wheel"/>
        <geom name="left_idler" class="track_wheel"/>
      </body>

      <!-- right track (y < 0) -->
      <body name="right_sprocket" pos="2.125 -1.155 0.2">
        <joint name="right_sprocket" class="track_wheel"/>
        <geom name="right_sprocket" class="track_wheel"/>
      </body>
      <body name="right_wheel_1" pos="1.4 -1.155 0">
        <joint name="right_susp_1" class="suspension"/>
        <joint name="right_wheel_1" class="track_wheel"/>
        <geom name="right_wheel_1" class="track_wheel"/>
      </body>
      <body name="right_wheel_2" pos="0.7 -1.155 0">
        <joint name="right_susp_2" class="suspension"/>
        <joint name="right_wheel_2" class="track_wheel"/>
        <geom name="right_wheel_2" class="track_wheel"/>
      </body>
      <body name="right_wheel_3" pos="0 -1.155 0">
        <joint name="right_susp_3" class="suspension"/>
        <joint name="right_wheel_3" class="track_wheel"/>
        <geom name="right_wheel_3" class="track_wheel"/>
      </body>
      <body name="right_wheel_4" pos="-0.7 -1.155 0">
        <joint name="right_susp_4" class="suspension"/>
        <joint name="right_wheel_4" class="track_wheel"/>
        <geom name="right_wheel_4" class="track_wheel"/>
      </body>
      <body name="right_wheel_5" pos="-1.4 -1.155 0">
        <joint name="right_susp_5" class="suspension"/>
        <joint name="right_wheel_5" class="track_wheel"/>
        <geom name="right_wheel_5" class="track_wheel"/>
      </body>
      <body name="right_idler" pos="-2.125 -1.155 0.2">
        <joint name="right_idler" class="track_wheel"/>
        <geom name="right_idler" class="track_wheel"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- Length rate = wheel radius x mean wheel speed = track surface speed (m/s):
         coef = 0.305 / 7 = 0.0435714 per wheel hinge. -->
    <fixed name="left_track">
      <joint joint="left_sprocket" coef="0.0435714"/>
      <joint joint="left_wheel_1" coef="0.0435714"/>
      <joint joint="left_wheel_2" coef="0.0435714"/>
      <joint joint="left_wheel_3" coef="0.0435714"/>
      <joint joint="left_wheel_4" coef="0.0435714"/>
      <joint joint="left_wheel_5" coef="0.0435714"/>
      <joint joint="left_idler" coef="0.0435714"/>
    </fixed>
    <fixed name="right_track">
      <joint joint="right_sprocket" coef="0.0435714"/>
      <joint joint="right_wheel_1" coef="0.0435714"/>
      <joint joint="right_wheel_2" coef="0.0435714"/>
      <joint joint="right_wheel_3" coef="0.0435714"/>
      <joint joint="right_wheel_4" coef="0.0435714"/>
      <joint joint="right_wheel_5" coef="0.0435714"/>
      <joint joint="right_idler" coef="0.0435714"/>
    </fixed>
  </tendon>

  <equality>
    <!-- A track turns all its wheels together. -->
    <joint joint1="left_wheel_1" joint2="left_sprocket"/>
    <joint joint1="left_wheel_2" joint2="left_sprocket"/>
    <joint joint1="left_wheel_3" joint2="left_sprocket"/>
    <joint joint1="left_wheel_4" joint2="left_sprocket"/>
    <joint joint1="left_wheel_5" joint2="left_sprocket"/>
    <joint joint1="left_idler" joint2="left_sprocket"/>
    <joint joint1="right_wheel_1" joint2="right_sprocket"/>
    <joint joint1="right_wheel_2" joint2="right_sprocket"/>
    <joint joint1="right_wheel_3" joint2="right_sprocket"/>
    <joint joint1="right_wheel_4" joint2="right_sprocket"/>
    <joint joint1="right_wheel_5" joint2="right_sprocket"/>
    <joint joint1="right_idler" joint2="right_sprocket"/>
  </equality>

  <actuator>
    <!-- ctrl = commanded track surface speed (m/s); force = tractive effort of one track (N).
         forcerange = 1.5 x mu x m g / 2 so that traction, not the engine, limits a climb. -->
    <velocity name="left_track" tendon="left_track" kv="101144" ctrlrange="-17.8 17.8"
              forcerange="-50572 50572"/>
    <velocity name="right_track" tendon="right_track" kv="101144" ctrlrange="-17.8 17.8"
              forcerange="-50572 50572"/>
  </actuator>
</mujoco>
