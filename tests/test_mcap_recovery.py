"""Recovery of cut-short MCAP files, message by message (jaxnav.demos.mcap_scan).

The oracle for what a cut file still holds is built from the complete file by
the mcap library (its chunks and messages) and an independent decoder of each
chunk's compressed prefix (backports.zstd, the binding rosbags uses, for zstd;
lz4 frame block headers for a lower bound on lz4), never from the code under
test: every message written completely before the cut whose bytes decode must
come back, in file order, and nothing else.
"""

import io
import math
import struct
import types
import warnings

import lz4.frame
import numpy as np
import pytest
import zstandard
from backports import zstd as backports_zstd
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from jaxnav.demos.mcap_io import (CMD_TOPIC, ODOM_TOPIC, SCAN_TOPIC, DemoFileError, DemoWriter,
                                  read_recording)
from jaxnav.demos.mcap_scan import CorruptMcap, McapScan

COMPRESSIONS = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4,
                "zstd": CompressionType.ZSTD}
BIG = 1 << 40  # a chunk size / flush interval never reached: the whole file is one chunk


def lidar(beams):
    return types.SimpleNamespace(angles=np.linspace(-math.pi, math.pi, beams, endpoint=False),
                                 range_min=0.12, range_max=3.5)


def jaxnav_file(path, compression, chunk_size, episodes=1, steps=5, beams=8, seed=0):
    """A recording as DemoWriter writes it (random ranges: they compress badly,
    like a real lidar's)."""
    rng = np.random.default_rng(seed)
    lid = lidar(beams)
    with DemoWriter(path, "corridor", {"dt": 0.1}, compression=COMPRESSIONS[compression],
                    chunk_size=chunk_size, flush_interval_s=BIG) as w:
        t = 0.0
        for ep in range(episodes):
            w.begin_episode(t)
            w.goal(t, (3.0, 1.0 + ep))
            for k in range(steps + 1):
                w.observation(t, rng.uniform(0.2, 3.5, beams), lid, (0.05 * k, 0.0, 0.1 * k))
                if k < steps:
                    w.command(t, 0.1, -0.2 if k % 3 else 0.0)
                    t += 0.1
                    w.reward(t, -0.5)
            w.end_episode(t, False, True, "time_limit")
            t += 1.0
    return path.read_bytes()


def rosbags_file(directory, compressed, steps, beams=360):
    """A rosbag2 MCAP bag as the independent rosbags writer makes it: schemas and
    channels inside the first chunk, chunks of about 1 MiB, zstd or none, no CRC."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    bag = directory / ("bag_zstd" if compressed else "bag_none")
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    if compressed:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    rng = np.random.default_rng(1)
    with writer:
        scan_c = writer.add_connection(SCAN_TOPIC, "sensor_msgs/msg/LaserScan", typestore=ts)
        odom_c = writer.add_connection(ODOM_TOPIC, "nav_msgs/msg/Odometry", typestore=ts)
        cmd_c = writer.add_connection(CMD_TOPIC, "geometry_msgs/msg/Twist", typestore=ts)
        Time, Header, Vec = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"], T["geometry_msgs/msg/Vector3"]
        for k in range(steps):
            t = 10**18 + k * 10**8
            stamp = Time(sec=t // 10**9, nanosec=t % 10**9)
            # ranges on a 1 mm grid, as an LDS reports them: they compress a little
            ranges = np.round(rng.uniform(0.12, 3.5, beams), 3).astype(np.float32)
            scan = T["sensor_msgs/msg/LaserScan"](
                header=Header(stamp=stamp, frame_id="base_scan"), angle_min=0.0,
                angle_max=2 * math.pi, angle_increment=2 * math.pi / beams, time_increment=0.0,
                scan_time=0.2, range_min=0.12, range_max=3.5, ranges=ranges,
                intensities=np.zeros(0, np.float32))
            writer.write(scan_c, t, ts.serialize_cdr(scan, scan.__msgtype__))
            P = T["geometry_msgs/msg/Pose"]
            pose = T["geometry_msgs/msg/PoseWithCovariance"](
                pose=P(position=T["geometry_msgs/msg/Point"](x=0.01 * k, y=0.0, z=0.0),
                       orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
                covariance=np.zeros(36))
            twist = T["geometry_msgs/msg/Twist"](linear=Vec(x=0.1, y=0.0, z=0.0),
                                                 angular=Vec(x=0.0, y=0.0, z=0.0))
            odom = T["nav_msgs/msg/Odometry"](
                header=Header(stamp=stamp, frame_id="odom"), child_frame_id="base_footprint",
                pose=pose, twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=twist, covariance=np.zeros(36)))
            writer.write(odom_c, t, ts.serialize_cdr(odom, odom.__msgtype__))
            writer.write(cmd_c, t, ts.serialize_cdr(twist, twist.__msgtype__))
    (path,) = bag.glob("*.mcap")
    return path, path.read_bytes()


def key(m):
    return m.channel_id, m.sequence, m.log_time, m.data


def scanned(buf):
    return [key(m) for _, _, m in McapScan(buf).messages()]


# ------------------------------------------------------------------------------- oracle
def _decode_prefix(compression, prefix):
    """What an independent streaming decoder makes of a chunk's first bytes."""
    if compression == "":
        return prefix
    if compression == "zstd":
        return backports_zstd.ZstdDecompressor().decompress(prefix)
    assert compression == "lz4"
    out = lz4.frame.LZ4FrameDecompressor().decompress(prefix)
    assert len(out) >= _lz4_complete_blocks_bytes(prefix)
    return out


