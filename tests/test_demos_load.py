"""jaxnav.demos.load: recordings rebuilt in an env's terms."""

import math
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxnav.demos as demos
from jaxnav.replay import Transition
from jaxnav.demos import convert, rosmsg
from jaxnav.demos.mcap_io import DemoFileError, DemoWriter
from jaxnav.demos.record import EpisodeRecorder, make_env

from conftest import HUMAN_MAT as MAT, require


@pytest.fixture(scope="module")
def env():
    return make_env("corridor")


@pytest.fixture(scope="module")
def rollout(env, tmp_path_factory):
    """Three recorded episodes, one ending in a crash, with the env's own values."""
    path = tmp_path_factory.mktemp("rec") / "rollout.mcap"
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    rng = np.random.default_rng(0)
    rec = EpisodeRecorder.create(env, path, "corridor")
    ref = {k: [] for k in ("obs", "action", "reward", "next_obs", "terminated")}
    for ep in range(3):
        s = reset(jax.random.PRNGKey(ep))
        rec.begin(s)
        for i in range(150 if ep == 0 else 40):
            # episode 0 drives straight at the box ahead of the start; the others wander
            a = np.array([0.0, 1.0] if ep == 0 else rng.uniform(-1.2, 1.2, 2), np.float32)
            s2 = step(s, a)
            rec.step(a, s2)
            for k, v in zip(ref, (s.obs, np.clip(a, -1, 1), s2.reward, s2.obs, s2.done)):
                ref[k].append(np.asarray(v))
            s = s2
            if float(s2.done):
                rec.end(True, False, "crash")
                break
        else:
            rec.end(False, True, "time_limit")
    rec.finish()
    return path, {k: np.array(v) for k, v in ref.items()}


def test_rebuilt_transitions_equal_the_env_rollout(env, rollout):
    path, ref = rollout
    tr = demos.load(path, env)
    assert isinstance(tr, Transition) and tr.count == len(ref["reward"])
    assert ref["terminated"][:150].sum() == 1, "episode 0 should end in a crash"
    np.testing.assert_allclose(tr.obs, ref["obs"], atol=1e-5)
    np.testing.assert_allclose(tr.next_obs, ref["next_obs"], atol=1e-5)
    np.testing.assert_allclose(tr.action, ref["action"], atol=1e-6)
    np.testing.assert_allclose(tr.reward, ref["reward"], rtol=1e-4, atol=1e-3)
    np.testing.assert_array_equal(tr.terminated, ref["terminated"])
    # the two time-limited episodes end in a truncation, the crash does not
    assert tr.truncated.sum() == 2 and not (tr.truncated * tr.terminated).any()
    assert all(x.dtype == np.float32 for x in tr)


def test_wrapped_env_loads_the_same(env, rollout):
    from jaxnav.envs import wrap_for_training

    wrapped = wrap_for_training(env, num_envs=2, episode_length=500)
    a, b = demos.load(rollout[0], env), demos.load(rollout[0], wrapped)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_loaded_demos_go_into_the_replay_buffer(env, rollout):
    from jaxnav.replay import uniform

    tr = demos.load([rollout[0]], env)
    buf = uniform.init(Transition(*(x[0] for x in tr)), capacity=1000)
    buf = uniform.add_batch(buf, tr)
    assert int(buf.size) == tr.count
    np.testing.assert_allclose(np.asarray(buf.data.obs[: tr.count]), tr.obs)


