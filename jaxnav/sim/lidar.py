"""Batched ray-cast lidar, exact against the primitive geoms of a static world.

Two casters share one semantics, MuJoCo's `mj_ray`: the distance to the nearest
surface crossing at t >= 0 (the exit surface when the origin is inside a geom);
planes are hit only from their front side and inside their rendered rectangle.

* `cast_planar` serves the kinematic robot, whose scan plane is horizontal at a fixed
  height. Everything the height decides (which geoms the plane cuts, the radius of the
  circle a sphere leaves in it) is settled once at construction, so a beam costs only
  2-D slab and circle tests. Geoms that do not stand upright fall back to the 3-D tests.
* `cast_3d` takes any origin and frame (the dynamic robot tilts and bounces).

`mjx.ray` is not used: it ignores cylinders (the study worlds have them) and tests every
geom by brute force at several times the cost (see benchmarks/).
"""
from __future__ import annotations

import dataclasses
from typing import Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxnav.sim import noise
from jaxnav.sim.world import StaticGeoms

PLANE, SPHERE, CAPSULE, ELLIPSOID, CYLINDER, BOX = (int(t) for t in (
    mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE,
    mujoco.mjtGeom.mjGEOM_ELLIPSOID, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_BOX))
MINVAL = 1e-15  # mjMINVAL
_TINY = 1e-12   # keeps reciprocals finite for beams parallel to a slab


@dataclasses.dataclass(frozen=True)
class LidarConfig:
    """Beam layout and range model. Angles are in the `base_scan` frame, x forward, y left."""
    num_beams: int = 24
    angle_min: float = -1.5707
    angle_max: float = 1.5707
    range_min: float = 0.12
    range_max: float = 3.5
    noise_sigma: float = 0.01
    reverse: bool = False   # beam order: False = from angle_min (right) counterclockwise
    noise_draw: str = "exact"  # how hashed bits become N(0, 1): "exact" | "table" (jaxnav.sim.noise)

    def __post_init__(self):
        if self.num_beams < 1:
            raise ValueError(f"lidar num_beams must be >= 1, got {self.num_beams}")
        if not 0 <= self.range_min < self.range_max:
            raise ValueError(f"lidar needs 0 <= range_min < range_max, got {self.range_min}, {self.range_max}")
        if self.noise_sigma < 0:
            raise ValueError(f"lidar noise_sigma must be >= 0, got {self.noise_sigma}")
        if self.angle_max < self.angle_min:
            raise ValueError("lidar angle_max must be >= angle_min")
        noise.check_draw(self.noise_draw)

    def standard_normal(self, bits: jax.Array) -> jax.Array:
        """uint32 hashed bits -> the N(0, 1) draws for `finalize`, by `noise_draw`."""
        return noise.standard_normal(bits, self.noise_draw)

    @property
    def angles(self) -> np.ndarray:
        """Beam angles in radians, in beam order (the order of the observation)."""
        if self.num_beams == 1:
            a = np.array([0.5 * (self.angle_min + self.angle_max)])
        else:
            a = np.linspace(self.angle_min, self.angle_max, self.num_beams)
        return a[::-1].copy() if self.reverse else a

    def finalize(self, raw: jax.Array, standard_normal: jax.Array | None = None) -> jax.Array:
        """Raw distances (inf = no return) -> the filtered ranges a driver publishes.

        `standard_normal` (same shape, N(0, 1) draws) adds the Gaussian range noise.
        """
        ranges = jnp.where(raw <= self.range_max, raw, self.range_max)
        if standard_normal is not None and self.noise_sigma > 0:
            ranges = ranges + self.noise_sigma * standard_normal
        # the study's range filter clamps into [range_min, range_max]
        return jnp.clip(ranges, self.range_min, self.range_max)


# The DDPG collision-avoidance study: 24 beams over the front 180 deg, beam 0 to the right.
HRSE = LidarConfig()
# The ROBOTIS DQN stages: 24 beams over the full circle, starting straight ahead.
ROBOTIS = LidarConfig(num_beams=24, angle_min=0.0, angle_max=2 * np.pi * 23 / 24, range_min=0.12,
                      range_max=3.5, noise_sigma=0.01)
