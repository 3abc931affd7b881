"""jaxnav.ros2 without a ROS 2 graph: messages -> observation (the env's, exactly), safety stops,
replay of a bag written by an independent writer (rosbags), the closed loop through CDR bytes."""
import math
import subprocess
import sys
import warnings

import jax
import numpy as np
import pytest

import jaxnav
from jaxnav import agents, export, trainer
from jaxnav import policy as policy_lib
from jaxnav.demos import DemoFileError, rosmsg
from jaxnav.envs import base as env_base
from jaxnav.ros2 import cdr
from jaxnav.ros2.controller import Controller
from jaxnav.ros2.replay import main as replay_main
from jaxnav.ros2.replay import replay
from jaxnav.ros2.sim import MessageSim, closed_loop


def fresh_policy(env, algo, preset, path, **over):
    acfg = agents.make_config(algo, preset, **over)
    st = agents.get(algo).init(acfg, jax.random.PRNGKey(5), env_base.observation_space(env),
                               env_base.action_space(env), 4)
    return acfg, st, export.export_agent(env, algo, acfg, st, path, env_name="env")


@pytest.fixture(scope="module")
def corridor():
    return jaxnav.make("corridor")


@pytest.fixture(scope="module")
def corridor_policy(corridor, tmp_path_factory):
    return fresh_policy(corridor, "ddpg", "parallel", tmp_path_factory.mktemp("p") / "p.npz", angle_inputs=(25,))


@pytest.mark.parametrize("name", ["corridor", "robotis-stage4", "robotis-stage1"])
def test_messages_give_the_env_observation(tmp_path, name):
    """The simulator's state as LaserScan / Odometry / PoseStamped CDR bytes -> the env's own obs."""
    env = jaxnav.make(name)
    algo = "ddpg" if name == "corridor" else "dqn"
    _, _, pol = fresh_policy(env, algo, "parallel", tmp_path / "p.npz")
    sim = MessageSim(env, jax.random.PRNGKey(2), missions=8, steps=30)
    ctls = [Controller(pol, stop_on_arrival=False) for _ in range(8)]
    for m, c in enumerate(ctls):
        c.goal(cdr.decode(rosmsg.POSE_STAMPED, sim.goal_bytes(m)))
    rng = np.random.default_rng(0)
    worst, checked = 0.0, 0
    for _ in range(30):
        obs = np.asarray(sim.state.obs)
        twists = {}
        for m in sim.running:
            scan, odom = sim.sensor_bytes(m)
            ctls[m].scan(cdr.decode(rosmsg.LASER_SCAN, scan), sim.t_ns)
            ctls[m].odom(cdr.decode(rosmsg.ODOMETRY, odom), sim.t_ns)
            ctls[m].last = tuple(float(v) for v in sim._vel[m]) if name == "corridor" else (0.0, 0.0)
            worst = max(worst, float(np.abs(ctls[m].observation() - obs[m]).max()))
            checked += 1
            if name == "corridor":
                v, w = rng.uniform(0, 0.26), rng.uniform(-1, 1)
            else:
                v, w = 0.15, float(rng.choice(pol.table[:, 1]))
            twists[m] = cdr.encode(rosmsg.TWIST, rosmsg.twist(v, w))
        sim.step(twists)
    assert checked > 100 and worst < 1e-5


def test_closed_loop_equals_the_jax_evaluation(corridor, corridor_policy):
    """Same missions, same outcomes and lengths as jaxnav.trainer.evaluate with the JAX policy."""
    acfg, st, pol = corridor_policy
    key = jax.random.PRNGKey(10)
    ev = trainer.evaluate(corridor, "ddpg", acfg, st, key, missions=4, episode_length=150)
    res = closed_loop(corridor, pol, key, 4, 150)
    assert res["outcomes"] == ev["outcomes"]
    assert res["commands"] == {"ok": sum(len(t) - 1 for t in ev["_trajectories"])}


def scan_msg(ranges, angle_min=0.0, inc=None, range_max=3.5):
    n = len(ranges)
    inc = 2 * math.pi / n if inc is None else inc
    return cdr.decode(rosmsg.LASER_SCAN, cdr.encode(rosmsg.LASER_SCAN, rosmsg.laser_scan(
        0, ranges, angle_min, inc, 0.12, range_max)))


