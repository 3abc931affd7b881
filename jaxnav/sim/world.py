"""A world's static geometry, as the lidar and the footprint check see it.

A world is any MJCF file whose `<worldbody>` holds static geoms (on the world body or
on bodies without joints). Geoms in group 3 or above, or fully transparent, are
decorations: MuJoCo's own `mj_ray` skips transparent geoms and our lidar skips both;
group 1 holds the robot's own geoms. Where world files live and how a world is composed
with a robot: `jaxnav.sim.mjcf`; the TurtleBot3 family: `jaxnav.sim.diffdrive`.
"""
from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from jaxnav.sim.mjcf import DECORATION_GROUP, ROBOT_GROUP, world_path  # noqa: F401  (re-exported)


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
