<!-- robotis_stage4: written by models/tools/build_robotis.py from shared/data/robotis/turtlebot3_stage_4.world -->
<mujoco model="robotis_stage4">
  <compiler angle="radian" />
  <asset>
    <material name="obstacle" rgba="0.75 0.72 0.65 1" />
    <material name="floor" rgba="0.55 0.57 0.6 1" />
  </asset>
  <custom>
    <numeric name="target_radius" data="0.15" />
    <numeric name="start_pose" data="-0.7 0 0" />
    <numeric name="first_goal" data="0.6 0" />
    <numeric name="state_size" data="28" />
    <numeric name="collision_reward" data="-500" />
    <numeric name="goal_reward" data="1000" />
    <numeric name="near_reward" data="-5" />
    <numeric name="near_range" data="0.5" />
    <numeric name="goal_list_x" data="0.6 1.9 0.5 0.2 -0.8 -1 -1.9 0.5 2 0.5 0 -0.1 -2" />
    <numeric name="goal_list_y" data="0 -0.5 -1.9 1.5 -0.9 1 1.1 -1.5 1.5 1.8 -1 1.6 -0.8" />
    <numeric name="obstacle_tick" data="0.1" />
    <numeric name="obstacle_1_legs" data="-0.005 -0.012 1.5 0.8 -0.01 0.007 0.5 1.5 -0.008 -0.002 -0.3 1.3 -0.007 -0.005 -1 0.8 -0.01 0.007 -2 1.5 -0.002 -0.007 -2.2 0.8 0.004 -0.011 -1.8 -0.3 0.003 -0.007 -1.5 -1 0.009 0.007 -0.6 -0.3 0.011 -0.011 0.5 -1.4 0.006 -0.006 1.1 -2 0.009 0.01 2 -1 -0.008 0.01 1.2 0 -0.007 0.005 0.5 0.5 0.017 0.008 2.2 1.3 -0.002 0.007 2 2" />
    <numeric name="obstacle_2_legs" data="0.007 -0.001 -1.3 -2.1 0.009 0.009 -0.4 -1.2 -0.006 0.006 -1 -0.6 0.008 -0.001 -0.2 -0.7 0.013 -0.013 1.1 -2 0.009 0.01 2 -1 -0.008 0.01 1.2 0 -0.007 0.02 0.5 2 -0.026 -0.002 -2.1 1.8 0.016 -0.016 -0.5 0.2 -0.004 -0.023 -0.9 -2.1 -0.011 0.001 -2 -2" />
  </custom>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1" material="floor" contype="3" conaffinity="3" />
    <geom name="Wall_0" type="box" size="2.5 0.075 0.25" pos="-2.425 0 0.25" euler="0 0 1.5708" material="obstacle" />
    <geom name="Wall_11" type="box" size="0.5 0.075 0.25" pos="-1.937 -1.467 0.25" euler="0 0 0" material="obstacle" />
    <geom name="Wall_13" type="box" size="0.5 0.075 0.25" pos="-0.22 -1.866 0.25" euler="0 0 -1.5708" material="obstacle" />
    <geom name="Wall_15" type="box" size="0.5 0.075 0.25" pos="1.195 -1.002 0.25" euler="0 0 1.5708" material="obstacle" />
    <geom name="Wall_17" type="box" size="0.5 0.075 0.25" pos="1.288 1.93 0.25" euler="0 0 -1.5708" material="obstacle" />
    <geom name="Wall_19" type="box" size="0.5 0.075 0.25" pos="1.91128 0.4632 0.25" euler="0 0 0" material="obstacle" />
    <geom name="Wall_2" type="box" size="2.5 0.075 0.25" pos="0 2.425 0.25" euler="0 0 0" material="obstacle" />
    <geom name="Wall_21" type="box" size="0.5 0.075 0.25" pos="0.204 0.215 0.25" euler="0 0 -1.5708" material="obstacle" />
    <geom name="Wall_3" type="box" size="2.5 0.075 0.25" pos="2.425 0 0.25" euler="0 0 -1.5708" material="obstacle" />
    <geom name="Wall_4" type="box" size="2.5 0.075 0.25" pos="0 -2.425 0.25" euler="0 0 3.14159" material="obstacle" />
    <geom name="Wall_7" type="box" size="0.5 0.075 0.25" pos="-1.064 1.548 0.25" euler="0 0 0" material="obstacle" />
    <geom name="Wall_9" type="box" size="0.5 0.075 0.25" pos="-1.502 0.092 0.25" euler="0 0 -1.5708" material="obstacle" />
    <body name="obstacle_1" mocap="true" pos="2 2 0.125">
      <geom type="cylinder" size="0.12 0.125" material="obstacle" />
    </body>
    <body name="obstacle_2" mocap="true" pos="-2 -2 0.125">
      <geom type="cylinder" size="0.12 0.125" material="obstacle" />
    </body>
  </worldbody>
</mujoco>
