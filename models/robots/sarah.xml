<!-- A SARAH-like biped (shared/spec/sarah_biped.md), designed for jaxnav issue 10.

The study's scene file (dimensions, masses, the CPG) is not public; every number below is
a choice, written next to the fact it answers. Orders of magnitude follow the DM Control
walker (the spec's public stand-in: gears 20-100, damping 0.1, armature 0.01, friction 0.7).

Facts it meets:
  * per leg: abduction hinge (about x), hip pitch hinge (about y), telescopic slide (along
    the leg): 6 actuated joints, position servos driven by the CPG (jaxnav/sim/cpg.py).
  * a central body carrying an IMU (accelerometer + gyro at site "imu").
  * two pads per foot, front and back, each with a touch (normal force) reading:
    LF, LB, RF, RB. Touch sites are boxes that strictly enclose their sphere pad's contact
    point (the spec: box / sphere pads, never cylinder touch sites in MJX).
  * standing: central body origin at z = 0.920 m, inside the alive band 0.85 < z < 1.0 with
    7-8 cm of margin either way; whole-robot centre of mass 0.881 m as built ("about 0.9 m"),
    0.867 m once the slides have sagged 1.4 cm under the weight (torso origin then 0.905 m).
  * only the four pads collide (pads contype 1 / conaffinity 0, floor 0 / 1): four
    sphere-plane contacts at most, the cheapest MJX collision there is.

Masses (total 18.6 kg, weight 182.5 N at g = 9.81):
  torso 16 kg (battery, electronics and the actuators sit in the central body; a heavy
  body on light legs is what puts the CoM near the hips), thigh 0.6 kg x 2, shank 0.4 kg x 2,
  foot 0.3 kg x 2 (two pads of 0.15 kg).
  CoM z = (16 * 0.95 + 2 * 0.6 * 0.745 + 2 * 0.4 * 0.345 + 2 * 0.3 * 0.025) / 18.6 = 0.881 m.

Solver (mjx_pitfalls.md, Playground's legged robots): Euler at 5 ms, eulerdamp off,
iterations 4 / ls_iterations 6 (the walker uses 2 / 5; 4 keeps the four pad forces within
2 % of the weight at rest, tests/test_biped.py), pyramidal cone, condim 3.
Stability of explicit Euler with the servo dampers (kv dt / m < 2, mjx_pitfalls.md):
slide kv 100 N s/m on 0.7 kg + armature 0.2 -> 100 * 0.005 / 0.9 = 0.56 (and kp 20000:
omega dt = sqrt(20000 / 0.9) * 0.005 = 0.75 < 2); hinges kv 8 N m s/rad
on >= 0.05 kg m^2 of armature + link inertia -> < 0.8.
-->
<mujoco model="sarah">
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
          <geom name="left_front_pad" class="pad" pos="0.08 0 -0.895"/>
          <geom name="left_back_pad" class="pad" pos="-0.08 0 -0.895"/>
          <geom name="left_sole" type="capsule" fromto="-0.08 0 -0.895 0.08 0 -0.895" size="0.015" mass="0"/>
          <site name="left_front" class="touch" pos="0.08 0 -0.895"/>
          <site name="left_back" class="touch" pos="-0.08 0 -0.895"/>
        </body>
      </body>
      <body name="right_thigh" pos="0 -0.15 0">
        <joint name="right_abduction" class="abduction"/>
        <joint name="right_hip" class="hip"/>
        <geom name="right_thigh" type="capsule" fromto="0 0 0 0 0 -0.35" size="0.04" mass="0.6"/>
        <body name="right_shank" pos="0 0 0">
          <joint name="right_leg" class="slide"/>
          <geom name="right_shank" type="capsule" fromto="0 0 -0.30 0 0 -0.85" size="0.03" mass="0.4"/>
          <geom name="right_front_pad" class="pad" pos="0.08 0 -0.895"/>
          <geom name="right_back_pad" class="pad" pos="-0.08 0 -0.895"/>
          <geom name="right_sole" type="capsule" fromto="-0.08 0 -0.895 0.08 0 -0.895" size="0.015" mass="0"/>
          <site name="right_front" class="touch" pos="0.08 0 -0.895"/>
          <site name="right_back" class="touch" pos="-0.08 0 -0.895"/>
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
  </sensor>
</mujoco>
