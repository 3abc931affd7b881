"""Top-down frames of a jaxnav env state: world, robot, lidar beams and target as an RGB array.

    frames = TopDown(env)                 # env: a bare jaxnav env (jaxnav.make(...))
    image = frames.frame(state)           # (H, W, 3) uint8; H and W are multiples of 16 (video encoders)

Drawn with matplotlib's Agg canvas (no display, no OpenGL): the static world (`env.world_outline`) is
drawn once and kept as the background; each frame restores it and draws the moving parts on top
(blitting), a few milliseconds per frame. What a frame shows comes from the env's own hooks:
`position(state)` / `target_position(state)` of `jaxnav.envs.base.JaxnavEnv`, and where the env has
them (the navigation task), `base_pose(pipeline_state)` with `robot.footprint_*` for the robot's base
rectangle and heading, `lidar_config` with `state.info["ranges"]` for the beams, and the target rule
for the view's extent. `gymnasium.wrappers.RecordVideo` records these frames through `jaxnav.gym`.
"""
from __future__ import annotations

import math

import numpy as np

from jaxnav.envs import base

ROBOT_COLOR = (0.12, 0.35, 0.85)    # blue base rectangle
TARGET_COLOR = (0.85, 0.15, 0.15)   # red target
BEAM_COLOR = (0.1, 0.65, 0.2)       # green beams
MAX_SIDE_PX = 640


def can_render(env) -> bool:
    """True where the env states a planar robot position (JaxnavEnv.position overridden)."""
    u = base.unwrapped(env)
    return getattr(type(u), "position", None) not in (None, base.JaxnavEnv.position)


