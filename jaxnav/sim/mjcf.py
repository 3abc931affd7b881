"""Find robot and world MJCF files and compose a world with a robot into one model.

Where the files are (`models_dir()`): `$JAXNAV_MODELS` when set; else the copy of the
repository's top-level `models/` that an installed wheel carries as package data
(`jaxnav/models/`, read through `importlib.resources`); else, in a source checkout,
`models/` beside the package. Robots are `robots/<name>.xml`, worlds `worlds/<name>.xml`;
a world may also be any user MJCF path ending in `.xml`.

`compose(world_root, robot_root, name)` is the robot-independent part: the robot's
compiler settings overlaid by the world's (the world's angle unit governs), the robot's
`<option>`, both `<asset>`, `<default>` and `<custom>` sections, the world's bodies and
geoms then the robot's, any extra bodies, and both sets of actuators, sensors, contact
pairs / excludes and equality constraints. Every plane of the world gets contact bit 2
(contype / conaffinity |= 2), the bit robots give to the geoms that touch the floor.
A robot family (`jaxnav.sim.diffdrive`) prepares its own MJCF before composing.
"""
from __future__ import annotations

import importlib.resources
import os
import pathlib
import xml.etree.ElementTree as ET

FLOOR_CONTACT_BIT = 2
ROBOT_GROUP = 1        # a robot's own geoms (the lidar never sees them)
DECORATION_GROUP = 3   # geoms in this group or above are decorations (the lidar skips them)
_SECTIONS = ("asset", "default", "custom")
_TAIL_SECTIONS = ("actuator", "sensor", "contact", "equality")


def models_dir() -> pathlib.Path:
    """The folder holding `robots/` and `worlds/` (see the module docstring)."""
    env = os.environ.get("JAXNAV_MODELS")
    if env:
        return pathlib.Path(env)
    packaged = importlib.resources.files("jaxnav") / "models"
    if packaged.is_dir():
        return pathlib.Path(str(packaged))
    return pathlib.Path(__file__).resolve().parents[2] / "models"


def world_path(world: str | os.PathLike) -> pathlib.Path:
    """A named world (`models/worlds/<name>.xml`) or a path to a user MJCF file."""
    p = pathlib.Path(world)
    if p.suffix == ".xml":
        if not p.is_file():
            raise FileNotFoundError(f"world file not found: {p}")
        return p
    folder = models_dir() / "worlds"
    named = folder / f"{world}.xml"
    if not named.is_file():
        known = sorted(q.stem for q in folder.glob("*.xml"))
        raise ValueError(f"unknown world {world!r}: use one of {known} or a path to an MJCF .xml file")
    return named


def robot_file(name: str) -> pathlib.Path:
    """`models/robots/<name>.xml`."""
    path = models_dir() / "robots" / f"{name}.xml"
    if not path.is_file():
        known = sorted(q.stem for q in (models_dir() / "robots").glob("*.xml"))
        raise ValueError(f"no robot model {name!r} in {path.parent}: have {known}")
    return path


def merge_section(dst_root: ET.Element, src_root: ET.Element, tag: str) -> None:
    """Append the children of `src_root`'s `<tag>` to `dst_root`'s (created if absent)."""
    src = src_root.find(tag)
    if src is None:
        return
    dst = dst_root.find(tag)
    if dst is None:
        dst = ET.SubElement(dst_root, tag)
    dst.extend(list(src))


def compose(world_root: ET.Element, robot_root: ET.Element, name: str,
            extra_bodies: tuple[ET.Element, ...] = ()) -> ET.Element:
    """One `<mujoco>` element holding world + robot (+ `extra_bodies` on the world body)."""
    root = ET.Element("mujoco", model=name)
    # a robot file without angles leaves the world's compiler settings (degrees by default) in charge
    attrib = dict(robot_root.find("compiler").attrib) if robot_root.find("compiler") is not None else {}
    if world_root.find("compiler") is not None:
        attrib.update(world_root.find("compiler").attrib)
    ET.SubElement(root, "compiler", attrib=attrib)
    if robot_root.find("option") is not None:
        root.append(robot_root.find("option"))
    for tag in _SECTIONS:
        merge_section(root, robot_root, tag)
        merge_section(root, world_root, tag)
    worldbody = ET.SubElement(root, "worldbody")
    for child in world_root.find("worldbody"):
        if child.tag == "geom" and child.get("type") == "plane":
            child.set("contype", str(int(child.get("contype", "1")) | FLOOR_CONTACT_BIT))
            child.set("conaffinity", str(int(child.get("conaffinity", "1")) | FLOOR_CONTACT_BIT))
        worldbody.append(child)
    worldbody.extend(list(robot_root.find("worldbody")))
    worldbody.extend(extra_bodies)
    for tag in _TAIL_SECTIONS:
        merge_section(root, robot_root, tag)
        merge_section(root, world_root, tag)
    return root


def numeric(root: ET.Element, name: str) -> list[float] | None:
    """The data of a `<custom><numeric name=...>` entry of an MJCF tree, or None."""
    for entry in root.iter("numeric"):
        if entry.get("name") == name:
            return [float(v) for v in entry.get("data", "").split()]
    return None


def marker_body(name: str, radius: float, rgba: str = "0.1 0.8 0.2 0.4") -> ET.Element:
    """A mocap body with one sphere in the decoration group: seen by renderers, not by the lidar."""
    body = ET.Element("body", name=name, mocap="true", pos="0 0 0")
    ET.SubElement(body, "geom", name=name, type="sphere", size=str(radius), pos=f"0 0 {radius}",
                  contype="0", conaffinity="0", group=str(DECORATION_GROUP), rgba=rgba)
    return body
