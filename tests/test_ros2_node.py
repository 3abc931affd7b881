"""The real ROS 2 node (rclpy from the jaxnav[ros2] wheels) driven by a simulated robot node over
ROS 2: loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a random ROS_DOMAIN_ID), bounded in time."""
import json
import os
import random
import subprocess
import sys

import jax
import pytest

import jaxnav
from jaxnav import policy as policy_lib
from jaxnav.ros2.node import ros_environment
from jaxnav.ros2.sim import closed_loop

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def graph_env():
    env = ros_environment()
    env.update(ROS_DOMAIN_ID=str(random.randint(1, 200)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_LOCALHOST_ONLY="1", PYTHONPATH=ROOT + os.pathsep + env.get("PYTHONPATH", ""))
    return env


def drive(tmp_path, robot_args, node_args=("--on-scan",), seconds=120):
    env = graph_env()
    node = subprocess.Popen([sys.executable, "-m", "jaxnav.ros2.node", "--policy", "corridor",
                             "--max-seconds", str(seconds), *node_args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        out = tmp_path / "robot.json"
        robot = subprocess.run([sys.executable, "-m", "jaxnav.ros2.robot", "--env", "corridor", "--out", str(out),
                                "--max-seconds", str(seconds - 10), *robot_args], env=env, capture_output=True,
                               text=True, timeout=seconds + 30)
        assert robot.returncode == 0, robot.stderr[-2000:]
        return json.loads(out.read_text())
    finally:
        node.terminate()
        log, _ = node.communicate(timeout=30)
        assert node.returncode == 0, log[-2000:]


def test_node_drives_the_simulated_robot_over_ros2(tmp_path):
    """Mission 0 of seed 0's evaluation: reached, in the same number of steps as the message-path loop."""
    res = drive(tmp_path, ["--seed", "0", "--only", "0"])
    ref = closed_loop(jaxnav.make("corridor"), policy_lib.load("corridor"), jax.random.PRNGKey(10_000), 20, 1000,
                      only=[0])
    assert res["outcomes"] == ref["outcomes"] == ["success"]
    assert res["mission_steps"] == ref["mission_steps"]
    assert res["commands"] == {"ok": res["steps"]}


def test_node_timer_rate_and_stop_without_a_scan(tmp_path):
    """Default mode: a Twist at the policy's 10 Hz; with no scan every one of them is a stop."""
    code = ("import time, rclpy\nfrom rclpy.node import Node\nfrom geometry_msgs.msg import Twist\n"
            "from std_msgs.msg import String\nrclpy.init(); n = Node('listen'); got = []; st = []\n"
            "n.create_subscription(Twist, '/cmd_vel', lambda m: got.append((time.monotonic(), m.linear.x, m.angular.z)), 10)\n"
            "n.create_subscription(String, '/jaxnav/status', lambda m: st.append(m.data), 10)\n"
            "t0 = time.monotonic()\n"
            "while time.monotonic() - t0 < 40 and len(got) < 25: rclpy.spin_once(n, timeout_sec=0.05)\n"
            "ts = [t for t, _, _ in got[5:]]\n"
            "import json; print(json.dumps([len(got), (len(ts) - 1) / (ts[-1] - ts[0]), "
            "sorted(set((v, w) for _, v, w in got)), sorted(set(st))]))\n")
    env = graph_env()
    node = subprocess.Popen([sys.executable, "-m", "jaxnav.ros2.node", "--policy", "corridor", "--max-seconds", "60"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=90)
    finally:
        node.terminate()
        node.wait(timeout=30)
    assert out.returncode == 0, out.stderr[-2000:]
    n, rate, values, statuses = json.loads(out.stdout.strip().splitlines()[-1])
    assert n >= 25 and 7.0 < rate < 13.0
    assert values == [[0.0, 0.0]] and statuses == ["no-scan"]


@pytest.mark.slow
def test_node_reaches_the_missions_of_the_jax_policy(tmp_path):
    """All 20 evaluation missions of seed 0 (the shipped policy's own run: 20/20 in JAX)."""
    res = drive(tmp_path, ["--seed", "0"], seconds=1200)
    assert res["success"] >= 19, res