PRESETS = {"hrse": HRSE, "robotis": ROBOTIS}


def _nearest(t: jax.Array, valid: jax.Array) -> jax.Array:
    return jnp.where(valid & (t >= 0), t, jnp.inf)


def _ray_roots(p, d, radius_sq, axes=3):
    """Crossings of p + t d with the sphere |x| = r (over the first `axes` coordinates).

    The root is built from the perpendicular offset of the centre from the ray, not from
    b^2 - a c: in float32 the textbook form loses ~1e-4 m at 10 m, this one does not.
    Returns (t_near, t_far, ok); ok is False where mj_ray's ray_quad finds no root.
    """
    p, d = p[..., :axes], d[..., :axes]
    a = jnp.sum(d * d, -1)
    ok = a > MINVAL
    a_safe = jnp.where(ok, a, 1.0)
    centre_t = -jnp.sum(d * p, -1) / a_safe
    perp = p + centre_t[..., None] * d
    half_sq = (radius_sq - jnp.sum(perp * perp, -1)) / a_safe   # (b^2 - a c) / a^2
    ok = ok & (half_sq * a_safe * a_safe >= MINVAL)
    half = jnp.sqrt(jnp.where(ok, half_sq, 0.0))
    return centre_t - half, centre_t + half, ok


def _first_root(t0, t1, ok):
    return jnp.where(ok, jnp.where(t0 >= 0, t0, jnp.where(t1 >= 0, t1, jnp.inf)), jnp.inf)


def _safe_recip(x):
    return 1.0 / jnp.where(jnp.abs(x) > _TINY, x, jnp.where(x >= 0, _TINY, -_TINY))


# ---------------------------------------------------------------- 3-D tests, local frame
# p: (G, 1, 3) local origins, d: (G, R, 3) local directions, s: (G, 1, 3) sizes.

def _box3(p, d, s):
    inv = _safe_recip(d)
    t1, t2 = (-s - p) * inv, (s - p) * inv
    near = jnp.max(jnp.minimum(t1, t2), axis=-1)
    far = jnp.min(jnp.maximum(t1, t2), axis=-1)
    hit = (near <= far) & (far >= 0)
    return jnp.where(hit, jnp.where(near >= 0, near, far), jnp.inf)


def _sphere3(p, d, s):
    return _first_root(*_ray_roots(p, d, s[..., 0] ** 2))


def _ellipsoid3(p, d, s):
    return _sphere3(p / s, d / s, jnp.ones_like(s))


def _round_side(p, d, r, h):
    t = _first_root(*_ray_roots(p, d, r ** 2, axes=2))
    return jnp.where(jnp.abs(p[..., 2] + t * d[..., 2]) <= h, t, jnp.inf)


def _cylinder3(p, d, s):
    r, h = s[..., 0], s[..., 1]
    best = _round_side(p, d, r, h)
    dz = d[..., 2]
    inv = _safe_recip(dz)
    for side in (-1.0, 1.0):
        t = (side * h - p[..., 2]) * inv
        x, y = p[..., 0] + t * d[..., 0], p[..., 1] + t * d[..., 1]
        best = jnp.minimum(best, _nearest(t, (jnp.abs(dz) > MINVAL) & (x * x + y * y <= r * r)))
    return best


def _capsule3(p, d, s):
    r, h = s[..., 0], s[..., 1]
    best = _round_side(p, d, r, h)
    for side in (-1.0, 1.0):
        q = p - jnp.stack([jnp.zeros_like(h), jnp.zeros_like(h), side * h], -1)
        t0, t1, ok = _ray_roots(q, jnp.broadcast_to(d, jnp.broadcast_shapes(d.shape, q.shape)), r * r)
        for t in (t0, t1):
            z = p[..., 2] + t * d[..., 2]
            cap = (z >= h) if side > 0 else (z <= -h)
            best = jnp.minimum(best, _nearest(t, ok & cap))
    return best


