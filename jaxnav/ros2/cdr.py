"""CDR bytes of the node's messages, without a ROS install: the definitions of
`jaxnav.demos.rosmsg`, mcap_ros2's encoder, `jaxnav.demos.fastcdr`'s decoders for LaserScan and
Odometry (mcap_ros2's generic decoder for the rest). The bytes are what rclpy publishes and
receives (`publish(bytes)`, `raw=True` subscriptions) and what rosbag2 stores."""
from __future__ import annotations

import functools

from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from jaxnav.demos import fastcdr, rosmsg
from jaxnav.demos.convert import _cmd_of as twist_of  # noqa: F401  ((v, w) of a Twist or TwistStamped)


@functools.lru_cache(maxsize=None)
def encoder(type_name: str):
    return serialize_dynamic(type_name, rosmsg.MSGDEFS[type_name])[type_name]


@functools.lru_cache(maxsize=None)
def decoder(type_name: str):
    fast = fastcdr.FAST.get(type_name)
    if fast is not None:
        return fast[0]
    return generate_dynamic(type_name, rosmsg.MSGDEFS[type_name])[type_name]


def encode(type_name: str, msg: dict) -> bytes:
    return bytes(encoder(type_name)(msg))


def decode(type_name: str, data: bytes):
    return decoder(type_name)(bytes(data))
