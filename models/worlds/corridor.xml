<!-- corridor: converted by models/tools/build_models.py from shared/data/hrse/turtlebot3_modified_corridor2.world (poses from its <state> block) -->
<mujoco model="corridor">
  <compiler angle="radian"/>
  <asset>
    <material name="obstacle" rgba="0.75 0.72 0.65 1"/>
    <material name="floor" rgba="0.55 0.57 0.6 1"/>
    <material name="target" rgba="0.1 0.8 0.2 0.4"/>
  </asset>
  <custom>
    <!-- radius of the target marker: visual only (group 3), the lidar does not see it -->
    <numeric name="target_radius" data="0.2"/>
    <!-- the navigation task's data (jaxnav.envs.nav): start pose x y yaw (m, m, rad), and the target
         region, uniform in a box of target_size (m) centred at one of the x centres and one of the
         y centres, each picked with equal probability -->
    <numeric name="start_pose" data="0.0 0.0 3.141592653589793"/>
    <numeric name="target_x_centres" data="14.0 -14.0"/>
    <numeric name="target_y_centres" data="0.0"/>
    <numeric name="target_size" data="5.0 3.0"/>
  </custom>
  <worldbody>
    <!-- contype/conaffinity 3: the floor also carries bit 2, which the robot's wheels and casters use -->
    <geom name="floor" type="plane" size="50 50 0.1" material="floor" contype="3" conaffinity="3"/>
    <geom name="grey_wall" type="box" size="3.75 0.1 1.4" pos="-2.22979 5.88104 1.4" euler="0 0 -1.5665" material="obstacle"/>
    <geom name="grey_wall_0" type="box" size="3.75 0.1 1.4" pos="-4.20398 -2.01379 1.4"  material="obstacle"/>
    <geom name="grey_wall_1" type="box" size="3.75 0.1 1.4" pos="-2.33651 13.349 1.4" euler="0 0 -1.53854" material="obstacle"/>
    <geom name="grey_wall_3" type="box" size="3.75 0.1 1.4" pos="2.13822 5.96148 1.40212" euler="0 0 -1.57102" material="obstacle"/>
    <geom name="grey_wall_4" type="box" size="3.75 0.1 1.4" pos="3.23252 -2.01378 1.4"  material="obstacle"/>
    <geom name="grey_wall_5" type="box" size="3.75 0.1 1.4" pos="-5.99366 2.17051 1.4"  material="obstacle"/>
    <geom name="grey_wall_6" type="box" size="3.75 0.1 1.4" pos="5.78394 2.30025 1.4"  material="obstacle"/>
    <geom name="unit_box_0" type="box" size="0.5 0.5 0.5" pos="-2.09115 -0.600005 0.499995" euler="0 0 -2e-06" material="obstacle"/>
    <geom name="unit_box_1" type="box" size="0.5 0.5 0.5" pos="2.39656 -1.16294 0.5" euler="0 0 0.472633" material="obstacle"/>
    <geom name="unit_box_2" type="box" size="0.5 0.5 0.5" pos="9.57464 1.18706 0.499995" euler="0 0 0.368709" material="obstacle"/>
    <geom name="unit_cylinder_0" type="cylinder" size="0.5 0.5" pos="4.81109 0.631235 0.499994"  material="obstacle"/>
    <geom name="unit_box_3" type="box" size="0.5 0.5 0.5" pos="6.78572 -1.31681 0.499995" euler="0 0 -0.004436" material="obstacle"/>
    <geom name="unit_cylinder_1" type="cylinder" size="0.5 0.5" pos="-5.13375 0.934836 0.499994"  material="obstacle"/>
    <geom name="unit_box_4" type="box" size="0.5 0.5 0.5" pos="-1.2567 8.79878 0.5" euler="0 0 0.588067" material="obstacle"/>
    <geom name="grey_wall_1_clone" type="box" size="3.75 0.1 1.4" pos="1.97892 13.3617 1.4" euler="0 0 -1.53854" material="obstacle"/>
  </worldbody>
</mujoco>
