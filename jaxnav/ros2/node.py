"""The ROS 2 node: a jaxnav policy driving a TurtleBot3.

    python -m jaxnav.ros2.node --policy policy.npz            # or a shipped name: --policy corridor

Subscribes to /scan (sensor_msgs/LaserScan, sensor-data QoS), /odom (nav_msgs/Odometry) and
/goal_pose (geometry_msgs/PoseStamped, e.g. RViz's "2D Goal Pose"; or --goal X Y), and publishes
/cmd_vel (geometry_msgs/Twist; --stamped: TwistStamped, as Jazzy's TurtleBot3 bringup expects) at
the policy's control rate (10 Hz for the corridor policy; --rate to change it), plus
/jaxnav/status (std_msgs/String: "ok" or why it stops) with every command. The logic is
`jaxnav.ros2.controller.Controller`: the env's observation from the messages, the policy in NumPy,
the command clipped to the robot's limits, a zero command when the scan is older than 0.5 s, a
beam is inside the collision distance, or the goal is reached.

--on-scan publishes one command per scan instead (the ROBOTIS DQN node's rhythm: one step per
scan), computed once the odometry is at least as new as the scan (header stamps).

rclpy from the PyPI wheels (`pip install 'jaxnav[ros2]'`) finds its libraries through the
`ros_wheels_bootstrapper` .pth file they install: it re-executes the interpreter once with
LD_LIBRARY_PATH extended by sys.prefix/lib and site-packages/ros_*.libs (guard variable
_ROS_WHEELS_BOOTSTRAP_COMPLETE). `ros_environment()` computes the same for a subprocess. With a
system ROS 2 install, source its setup script instead.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path


def ros_environment(base: dict | None = None) -> dict:
    """os.environ plus what the rclpy wheels need (LD_LIBRARY_PATH to their libraries), with the
    bootstrapper's guard set so the interpreter is not re-executed."""
    env = dict(os.environ if base is None else base)
    site = Path(sys.prefix) / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    parts = [str(Path(sys.prefix) / "lib")] + sorted(str(p) for p in site.glob("ros_*.libs") if p.is_dir())
    old = [p for p in env.get("LD_LIBRARY_PATH", "").split(os.pathsep) if p]
    env["LD_LIBRARY_PATH"] = os.pathsep.join(parts + [p for p in old if p not in parts])
    env["_ROS_WHEELS_BOOTSTRAP_COMPLETE"] = "1"
    return env


def _stamp_ns(msg) -> int:
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def make_node(policy, rate_hz: float | None = None, goal=None, on_scan: bool = False, stamped: bool = False,
              name: str = "jaxnav_policy"):
    """The rclpy Node (rclpy.init() first)."""
    from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan
    from std_msgs.msg import String

    from jaxnav.ros2.controller import Controller

    class PolicyNode(Node):
        def __init__(self):
            super().__init__(name)
            self.ctl = Controller(policy, goal=goal)
            self.stamped = stamped
            self.pub = self.create_publisher(TwistStamped if stamped else Twist, "/cmd_vel", 10)
            self.status_pub = self.create_publisher(String, "/jaxnav/status", 10)
            self.create_subscription(LaserScan, "/scan", self.on_scan, qos_profile_sensor_data)
            self.create_subscription(Odometry, "/odom", self.on_odom, QoSProfile(depth=10))
            self.create_subscription(PoseStamped, "/goal_pose", self.on_goal, QoSProfile(depth=10))
            self.on_scan_mode = on_scan
            self.pending = None      # (--on-scan) the stamp of a scan waiting for its odometry
            self.odom_stamp = -1
            self.published = 0
            self.last_status = ""
            if not on_scan:
                self.create_timer(1.0 / (rate_hz or 1.0 / policy.control_dt), self.tick)
            self.get_logger().info(f"{policy.describe()}; publishing /cmd_vel "
                                   + ("per scan" if on_scan else f"at {rate_hz or 1.0 / policy.control_dt:g} Hz"))

        def now_ns(self) -> int:
            return self.get_clock().now().nanoseconds

        def on_scan(self, msg):
            try:
                self.ctl.scan(msg, self.now_ns())
            except ValueError as exc:
                self.get_logger().error(str(exc), throttle_duration_sec=5.0)
                self.ctl.ranges = None
                return
            if self.on_scan_mode:
                self.pending = _stamp_ns(msg)
                if self.odom_stamp >= self.pending:
                    self.tick()

        def on_odom(self, msg):
            self.ctl.odom(msg)
            self.odom_stamp = _stamp_ns(msg)
            if self.on_scan_mode and self.pending is not None and self.odom_stamp >= self.pending:
                self.tick()

        def on_goal(self, msg):
            try:
                self.ctl.goal(msg)
            except ValueError as exc:
                self.get_logger().error(str(exc))

        def tick(self):
            self.pending = None
            cmd = self.ctl.command(self.now_ns())
            twist = Twist()
            twist.linear.x, twist.angular.z = float(cmd.v), float(cmd.w)
            if self.stamped:
                out = TwistStamped()
                out.header.stamp = self.get_clock().now().to_msg()
                out.header.frame_id = "base_link"
                out.twist = twist
                twist = out
            self.pub.publish(twist)
            self.status_pub.publish(String(data=cmd.status))
            self.published += 1
            if cmd.status != self.last_status:
                self.get_logger().info(f"status: {cmd.status}")
                self.last_status = cmd.status

    return PolicyNode()


def main(argv=None) -> int:
    from jaxnav import cli
    from jaxnav import policy as policy_lib
    p = cli.ArgumentParser(prog="python -m jaxnav.ros2.node", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", required=True, help="a policy file (python -m jaxnav.export) or a shipped name")
    p.add_argument("--rate", type=float, default=None, help="commands per second (default: the policy's "
                   "control rate)")
    p.add_argument("--goal", nargs=2, type=float, metavar=("X", "Y"), default=None,
                   help="a goal in the odometry frame (default: wait for /goal_pose)")
    p.add_argument("--on-scan", action="store_true", help="one command per scan instead of a timer")
    p.add_argument("--stamped", action="store_true", help="publish geometry_msgs/TwistStamped (Jazzy and later)")
    p.add_argument("--max-seconds", type=float, default=None, help="stop after this long (tests)")
    args = p.parse_args(argv)
    if args.rate is not None and not args.rate > 0:
        raise cli.UsageError(f"--rate {args.rate}: must be > 0")
    pol = policy_lib.load(args.policy)
    try:
        import rclpy
    except ImportError as exc:
        raise cli.UsageError(f"rclpy is not importable ({exc}): pip install 'jaxnav[ros2]' or source a ROS 2 "
                             f"install (docs/deploy.md)") from None
    from rclpy.executors import ExternalShutdownException
    rclpy.init()
    node = make_node(pol, args.rate, args.goal, args.on_scan, args.stamped)
    import time
    t_end = None if args.max_seconds is None else time.monotonic() + args.max_seconds
    try:
        while rclpy.ok() and (t_end is None or time.monotonic() < t_end):
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:   # a last zero command: the robot stops when the node does
            from geometry_msgs.msg import Twist
            if not node.stamped:
                node.pub.publish(Twist())
        except Exception:
            pass
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
