"""A jaxnav policy on a TurtleBot3 over ROS 2 (docs/deploy.md).

| module       | what                                                                                   |
|--------------|----------------------------------------------------------------------------------------|
| `controller` | `Controller`: the node's logic without ROS (messages -> observation -> clipped Twist, safety stops) |
| `node`       | `python -m jaxnav.ros2.node --policy policy.npz`: the rclpy node (/scan, /odom, /goal_pose -> /cmd_vel) |
| `replay`     | `python -m jaxnav.ros2.replay BAG --policy ... --goal X Y --out cmd.mcap`: the node's logic on a rosbag2 MCAP |
| `sim`        | `python -m jaxnav.ros2.sim --policy ...`: the simulator's missions through LaserScan / Odometry / Twist CDR bytes |
| `robot`      | `python -m jaxnav.ros2.robot`: the simulator as a ROS 2 robot node, to test `node` for real     |
| `cdr`        | CDR bytes of the node's messages without a ROS install                                     |

`controller`, `cdr`, `node` and `replay` import no JAX (what runs on the robot); `sim` and `robot`
need the simulator.
"""
