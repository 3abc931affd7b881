<!-- maze: converted by models/tools/build_models.py from shared/data/hrse/turtlebot3_modified_maze.world (poses from its <state> block) -->
<mujoco model="maze">
  <compiler angle="radian"/>
  <asset>
    <material name="obstacle" rgba="0.75 0.72 0.65 1"/>
    <material name="floor" rgba="0.55 0.57 0.6 1"/>
    <material name="target" rgba="0.1 0.8 0.2 0.4"/>
  </asset>
  <custom>
    <!-- radius of the target marker: visual only (group 3), the lidar does not see it -->
    <numeric name="target_radius" data="0.5"/>
    <!-- the navigation task's data (jaxnav.envs.nav): start pose x y yaw (m, m, rad), and the target
         region, uniform in a box of target_size (m) centred at one of the x centres and one of the
         y centres, each picked with equal probability -->
    <numeric name="start_pose" data="0.0 0.0 3.141592653589793"/>
    <numeric name="target_x_centres" data="12.0 -12.0"/>
    <numeric name="target_y_centres" data="12.0 -12.0"/>
    <numeric name="target_size" data="5.0 5.0"/>
  </custom>
  <worldbody>
    <!-- contype/conaffinity 3: the floor also carries bit 2, which the robot's wheels and casters use -->
    <geom name="floor" type="plane" size="50 50 0.1" material="floor" contype="3" conaffinity="3"/>
    <geom name="unit_box_0" type="box" size="0.5 0.5 0.5" pos="-4.04425 3.20234 0.499995"  material="obstacle"/>
    <geom name="unit_box_1" type="box" size="0.5 0.5 0.5" pos="-5.14539 7.37162 0.499995"  material="obstacle"/>
    <geom name="unit_box_2" type="box" size="0.5 0.5 0.5" pos="-1.71052 6.6387 0.499995"  material="obstacle"/>
    <geom name="unit_box_3" type="box" size="0.5 0.5 0.5" pos="-6.50286 -0.994075 0.499995"  material="obstacle"/>
    <geom name="unit_box_4" type="box" size="0.5 0.5 0.5" pos="5.0846 6.34804 0.499995"  material="obstacle"/>
    <geom name="unit_cylinder_0" type="cylinder" size="0.5 0.5" pos="4.48937 3.02562 0.499993"  material="obstacle"/>
    <geom name="unit_cylinder_1" type="cylinder" size="0.5 0.5" pos="-2.26939 -2.15261 0.499998"  material="obstacle"/>
    <geom name="unit_cylinder_2" type="cylinder" size="0.5 0.5" pos="-5.00778 -5.72124 0.499993"  material="obstacle"/>
    <geom name="unit_box_5" type="box" size="0.5 0.5 0.5" pos="4.12434 -1.66097 0.499995"  material="obstacle"/>
    <geom name="unit_cylinder_3" type="cylinder" size="0.5 0.5" pos="2.4509 -5.46721 0.499993"  material="obstacle"/>
    <geom name="unit_sphere_1" type="sphere" size="0.5" pos="7.39829 0.553822 0.5" material="obstacle"/>
    <geom name="unit_cylinder_4" type="cylinder" size="0.5 0.5" pos="7.31786 -5.83205 0.499998"  material="obstacle"/>
    <geom name="unit_box_6" type="box" size="0.5 0.5 0.5" pos="-7.26809 -9.17929 0.499995"  material="obstacle"/>
    <geom name="unit_box_7" type="box" size="0.5 0.5 0.5" pos="7.65097 -9.61432 0.499995"  material="obstacle"/>
    <geom name="unit_box_8" type="box" size="0.5 0.5 0.5" pos="0.166115 -8.22319 0.499995"  material="obstacle"/>
    <geom name="unit_box_9" type="box" size="0.5 0.5 0.5" pos="0.923208 3.95612 0.499995"  material="obstacle"/>
    <geom name="unit_box_10" type="box" size="0.5 0.5 0.5" pos="-8.63656 8.3542 0.499995"  material="obstacle"/>
    <geom name="unit_box_11" type="box" size="0.5 0.5 0.5" pos="8.99149 8.22035 0.499995"  material="obstacle"/>
    <geom name="unit_cylinder_5" type="cylinder" size="0.5 0.5" pos="-8.39409 2.53726 0.499992"  material="obstacle"/>
    <geom name="unit_cylinder_6" type="cylinder" size="0.5 0.5" pos="8.62944 3.46707 0.499998"  material="obstacle"/>
    <geom name="unit_cylinder_7" type="cylinder" size="0.5 0.5" pos="-8.03787 -4.33587 0.499997"  material="obstacle"/>
    <geom name="unit_box_12" type="box" size="0.5 0.5 0.5" pos="8.52195 -2.66946 0.5"  material="obstacle"/>
  </worldbody>
</mujoco>
