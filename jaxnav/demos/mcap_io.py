"""Write and read demonstrations as rosbag2-compatible ROS 2 MCAP files.

Layout of a jaxnav recording (one 0.1 s control step = one ``/cmd_vel``):

* ``/jaxnav/episode`` std_msgs/String, JSON: ``{"event": "start", "episode": k}``
  before the first observation of an episode and ``{"event": "end", "episode": k,
  "terminated": bool, "truncated": bool, "reason": str}`` after its last one;
* ``/goal_pose`` geometry_msgs/PoseStamped whenever the target changes;
* ``/scan`` sensor_msgs/LaserScan and ``/odom`` nav_msgs/Odometry at every step
  time ``t_k`` (the state the command at ``t_k`` is chosen from);
* ``/cmd_vel`` geometry_msgs/Twist at ``t_k``; ``/jaxnav/reward`` std_msgs/Float32
  at ``t_{k+1}`` (the env's reward for that step, for inspection only);
* metadata record ``jaxnav`` with the env name and its settings.

Message log times are ``start_ns + simulated time``, so ``ros2 bag play`` replays
a recording at the speed it was driven.
"""

from __future__ import annotations

import json
import mmap
import os
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

from mcap.reader import make_reader
from mcap.records import Channel, Schema
from mcap.well_known import SchemaEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2 import __version__ as _mcap_ros2_version
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from . import rosmsg
from .fastcdr import FAST
from .mcap_scan import MAGIC, CorruptMcap, McapScan, ScanEnd

SCAN_TOPIC = "/scan"
CMD_TOPIC = "/cmd_vel"
ODOM_TOPIC = "/odom"
GOAL_TOPIC = "/goal_pose"
EPISODE_TOPIC = "/jaxnav/episode"
REWARD_TOPIC = "/jaxnav/reward"
METADATA_NAME = "jaxnav"
FORMAT_VERSION = "1"

_TOPICS = {
    SCAN_TOPIC: (rosmsg.LASER_SCAN, rosmsg.QOS_BEST_EFFORT),
    CMD_TOPIC: (rosmsg.TWIST, rosmsg.QOS_RELIABLE),
    ODOM_TOPIC: (rosmsg.ODOMETRY, rosmsg.QOS_RELIABLE),
    GOAL_TOPIC: (rosmsg.POSE_STAMPED, rosmsg.QOS_RELIABLE),
    EPISODE_TOPIC: (rosmsg.STRING, rosmsg.QOS_RELIABLE),
    REWARD_TOPIC: (rosmsg.FLOAT32, rosmsg.QOS_RELIABLE),
}

# What a channel's type is when a foreign file gives no schema at all.
_DEFAULT_TYPES = {
    SCAN_TOPIC: rosmsg.LASER_SCAN,
    ODOM_TOPIC: rosmsg.ODOMETRY,
    GOAL_TOPIC: rosmsg.POSE_STAMPED,
    EPISODE_TOPIC: rosmsg.STRING,
    REWARD_TOPIC: rosmsg.FLOAT32,
}


class DemoFileError(ValueError):
    """A file that is not a readable demonstration (corrupt, foreign, unfit), or a
    demonstration file that cannot be written."""


class DemoFileNotFoundError(DemoFileError, FileNotFoundError):
    """A demonstration path that does not exist (both a DemoFileError and a
    FileNotFoundError)."""