def _plane3(p, d, s):
    dz = d[..., 2]
    t = -p[..., 2] * _safe_recip(dz)
    x, y = p[..., 0] + t * d[..., 0], p[..., 1] + t * d[..., 1]
    inside = ((s[..., 0] <= 0) | (jnp.abs(x) <= s[..., 0])) & ((s[..., 1] <= 0) | (jnp.abs(y) <= s[..., 1]))
    return _nearest(t, (dz <= -MINVAL) & inside)


_TESTS_3D = {PLANE: _plane3, SPHERE: _sphere3, CAPSULE: _capsule3, ELLIPSOID: _ellipsoid3,
             CYLINDER: _cylinder3, BOX: _box3}


def _cast_3d_groups(groups, origin, dirs):
    """origin (3,), dirs (R, 3) world -> (R,) nearest distance (inf = miss)."""
    best = jnp.full(dirs.shape[:1], jnp.inf, dirs.dtype)
    for gtype, (pos, mat, size) in groups:
        p = jnp.einsum("gi,gij->gj", origin[None] - pos, mat)[:, None, :]
        d = jnp.einsum("ri,gij->grj", dirs, mat)
        best = jnp.minimum(best, jnp.min(_TESTS_3D[gtype](p, d, size[:, None, :]), axis=0))
    return best


def _group_3d(geoms: StaticGeoms, index: np.ndarray, dtype):
    groups = []
    for gtype in _TESTS_3D:
        sel = index[geoms.type[index] == gtype]
        if len(sel):
            groups.append((gtype, (jnp.asarray(geoms.pos[sel], dtype), jnp.asarray(geoms.mat[sel], dtype),
                                   jnp.asarray(geoms.size[sel], dtype))))
    return groups


# ---------------------------------------------------------------- planar scan plane

