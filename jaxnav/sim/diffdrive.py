"""Differential-drive robots (the TurtleBot3 family): model files, the planar variant, limits.

`compose_xml(world, robot, mode)` puts a TurtleBot3 (`models/robots/turtlebot3_<robot>.xml`)
into a world through `jaxnav.sim.mjcf.compose`, with a mocap `target` marker for
navigation tasks. `mode="dynamic"` keeps the robot as modelled: a free base on two
velocity-servoed wheel hinges. `mode="kinematic"` replaces the free joint with planar
joints (slide x, slide y, hinge yaw) moved directly by the task, removes the wheel joints,
actuators and every contact of the robot.

`robot_geometry(model)` reads what a task needs from the compiled model: the velocity
limits and wheel geometry (the robot file's `<custom>` numerics), the base box (the
footprint), and the `base_scan` site (where the lidar sits).
"""
from __future__ import annotations

import dataclasses
import os
import pathlib
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from jaxnav.sim import mjcf
from jaxnav.sim.mjcf import ROBOT_GROUP  # noqa: F401  (the group the robot files put their geoms in)

ROBOTS = ("burger", "waffle_pi")
MODES = ("kinematic", "dynamic")
DEFAULT_TARGET_RADIUS = 0.2


def robot_path(robot: str) -> pathlib.Path:
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}: use one of {list(ROBOTS)}")
    return mjcf.robot_file(f"turtlebot3_{robot}")


def _kinematic_robot(robot_root: ET.Element) -> None:
    """Turn the free-base wheeled robot into a planar one moved by its joint positions."""
    base = robot_root.find("worldbody/body")
    free = base.find("freejoint")
    index = list(base).index(free)
    base.remove(free)
    # planar joints: x, y, yaw; the base moves exactly as commanded
    for i, (name, kind, axis) in enumerate((("root_x", "slide", "1 0 0"), ("root_y", "slide", "0 1 0"),
                                           ("root_yaw", "hinge", "0 0 1"))):
        base.insert(index + i, ET.Element("joint", name=name, type=kind, axis=axis, damping="0"))
    for wheel in base.findall("body"):
        for joint in wheel.findall("joint"):
            wheel.remove(joint)
    for geom in base.iter("geom"):
        geom.set("contype", "0")
        geom.set("conaffinity", "0")
    actuator = robot_root.find("actuator")
    if actuator is not None:
        robot_root.remove(actuator)


def compose_xml(world: str | os.PathLike, robot: str = "waffle_pi", mode: str = "kinematic",
                target_radius: float | None = None) -> str:
    """MJCF text of world + robot + a mocap target marker (radius: the world's `target_radius`)."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}: use one of {list(MODES)}")
    wpath = mjcf.world_path(world)
    world_root = ET.parse(wpath).getroot()
    robot_root = ET.parse(robot_path(robot)).getroot()
    if mode == "kinematic":
        _kinematic_robot(robot_root)
    if target_radius is None:
        data = mjcf.numeric(world_root, "target_radius")
        target_radius = data[0] if data else DEFAULT_TARGET_RADIUS
    root = mjcf.compose(world_root, robot_root, f"{world_root.get('model', wpath.stem)}_{robot}_{mode}",
                        extra_bodies=(mjcf.marker_body("target", target_radius),))
    return ET.tostring(root, encoding="unicode")


def compose_model(world: str | os.PathLike, robot: str = "waffle_pi", mode: str = "kinematic") -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(compose_xml(world, robot, mode))


@dataclasses.dataclass(frozen=True)
class RobotGeometry:
    """What the task needs to know about the robot body, read from the compiled model."""
    max_linear: float               # m/s
    max_angular: float              # rad/s
    wheel_separation: float         # m
    wheel_radius: float             # m
    footprint_center: np.ndarray    # (2,) base box centre in the base frame
    footprint_half: np.ndarray      # (2,) half length, half width
    height: float                   # top of the base box above the floor
    scan_offset: np.ndarray         # (3,) base_scan site in the base frame


def _numeric(m: mujoco.MjModel, name: str) -> float:
    return float(m.numeric(name).data[0])


def robot_geometry(m: mujoco.MjModel) -> RobotGeometry:
    base = m.geom("base")
    site = m.site("base_scan")
    return RobotGeometry(
        max_linear=_numeric(m, "max_linear_velocity"),
        max_angular=_numeric(m, "max_angular_velocity"),
        wheel_separation=_numeric(m, "wheel_separation"),
        wheel_radius=_numeric(m, "wheel_radius"),
        footprint_center=np.array(base.pos[:2]),
        footprint_half=np.array(base.size[:2]),
        height=float(base.pos[2] + base.size[2]),
        scan_offset=np.array(site.pos),
    )


def limits(robot: str) -> tuple[float, float]:
    """(max linear m/s, max angular rad/s) of a robot, from its model file."""
    root = ET.parse(robot_path(robot)).getroot()
    return mjcf.numeric(root, "max_linear_velocity")[0], mjcf.numeric(root, "max_angular_velocity")[0]
