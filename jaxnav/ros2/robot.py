"""A simulated TurtleBot3 as a ROS 2 node, to test `jaxnav.ros2.node` for real (no robot needed).

    python -m jaxnav.ros2.robot --env corridor --seed 0 --missions 20 --out result.json

Drives the evaluation missions (`jaxnav.trainer.evaluate`'s, key PRNGKey(10_000 + seed)) one
after another in lock step with a policy node started with --on-scan: per control step it
publishes /odom then /scan (CDR bytes from `jaxnav.ros2.sim.MessageSim`, published raw), waits
for the /cmd_vel and /jaxnav/status that answer them, decodes the Twist into the simulator and
steps. Each mission starts by publishing its /goal_pose until the node answers with a status other
than no-goal / no-odom / no-scan. Writes the missions' outcomes as JSON. Bounded in time
(--timeout per answer, --max-seconds overall).
"""
from __future__ import annotations

import json
import sys
import time

NOT_READY = ("no-goal", "no-odom", "no-scan")


def run(env, key, missions: int, steps: int, answer_timeout: float = 5.0, max_seconds: float = 600.0,
        only=None) -> dict:
    """Drive missions `only` (default all) of the `missions` drawn from `key`."""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

    from geometry_msgs.msg import PoseStamped, Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan
    from std_msgs.msg import String

    from jaxnav.ros2.sim import MessageSim

    rclpy.init()
    node = Node("jaxnav_sim_robot")
    pub_scan = node.create_publisher(LaserScan, "/scan", qos_profile_sensor_data)
    pub_odom = node.create_publisher(Odometry, "/odom", QoSProfile(depth=10))
    pub_goal = node.create_publisher(PoseStamped, "/goal_pose", QoSProfile(depth=10))
    inbox = {"twist": [], "status": []}
    node.create_subscription(Twist, "/cmd_vel", lambda b: inbox["twist"].append(b), QoSProfile(depth=50), raw=True)
    node.create_subscription(String, "/jaxnav/status", lambda m: inbox["status"].append(m.data), QoSProfile(depth=50))
    t_end = time.monotonic() + max_seconds
    outcomes, statuses, ticks, lengths = [], {}, 0, []
    timing = {"step_s": 0.0, "wait_s": 0.0}

    def answer():
        """The next (twist bytes, status) pair, or None after answer_timeout."""
        t0 = time.monotonic()
        try:
            while not (inbox["twist"] and inbox["status"]):
                if time.monotonic() - t0 > answer_timeout or time.monotonic() > t_end:
                    return None
                rclpy.spin_once(node, timeout_sec=0.01)
            return inbox["twist"].pop(0), inbox["status"].pop(0)
        finally:
            timing["wait_s"] += time.monotonic() - t0

    try:
        for m in (range(missions) if only is None else only):
            sim = MessageSim(env, key, missions, steps, select=[m], start_ns=ticks * 100_000_000)
            ready = False
            while not sim.finished:
                if time.monotonic() > t_end:
                    raise TimeoutError(f"--max-seconds {max_seconds} passed in mission {m}")
                if not ready:
                    pub_goal.publish(sim.goal_bytes(0))
                scan, odom = sim.sensor_bytes(0)
                pub_odom.publish(odom)
                pub_scan.publish(scan)
                got = answer()
                if got is None:
                    if ready:
                        raise TimeoutError(f"no /cmd_vel answer within {answer_timeout} s (mission {m}, "
                                           f"step {sim.tick})")
                    continue   # the node is not up yet, or missed a best-effort scan: publish again
                twist, status = got
                if not ready:
                    if status in NOT_READY:
                        continue
                    ready = True
                statuses[status] = statuses.get(status, 0) + 1
                t_step = time.perf_counter()
                sim.step({0: bytes(twist)})
                timing["step_s"] += time.perf_counter() - t_step
                ticks += 1
            outcomes.append(sim.outcome[0])
            lengths.append(sim.mission_steps[0])
            inbox["twist"].clear()
            inbox["status"].clear()
    finally:
        node.destroy_node()
        rclpy.shutdown()
    names = {}
    for o in outcomes:
        names[o] = names.get(o, 0) + 1
    return {"missions": len(outcomes), **names, "outcomes": outcomes, "mission_steps": lengths, "commands": statuses, "steps": ticks,
            "seconds": {k: round(v, 2) for k, v in timing.items()}}


def main(argv=None) -> int:
    from jaxnav import cli
    p = cli.ArgumentParser(prog="python -m jaxnav.ros2.robot", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="corridor")
    p.add_argument("--seed", type=int, default=0, help="missions from PRNGKey(10_000 + seed) (default 0)")
    p.add_argument("--missions", type=int, default=20)
    p.add_argument("--only", type=int, nargs="+", default=None, help="drive only these missions (indices)")
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for each answer")
    p.add_argument("--max-seconds", type=float, default=600.0)
    p.add_argument("--out", default=None, help="write the result JSON here (default: print it)")
    args = p.parse_args(argv)
    import jax

    import jaxnav
    env = jaxnav.make(args.env)
    res = run(env, jax.random.PRNGKey(10_000 + args.seed), args.missions, args.steps, args.timeout,
              args.max_seconds, args.only)
    text = json.dumps(res)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