def odom_msg(x=0.0, y=0.0, yaw=0.0):
    return cdr.decode(rosmsg.ODOMETRY, cdr.encode(rosmsg.ODOMETRY, rosmsg.odometry(0, x, y, yaw)))


def test_any_scan_layout_inf_nan_and_safety_stops(corridor_policy):
    _, _, pol = corridor_policy
    ctl = Controller(pol)
    assert ctl.command(0).status == "no-scan"
    # a real LDS-01 scan: 360 beams from 0 over the full circle, inf for no return, NaN now and then
    r = np.full(360, 2.0, np.float32)
    r[270], r[0], r[300] = np.inf, np.nan, 9.0      # right (-90 deg: beam 0 of the policy), ahead, beyond range
    ctl.scan(scan_msg(r.tolist()), 0)
    assert ctl.ranges.shape == (24,)
    assert ctl.ranges[0] == pytest.approx(3.5)      # inf -> range_max
    k_ahead = int(np.argmin(np.abs(pol.beam_angles)))
    assert ctl.ranges[k_ahead] in (0.0, 2.0)
    assert ctl.command(0).status == "no-odom"
    ctl.odom(odom_msg())
    assert ctl.command(0).status == "no-goal"
    ctl.goal((5.0, 0.0))
    cmd = ctl.command(int(0.4e9))
    assert cmd.ok and 0 <= cmd.v <= 0.26 and abs(cmd.w) <= 1.0
    assert ctl.command(int(0.6e9)).status == "stale-scan"
    r[ctl.resampler.indices(scan_msg(r.tolist()))[12]] = 0.2   # a policy beam inside 0.25 m: stop
    ctl.scan(scan_msg(r.tolist()), 10)
    c = ctl.command(10)
    assert (c.status, c.v, c.w) == ("collision", 0.0, 0.0)
    ctl.scan(scan_msg([2.0] * 360), 20)
    ctl.goal((0.5, 0.0))
    assert ctl.command(20).status == "arrived"
    # a front-only scan cannot serve a 360 deg policy (and a coarse one no policy): one-line errors
    with pytest.raises(DemoFileError, match="does not cover"):
        ctl.scan(scan_msg([1.0] * 10, -0.5, 0.1), 30)
    with pytest.raises(DemoFileError, match="no beam within"):
        ctl.scan(scan_msg([1.0] * 36), 30)


