"""Geometric crash check: the robot's base rectangle against the world's obstacles.

Obstacles are taken at the robot's height band [0, height]: upright boxes become
rectangles, upright cylinders, spheres and capsules the widest circle they leave in
that band. Planes, ellipsoids and tilted geoms are left to the lidar check.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.sim.lidar import BOX, CAPSULE, CYLINDER, SPHERE
from jaxnav.sim.world import StaticGeoms


def obstacle_shapes(geoms: StaticGeoms, height: float) -> tuple[np.ndarray, np.ndarray]:
    """(rects (K, 6): cx, cy, cos, sin, hx, hy), (circles (C, 3): cx, cy, r) cut by the band [0, height]."""
    rects, circles = [], []
    for i in range(len(geoms.type)):
        t, (cx, cy, cz), size, mat = int(geoms.type[i]), geoms.pos[i], geoms.size[i], geoms.mat[i]
        if abs(abs(mat[2, 2]) - 1.0) > 1e-9:
            continue
        half_z = {BOX: size[2], CYLINDER: size[1], SPHERE: size[0], CAPSULE: size[0] + size[1]}.get(t)
        if half_z is None or cz + half_z < 0 or cz - half_z > height:
            continue
        if t == BOX:
            rects.append((cx, cy, mat[0, 0], mat[1, 0], size[0], size[1]))
        elif t == CYLINDER:
            circles.append((cx, cy, size[0]))
        else:
            core = 0.0 if t == SPHERE else size[1]
            # distance from the band to the nearest point of the axis segment decides the cut radius
            gap = max(0.0, (cz - core) - height, 0.0 - (cz + core))
            circles.append((cx, cy, float(np.sqrt(max(size[0] ** 2 - gap ** 2, 0.0)))))
    return np.array(rects, np.float64).reshape(-1, 6), np.array(circles, np.float64).reshape(-1, 3)


def overlaps(x, y, yaw, center, half, rects: jax.Array, circles: jax.Array) -> jax.Array:
    """True where the rotated base rectangle touches any obstacle (separating-axis test)."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    rx = x + c * center[0] - s * center[1]
    ry = y + s * center[0] + c * center[1]
    hit = jnp.zeros((), bool)
    if rects.shape[0]:
        ox, oy, oc, os_, hx, hy = (rects[:, k] for k in range(6))
        dx, dy = ox - rx, oy - ry
        axes = ((c, s), (-s, c), (oc, os_), (-os_, oc))
        separated = jnp.zeros(rects.shape[0], bool)
        for ax, ay in axes:
            dist = jnp.abs(dx * ax + dy * ay)
            robot_r = half[0] * jnp.abs(c * ax + s * ay) + half[1] * jnp.abs(-s * ax + c * ay)
            obst_r = hx * jnp.abs(oc * ax + os_ * ay) + hy * jnp.abs(-os_ * ax + oc * ay)
            separated = separated | (dist > robot_r + obst_r)
        hit = hit | jnp.any(~separated)
    if circles.shape[0]:
        ox, oy, r = circles[:, 0] - rx, circles[:, 1] - ry, circles[:, 2]
        lx, ly = c * ox + s * oy, -s * ox + c * oy
        qx = lx - jnp.clip(lx, -half[0], half[0])
        qy = ly - jnp.clip(ly, -half[1], half[1])
        hit = hit | jnp.any(qx * qx + qy * qy <= r * r)
    return hit


def draw_world(ax, geoms: StaticGeoms, color="0.45") -> None:
    """Top-down outline of the obstacles on a matplotlib axis."""
    import matplotlib.patches as patches

    rects, circles = obstacle_shapes(geoms, height=10.0)
    for cx, cy, c, s, hx, hy in rects:
        corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        rot = np.array([[c, -s], [s, c]])
        ax.add_patch(patches.Polygon(corners @ rot.T + [cx, cy], closed=True, color=color))
    for cx, cy, r in circles:
        ax.add_patch(patches.Circle((cx, cy), r, color=color))
    ax.set_aspect("equal")
