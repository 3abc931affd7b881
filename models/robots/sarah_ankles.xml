<!-- The SARAH-like biped of sarah.xml with an actuated ankle pitch joint per foot: a model
extension, not the study's robot (SARAH has 3 joints per leg and no ankles; docs/biped.md,
"Differences from the study"). Everything else is sarah.xml's, number for number (its comments
give the why of every dimension, mass and gain); the differences:

  * each foot is a body of its own ("left_foot", "right_foot") hinged to the shank 0.045 m above
    the pad centres (0.85 m below the hip) about y: "left_ankle", "right_ankle", +-0.5 rad. The
    pads, sole and touch sites move into it unchanged in world position (0.895 m below the hip).
  * two position servos on the ankles, the hips' gains: kp 300 N m/rad, kv 8, +-150 N m. The whole
    robot's weight on a pad 0.08 m off the ankle is 182.5 x 0.08 = 14.6 N m, 0.05 rad of servo
    deflection: a held ankle is a compliant one, so the passive stand leans further under a push
    than with sarah.xml's rigid feet (it rides out single pushes to about 22 N instead of 29 N),
    and a controller that drives the ankle against the lean gets the rigid foot's reach back and
    more (docs/biped.md).
  * their actuators come after the six leg servos and before "push_x" (jaxnav/envs/biped.py
    writes the two ankle targets there), their joint readings after the six leg readings.
