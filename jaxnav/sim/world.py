"""Compose a world MJCF and a robot MJCF into one model, and read the world's static geometry.

A world is any MJCF file whose `<worldbody>` holds static geoms (on the world body or
on bodies without joints). Geoms in group 3 or above, or fully transparent, are
decorations: MuJoCo's own `mj_ray` skips transparent geoms and our lidar skips both.
The floor should carry contact bit 2 (contype/conaffinity 3) so that the robot's
wheels touch it in dynamic mode; `compose_model` adds the bit to every plane.
"""
from __future__ import annotations

import dataclasses
import os
import pathlib
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

MODELS_DIR = pathlib.Path(os.environ.get("JAXNAV_MODELS", pathlib.Path(__file__).resolve().parents[2] / "models"))
ROBOTS = ("burger", "waffle_pi")
MODES = ("kinematic", "dynamic")
ROBOT_GROUP = 1
DECORATION_GROUP = 3


def world_path(world: str | os.PathLike) -> pathlib.Path:
    """A study world by name (`corridor`, `maze`) or a path to a user MJCF file."""
    p = pathlib.Path(world)
    if p.suffix == ".xml":
        if not p.is_file():
            raise FileNotFoundError(f"world file not found: {p}")
        return p
    named = MODELS_DIR / "worlds" / f"{world}.xml"
    if not named.is_file():
        known = sorted(q.stem for q in (MODELS_DIR / "worlds").glob("*.xml"))
        raise ValueError(f"unknown world {world!r}: use one of {known} or a path to an MJCF .xml file")
    return named


def robot_path(robot: str) -> pathlib.Path:
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}: use one of {list(ROBOTS)}")
    return MODELS_DIR / "robots" / f"turtlebot3_{robot}.xml"


def _merge_section(dst_root: ET.Element, src_root: ET.Element, tag: str) -> None:
    src = src_root.find(tag)
    if src is None:
        return
    dst = dst_root.find(tag)
    if dst is None:
        dst = ET.SubElement(dst_root, tag)
    dst.extend(list(src))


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
    """MJCF text of world + robot + a mocap target marker."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}: use one of {list(MODES)}")
    wpath = world_path(world)
    world_root = ET.parse(wpath).getroot()
    robot_root = ET.parse(robot_path(robot)).getroot()
    if mode == "kinematic":
        _kinematic_robot(robot_root)
    root = ET.Element("mujoco", model=f"{world_root.get('model', wpath.stem)}_{robot}_{mode}")
    # the robot has no angles in it, so the world's compiler settings (degrees by default) govern
    attrib = dict(robot_root.find("compiler").attrib)
    if world_root.find("compiler") is not None:
        attrib.update(world_root.find("compiler").attrib)
    ET.SubElement(root, "compiler", attrib=attrib)
    if robot_root.find("option") is not None:
        root.append(robot_root.find("option"))
    for tag in ("asset", "default", "custom"):
        _merge_section(root, robot_root, tag)
        _merge_section(root, world_root, tag)
    worldbody = ET.SubElement(root, "worldbody")
    for child in world_root.find("worldbody"):
        if child.tag == "geom" and child.get("type") == "plane":
            child.set("contype", str(int(child.get("contype", "1")) | 2))
            child.set("conaffinity", str(int(child.get("conaffinity", "1")) | 2))
        worldbody.append(child)
    worldbody.extend(list(robot_root.find("worldbody")))
    if target_radius is None:
        target_radius = 0.2
        for numeric in world_root.iter("numeric"):
            if numeric.get("name") == "target_radius":
                target_radius = float(numeric.get("data"))
    marker = ET.SubElement(worldbody, "body", name="target", mocap="true", pos="0 0 0")
    ET.SubElement(marker, "geom", name="target", type="sphere", size=str(target_radius),
                  pos=f"0 0 {target_radius}", contype="0", conaffinity="0", group=str(DECORATION_GROUP),
                  rgba="0.1 0.8 0.2 0.4")
    _merge_section(root, robot_root, "actuator")
    _merge_section(root, world_root, "actuator")
    return ET.tostring(root, encoding="unicode")


def compose_model(world: str | os.PathLike, robot: str = "waffle_pi", mode: str = "kinematic") -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(compose_xml(world, robot, mode))


@dataclasses.dataclass(frozen=True)
class RobotGeometry:
    """What the task needs to know about the robot body, read from the compiled model."""
    max_linear: float
    max_angular: float
    wheel_separation: float
    wheel_radius: float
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


@dataclasses.dataclass(frozen=True)
class StaticGeoms:
    """World geoms the lidar can see, in world coordinates (MuJoCo's compiled values)."""
    type: np.ndarray   # (G,) mjtGeom
    pos: np.ndarray    # (G, 3)
    mat: np.ndarray    # (G, 3, 3) local -> world
    size: np.ndarray   # (G, 3)
    geom_id: np.ndarray
    names: tuple[str, ...]


SUPPORTED = {int(t) for t in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE,
                               mujoco.mjtGeom.mjGEOM_ELLIPSOID, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_BOX)}


def static_geoms(m: mujoco.MjModel) -> StaticGeoms:
    """Every visible, static, non-robot geom, posed by MuJoCo's own forward kinematics."""
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    keep = []
    for g in range(m.ngeom):
        if m.body_weldid[m.geom_bodyid[g]] != 0 or m.body_mocapid[m.geom_bodyid[g]] >= 0:
            continue  # moves with a joint or mocap: not part of the static world
        if m.geom_group[g] >= DECORATION_GROUP or m.geom_group[g] == ROBOT_GROUP:
            continue
        alpha = m.mat_rgba[m.geom_matid[g], 3] if m.geom_matid[g] >= 0 else m.geom_rgba[g, 3]
        if alpha == 0:
            continue
        if int(m.geom_type[g]) not in SUPPORTED:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}"
            raise ValueError(f"world geom {name!r} has type {mujoco.mjtGeom(m.geom_type[g]).name}, which the "
                             f"lidar does not support (use plane, sphere, capsule, ellipsoid, cylinder or box)")
        keep.append(g)
    keep = np.array(keep, dtype=int)
    return StaticGeoms(
        type=m.geom_type[keep].copy(), pos=d.geom_xpos[keep].copy(),
        mat=d.geom_xmat[keep].reshape(-1, 3, 3).copy(), size=m.geom_size[keep].copy(), geom_id=keep,
        names=tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"#{g}" for g in keep))