def _lz4_complete_blocks_bytes(frame):
    """Bytes that the complete blocks of an lz4 frame prefix decode to, from the
    frame format alone (the mcap writer's frames: no dictionary)."""
    if len(frame) < 7:
        return 0
    flg, bd = frame[4], frame[5]
    pos = 6 + (8 if flg & 0x08 else 0) + 1
    block_max = {4: 1 << 16, 5: 1 << 18, 6: 1 << 20, 7: 1 << 22}[(bd >> 4) & 7]
    blocks = 0
    while pos + 4 <= len(frame):
        (size,) = struct.unpack_from("<I", frame, pos)
        if size == 0:
            return 1 << 62  # end mark: every block is there
        pos += 4 + (size & 0x7FFFFFFF) + (4 if flg & 0x10 else 0)
        if pos > len(frame):
            break
        blocks += 1
    return blocks * block_max


class Oracle:
    """The chunks of a complete file as the mcap library reads them, where their
    bytes lie in the file, and where each message record ends in its chunk."""

    def __init__(self, data):
        self.data = data
        self.chunks = []
        self.messages = []
        pos = 0
        for rec in StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records:
            if not isinstance(rec, Chunk):
                assert not isinstance(rec, Message), "these writers always chunk"
                continue
            off = data.find(rec.data, pos)  # its records, verbatim after its header
            assert off > pos
            pos = off + len(rec.data)
            raw = {"": lambda b: b, "lz4": lz4.frame.decompress,
                   "zstd": lambda b: zstandard.ZstdDecompressor().decompress(
                       b, max_output_size=rec.uncompressed_size)}[rec.compression](rec.data)
            msgs = [r for r in breakup_chunk(rec, validate_crc=True) if isinstance(r, Message)]
            ends, p = [], 0
            for m in msgs:
                rb = struct.pack("<BQHIQQ", 5, 22 + len(m.data), m.channel_id, m.sequence,
                                 m.log_time, m.publish_time) + m.data
                p = raw.index(rb, p) + len(rb)
                ends.append(p)
            self.chunks.append(types.SimpleNamespace(
                off=off, end=pos, compression=rec.compression, crc=rec.uncompressed_crc,
                msgs=[key(m) for m in msgs], ends=ends))
            self.messages += [key(m) for m in msgs]
        self.data_end = data.rindex(b"\x0f" + struct.pack("<Q", 4))  # the Data End record

    def expected(self, cut):
        data = self.data
        # zeros at the cut cannot be told from bytes a crash never wrote: they do
        # not count, except inside a chunk whose CRC vouches for them
        last_nonzero = max(len(data[:cut].rstrip(b"\0")), 8)
        out = []
        for c in self.chunks:
            if c.end <= last_nonzero or (c.end <= cut and c.crc):
                out += c.msgs
                continue
            if last_nonzero > c.off:
                n = len(_decode_prefix(c.compression, data[c.off:last_nonzero]))
                out += [m for m, e in zip(c.msgs, c.ends) if e <= n]
            break
        return out