# ---------------------------------------------------------------- a real TurtleBot3 bag
def _real_bag(path, gap=True, scans=360, with_cmd=True, inf_at=4, nan_at=90):
    """A rosbag2 directory as a Jazzy TurtleBot3 writes it, through rosbags' own writer:
    5 Hz 360-beam scans with inf/NaN, 30 Hz odometry, 10 Hz TwistStamped teleop."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]

    def hdr(t):
        return Header(stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id="base_scan")

    def vec(x=0.0, z=0.0):
        return T["geometry_msgs/msg/Vector3"](x=x, y=0.0, z=z)

    def twist(v, w):
        return T["geometry_msgs/msg/Twist"](linear=vec(x=v), angular=vec(z=w))

    base = 1_700_000_000 * 10**9
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c_scan = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        c_odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        c_cmd = w.add_connection("/cmd_vel", "geometry_msgs/msg/TwistStamped", typestore=ts)
        spans = [(0.0, 3.0), (5.0, 6.0)] if gap else [(0.0, 3.0)]
        x = y = yaw = 0.0
        for t0, t1 in spans:
            for k in range(int(round((t1 - t0) * 30))):
                t = t0 + k / 30
                v, om = (0.2, 0.3) if t < 1.5 else (0.1, -0.5)
                tn = base + int(round(t * 1e9))
                if k % 6 == 0:  # 5 Hz
                    r = np.linspace(1.0, 3.0, scans, dtype=np.float32)
                    r[inf_at], r[nan_at] = np.inf, np.nan
                    msg = T["sensor_msgs/msg/LaserScan"](
                        header=hdr(tn), angle_min=0.0, angle_max=2 * math.pi * (scans - 1) / scans,
                        angle_increment=2 * math.pi / scans, time_increment=0.0, scan_time=0.2,
                        range_min=0.12, range_max=3.5, ranges=r, intensities=np.zeros(0, np.float32))
                    w.write(c_scan, tn, ts.serialize_cdr(msg, "sensor_msgs/msg/LaserScan"))
                q = rosmsg.quaternion_from_yaw(yaw)
                pose = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](**q))
                odom = T["nav_msgs/msg/Odometry"](
                    header=hdr(tn), child_frame_id="base_footprint",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist(v, om),
                                                                      covariance=np.zeros(36)))
                w.write(c_odom, tn, ts.serialize_cdr(odom, "nav_msgs/msg/Odometry"))
                if with_cmd and k % 3 == 0:  # 10 Hz
                    cmd = T["geometry_msgs/msg/TwistStamped"](header=hdr(tn), twist=twist(v, om))
                    w.write(c_cmd, tn, ts.serialize_cdr(cmd, "geometry_msgs/msg/TwistStamped"))
                x += v / 30 * math.cos(yaw)
                y += v / 30 * math.sin(yaw)
                yaw += om / 30
    return path


def test_real_turtlebot3_bag_loads(env, tmp_path):
    bag = _real_bag(tmp_path / "tb3_bag")
    tr = demos.load(bag, env, target=(2.0, 1.0))
    # two stretches (the 2 s pause splits them) on a 0.1 s grid from the first to
    # the last scan of each: 0..2.8 s and 5.0..5.8 s
    assert tr.count == 28 + 8
    # a NaN beam reads 0 m, which the env's crash rule (< 0.25 m) takes as a crash
    assert tr.terminated.all() and not tr.truncated.any()
    rear_nan = demos.load(_real_bag(tmp_path / "rear", nan_at=180), env, target=(2.0, 1.0))
    assert not rear_nan.terminated.any()
    np.testing.assert_array_equal(np.nonzero(rear_nan.truncated)[0], [27, 35])  # segment ends
    # env beams at -90..+90 deg pick the 360-beam scan at 270..359, 0..90 (nearest degree)
    idx = convert.beam_indices(convert.ScanLayout(360, 0.0, 2 * math.pi / 360, 3.5),
                               env.lidar_config.angles, 3.5)
    assert idx[0] == 270 and idx[-1] == 90 and idx[12] == 4
    lin = np.linspace(1.0, 3.0, 360, dtype=np.float32)
    expect = lin[idx] / 3.5
    expect[12] = 1.0  # inf -> range_max
    expect[23] = 0.0  # NaN -> 0
    np.testing.assert_allclose(tr.obs[:, :24], np.broadcast_to(expect, (36, 24)), atol=1e-6)
    # /cmd_vel (0.2 m/s, 0.3 rad/s) then (0.1, -0.5) as env actions
    np.testing.assert_allclose(tr.action[0], [0.3, 2 * 0.2 / 0.26 - 1], atol=1e-6)
    np.testing.assert_allclose(tr.action[20], [-0.5, 2 * 0.1 / 0.26 - 1], atol=1e-6)
    # the previous command is in the next observation
    np.testing.assert_allclose(tr.next_obs[:-1, 26:], tr.obs[1:, 26:], atol=1e-6)
    assert tr.obs[0, 26] == 0.0 and tr.next_obs[0, 26] == pytest.approx(0.2, abs=1e-6)
    # distance to the given target from the odometry pose (robot starts at the origin)
    assert tr.obs[0, 24] == pytest.approx(math.hypot(2.0, 1.0), abs=1e-5)
    assert tr.obs[0, 25] == pytest.approx(math.atan2(1.0, 2.0), abs=1e-5)


def test_bag_without_target_heads_for_its_last_pose(env, tmp_path):
    tr = demos.load(_real_bag(tmp_path / "b", gap=False), env)
    assert tr.next_obs[-1, 24] < 0.05  # the last odometry position is the target
    assert tr.terminated[-1] == 1.0  # arrival (< 1 m)


def test_bag_with_front_only_lidar_cannot_fit_a_360_env(tmp_path):
    bag = tmp_path / "front.mcap"
    with DemoWriter(bag, "corridor") as w:
        import types
        lid = types.SimpleNamespace(angles=np.linspace(-1.5707, 1.5707, 24), range_min=0.12,
                                    range_max=3.5)
        w.begin_episode(0.0)
        for k in range(3):
            w.observation(0.1 * k, np.ones(24), lid, (0, 0, 0))
            w.command(0.1 * k, 0.1, 0.0)
    env360 = make_env("corridor", lidar="robotis")
    with pytest.raises(DemoFileError, match=r"front\.mcap.*does not cover"):
        demos.load(bag, env360)


def test_coarse_lidar_cannot_fit(env):
    # the ROBOTIS 24-beam full circle (15 deg apart) for the study's 7.8 deg fan
    robotis = convert.ScanLayout(24, 0.0, 2 * math.pi / 24, 3.5)
    with pytest.raises(DemoFileError, match="no beam within 1.0 deg"):
        convert.beam_indices(robotis, env.lidar_config.angles, 3.5, "x.mcap")


def test_short_range_lidar_cannot_fit(env, tmp_path):
    layout = convert.ScanLayout(360, 0.0, 2 * math.pi / 360, 2.0)
    with pytest.raises(DemoFileError, match="reaches only 2 m"):
        convert.beam_indices(layout, env.lidar_config.angles, 3.5, "x.mcap")


def test_files_with_different_lidars_do_not_mix(env, rollout, tmp_path):
    bag = _real_bag(tmp_path / "tb3")
    with pytest.raises(DemoFileError, match="differs"):
        demos.load([rollout[0], bag], env, target=(1.0, 0.0))


def test_recording_at_another_control_period_is_refused(env, tmp_path):
    import types

    p = tmp_path / "fast.mcap"
    lid = types.SimpleNamespace(angles=env.lidar_config.angles, range_min=0.12, range_max=3.5)
    with DemoWriter(p, "corridor") as w:
        w.begin_episode(0.0)
        for k in range(5):
            w.observation(0.05 * k, np.ones(24), lid, (0, 0, 0))
            w.command(0.05 * k, 0.1, 0.0)
        w.end_episode(0.2, False, True)
    with pytest.raises(DemoFileError, match=r"fast\.mcap.*0\.05 s per step, the env steps 0\.1 s"):
        demos.load(p, env)


def test_missing_cmd_vel_is_explained(env, tmp_path):
    with pytest.raises(DemoFileError, match=r"no /cmd_vel"):
        demos.load(_real_bag(tmp_path / "nocmd", with_cmd=False), env)


def test_clean_ranges_rule():
    r = convert.clean_ranges(np.array([np.inf, np.nan, 5.0, 0.05, 1.2]), 3.5)
    np.testing.assert_array_equal(r, [3.5, 0.0, 3.5, 0.05, 1.2])


# ---------------------------------------------------------------- the study's .mat data
def test_study_mat_loads_and_relabels(env):
    require(MAT)
    from scipy.io import loadmat

    data = loadmat(MAT)["data"]
    tr = demos.load(MAT, env)
    assert tr.count == 1040 and tr.obs.shape == (1040, 28)
    for got, state in ((tr.obs, data[:, :28]), (tr.next_obs, data[:, 31:59])):
        np.testing.assert_allclose(got[:, :27], state[:, :27], atol=1e-5)
        # the last angular command as the env can show it (the human turned at 1.6 rad/s)
        np.testing.assert_allclose(got[:, 27], np.clip(state[:, 27], -1, 1), atol=1e-6)
    assert np.abs(data[:, 27]).max() > 1.5
    np.testing.assert_allclose(tr.action[:, 1], np.clip(2 * data[:, 29] / 0.26 - 1, -1, 1), atol=1e-6)
    np.testing.assert_allclose(tr.action[:, 0], np.clip(data[:, 28], -1, 1), atol=1e-6)
    # the env's reward reproduces the study's own reward on most rows (88 % measured;
    # the rest differ by the original's stale-sensor timing, not by the formula)
    assert np.mean(np.isclose(tr.reward, data[:, 30], atol=1e-2)) > 0.85
    assert tr.terminated.sum() == np.sum((data[:, 31 + 24] < 1.0) | (data[:, 31:55].min(1) * 3.5 < 0.25))


def test_mat_converted_to_mcap_loads_the_same(env, tmp_path):
    require(MAT)
    from jaxnav.demos.mat import main

    out = tmp_path / "human.mcap"
    assert main([str(MAT), str(out)]) == 0
    direct, via = demos.load(MAT, env), demos.load(out, env)
    np.testing.assert_allclose(via.obs, direct.obs, atol=1e-4)
    np.testing.assert_allclose(via.next_obs, direct.next_obs, atol=1e-4)
    np.testing.assert_allclose(via.action, direct.action, atol=1e-6)
    np.testing.assert_allclose(via.reward, direct.reward, atol=1e-2)  # float32 poses
    np.testing.assert_array_equal(via.terminated, direct.terminated)
    np.testing.assert_array_equal(via.truncated, direct.truncated)


def test_mat_errors(env, tmp_path):
    from scipy.io import savemat

    bad = tmp_path / "bad.mat"
    savemat(bad, {"data": np.zeros((5, 59))})
    with pytest.raises(DemoFileError, match=r"bad\.mat.*\(N, 60\)"):
        demos.load(bad, env)
    other = tmp_path / "other.mat"
    savemat(other, {"x": np.zeros((5, 60))})
    with pytest.raises(DemoFileError, match="no variable 'data'"):
        demos.load(other, env)
    ok = tmp_path / "ok.mat"
    savemat(ok, {"data": np.ones((3, 60))})
    with pytest.raises(DemoFileError, match="24 beams"):
        demos.load(ok, make_env("corridor", lidar=_lidar(36)))


def _lidar(n):
    from jaxnav.sim.lidar import LidarConfig
    return LidarConfig(num_beams=n)
