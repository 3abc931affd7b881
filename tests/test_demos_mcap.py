"""The MCAP layer of jaxnav.demos: no env needed."""

import json
import math
import types
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.well_known import SchemaEncoding
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic

from jaxnav.demos import rosmsg
from jaxnav.demos.mcap_io import (CMD_TOPIC, EPISODE_TOPIC, GOAL_TOPIC, ODOM_TOPIC,
                                  SCAN_TOPIC, DemoFileError, DemoWriter, read_recording)

LIDAR = types.SimpleNamespace(angles=np.linspace(-1.5707, 1.5707, 24), range_min=0.12,
                              range_max=3.5)


def write_demo(path, episodes=2, steps=30, seed=0, **kw):
    """Synthetic episodes; returns what was written, per step."""
    rng = np.random.default_rng(seed)
    written = []
    with DemoWriter(path, "corridor", {"dt": 0.1, "lidar": "hrse"}, **kw) as w:
        t = 0.0
        for ep in range(episodes):
            w.begin_episode(t)
            w.goal(t, (5.0 + ep, -1.0))
            for k in range(steps + 1):
                ranges = rng.uniform(0.2, 3.5, 24)
                pose = (0.1 * k, 0.02 * k, math.pi - 0.01 * k)
                w.observation(t, ranges, LIDAR, pose)
                written.append((ranges, pose))
                if k < steps:
                    w.command(t, 0.13, -0.3)
                    t += 0.1
                    w.reward(t, -1.0)
            w.end_episode(t, False, True, "time_limit")
            t += 1.0
    return written


def test_roundtrip_values_metadata_and_order(tmp_path):
    p = tmp_path / "d.mcap"
    written = write_demo(p)
    rec = read_recording(p)
    scans, odom = rec.messages[SCAN_TOPIC], rec.messages[ODOM_TOPIC]
    assert len(scans) == len(odom) == len(written) == 62
    for (ranges, pose), (_, _, s), (_, _, o) in zip(written, scans, odom):
        np.testing.assert_allclose(s.ranges, ranges, rtol=1e-6)  # float32 on the wire
        assert o.pose.pose.position.x == pytest.approx(pose[0])
        assert rosmsg.yaw_from_quaternion(o.pose.pose.orientation) == pytest.approx(pose[2])
    assert scans[0][2].angle_min == pytest.approx(-1.5707)
    assert scans[0][2].angle_increment == pytest.approx(2 * 1.5707 / 23)
    times = [t for t, _, _ in scans]
    assert times == sorted(times) and np.allclose(np.diff(times[:30]), 1e8)
    assert rec.metadata["jaxnav"]["env"] == "corridor"
    assert json.loads(rec.metadata["jaxnav"]["dt"]) == 0.1
    events = [json.loads(m.data) for _, _, m in rec.messages[EPISODE_TOPIC]]
    assert [e["event"] for e in events] == ["start", "end", "start", "end"]
    assert events[1]["truncated"] is True and events[1]["terminated"] is False
    assert rec.types[CMD_TOPIC] == rosmsg.TWIST and not rec.recovered


def test_file_is_rosbag2_compatible(tmp_path):
    """What `ros2 bag info` needs, checked with an independent reader (rosbags)."""
    from rosbags.highlevel import AnyReader

    p = tmp_path / "d.mcap"
    write_demo(p)
    with open(p, "rb") as f:
        reader = make_reader(f)
        header, summary = reader.get_header(), reader.get_summary()
    assert header.profile == "ros2"
    stats = summary.statistics
    # 62 scans + 62 odom + 60 cmd + 60 reward + 2 goals + 4 episode events
    assert stats is not None and stats.message_count == 250
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        assert ch.message_encoding == "cdr" and schema.encoding == "ros2msg"
        assert "/msg/" in schema.name
        assert "offered_qos_profiles" in ch.metadata
    with AnyReader([Path(p)]) as rd:
        qos = {c.topic: c.ext.offered_qos_profiles for c in rd.connections}
        assert qos[SCAN_TOPIC][0].reliability.value == 2  # best effort, like a real LDS driver
        assert qos[CMD_TOPIC][0].reliability.value == 1
        n = 0
        for conn, _, raw in rd.messages():
            msg = rd.deserialize(raw, conn.msgtype)
            if conn.topic == SCAN_TOPIC:
                assert len(msg.ranges) == 24
            n += 1
    assert n == stats.message_count == sum(stats.channel_message_counts.values())