def check_cut(oracle, cut):
    got = scanned(oracle.data[:cut])
    want = oracle.expected(cut)
    assert got == want, (f"cut at {cut}: recovered {len(got)} messages, expected {len(want)}; "
                         f"a prefix of the file's: {got == oracle.messages[:len(got)]}")
    return len(got)


# ------------------------------------------------------------- the reader, whole files
WRITERS = [(c, s) for c in COMPRESSIONS for s in ("small", "one")]


def _chunk_size(s):
    return 600 if s == "small" else BIG


@pytest.mark.parametrize("compression,chunks", WRITERS)
def test_scan_of_a_complete_file_equals_the_mcap_library(tmp_path, compression, chunks):
    data = jaxnav_file(tmp_path / "d.mcap", compression, _chunk_size(chunks), episodes=3,
                       steps=20, beams=24)
    lib = [key(r) for r in StreamReader(io.BytesIO(data), validate_crcs=True).records
           if isinstance(r, Message)]
    scan = McapScan(data)
    assert [key(m) for _, _, m in scan.messages()] == lib and len(lib) == 3 * (4 * 20 + 5)
    assert scan.end.complete and scan.end.footer and scan.end.partial is None
    assert scan.profile == "ros2" and scan.metadata["jaxnav"]["env"] == "corridor"
    assert (scan.end.chunks > 5) == (chunks == "small")


@pytest.mark.parametrize("compressed", [False, True])
def test_scan_of_a_rosbags_bag_equals_the_mcap_library(tmp_path, compressed):
    _, data = rosbags_file(tmp_path, compressed, steps=40)
    lib = [key(r) for r in StreamReader(io.BytesIO(data)).records if isinstance(r, Message)]
    scan = McapScan(data)
    assert [key(m) for _, _, m in scan.messages()] == lib and len(lib) == 120
    assert {c.topic for c in scan.channels.values()} == {SCAN_TOPIC, ODOM_TOPIC, CMD_TOPIC}