def rosbags_bag(path, seconds=3.0, goal=None, beams=360):
    """A rosbag2 MCAP directory as a TurtleBot3 records it, by rosbags' own writer: 5 Hz 360-beam
    scans with inf / NaN, 30 Hz odometry (first odometry after the first scans)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types

    def hdr(t, frame):
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9),
                                        frame_id=frame)

    base = 1_700_000_000 * 10**9
    n_scan = 0
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_scan = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        c_odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        if goal is not None:
            c_goal = w.add_connection("/goal_pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
        for k in range(int(seconds * 30)):
            tn = base + int(round(k / 30 * 1e9))
            x = 0.1 * k / 30
            if k % 6 == 0:
                r = np.full(beams, 2.5, np.float32)
                r[5], r[100] = np.inf, np.nan
                w.write(c_scan, tn, ts.serialize_cdr(T["sensor_msgs/msg/LaserScan"](
                    header=hdr(tn, "base_scan"), angle_min=0.0, angle_max=2 * math.pi * (beams - 1) / beams,
                    angle_increment=2 * math.pi / beams, time_increment=0.0, scan_time=0.2, range_min=0.12,
                    range_max=3.5, ranges=r, intensities=np.zeros(0, np.float32)), "sensor_msgs/msg/LaserScan"))
                n_scan += 1
            if k >= 7:
                pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0),
                                                   orientation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1))
                vec = T["geometry_msgs/msg/Vector3"]
                w.write(c_odom, tn, ts.serialize_cdr(T["nav_msgs/msg/Odometry"](
                    header=hdr(tn, "odom"), child_frame_id="base_footprint",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](
                        linear=vec(x=0.1, y=0, z=0), angular=vec(x=0, y=0, z=0)), covariance=np.zeros(36))),
                    "nav_msgs/msg/Odometry"))
            if goal is not None and k == 0:
                w.write(c_goal, tn, ts.serialize_cdr(T["geometry_msgs/msg/PoseStamped"](
                    header=hdr(tn, "odom"), pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=goal[0], y=goal[1], z=0.0),
                        orientation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1))),
                    "geometry_msgs/msg/PoseStamped"))
    return path, n_scan


def test_replay_a_rosbags_bag(tmp_path, corridor_policy, capsys):
    from rosbags.highlevel import AnyReader

    _, _, pol = corridor_policy
    bag, n_scan = rosbags_bag(tmp_path / "bag")
    out = tmp_path / "cmd.mcap"
    assert replay_main([str(bag), "--policy", pol.source, "--goal", "4", "1", "--out", str(out)]) == 0
    assert "cmd.mcap: 13 /cmd_vel Twists for 15 scans" in capsys.readouterr().out
    # the first odometry comes at 7/30 s: scans at 0 and 0.2 s get no command; 5 Hz scans for 3 s -> 15
    res = replay(bag, pol, (4.0, 1.0))
    assert n_scan == 15 and len(res["commands"]) == n_scan - 2 and res["statuses"] == {"ok": 13}
    with AnyReader([out]) as rd:
        got = [(t, rd.deserialize(raw, c.msgtype)) for c, t, raw in rd.messages()]
        assert {c.topic for c in rd.connections if c.msgcount} == {"/cmd_vel"}
    assert [t for t, _ in got] == [c[0] for c in res["commands"]]
    assert np.allclose([(m.linear.x, m.angular.z) for _, m in got], [(c[1], c[2]) for c in res["commands"]])
    # the bag's own /goal_pose serves when --goal is not given
    bag2, _ = rosbags_bag(tmp_path / "bag2", goal=(4.0, 1.0))
    assert replay(bag2, pol)["commands"] == res["commands"]


def test_replay_errors(tmp_path, corridor_policy):
    _, _, pol = corridor_policy
    bag, _ = rosbags_bag(tmp_path / "bag")
    with pytest.raises(DemoFileError, match="give the goal with --goal"):
        replay(bag, pol)
    foreign = tmp_path / "x.db3"
    foreign.write_bytes(b"SQLite format 3\0" + b"\0" * 100)
    with pytest.raises(DemoFileError, match="SQLite"):
        replay(foreign, pol, (1, 1))
    # a bag cut short: what was recorded completely, with a warning
    data = next(bag.glob("*.mcap")).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = replay(cut, pol, (4, 1))
    assert any("cut short" in str(w.message) for w in caught)
    assert 0 < len(res["commands"]) <= 13
    cut.write_bytes(data[:20])
    out = subprocess.run([sys.executable, "-m", "jaxnav.ros2.replay", str(cut), "--policy", pol.source,
                          "--goal", "1", "1"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stderr.startswith("error: ") and out.stderr.count("\n") == 1


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_shipped_corridor_policy_through_messages(seed):
    """The shipped corridor policy, driven through the message path on the 20 evaluation missions."""
    pol = policy_lib.load("corridor")
    res = closed_loop(jaxnav.make("corridor"), pol, jax.random.PRNGKey(10_000 + seed), 20, 1000)
    assert res["success"] == 20, res


def test_node_logic_imports_no_jax():
    """What the robot runs (controller, message decoding, the node module) loads neither JAX nor MuJoCo."""
    code = ("import sys, jaxnav.ros2.controller, jaxnav.ros2.cdr, jaxnav.ros2.node, jaxnav.ros2.replay\n"
            "print([m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib', 'mujoco', 'brax')])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.slow
def test_shipped_robotis_stage4_policy_through_messages():
    """The shipped ROBOTIS stage 4 DQN on its run's 50 evaluation missions: within one mission of the JAX
    evaluation recorded in the file (experiments.robotis's evaluator on the same missions)."""
    pol = policy_lib.load("robotis-stage4")
    res = closed_loop(jaxnav.make("robotis-stage4"), pol, jax.random.PRNGKey(1000), 50, 500)
    assert abs(res["success"] - pol.meta["evaluation"]["jax_seed0"]["success"]) <= 1, res
