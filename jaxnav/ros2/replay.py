"""The node's logic on a recorded bag: what /cmd_vel it would have published.

    python -m jaxnav.ros2.replay BAG --policy policy.npz --goal X Y --out cmd.mcap

BAG: a rosbag2 MCAP file or bag directory (its *.mcap files in order) with /scan
(sensor_msgs/LaserScan) and /odom (nav_msgs/Odometry); the goal is --goal X Y in the odometry
frame, or the bag's /goal_pose (geometry_msgs/PoseStamped) messages. Messages are replayed in log
time order through `jaxnav.ros2.controller.Controller`: one Twist per scan from the first
odometry on, stamped at the scan's log time (the node acts when a scan arrives), safety stops
included (a stop is a zero Twist). The output is a rosbag2-compatible MCAP (`ros2 bag info`,
rosbags, Foxglove open it) written by `jaxnav.demos.DemoWriter`. A truncated bag gives what was
recorded completely (with a warning); an unreadable or foreign one a one-line error.
"""
from __future__ import annotations

import heapq
import os
from pathlib import Path

from jaxnav.demos.mcap_io import (CMD_TOPIC, GOAL_TOPIC, ODOM_TOPIC, SCAN_TOPIC, DemoFileError, DemoWriter,
                                  read_recording)
from jaxnav.demos import rosmsg

_TOPICS = (SCAN_TOPIC, ODOM_TOPIC, GOAL_TOPIC)


def _files(bag) -> list[Path]:
    p = Path(bag)
    if p.is_dir():
        found = sorted(p.glob("*.mcap"))
        if not found:
            raise DemoFileError(f"{p}: directory holds no .mcap file")
        return found
    if not p.exists():
        raise DemoFileError(f"{p}: no such bag")
    return [p]


def replay(bag, policy, goal=None, out=None) -> dict:
    """Run the controller over `bag`; write the commands to `out` (None: do not write).
    Returns {"commands": [(t_ns, v, w, status)], "scans", "odometry", "statuses"}."""
    from jaxnav.ros2.controller import Controller

    streams = []
    for path in _files(bag):
        rec = read_recording(path, topics=_TOPICS)
        for topic, what, types in ((SCAN_TOPIC, "LaserScan", (rosmsg.LASER_SCAN,)),
                                   (ODOM_TOPIC, "Odometry", (rosmsg.ODOMETRY,))):
            if not rec.messages.get(topic):
                have = ", ".join(sorted(rec.messages)) or "none of /scan, /odom, /goal_pose"
                raise DemoFileError(f"{path}: no {topic} ({what}) messages; topics read: {have}")
            if rec.types.get(topic) not in types:
                raise DemoFileError(f"{path}: {topic} has type {rec.types.get(topic)}, expected {types[0]}")
        if rec.messages.get(GOAL_TOPIC) and rec.types.get(GOAL_TOPIC) != rosmsg.POSE_STAMPED:
            raise DemoFileError(f"{path}: {GOAL_TOPIC} has type {rec.types.get(GOAL_TOPIC)}, expected "
                                f"{rosmsg.POSE_STAMPED}")
        for topic, msgs in rec.messages.items():
            streams.append([(t, order, topic, m) for order, (t, _, m) in enumerate(msgs)])
    events = list(heapq.merge(*streams, key=lambda e: (e[0], e[2] != ODOM_TOPIC, e[1])))
    has_goal = any(topic == GOAL_TOPIC for _, _, topic, _ in events)
    if goal is None and not has_goal:
        raise DemoFileError(f"{bag}: no {GOAL_TOPIC} messages; give the goal with --goal X Y")
    ctl = Controller(policy, goal=goal)
    commands, statuses, n_scan, n_odom = [], {}, 0, 0
    for t, _, topic, msg in events:
        if topic == ODOM_TOPIC:
            ctl.odom(msg, t)
            n_odom += 1
        elif topic == GOAL_TOPIC:
            if goal is None:   # --goal wins over the bag's goals
                ctl.goal(msg)
        else:
            n_scan += 1
            try:
                ctl.scan(msg, t)
            except DemoFileError as exc:
                raise DemoFileError(f"{bag}: {exc}") from None
            if ctl.pose is None:
                continue
            cmd = ctl.command(t)
            statuses[cmd.status] = statuses.get(cmd.status, 0) + 1
            commands.append((int(t), cmd.v, cmd.w, cmd.status))
    if out is not None:
        writer = DemoWriter(out, policy.meta.get("env", ""), {"policy": os.path.basename(policy.source),
                                                              "source_bag": str(bag)},
                            start_ns=commands[0][0] if commands else 0)
        with writer:
            for t, v, w, _ in commands:
                writer.write(CMD_TOPIC, rosmsg.twist(v, w), t)
    return {"commands": commands, "scans": n_scan, "odometry": n_odom, "statuses": statuses}


def main(argv=None) -> int:
    from jaxnav import cli
    from jaxnav import policy as policy_lib
    p = cli.ArgumentParser(prog="python -m jaxnav.ros2.replay", description=__doc__.split("\n\n")[0])
    p.add_argument("bag", help="a rosbag2 MCAP file or bag directory with /scan and /odom")
    p.add_argument("--policy", required=True, help="a policy file (python -m jaxnav.export) or a shipped name")
    p.add_argument("--goal", nargs=2, type=float, metavar=("X", "Y"), default=None,
                   help="the goal in the odometry frame (default: the bag's /goal_pose)")
    p.add_argument("--out", default="cmd.mcap", help="the /cmd_vel bag to write (default cmd.mcap)")
    args = p.parse_args(argv)
    pol = policy_lib.load(args.policy)
    res = replay(args.bag, pol, args.goal, args.out)
    st = ", ".join(f"{n} {k}" for k, n in sorted(res["statuses"].items()))
    print(f"{args.out}: {len(res['commands'])} /cmd_vel Twists for {res['scans']} scans "
          f"({res['odometry']} odometry messages); {st or 'no commands'}")
    return 0


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