class DemoWriter:
    """Records demonstration steps into one MCAP file.

    Flushes (closes the current chunk and hands it to the OS) at least every
    ``flush_interval_s`` of wall time and, if ``flush_recorded_s`` is set, as soon
    as the messages not yet flushed span that much recorded (log) time, so a
    process killed at any moment loses only messages logged within the last
    ``flush_recorded_s``: every message logged at least that long before the last
    one written is on disk. Use as a context manager or call ``finish()``, which
    writes the summary and statistics ``ros2 bag info`` needs.
    """

    def __init__(self, path: str | os.PathLike, env_name: str,
                 settings: Mapping[str, Any] | None = None, *,
                 start_ns: int | None = None, flush_interval_s: float = 1.0,
                 flush_recorded_s: float | None = None,
                 compression: CompressionType = CompressionType.ZSTD,
                 chunk_size: int = 1024 * 1024):
        self.path = os.fspath(path)
        if os.path.isdir(self.path):
            raise DemoFileError(f"{self.path}: is a directory; give the recording's file "
                                f"name, e.g. {os.path.join(self.path, 'demo.mcap')}")
        try:
            parent = os.path.dirname(self.path)
            if parent:
                os.makedirs(parent, exist_ok=True)
            self._file = open(self.path, "wb")
        except OSError as exc:
            raise DemoFileError(f"{self.path}: cannot write: {exc.strerror or exc}") from exc
        self._writer = McapWriter(self._file, compression=compression,
                                  chunk_size=chunk_size, use_statistics=True)
        self._writer.start(profile="ros2",
                           library=f"jaxnav mcap-ros2-support/{_mcap_ros2_version}")
        self._channels: dict[str, int] = {}
        self._encoders: dict[str, Any] = {}
        for topic, (type_name, qos) in _TOPICS.items():
            schema_id = self._writer.register_schema(
                type_name, SchemaEncoding.ROS2, rosmsg.MSGDEFS[type_name].encode())
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schema_id,
                metadata={"offered_qos_profiles": qos})
            self._encoders[topic] = serialize_dynamic(
                type_name, rosmsg.MSGDEFS[type_name])[type_name]
        meta = {"format_version": FORMAT_VERSION, "env": str(env_name)}
        for key, value in (settings or {}).items():
            meta[str(key)] = value if isinstance(value, str) else json.dumps(value)
        self._writer.add_metadata(METADATA_NAME, meta)
        self.start_ns = time.time_ns() if start_ns is None else int(start_ns)
        self._flush_interval = float(flush_interval_s)
        self._flush_recorded_ns = (None if flush_recorded_s is None
                                   else int(round(float(flush_recorded_s) * 1e9)))
        self._last_flush = time.monotonic()
        self._unflushed_since: int | None = None  # log time of the oldest unflushed message
        self._seq = 0
        self._finished = False
        self.episode = -1
        self.message_count = 0

    # -- low level -------------------------------------------------------------
    def _t(self, sim_time_s: float) -> int:
        return self.start_ns + int(round(sim_time_s * 1e9))

    def write(self, topic: str, msg: Mapping[str, Any], t_ns: int) -> None:
        if self._finished:
            raise RuntimeError(f"{self.path}: writer already finished")
        data = self._encoders[topic](msg)
        self._seq += 1
        self._writer.add_message(channel_id=self._channels[topic], log_time=t_ns,
                                 publish_time=t_ns, sequence=self._seq, data=data)
        self.message_count += 1
        if self._unflushed_since is None:
            self._unflushed_since = t_ns
        if (time.monotonic() - self._last_flush >= self._flush_interval
                or (self._flush_recorded_ns is not None
                    and t_ns - self._unflushed_since >= self._flush_recorded_ns)):
            self.flush()

    # -- demonstration level ---------------------------------------------------
    def begin_episode(self, sim_time_s: float) -> int:
        self.episode += 1
        self.write(EPISODE_TOPIC, {"data": json.dumps(
            {"event": "start", "episode": self.episode})}, self._t(sim_time_s))
        return self.episode

    def end_episode(self, sim_time_s: float, terminated: bool, truncated: bool,
                    reason: str = "") -> None:
        self.write(EPISODE_TOPIC, {"data": json.dumps(
            {"event": "end", "episode": self.episode, "terminated": bool(terminated),
             "truncated": bool(truncated), "reason": str(reason)})},
            self._t(sim_time_s))

    def observation(self, sim_time_s: float, ranges, lidar, pose_xy_yaw,
                    velocity=(0.0, 0.0)) -> None:
        """Scan + odometry at a step time. ``lidar`` needs angles (evenly spaced),
        range_min, range_max."""
        t = self._t(sim_time_s)
        angles = [float(a) for a in lidar.angles]
        inc = (angles[-1] - angles[0]) / (len(angles) - 1) if len(angles) > 1 else 0.0
        self.write(SCAN_TOPIC, rosmsg.laser_scan(
            t, [float(r) for r in ranges], angles[0], inc,
            float(lidar.range_min), float(lidar.range_max)), t)
        x, y, yaw = (float(v) for v in pose_xy_yaw[:3])
        self.write(ODOM_TOPIC, rosmsg.odometry(t, x, y, yaw, float(velocity[0]),
                                               float(velocity[1])), t)

    def goal(self, sim_time_s: float, target_xy) -> None:
        t = self._t(sim_time_s)
        self.write(GOAL_TOPIC, rosmsg.pose_stamped(t, float(target_xy[0]),
                                                   float(target_xy[1])), t)

    def command(self, sim_time_s: float, linear: float, angular: float) -> None:
        self.write(CMD_TOPIC, rosmsg.twist(linear, angular), self._t(sim_time_s))

    def reward(self, sim_time_s: float, value: float) -> None:
        self.write(REWARD_TOPIC, {"data": float(value)}, self._t(sim_time_s))

    def flush(self) -> None:
        self._writer.flush()  # also flushes the file object: the bytes are the OS's now
        self._last_flush = time.monotonic()
        self._unflushed_since = None

    def finish(self) -> None:
        if self._finished:
            return
        self._finished = True
        try:
            self._writer.finish()
        finally:
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.finish()


