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
import os
import struct
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import SchemaEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2 import __version__ as _mcap_ros2_version
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from . import rosmsg
from .fastcdr import FAST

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
    """A file that is not a readable demonstration (corrupt, foreign, unfit)."""


class DemoWriter:
    """Records demonstration steps into one MCAP file.

    Flushes (closes the current chunk) at least every ``flush_interval_s`` of wall
    time so a crash loses at most that much; use as a context manager or call
    ``finish()``, which writes the summary and statistics ``ros2 bag info`` needs.
    """

    def __init__(self, path: str | os.PathLike, env_name: str,
                 settings: Mapping[str, Any] | None = None, *,
                 start_ns: int | None = None, flush_interval_s: float = 1.0,
                 compression: CompressionType = CompressionType.ZSTD,
                 chunk_size: int = 1024 * 1024):
        self.path = os.fspath(path)
        parent = os.path.dirname(self.path)
        if parent:
            os.makedirs(parent, exist_ok=True)
        self._file = open(self.path, "wb")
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
        self._last_flush = time.monotonic()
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
        now = time.monotonic()
        if now - self._last_flush >= self._flush_interval:
            self._writer.flush()
            self._last_flush = now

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
        self._writer.flush()
        self._last_flush = time.monotonic()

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


# Errors that mean "the bytes stop early" rather than "the bytes are wrong".
_TRUNCATION_ERRORS = (EndOfFile, EOFError)


def read_recording(path: str | os.PathLike, topics: Iterable[str] | None = None) -> Recording:
    """Decode every message (optionally only ``topics``) of one MCAP file.

    A file cut short (a crash while recording) yields every message of its
    complete chunks with a warning; anything else unreadable raises one
    :class:`DemoFileError` naming the file.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            magic = f.read(8)
    except OSError as exc:
        raise DemoFileError(f"{path}: cannot open: {exc}") from exc
    if magic != b"\x89MCAP0\r\n":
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
        return _recover(path, topics)  # no usable summary/footer: stream it
    _check_profile(col.rec, profile)
    col.rec.sort()
    return col.rec


def _check_profile(rec: Recording, profile: str) -> None:
    if profile not in ("ros2", ""):
        raise DemoFileError(f"{rec.path}: MCAP profile {profile!r} is not 'ros2'")


def _recover(path: str, topics) -> Recording:
    col = _Collector(path, topics)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    truncated = False
    profile = ""
    try:
        with open(path, "rb") as f:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        raise McapError(f"message on unknown channel {record.channel_id}")
                    col.add(schemas.get(channel.schema_id), channel, record)
                elif isinstance(record, Metadata):
                    col.rec.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Header):
                    profile = record.profile
    except DemoFileError:
        raise
    except _TRUNCATION_ERRORS:
        truncated = True
    except struct.error as exc:
        # A short read inside a record header also means the file stops early.
        if "unpack requires a buffer" in str(exc):
            truncated = True
        else:
            raise DemoFileError(f"{path}: corrupt MCAP file: {exc}") from exc
    except Exception as exc:  # CRC, decompression, bad record lengths, ...
        raise DemoFileError(
            f"{path}: corrupt MCAP file ({type(exc).__name__}: {exc})") from exc
    _check_profile(col.rec, profile)
    col.rec.recovered = True
    n = col.rec.message_count
    if truncated and n == 0:
        raise DemoFileError(f"{path}: truncated MCAP file with no complete chunk; "
                            f"nothing to recover")
    col.rec.sort()
    warnings.warn(f"{path}: file is truncated or was not finished; recovered {n} "
                  f"messages from its complete chunks", RuntimeWarning, stacklevel=3)
    return col.rec