def test_periodic_flush_bounds_what_a_crash_loses(tmp_path):
    p = tmp_path / "live.mcap"
    w = DemoWriter(p, "corridor", flush_interval_s=0.0)  # flush after every message
    w.begin_episode(0.0)
    for k in range(50):
        w.observation(0.1 * k, np.full(24, 2.0), LIDAR, (0, 0, 0))
    # the process "dies" here: no finish(); read what is on disk now
    crashed = tmp_path / "crashed.mcap"
    crashed.write_bytes(p.read_bytes())
    with pytest.warns(RuntimeWarning, match=r"crashed\.mcap.*recovered 101 messages"):
        rec = read_recording(crashed)
    assert rec.recovered and len(rec.messages[SCAN_TOPIC]) == 50
    w.finish()


def test_truncated_file_recovers_complete_chunks(tmp_path):
    full = tmp_path / "full.mcap"
    write_demo(full, episodes=20, steps=100, chunk_size=20_000)
    ref = read_recording(full).messages[SCAN_TOPIC]
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.warns(RuntimeWarning, match=r"cut\.mcap.*recovered (\d+) messages") as rec_w:
        rec = read_recording(cut)
    got = rec.messages[SCAN_TOPIC]
    assert 0 < len(got) < len(ref)
    assert str(rec.message_count) in str(rec_w[0].message)
    for (t, _, a), (t2, _, b) in zip(got, ref):  # a prefix of the full recording
        assert t == t2 and list(a.ranges) == list(b.ranges)


@pytest.mark.parametrize("content", [b"", b"not an mcap file at all\n" * 50, b"\x89MCAP0\r\n"])
def test_foreign_or_empty_file_is_one_clear_error(tmp_path, content):
    p = tmp_path / "foreign.mcap"
    p.write_bytes(content)
    with pytest.raises(DemoFileError, match="foreign.mcap"):
        read_recording(p)
    assert issubclass(DemoFileError, ValueError)


def test_corrupt_chunk_is_one_clear_error(tmp_path):
    p = tmp_path / "bad.mcap"
    write_demo(p, episodes=5, steps=100)
    b = bytearray(p.read_bytes())
    mid = len(b) // 2
    b[mid:mid + 64] = bytes(64)
    p.write_bytes(bytes(b))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no partial-recovery warning for corruption
        with pytest.raises(DemoFileError, match=r"bad\.mcap.*corrupt"):
            read_recording(p)


def _foreign_bag(path, scan_schema, odom_schema):
    """A file as other recorders write them: odd schema encodings and names."""
    with open(path, "wb") as f:
        w = McapWriter(f)
        w.start(profile="ros2", library="elsewhere")
        sid = w.register_schema(*scan_schema)
        oid = w.register_schema(*odom_schema)
        cs = w.register_channel(SCAN_TOPIC, "cdr", sid)
        co = w.register_channel(ODOM_TOPIC, "cdr", oid)
        enc_s = serialize_dynamic(rosmsg.LASER_SCAN, rosmsg.MSGDEFS[rosmsg.LASER_SCAN])[rosmsg.LASER_SCAN]
        enc_o = serialize_dynamic(rosmsg.ODOMETRY, rosmsg.MSGDEFS[rosmsg.ODOMETRY])[rosmsg.ODOMETRY]
        for k in range(5):
            t = 10**9 + k * 10**8
            w.add_message(cs, t, enc_s(rosmsg.laser_scan(t, [1.0 + k] * 360, 0.0, math.radians(1), 0.12, 3.5)), t)
            w.add_message(co, t, enc_o(rosmsg.odometry(t, k, 0, 0.5)), t)
        w.finish()


@pytest.mark.parametrize("encoding,data", [("ros2idl", b"module sensor_msgs { ... };"),
                                           ("", b""), ("unknown", b"?")])
def test_idl_unknown_or_empty_schemas_use_builtin_definitions(tmp_path, encoding, data):
    p = tmp_path / "foreign.mcap"
    _foreign_bag(p, ("sensor_msgs/msg/LaserScan", encoding, data),
                 ("nav_msgs/Odometry", encoding, data))  # ROS 1 style name too
    rec = read_recording(p)
    assert [m.ranges[0] for _, _, m in rec.messages[SCAN_TOPIC]] == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert rec.messages[ODOM_TOPIC][3][2].pose.pose.position.x == 3.0
    assert rec.types[ODOM_TOPIC] == rosmsg.ODOMETRY


