<!-- robotis_stage3: written by models/tools/build_robotis.py from shared/data/robotis/turtlebot3_stage_3.world -->
<mujoco model="robotis_stage3">
  <compiler angle="radian" />
  <asset>
    <material name="obstacle" rgba="0.75 0.72 0.65 1" />
    <material name="floor" rgba="0.55 0.57 0.6 1" />
  </asset>
  <custom>
    <numeric name="target_radius" data="0.15" />
    <numeric name="start_pose" data="0 0 0" />
    <numeric name="first_goal" data="0.6 0" />
    <numeric name="state_size" data="28" />
    <numeric name="collision_reward" data="-150" />
    <numeric name="goal_reward" data="200" />
    <numeric name="near_reward" data="0" />
    <numeric name="near_range" data="0.5" />
    <numeric name="goal_grid" data="-1.2 1.2 0.1" />
    <numeric name="goal_exclude" data="0.6 0.6 0.6 -0.6 -0.6 0.6 -0.6 -0.6 0 0" />
    <numeric name="goal_exclude_margin" data="0.4" />
    <numeric name="goal_last_margin" data="1" />
    <numeric name="obstacle_rotation" data="0.5" />
  </custom>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1" material="floor" contype="3" conaffinity="3" />
    <geom name="Wall_0" type="box" size="2 0.075 0.25" pos="0 1.925 0.25" euler="0 0 0" material="obstacle" />
    <geom name="Wall_2" type="box" size="2 0.075 0.25" pos="-1.925 0 0.25" euler="0 0 -1.5708" material="obstacle" />
    <geom name="Wall_3" type="box" size="2 0.075 0.25" pos="0 -1.925 0.25" euler="0 0 0" material="obstacle" />
    <geom name="Wall_4" type="box" size="2 0.075 0.25" pos="1.925 0 0.25" euler="0 0 1.5708" material="obstacle" />
    <body name="obstacle_1" mocap="true" pos="0.6 0.6 0.25">
      <geom type="cylinder" size="0.15 0.25" material="obstacle" />
    </body>
    <body name="obstacle_2" mocap="true" pos="0.6 -0.6 0.25">
      <geom type="cylinder" size="0.15 0.25" material="obstacle" />
    </body>
    <body name="obstacle_3" mocap="true" pos="-0.6 0.6 0.25">
      <geom type="cylinder" size="0.15 0.25" material="obstacle" />
    </body>
    <body name="obstacle_4" mocap="true" pos="-0.6 -0.6 0.25">
      <geom type="cylinder" size="0.15 0.25" material="obstacle" />
    </body>
  </worldbody>
</mujoco>