def _extent(u) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) holding the obstacles, the start pose and the target region, plus a margin."""
    xs, ys = [], []
    geoms = getattr(u, "geoms", None)
    if geoms is not None:
        from jaxnav.sim import footprint
        rects, circles = footprint.obstacle_shapes(geoms, height=10.0)
        for cx, cy, c, s, hx, hy in rects:
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                xs.append(cx + c * sx * hx - s * sy * hy)
                ys.append(cy + s * sx * hx + c * sy * hy)
        for cx, cy, r in circles:
            xs += [cx - r, cx + r]
            ys += [cy - r, cy + r]
    start = getattr(u, "start_pose", None)
    if start is not None:
        xs.append(start[0])
        ys.append(start[1])
    rule = getattr(u, "target_rule", None)
    if rule is not None:
        for cx in rule.x_centres:
            xs += [cx - rule.size[0] / 2, cx + rule.size[0] / 2]
        for cy in rule.y_centres:
            ys += [cy - rule.size[1] / 2, cy + rule.size[1] / 2]
    if not xs:
        return -5.0, 5.0, -5.0, 5.0
    margin = 0.5
    x0, x1, y0, y1 = min(xs) - margin, max(xs) + margin, min(ys) - margin, max(ys) + margin
    if x1 - x0 < 1.0:
        x0, x1 = x0 - 0.5, x1 + 0.5
    if y1 - y0 < 1.0:
        y0, y1 = y0 - 0.5, y1 + 0.5
    return float(x0), float(x1), float(y0), float(y1)


class TopDown:
    """Renders states of one env (see the module docstring)."""

    def __init__(self, env, max_side_px: int = MAX_SIDE_PX):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle, Polygon

        if not can_render(env):
            raise ValueError(f"{type(base.unwrapped(env)).__name__} states no robot position: nothing to draw")
        self.env = u = base.unwrapped(env)
        x0, x1, y0, y1 = _extent(u)
        scale = max_side_px / max(x1 - x0, y1 - y0)          # pixels per metre
        w = max(16, 16 * round((x1 - x0) * scale / 16))
        h = max(16, 16 * round((y1 - y0) * scale / 16))
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)            # exact pixel aspect: widen the view to w x h
        half_w, half_h = 0.5 * w / scale, 0.5 * h / scale
        self.size = (h, w)
        self.scale, self._corner = scale, (cx - half_w, cy + half_h)   # pixels per metre; top-left in metres
        dpi = 100
        self.figure = fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi, facecolor="white")
        self.canvas = FigureCanvasAgg(fig)
        self.ax = ax = fig.add_axes((0, 0, 1, 1))
        ax.set_axis_off()
        if hasattr(u, "world_outline"):
            u.world_outline(ax)
        ax.set_aspect("auto")
        ax.set_xlim(cx - half_w, cx + half_w)
        ax.set_ylim(cy - half_h, cy + half_h)
        lidar = getattr(u, "lidar_config", None)
        self._angles = None if lidar is None else np.asarray(lidar.angles, np.float64)
        robot = getattr(u, "robot", None)
        self._footprint = None
        if robot is not None and hasattr(robot, "footprint_half"):
            hx, hy = (float(v) for v in robot.footprint_half)
            fx, fy = (float(v) for v in robot.footprint_center)
            self._footprint = np.array([[fx - hx, fy - hy], [fx + hx, fy - hy], [fx + hx, fy + hy], [fx - hx, fy + hy]])
            self._scan_offset = np.asarray(robot.scan_offset[:2], np.float64)
        arrive = getattr(getattr(u, "config", None), "arrive_distance", None)
        self.beams = LineCollection([], colors=[BEAM_COLOR], linewidths=0.8, alpha=0.8, animated=True)
        ax.add_collection(self.beams)
        self.target_zone = Circle((0, 0), arrive or 0.0, fill=False, ec=TARGET_COLOR, lw=1.0, ls="--",
                                  animated=True, visible=bool(arrive))
        self.target = Circle((0, 0), max(0.15, 4 / scale), color=TARGET_COLOR, animated=True)
        robot_shape = self._footprint if self._footprint is not None else np.zeros((4, 2))
        self.robot = Polygon(robot_shape, closed=True, color=ROBOT_COLOR, animated=True)
        self.heading, = ax.plot([], [], color="white", lw=1.5, animated=True)
        # a halo a few pixels wide keeps a small robot visible in a big world
        self.dot = Circle((0, 0), max(0.15, 6 / scale), color=ROBOT_COLOR, animated=True,
                          alpha=0.35 if self._footprint is not None else 1.0)
        for artist in (self.target_zone, self.target, self.robot, self.dot):
            ax.add_patch(artist)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(fig.bbox)

    def _pose(self, state):
        if hasattr(self.env, "base_pose") and state.pipeline_state is not None:
            x, y, yaw = (float(v) for v in self.env.base_pose(state.pipeline_state))
            return x, y, yaw
        pos = self.env.position(state)
        return float(pos[0]), float(pos[1]), None

    def frame(self, state) -> np.ndarray:
        """The (H, W, 3) uint8 image of one (unbatched) env state."""
        x, y, yaw = self._pose(state)
        c, s = (math.cos(yaw), math.sin(yaw)) if yaw is not None else (1.0, 0.0)
        rot = np.array([[c, -s], [s, c]])
        if self._footprint is not None and yaw is not None:
            self.robot.set_xy(self._footprint @ rot.T + [x, y])
            self.robot.set_visible(True)
            nose = rot @ [float(self._footprint[:, 0].max()), 0.0] + [x, y]
            self.heading.set_data([x, nose[0]], [y, nose[1]])
        else:
            self.robot.set_visible(False)
            self.heading.set_data([], [])
        self.dot.center = (x, y)
        target = self.env.target_position(state)
        if target is not None:
            t = (float(target[0]), float(target[1]))
            self.target.center = self.target_zone.center = t
        self.target.set_visible(target is not None)
        ranges = state.info.get("ranges") if isinstance(state.info, dict) else None
        if self._angles is not None and ranges is not None and yaw is not None and self._footprint is not None:
            origin = rot @ self._scan_offset + [x, y]
            ang = yaw + self._angles
            r = np.asarray(ranges, np.float64)
            ends = np.stack([origin[0] + r * np.cos(ang), origin[1] + r * np.sin(ang)], -1)
            self.beams.set_segments([[origin, e] for e in ends])
        else:
            self.beams.set_segments([])
        self.canvas.restore_region(self._background)
        for artist in (self.beams, self.target_zone, self.target, self.dot, self.robot, self.heading):
            if artist.get_visible():
                self.ax.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def pixel(self, x: float, y: float) -> tuple[float, float]:
        """(column, row) of the world point (x, y) in a frame."""
        return (x - self._corner[0]) * self.scale, (self._corner[1] - y) * self.scale

    def close(self) -> None:
        self.figure.clear()


# ---------------------------------------------------------------------- offscreen OpenGL (MuJoCo's renderer)
_GL_OFF = ("disable", "disabled", "off", "false", "0")
_skip_said: set = set()


def gl_backend() -> str | None:
    """The OpenGL backend MuJoCo's offscreen renderer can use here, or None: `MUJOCO_GL` where the
    user set it; else GLFW where there is a display; else EGL, else OSMesa, where the library is
    installed (a headless machine); else None."""
    import ctypes.util
    import os
    explicit = os.environ.get("MUJOCO_GL", "").lower().strip()
    if explicit in _GL_OFF:
        return None
    if explicit:
        return explicit
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return "glfw"
    for backend, lib in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(lib):
            return backend
    return None


def offscreen_renderer(model, height: int, width: int, what: str = "render"):
    """A `mujoco.Renderer` on a backend that works here, or None after one line saying `what` is
    skipped (no display, no EGL / OSMesa, or the context fails). Never lets GLFW try a missing
    display: mujoco picks its backend from MUJOCO_GL when it is imported (GLFW when unset), so on a
    headless machine with MUJOCO_GL unset the EGL / OSMesa context is put in its place here."""
    import importlib
    import os

    import mujoco
    backend = gl_backend()
    if backend is None:
        gl = os.environ.get("MUJOCO_GL", "").strip()
        _say_skipped(what, f"MUJOCO_GL={gl}" if gl else "no display and no EGL / OSMesa library (set MUJOCO_GL to "
                     "choose a backend)")
        return None
    try:
        if not os.environ.get("MUJOCO_GL") and backend in ("egl", "osmesa"):
            from mujoco.rendering.classic import gl_context
            gl_context.GLContext = importlib.import_module(f"mujoco.{backend}").GLContext
        return mujoco.Renderer(model, height, width)
    except Exception as e:  # a driver without offscreen support: skip, once, with the reason
        _say_skipped(what, f"the {backend} OpenGL context failed ({type(e).__name__}: {str(e)[:120]})")
        return None


def _say_skipped(what: str, why: str) -> None:
    if what not in _skip_said:
        _skip_said.add(what)
        print(f"{what} skipped: {why}", flush=True)