def test_unknown_type_without_definition_is_a_clear_error(tmp_path):
    p = tmp_path / "odd.mcap"
    _foreign_bag(p, ("my_msgs/msg/Weird", "ros2idl", b"x"), ("nav_msgs/msg/Odometry", "ros2msg",
                                                            rosmsg.MSGDEFS[rosmsg.ODOMETRY].encode()))
    with pytest.raises(DemoFileError, match=r"odd\.mcap.*my_msgs/msg/Weird"):
        read_recording(p)


def test_message_definitions_parse_and_roundtrip():
    from mcap_ros2._dynamic import generate_dynamic

    for name, text in rosmsg.MSGDEFS.items():
        assert name in serialize_dynamic(name, text) and name in generate_dynamic(name, text)
    enc = serialize_dynamic(rosmsg.TWIST_STAMPED, rosmsg.MSGDEFS[rosmsg.TWIST_STAMPED])[rosmsg.TWIST_STAMPED]
    dec = generate_dynamic(rosmsg.TWIST_STAMPED, rosmsg.MSGDEFS[rosmsg.TWIST_STAMPED])[rosmsg.TWIST_STAMPED]
    m = dec(enc({"header": rosmsg.header(5, "base"), "twist": rosmsg.twist(0.1, -0.7)}))
    assert (m.twist.linear.x, m.twist.angular.z, m.header.frame_id) == (0.1, -0.7, "base")
    for yaw in (-3.0, -1.0, 0.0, 2.5, math.pi):
        q = types.SimpleNamespace(**rosmsg.quaternion_from_yaw(yaw))
        assert math.isclose(math.remainder(rosmsg.yaw_from_quaternion(q) - yaw, 2 * math.pi), 0,
                            abs_tol=1e-12)


@pytest.mark.parametrize("frame", ["", "a", "ab", "abc", "base_scan", "odom_frame_x"])
def test_fast_decoders_equal_the_generic_ones(frame):
    from mcap_ros2._dynamic import generate_dynamic

    from jaxnav.demos import fastcdr

    def codec(t):
        return (serialize_dynamic(t, rosmsg.MSGDEFS[t])[t], generate_dynamic(t, rosmsg.MSGDEFS[t])[t])

    enc, dec = codec(rosmsg.LASER_SCAN)
    scan = rosmsg.laser_scan(1_234_567_890_123, [0.5, float("inf"), float("nan"), 3.25], -1.0,
                             0.01, 0.12, 3.5, frame_id=frame)
    scan["intensities"] = [1.0, 2.0]
    raw = enc(scan)
    fast = fastcdr.decode_laser_scan(raw)
    assert fastcdr.same_scan(fast, dec(raw)) and fast.header.frame_id == frame
    assert fast.ranges[0] == 0.5 and np.isinf(fast.ranges[1]) and np.isnan(fast.ranges[2])
    enc, dec = codec(rosmsg.ODOMETRY)
    odom = rosmsg.odometry(5, 1.5, -2.25, 0.7, 0.2, -0.3)
    odom["header"]["frame_id"], odom["child_frame_id"] = frame, frame + "child"
    odom["pose"]["covariance"] = [float(i) for i in range(36)]
    raw = enc(odom)
    fast = fastcdr.decode_odometry(raw)
    assert fastcdr.same_odometry(fast, dec(raw))
    assert fast.pose.pose.position.y == -2.25 and fast.twist.twist.angular.z == -0.3
    assert fast.pose.covariance[35] == 35.0


def test_a_fast_decoder_that_disagrees_is_not_used(tmp_path, monkeypatch):
    from jaxnav.demos import fastcdr, mcap_io

    p = tmp_path / "d.mcap"
    write_demo(p, episodes=1, steps=3)

    def wrong(data):
        m = fastcdr.decode_laser_scan(data)
        m.range_max = 99.0
        return m

    monkeypatch.setitem(mcap_io.FAST, rosmsg.LASER_SCAN, (wrong, fastcdr.same_scan))
    rec = read_recording(p)
    assert all(m.range_max == 3.5 for _, _, m in rec.messages[SCAN_TOPIC])