def test_scan_reads_an_unchunked_file(tmp_path):
    buf = io.BytesIO()
    w = McapWriter(buf, use_chunking=False)
    w.start(profile="ros2")
    sid = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
    cid = w.register_channel("/t", "cdr", sid)
    for k in range(5):
        w.add_message(cid, k, b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00", k, sequence=k)
    w.finish()
    data = buf.getvalue()
    assert [m[1] for m in scanned(data)] == [0, 1, 2, 3, 4]
    # cut inside the last message record: the four before it
    last = data.rindex(b"\x05" + struct.pack("<Q", 32))
    assert [m[1] for m in scanned(data[:last + 20])] == [0, 1, 2, 3]


# --------------------------------------------------------------------- cut at every offset
@pytest.mark.parametrize("compression,chunks", WRITERS)
def test_every_offset_of_a_small_jaxnav_file(tmp_path, compression, chunks):
    """Every offset up to the end of the data section, then every 7th byte."""
    oracle = Oracle(jaxnav_file(tmp_path / "d.mcap", compression, _chunk_size(chunks)))
    n = len(oracle.data)
    counts = [check_cut(oracle, c) for c in list(range(oracle.data_end + 1))
              + list(range(oracle.data_end + 1, n + 1, 7)) + [n]]
    assert counts[-1] == len(oracle.messages) == 25
    assert np.all(np.diff(counts) >= 0)
    if compression == "none":
        # uncompressed: each message is back as soon as its last byte is (or the next one,
        # where its data ends in zero bytes)
        assert len(set(counts)) == 26


@pytest.mark.parametrize("compression", list(COMPRESSIONS))
def test_dense_sweep_of_one_large_jaxnav_chunk(tmp_path, compression):
    """1 chunk of about 600 kB of records (the mcap writer's lz4 frames have 64 kB
    blocks, zstd up to 128 kB): 400 cuts, each checked against the oracle."""
    oracle = Oracle(jaxnav_file(tmp_path / "d.mcap", compression, BIG, episodes=4, steps=100,
                                beams=360))
    (chunk,) = oracle.chunks
    cuts = np.linspace(chunk.off, chunk.end + 40, 400).astype(int)
    counts = [check_cut(oracle, int(c)) for c in cuts]
    assert counts[-1] == len(oracle.messages)
    # cut at half its length the chunk still gives most of what lies before the cut
    half = check_cut(oracle, len(oracle.data) // 2)
    assert half > 0.3 * len(oracle.messages), half


@pytest.mark.parametrize("compressed", [False, True])
def test_dense_sweep_of_a_rosbags_bag(tmp_path, compressed):
    """An independent rosbag2 writer's bag: chunks of about 1 MiB (the first
    also holds the schemas and channels), cut at 300 offsets and around every
    chunk boundary."""
    _, data = rosbags_file(tmp_path, compressed, steps=1000)
    oracle = Oracle(data)
    assert len(oracle.chunks) == 3 and oracle.chunks[0].crc == 0
    cuts = set(np.linspace(0, len(data), 300).astype(int).tolist())
    for c in oracle.chunks:
        cuts |= {c.off + d for d in (-30, -1, 0, 1, 100)} | {c.end + d for d in (-1, 0, 1)}
    counts = [check_cut(oracle, c) for c in sorted(cuts)]
    assert counts[-1] == len(oracle.messages) == 3000
    assert np.all(np.diff(counts) >= 0)
    # the example: a bag of one large chunk, cut at half its length
    one_path, one = rosbags_file(tmp_path / "one", compressed, steps=400)
    one_oracle = Oracle(one)
    assert len(one_oracle.chunks) == 1
    assert check_cut(one_oracle, len(one) // 2) > 0.35 * len(one_oracle.messages)


# ------------------------------------------------------------------ read_recording / load
@pytest.mark.parametrize("compression", list(COMPRESSIONS))
def test_read_recording_of_a_cut_file_warns_with_counts(tmp_path, compression):
    full = tmp_path / "full.mcap"
    data = jaxnav_file(full, compression, BIG, episodes=4, steps=100, beams=360)
    ref = read_recording(full)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.warns(RuntimeWarning) as caught:
        rec = read_recording(cut)
    (w,) = [str(c.message) for c in caught]
    n = rec.message_count
    assert rec.recovered and str(cut) in w and f"recovered {n} messages" in w
    kind = "uncompressed" if compression == "none" else compression
    assert f"{n} from the {kind} chunk it ends in" in w
    assert "lost:" in w and "bytes of records (about" in w
    assert 0.3 * ref.message_count < n < ref.message_count
    for topic, msgs in rec.messages.items():
        assert [t for t, _, _ in msgs] == [t for t, _, _ in ref.messages[topic][:len(msgs)]]
    scans, refs = rec.messages[SCAN_TOPIC], ref.messages[SCAN_TOPIC]
    assert [list(m.ranges) for _, _, m in scans] == [list(m.ranges) for _, _, m in refs[:len(scans)]]
    # a step's scan and odometry come back together
    assert [t for t, _, _ in scans] == [t for t, _, _ in rec.messages[ODOM_TOPIC]]


@pytest.mark.parametrize("damage", ["footer", "trailing"])
def test_unreadable_summary_reads_every_message_by_scanning(tmp_path, damage):
    """The library's reader needs the footer and summary; the scan does not."""
    p = tmp_path / "d.mcap"
    data = bytearray(jaxnav_file(p, "zstd", 3000, episodes=2, steps=40, beams=60))
    ref = read_recording(p)
    if damage == "footer":
        footer = len(data) - 8 - 20  # Footer body: summary_start, summary_offset_start, crc
        data[footer:footer + 8] = struct.pack("<Q", len(data) * 7)
    else:
        data += b"garbage after the closing magic"
    p.write_bytes(bytes(data))
    with pytest.warns(RuntimeWarning, match=r"d\.mcap: its summary or index is unreadable "
                                            r"\(its data section is complete.*read all 330 "
                                            r"messages by scanning"):
        rec = read_recording(p)
    assert rec.metadata == ref.metadata and rec.types == ref.types
    for topic, msgs in ref.messages.items():
        assert [(t, ty) for t, ty, _ in rec.messages[topic]] == [(t, ty) for t, ty, _ in msgs]
    assert [list(m.ranges) for _, _, m in rec.messages[SCAN_TOPIC]] == \
           [list(m.ranges) for _, _, m in ref.messages[SCAN_TOPIC]]


def test_cut_before_any_message_is_one_clear_error(tmp_path):
    data = jaxnav_file(tmp_path / "d.mcap", "zstd", BIG)
    for n in (4, 8, 30, 200):
        p = tmp_path / f"early{n}.mcap"
        p.write_bytes(data[:n])
        with pytest.raises(DemoFileError, match=rf"early{n}\.mcap: truncated MCAP file"):
            read_recording(p)


def test_zero_filled_tail_reads_as_the_cut(tmp_path):
    """A crash can leave a file's unwritten end as zeros (delayed allocation)."""
    for compression in COMPRESSIONS:
        data = jaxnav_file(tmp_path / f"{compression}.mcap", compression, BIG, episodes=4,
                           steps=100, beams=360)
        ref = scanned(data)
        for frac in (0.3, 0.5, 0.8):
            cut = data[: int(len(data) * frac)]
            got = scanned(cut + bytes(5000))
            assert got == scanned(cut.rstrip(b"\0")) and got == ref[:len(got)] and got
            p = tmp_path / "zeros.mcap"
            p.write_bytes(cut + bytes(5000))
            with pytest.warns(RuntimeWarning, match=r"zeros\.mcap.*5\d\d\d zero bytes that "
                                                    r"were never written"):
                read_recording(p)
    # a whole file padded with zeros: every message, the padding ignored
    assert scanned(data + bytes(100)) == ref


def _outcome(p):
    """'ok', 'warned' or 'error'; anything else (a traceback from a decoder) fails."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            read_recording(p)
        except DemoFileError as exc:
            assert str(p) in str(exc)
            return "error"
    msgs = [str(c.message) for c in caught if issubclass(c.category, RuntimeWarning)]
    assert all(str(p) in m for m in msgs)
    return "warned" if msgs else "ok"


@pytest.mark.parametrize("compression", list(COMPRESSIONS))
def test_garbage_tail_is_a_clear_error_or_warning(tmp_path, compression):
    data = jaxnav_file(tmp_path / "d.mcap", compression, 3000, episodes=2, steps=40, beams=60)
    rng = np.random.default_rng(3)
    p = tmp_path / "garbage.mcap"
    seen = set()
    for trial in range(40):
        cut = int(rng.integers(200, len(data)))
        tail = rng.integers(0, 256, int(rng.integers(1, 3000)), dtype=np.uint8).tobytes()
        p.write_bytes(data[:cut] + tail)
        seen.add(_outcome(p))
    assert "error" in seen


@pytest.mark.parametrize("compression", list(COMPRESSIONS))
def test_corrupt_bytes_are_one_clear_error(tmp_path, compression):
    """Bytes overwritten inside the chunks of a whole file (their CRCs catch it)
    and inside the chunk a cut file ends in (nothing vouches for it there)."""
    data = jaxnav_file(tmp_path / "d.mcap", compression, 3000, episodes=2, steps=40, beams=60)
    oracle = Oracle(data)
    rng = np.random.default_rng(4)
    p = tmp_path / "corrupt.mcap"
    outcomes = {"whole": [], "cut": []}
    for trial in range(60):
        c = oracle.chunks[int(rng.integers(len(oracle.chunks)))]
        at = int(rng.integers(c.off, c.end - 4))  # in the chunk's records
        bad = bytearray(data)
        bad[at:at + 4] = rng.integers(0, 256, 4, dtype=np.uint8).tobytes()
        if bad == data:
            continue
        kind = "cut" if trial % 2 else "whole"
        if kind == "cut":
            bad = bad[: int(rng.integers(at + 4, c.end))]  # and cut inside that chunk
        p.write_bytes(bytes(bad))
        outcomes[kind].append(_outcome(p))
    # a whole chunk with a wrong byte is an error (its CRC); in a cut one it can pass
    assert set(outcomes["whole"]) == {"error"} and "error" in outcomes["cut"]


def test_corrupt_error_names_file_and_place(tmp_path):
    p = tmp_path / "flip.mcap"
    data = bytearray(jaxnav_file(p, "none", 3000, episodes=2, steps=40, beams=60))
    c = Oracle(bytes(data)).chunks[3]
    data[(c.off + c.end) // 2] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(DemoFileError, match=rf"flip\.mcap: corrupt MCAP file at byte \d+: "
                                            r"a chunk's records fail their CRC check"):
        read_recording(p)
    with pytest.raises(CorruptMcap):
        scanned(bytes(data))


def test_load_of_a_cut_recording_is_the_prefix_of_its_transitions(tmp_path):
    """jaxnav.demos.load on recordings of one large chunk cut at several places:
    the transitions of the steps that survive, equal to those of the whole file."""
    import jax

    import jaxnav.demos as demos
    from jaxnav.demos.record import EpisodeRecorder, make_env

    env = make_env("corridor")
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    recorders = {c: EpisodeRecorder.create(env, tmp_path / f"{c}.mcap", "corridor",
                                           compression=COMPRESSIONS[c], chunk_size=BIG,
                                           flush_interval_s=BIG) for c in COMPRESSIONS}
    rng = np.random.default_rng(0)
    for ep in range(3):
        s = reset(jax.random.PRNGKey(ep))
        for rec in recorders.values():
            rec.begin(s)
        for _ in range(150):
            a = rng.uniform(-1, 1, 2).astype(np.float32)
            s2 = step(s, a)
            for rec in recorders.values():
                rec.step(a, s2)
            s = s2
            if float(s2.done):
                break
        for rec in recorders.values():
            rec.end(bool(float(s.done)), not float(s.done), "")
    for rec in recorders.values():
        rec.finish()
    for c in recorders:
        path = tmp_path / f"{c}.mcap"
        full = demos.load(path, env)
        data = path.read_bytes()
        (chunk,) = Oracle(data).chunks
        cut = tmp_path / f"cut_{c}.mcap"
        sizes = []
        # every load of a new length compiles the relabelling: few cuts where the
        # scan tests above already cover the compression
        fracs = (0.5, 0.8) if c == "none" else (0.65,)
        cuts = [int(chunk.off + (chunk.end - chunk.off) * f) for f in fracs]
        if c == "none":
            # right after each message of a step (/cmd_vel, /jaxnav/reward, /scan, /odom):
            # between a scan and its odometry too
            mid = len(chunk.ends) // 2
            cuts = sorted(cuts + [chunk.off + e for e in chunk.ends[mid:mid + 4]])
        for at in cuts:
            cut.write_bytes(data[:at])
            with pytest.warns(RuntimeWarning, match=rf"cut_{c}\.mcap.*recovered \d+ messages"):
                tr = demos.load(cut, env)
            k = tr.count
            sizes.append(k)
            assert 0 < k < full.count
            # the same steps; float noise only (XLA's reductions vary with the batch length)
            for name in ("obs", "action", "reward", "next_obs"):
                np.testing.assert_allclose(getattr(tr, name), getattr(full, name)[:k],
                                           rtol=1e-5, atol=1e-5, err_msg=name)
            np.testing.assert_array_equal(tr.terminated, full.terminated[:k])
            # the cut episode ends in a truncation where the recording stops
            np.testing.assert_array_equal(tr.truncated[:-1], full.truncated[:k - 1])
            assert tr.truncated[-1] == 1.0 or full.terminated[k - 1] == 1.0
        assert sizes == sorted(sizes), (c, sizes, full.count)
        print(c, "transitions recovered", sizes, "of", full.count)