-->
<mujoco model="sarah_ankles">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="Euler" iterations="4" ls_iterations="6" cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>
  <custom>
    <!-- Playground's contact caps (walker: 4 / 4): the four pads are the only colliding geoms -->
    <numeric name="max_contact_points" data="4"/>
    <numeric name="max_geom_pairs" data="4"/>
    <!-- nominal leg length (hip axis to the pad centres, m) that the slide reading is added to -->
    <numeric name="leg_length_nominal" data="0.895"/>
  </custom>
  <asset>
    <!-- mjx.ray crashes on a model without a material (mjx_pitfalls.md); kept for uniformity -->
    <material name="body" rgba="0.55 0.6 0.7 1"/>
    <material name="leg" rgba="0.3 0.3 0.35 1"/>
    <material name="pad" rgba="0.8 0.3 0.2 1"/>
    <material name="floor" rgba="0.85 0.85 0.8 1"/>
  </asset>
  <default>
    <default class="sarah">
      <!-- only the pads collide: everything else has contact bits off -->
      <geom contype="0" conaffinity="0" material="leg"/>
      <!-- damping 1 / armature 0.05: an order above the walker's 0.1 / 0.01 for a robot ~2x heavier
           whose servos are stiffer (kp 300 vs the walker's direct torque of gear 100) -->
      <joint damping="1" armature="0.05"/>
      <default class="abduction">
        <!-- +-0.35 rad (20 deg): enough to shift the weight over one foot -->
        <joint type="hinge" axis="1 0 0" range="-0.35 0.35"/>
      </default>
      <default class="hip">
        <!-- -0.6..0.6 rad (34 deg): the walker's hip goes -20..100 deg; a balancing biped needs
             the symmetric middle of it -->
        <joint type="hinge" axis="0 1 0" range="-0.6 0.6"/>
      </default>
      <default class="slide">
        <!-- telescopic leg: -0.10 (shorter) .. +0.05 m (longer) about the nominal length -->
        <joint type="slide" axis="0 0 -1" range="-0.10 0.05" damping="5" armature="0.2"/>
      </default>
      <!-- ankle pitch: +-0.5 rad, the hips' damping and armature -->
      <default class="ankle">
        <joint type="hinge" axis="0 1 0" range="-0.5 0.5"/>
      </default>
      <default class="pad">
        <!-- friction 0.7: the walker's; the pads are the only colliding geoms -->
        <geom type="sphere" size="0.025" contype="1" conaffinity="0" condim="3" friction="0.7 0.005 0.0001"
              mass="0.15" material="pad"/>
      </default>
      <default class="touch">
        <!-- box touch site centred on the pad, 0.035 half-size > the pad radius 0.025: it strictly
             encloses the sphere-plane contact point (half-way into the penetration, below the pad) -->
        <site type="box" size="0.035 0.035 0.035" rgba="0 1 0 0.2"/>
      </default>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <!-- floor: conaffinity 1 only, so the pads (contype 1) touch it and nothing else does -->
    <geom name="floor" type="plane" size="20 20 0.1" contype="0" conaffinity="1" material="floor"/>
    <!-- central body origin at z 0.920: the hip axes -->
    <body name="torso" pos="0 0 0.92" childclass="sarah">
      <freejoint name="root"/>
      <!-- 0.30 x 0.36 x 0.20 m box, 16 kg, centred 3 cm above the hip axes (CoM of the body 0.95 m) -->
      <geom name="torso" type="box" size="0.15 0.18 0.10" pos="0 0 0.03" mass="16" material="body"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <!-- legs 0.30 m apart (hips at y = +-0.15): with pads 0.16 m apart front to back the
           support rectangle is 0.35 x 0.16 m -->
      <body name="left_thigh" pos="0 0.15 0">
        <joint name="left_abduction" class="abduction"/>
        <joint name="left_hip" class="hip"/>
        <!-- upper leg: capsule r 0.04 from the hip down 0.35 m, 0.6 kg (CoM 0.17 m below the hip) -->
        <geom name="left_thigh" type="capsule" fromto="0 0 0 0 0 -0.35" size="0.04" mass="0.6"/>
        <body name="left_shank" pos="0 0 0">
          <joint name="left_leg" class="slide"/>
          <!-- lower leg: capsule r 0.03 from 0.30 to 0.85 m below the hip, 0.4 kg, telescoping inside the thigh -->
          <geom name="left_shank" type="capsule" fromto="0 0 -0.30 0 0 -0.85" size="0.03" mass="0.4"/>
          <!-- foot: pads front (+x) and back (-x) 0.08 m from the leg axis, centres 0.895 m below the hip -->
          <body name="left_foot" pos="0 0 -0.85">
            <joint name="left_ankle" class="ankle"/>
            <geom name="left_front_pad" class="pad" pos="0.08 0 -0.045"/>
            <geom name="left_back_pad" class="pad" pos="-0.08 0 -0.045"/>
            <geom name="left_sole" type="capsule" fromto="-0.08 0 -0.045 0.08 0 -0.045" size="0.015" mass="0"/>
            <site name="left_front" class="touch" pos="0.08 0 -0.045"/>
            <site name="left_back" class="touch" pos="-0.08 0 -0.045"/>
          </body>
        </body>
      </body>
      <body name="right_thigh" pos="0 -0.15 0">
        <joint name="right_abduction" class="abduction"/>
        <joint name="right_hip" class="hip"/>
        <geom name="right_thigh" type="capsule" fromto="0 0 0 0 0 -0.35" size="0.04" mass="0.6"/>
        <body name="right_shank" pos="0 0 0">
          <joint name="right_leg" class="slide"/>
          <geom name="right_shank" type="capsule" fromto="0 0 -0.30 0 0 -0.85" size="0.03" mass="0.4"/>
          <body name="right_foot" pos="0 0 -0.85">
            <joint name="right_ankle" class="ankle"/>
            <geom name="right_front_pad" class="pad" pos="0.08 0 -0.045"/>
            <geom name="right_back_pad" class="pad" pos="-0.08 0 -0.045"/>
            <geom name="right_sole" type="capsule" fromto="-0.08 0 -0.045 0.08 0 -0.045" size="0.015" mass="0"/>
            <site name="right_front" class="touch" pos="0.08 0 -0.045"/>
            <site name="right_back" class="touch" pos="-0.08 0 -0.045"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <!-- position servos. Hinges kp 300 N m/rad: a 0.1 rad error gives 30 N m, about the torque the
         16 kg body needs held 0.19 m off the hip axis (30 N m). kv 8: near critical damping of
         the leg's swing. Torque limits 150 N m. Slide kp 20000 N/m: 91 N per leg sags 0.5 cm;
         kv 100 N s/m; force limit 600 N (3x the weight). The slides also hold the body's roll:
         2 kp (0.15 m)^2 = 900 N m/rad against gravity's m g h = 164 N m/rad (at kp 6000 and
         hips 0.12 m apart, 173 against 164, the standing robot slowly rolled over in 25 s). -->
    <position name="left_abduction" joint="left_abduction" kp="300" kv="8" ctrlrange="-0.35 0.35" forcerange="-150 150"/>
    <position name="left_hip" joint="left_hip" kp="300" kv="8" ctrlrange="-0.6 0.6" forcerange="-150 150"/>
    <position name="left_leg" joint="left_leg" kp="20000" kv="100" ctrlrange="-0.10 0.05" forcerange="-600 600"/>
    <position name="right_abduction" joint="right_abduction" kp="300" kv="8" ctrlrange="-0.35 0.35" forcerange="-150 150"/>
    <position name="right_hip" joint="right_hip" kp="300" kv="8" ctrlrange="-0.6 0.6" forcerange="-150 150"/>
    <position name="right_leg" joint="right_leg" kp="20000" kv="100" ctrlrange="-0.10 0.05" forcerange="-600 600"/>
    <!-- the external push: a force along world x on the free joint's translation (N), set by the
         task's push schedule (jaxnav/envs/biped.py); a control like any other, so MJX and
         native MuJoCo apply it the same way -->
    <position name="left_ankle" joint="left_ankle" kp="300" kv="8" ctrlrange="-0.5 0.5" forcerange="-150 150"/>
    <position name="right_ankle" joint="right_ankle" kp="300" kv="8" ctrlrange="-0.5 0.5" forcerange="-150 150"/>
    <motor name="push_x" joint="root" gear="1 0 0 0 0 0" ctrllimited="false"/>
  </actuator>
  <sensor>
    <accelerometer name="accelerometer" site="imu"/>
    <gyro name="gyro" site="imu"/>
    <touch name="LF" site="left_front"/>
    <touch name="LB" site="left_back"/>
    <touch name="RF" site="right_front"/>
    <touch name="RB" site="right_back"/>
    <jointpos name="left_abduction" joint="left_abduction"/>
    <jointpos name="right_abduction" joint="right_abduction"/>
    <jointpos name="left_hip" joint="left_hip"/>
    <jointpos name="right_hip" joint="right_hip"/>
    <jointpos name="left_leg" joint="left_leg"/>
    <jointpos name="right_leg" joint="right_leg"/>
    <jointpos name="left_ankle" joint="left_ankle"/>
    <jointpos name="right_ankle" joint="right_ankle"/>
  </sensor>
</mujoco>