class Lidar:
    """A lidar bound to one world. Build once per env; the arrays become jit constants."""

    def __init__(self, config: LidarConfig, geoms: StaticGeoms, scan_height: float | None = None,
                 dtype=jnp.float32):
        self.config = config
        self.geoms = geoms
        self.dtype = dtype
        angles = config.angles
        self.local_dirs = jnp.asarray(np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], -1), dtype)
        self._angles = jnp.asarray(angles, dtype)
        self._all3d = _group_3d(geoms, np.arange(len(geoms.type)), dtype)
        self.scan_height = scan_height
        if scan_height is not None:
            self._build_planar(float(scan_height))

    # --- planar set-up: what the fixed scan height decides
    def _build_planar(self, z: float) -> None:
        g = self.geoms
        upright = np.abs(np.abs(g.mat[:, 2, 2]) - 1.0) < 1e-9
        rects, circles, fallback = [], [], []
        for i in range(len(g.type)):
            t, (cx, cy, cz), size = int(g.type[i]), g.pos[i], g.size[i]
            dz = z - cz
            if t == PLANE:
                if abs(g.mat[i, 2, 2]) > 1 - 1e-9:
                    continue  # horizontal plane: a horizontal beam never hits its front face
                fallback.append(i)
            elif not upright[i]:
                fallback.append(i)
            elif t == BOX:
                if abs(dz) <= size[2]:
                    rects.append((cx, cy, g.mat[i, 0, 0], g.mat[i, 1, 0], size[0], size[1]))
            elif t == CYLINDER:
                if abs(dz) <= size[1]:
                    circles.append((cx, cy, size[0] ** 2))
            elif t == SPHERE:
                if size[0] ** 2 - dz ** 2 >= MINVAL:
                    circles.append((cx, cy, size[0] ** 2 - dz ** 2))
            elif t == CAPSULE:
                over = max(abs(dz) - size[1], 0.0)
                if size[0] ** 2 - over ** 2 >= MINVAL:
                    circles.append((cx, cy, size[0] ** 2 - over ** 2))
            else:  # ellipsoid
                fallback.append(i)
        d = self.dtype
        self._rects = jnp.asarray(np.array(rects, np.float64).reshape(-1, 6), d)
        self._circles = jnp.asarray(np.array(circles, np.float64).reshape(-1, 3), d)
        self._fallback = _group_3d(g, np.array(fallback, dtype=int), d)

    def cast_planar(self, x: jax.Array, y: jax.Array, yaw: jax.Array, circles: jax.Array | None = None) -> jax.Array:
        """Raw distances (inf = miss) from a horizontal scan at (x, y, scan_height) facing yaw.

        `circles` (M, 3): this step's extra upright round obstacles as (cx, cy, r^2) in the scan
        plane, e.g. moving cylinders (mocap bodies) posed per step by the task."""
        if self.scan_height is None:
            raise ValueError("this Lidar was built without scan_height: use cast_3d")
        heading = yaw + self._angles
        dx, dy = jnp.cos(heading), jnp.sin(heading)
        best = jnp.full(heading.shape, jnp.inf, self.dtype)
        if self._rects.shape[0]:
            cx, cy, c, s, hx, hy = (self._rects[:, k, None] for k in range(6))
            ox, oy = x - cx, y - cy
            # origin and beams in each rectangle's frame (rotation by -theta)
            px, py = c * ox + s * oy, -s * ox + c * oy
            ux, uy = c * dx + s * dy, -s * dx + c * dy
            ix, iy = _safe_recip(ux), _safe_recip(uy)
            tx1, tx2 = (-hx - px) * ix, (hx - px) * ix
            ty1, ty2 = (-hy - py) * iy, (hy - py) * iy
            near = jnp.maximum(jnp.minimum(tx1, tx2), jnp.minimum(ty1, ty2))
            far = jnp.minimum(jnp.maximum(tx1, tx2), jnp.maximum(ty1, ty2))
            t = jnp.where((near <= far) & (far >= 0), jnp.where(near >= 0, near, far), jnp.inf)
            best = jnp.minimum(best, jnp.min(t, axis=0))
        round_ = self._circles if circles is None else jnp.concatenate([self._circles, circles.astype(self.dtype)])
        if round_.shape[0]:
            cx, cy, r2 = (round_[:, k, None] for k in range(3))
            ox, oy = x - cx, y - cy
            # unit beams: the centre projects to t = -b; half chord from the perpendicular offset
            b = ox * dx + oy * dy
            px, py = ox - b * dx, oy - b * dy
            half_sq = r2 - (px * px + py * py)
            half = jnp.sqrt(jnp.maximum(half_sq, 0.0))
            t0, t1 = -b - half, -b + half
            t = jnp.where(half_sq >= MINVAL, jnp.where(t0 >= 0, t0, jnp.where(t1 >= 0, t1, jnp.inf)), jnp.inf)
            best = jnp.minimum(best, jnp.min(t, axis=0))
        if self._fallback:
            origin = jnp.stack([x, y, jnp.asarray(self.scan_height, self.dtype)])
            dirs = jnp.stack([dx, dy, jnp.zeros_like(dx)], -1)
            best = jnp.minimum(best, _cast_3d_groups(self._fallback, origin, dirs))
        return best

    def cast_3d(self, origin: jax.Array, frame: jax.Array) -> jax.Array:
        """Raw distances from `origin` (3,) with beams in the plane of `frame` (3, 3, local -> world)."""
        dirs = self.local_dirs @ frame.T
        return _cast_3d_groups(self._all3d, origin, dirs)


def mj_ray_scan(m: mujoco.MjModel, d: mujoco.MjData, site: str, config: LidarConfig,
                geomgroup: Sequence[int] = (1, 0, 1, 0, 0, 0)) -> np.ndarray:
    """The same scan through CPU MuJoCo's `mj_ray` (the oracle; also used by the native baseline)."""
    sid = m.site(site).id
    origin = d.site_xpos[sid].copy()
    frame = d.site_xmat[sid].reshape(3, 3)
    group = np.asarray(geomgroup, np.uint8)
    out = np.empty(config.num_beams)
    geomid = np.zeros(1, np.int32)
    for k, a in enumerate(config.angles):
        vec = frame @ np.array([np.cos(a), np.sin(a), 0.0])
        dist = mujoco.mj_ray(m, d, origin, vec, group, 1, -1, geomid)
        out[k] = np.inf if dist < 0 else dist
    return out