# ---------------------------------------------------------------------------- reading
@dataclass
class Recording:
    """Every decoded message of a file, by topic, as (log_time_ns, type, msg)."""

    path: str
    messages: dict[str, list[tuple[int, str, Any]]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    recovered: bool = False

    def sort(self) -> None:
        """Each topic in log-time order (stable: equal times keep file order)."""
        for msgs in self.messages.values():
            msgs.sort(key=lambda m: m[0])

    @property
    def message_count(self) -> int:
        return sum(len(v) for v in self.messages.values())


class BuiltinFallbackDecoderFactory(DecoderFactory):
    """mcap_ros2's CDR decoder, with our definitions for the known types when a
    file's schema is IDL, unknown or empty (real rosbag2 files have all three)."""

    def __init__(self) -> None:
        super().__init__()
        self._builtin: dict[str, Any] = {}

    def builtin(self, type_name: str):
        type_name = rosmsg.normalize_type(type_name)
        if type_name not in rosmsg.MSGDEFS:
            return None
        if type_name not in self._builtin:
            self._builtin[type_name] = generate_dynamic(
                type_name, rosmsg.MSGDEFS[type_name])[type_name]
        return self._builtin[type_name]

    def decoder_for(self, message_encoding, schema):
        if message_encoding != "cdr" or schema is None:
            return None
        if schema.encoding == SchemaEncoding.ROS2 and schema.data.strip():
            try:
                return super().decoder_for(message_encoding, schema)
            except Exception:
                # A broken embedded text: our own definition is the better bet.
                pass
        return self.builtin(schema.name)


def _type_of(schema: Schema | None, channel: Channel) -> str:
    if schema is not None and schema.name:
        return rosmsg.normalize_type(schema.name)
    return _DEFAULT_TYPES.get(channel.topic, "")


class _Collector:
    def __init__(self, path: str, topics: Iterable[str] | None):
        self.rec = Recording(path=path)
        self.topics = set(topics) if topics is not None else None
        self.factory = BuiltinFallbackDecoderFactory()
        self.decoders: dict[int, Any] = {}
        self.fast: dict[int, Any] = {}

    @staticmethod
    def _fast_for(type_name, decoder, data):
        # a fast decoder, once it agrees with the generic one on this channel's data
        if type_name not in FAST:
            return None
        fast, same = FAST[type_name]
        try:
            return fast if same(fast(data), decoder(data)) else None
        except Exception:
            return None

    def add(self, schema, channel, message) -> None:
        if self.topics is not None and channel.topic not in self.topics:
            return
        decoder = self.decoders.get(channel.id)
        type_name = _type_of(schema, channel)
        if decoder is None:
            if channel.message_encoding != "cdr":
                raise DemoFileError(
                    f"{self.rec.path}: topic {channel.topic} uses message encoding "
                    f"{channel.message_encoding!r}, not ROS 2 'cdr'")
            decoder = self.factory.decoder_for("cdr", schema) if schema else None
            if decoder is None:
                decoder = self.factory.builtin(type_name) if type_name else None
            if decoder is None:
                raise DemoFileError(
                    f"{self.rec.path}: cannot decode topic {channel.topic}: type "
                    f"{type_name or '(no schema)'} is not one jaxnav knows and the "
                    f"file carries no usable ros2msg definition")
            self.decoders[channel.id] = decoder
            self.rec.types[channel.topic] = type_name
        if channel.id not in self.fast:
            self.fast[channel.id] = self._fast_for(type_name, decoder, message.data)
        try:
            msg = (self.fast[channel.id] or decoder)(message.data)
        except Exception as exc:
            raise DemoFileError(
                f"{self.rec.path}: message on {channel.topic} does not decode as "
                f"{type_name}: {exc}") from exc
        self.rec.messages.setdefault(channel.topic, []).append(
            (message.log_time, type_name, msg))


def read_recording(path: str | os.PathLike, topics: Iterable[str] | None = None) -> Recording:
    """Decode every message (optionally only ``topics``) of one MCAP file.

    A file cut short (a crash while recording, an interrupted copy) yields, with
    a RuntimeWarning that says what was recovered and lost, every message that
    was written completely before the cut, also from a partly written chunk
    (see :mod:`jaxnav.demos.mcap_scan`); anything else unreadable raises one
    :class:`DemoFileError` naming the file.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            magic = f.read(8)
    except OSError as exc:
        raise DemoFileError(f"{path}: cannot open: {exc}") from exc
    if magic != MAGIC:
        if not magic:
            raise DemoFileError(f"{path}: empty file, not an MCAP recording")
        if len(magic) < 8 and MAGIC.startswith(magic):
            raise DemoFileError(f"{path}: truncated MCAP file of {len(magic)} bytes; "
                                f"nothing to recover")
        if magic.startswith(b"SQLite f"):
            raise DemoFileError(f"{path}: a rosbag2 SQLite (.db3) file, not MCAP; convert it "
                                f"with `ros2 bag convert` to the mcap storage")
        raise DemoFileError(f"{path}: not an MCAP file (bad magic bytes)")
    col = _Collector(path, topics)
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            wanted = list(topics) if topics is not None else None
            # file order, sorted per topic below: the reader's global log-time heap
            # costs more than all the decoding
            for schema, channel, message in reader.iter_messages(topics=wanted,
                                                                 log_time_order=False):
                col.add(schema, channel, message)
            col.rec.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            profile = reader.get_header().profile
    except DemoFileError:
        raise
    except Exception:
        return _recover(path, topics)  # no usable summary or footer: scan the records
    _check_profile(col.rec, profile)
    col.rec.sort()
    return col.rec


def _check_profile(rec: Recording, profile: str) -> None:
    if profile not in ("ros2", ""):
        raise DemoFileError(f"{rec.path}: MCAP profile {profile!r} is not 'ros2'")


def _recover(path: str, topics) -> Recording:
    col = _Collector(path, topics)
    try:
        with open(path, "rb") as f:
            data = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError) as exc:
        raise DemoFileError(f"{path}: cannot read: {exc}") from exc
    scan = McapScan(data)
    try:
        for schema, channel, message in scan.messages():
            col.add(schema, channel, message)
    except CorruptMcap as exc:
        n = scan.end.messages if scan.end else 0
        raise DemoFileError(f"{path}: corrupt MCAP file {exc} (after {n} readable "
                            f"messages)") from None
    finally:
        data.close()  # every record read is a copy
    end = scan.end
    rec = col.rec
    rec.metadata = scan.metadata
    rec.recovered = True
    _check_profile(rec, scan.profile)
    if end.messages == 0 and not end.complete:
        raise DemoFileError(f"{path}: truncated MCAP file ({end.describe()}); it holds no "
                            f"complete message to recover")
    rec.sort()
    dropped = _drop_unpaired_last_step(rec) if METADATA_NAME in rec.metadata else 0
    warnings.warn(_recovery_note(path, end, end.messages - dropped, dropped),
                  RuntimeWarning, stacklevel=3)
    return rec


def _drop_unpaired_last_step(rec: Recording) -> int:
    """A jaxnav recording writes a step's /scan and /odom at one log time: a cut
    between them leaves a scan that load() would pair with the previous pose."""
    scans, odom = rec.messages.get(SCAN_TOPIC), rec.messages.get(ODOM_TOPIC)
    if not scans or not odom:
        return 0
    last = min(scans[-1][0], odom[-1][0])
    dropped = 0
    for msgs in (scans, odom):
        while msgs and msgs[-1][0] > last:
            msgs.pop()
            dropped += 1
    return dropped


def _recovery_note(path: str, end: ScanEnd, n: int, dropped: int) -> str:
    if end.complete:
        return (f"{path}: its summary or index is unreadable ({end.describe()}); read all "
                f"{n} messages by scanning the file")
    note = f"{path}: file is cut short or was not finished ({end.describe()}); recovered {n} messages"
    part = end.partial
    if part is not None and part.compression is not None:
        kind = f"{part.compression} " if part.compression else "uncompressed "
        note += (f" ({end.messages - part.messages} from {end.chunks} complete chunks, "
                 f"{max(part.messages - dropped, 0)} from the {kind}chunk it ends in)")
        est = part.lost_messages_estimate()
        after = part.last_log_time if part.last_log_time is not None else part.message_start_time
        note += (f"; lost: {part.lost_bytes} of that chunk's {part.uncompressed_size} bytes of "
                 f"records (" + (f"about {est} messages, " if est is not None else "")
                 + f"logged up to {max(part.message_end_time - after, 0) / 1e9:.2f} s later)"
                 f" and whatever the writer had not written yet")
    elif part is not None:
        note += (f" from {end.chunks} complete chunks; lost: the chunk it ends in (its header "
                 f"is cut) and whatever the writer had not written yet")
    else:
        note += (f" from {end.chunks} complete chunks; lost: only what the writer had not "
                 f"written yet")
    if dropped:
        note += f"; {dropped} last /scan or /odom without its pair dropped"
    return note
