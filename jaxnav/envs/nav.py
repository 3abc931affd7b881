"""TurtleBot3 navigation with collision avoidance: the DDPG study's task (hrse_corridor.md).

Observation (28 values with the study's 24-beam lidar)::

    [0:B]   lidar ranges / range_max          (B = number of beams, beam 0 to the right)
    [B]     distance to the target (m)
    [B+1]   angle to the target in the robot frame, wrap(atan2(target - pos) - yaw), rad
    [B+2]   linear velocity command just applied (m/s)
    [B+3]   angular velocity command just applied (rad/s)

Action: 2 values in [-1, 1] (the range brax's trainers assume)::

    a[0] -> angular velocity = a[0] * max_angular_cmd rad/s   (the study's tanh head, 1 rad/s)
    a[1] -> sigmoid-equivalent s = (a[1] + 1) / 2, linear velocity = s * max_linear_cmd m/s
            (the study's sigmoid head times 0.26 m/s)

Both commands are then clipped to the robot model's velocity limits. As spaces:
`observation_space` Box(-inf, inf, (B + 4,)), `action_space` Box(-1, 1, (2,), one_sided=(1,))
(a[1] is a forward-speed command: the study's epsilon exploration pushes it forward only).

The world carries the task's data (its MJCF `<custom>` numerics, written by
models/tools/build_models.py for the study worlds): `start_pose` (x, y, yaw) and the target
region (`target_x_centres`, `target_y_centres`, `target_size`, see `TargetRule`).
`NavConfig(start_pose=..., target_rule=...)` overrides them, and a user world without them
needs both.

`state.pipeline_state` is the MJX data of `mj_model`. In kinematic mode a step writes only
qpos (x, y, yaw), qvel, time and mocap_pos (the target marker); `env.forward(data)` runs
MJX kinematics when body or site poses are wanted. `state.info` holds `target`,
`step_count` (steps since reset), `velocity` (the applied (v, w)), `ranges` (metres),
`terminated` and `truncated`. Outcomes (`NAVIGATION`): success (metric `arrive`),
collision (`crash`), otherwise timeout.

Semantics (`semantics=`):
* ``"episodic"`` (default, the one to learn with): a crash or an arrival ends the episode
  (`terminated`); the time limit (`episode_length` steps) comes from the training wrapper and
  is a truncation, so learners bootstrap through it.
* ``"trial"`` (the original code): a crash costs -200 and puts the robot back at the
  start, an arrival gives +100 and draws a new target, and only the time limit ends the
  trial. `info['terminated']` still marks those events (the state jumps), so
  learners do not bootstrap across them; with `trial_bootstrap=True` it does not, and a
  learner's target runs on through the reset (the trial's own return: a crash costs -200
  plus the value of starting again, so it is never an escape from the per-step penalties).
"""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import State
from mujoco import mjx

from jaxnav import spaces
from jaxnav.envs import keys
from jaxnav.envs.base import NAVIGATION, JaxnavEnv
from jaxnav.sim import diffdrive, footprint, lidar, native, world
from jaxnav.sim import noise as noise_lib

SEMANTICS = ("episodic", "trial")
CRASH_SOURCES = ("lidar", "overlap", "either")
START_REGIONS = ("task", "world")
PHYSICS = ("mjx", "native")
# The dynamic TurtleBot with MJX physics: throughput already falls from 846 env steps/s at 64
# envs to 570 at 256 (benchmarks/results/dynamic-cpu-2core.json, each env step = 20 contact
# solves), and at 4096 envs the first call was still compiling / running after minutes:
# refused up front above this batch, naming the backend that runs it (native: ~3k steps/s).
MJX_DYNAMIC_MAX_ENVS = 1024


@dataclasses.dataclass(frozen=True)
class TargetRule:
    """Where targets are drawn: uniform in a box of `size` (m) centred at (cx, cy), with cx one
    of `x_centres` and cy one of `y_centres`, each picked with equal probability.

    The study's corridor: x_centres (14, -14), y_centres (0,), size (5, 3); its maze:
    (12, -12), (12, -12), (5, 5) (hrse_corridor.md, "Episode").
    """
    x_centres: tuple[float, ...]
    y_centres: tuple[float, ...]
    size: tuple[float, float]

    def __post_init__(self):
        for name in ("x_centres", "y_centres", "size"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        if not self.x_centres or not self.y_centres:
            raise ValueError("a TargetRule needs at least one x centre and one y centre")
        if len(self.size) != 2 or min(self.size) < 0:
            raise ValueError(f"TargetRule size must be (width, height) >= 0, got {self.size}")


_WORLD_TASK_KEYS = ("start_pose", "target_x_centres", "target_y_centres", "target_size")


def world_task(m: mujoco.MjModel) -> tuple[tuple[float, float, float] | None, TargetRule | None]:
    """(start pose, target rule) stored in a compiled world's `<custom>` numerics (None where absent)."""
    have = {m.numeric(i).name: tuple(float(v) for v in m.numeric(i).data) for i in range(m.nnumeric)}
    start = have.get("start_pose")
    if start is not None and len(start) != 3:
        raise ValueError(f"the world's start_pose numeric must hold x y yaw, got {start}")
    parts = [have.get(k) for k in _WORLD_TASK_KEYS[1:]]
    rule = TargetRule(*parts) if all(p is not None for p in parts) else None
    return start, rule


@dataclasses.dataclass(frozen=True)
class NavConfig:
    world: str = "corridor"               # a study world name or a path to an MJCF file
    robot: str = "waffle_pi"
    mode: str = "kinematic"               # "kinematic" (exact planar motion) or "dynamic" (MJX physics)
    lidar: str | lidar.LidarConfig = "hrse"
    semantics: str = "episodic"
    episode_length: int = 500             # steps per episode / trial (applied by the training wrapper)
    control_dt: float = 0.1               # s of simulated time per step
    target_rule: TargetRule | None = None   # None: the world's (MJCF <custom> target_*)
    start_pose: tuple[float, float, float] | None = None  # (x, y, yaw); None: the world's start_pose
    max_linear_cmd: float = 0.26          # m/s for a sigmoid output of 1
    max_angular_cmd: float = 1.0          # rad/s for a tanh output of 1
    wheel_acceleration: float | None = None  # m/s^2 per wheel (the Gazebo drive plugin's 1.0); None = instant
    crash_range: float = 0.25             # any beam below: crash (-200)
    near_range: float = 0.5               # any beam below: -80
    arrive_distance: float = 1.0
    crash_source: str = "lidar"           # what ends an episode as a crash: "lidar" (the study), "overlap", "either"
    # reward weights (420 = (5 / 0.1) * 1.2 * 7 in the original code)
    progress_scale: float = 420.0
    arrive_reward: float = 100.0
    crash_reward: float = -200.0
    near_reward: float = -80.0
    angular_punish: float = -1.0
    angular_punish_above: float = 0.8     # rad/s
    linear_punish: float = -2.0
    linear_punish_below: float = 0.2      # on the sigmoid output, not m/s
    substeps: int = 20                    # dynamic mode: physics steps per control step (5 ms)
    physics: str = "mjx"                  # dynamic mode: "mjx" (pure JAX) or "native" (MuJoCo C via mujoco.rollout)
    native_backend: str = "auto"          # physics="native": "auto" (XLA FFI if it builds), "ffi" or "callback"
    # Training starts (a curriculum, not the study's task): this share of resets puts the robot at a
    # random free pose (`random_start_clearance` m around its footprint, every beam beyond near_range)
    # with a random heading, in the box spanned by the start pose and the target region
    # (random_start_region "task") or that box grown to every obstacle's extent ("world"); the rest
    # start at start_pose. 0: always start_pose (the study). Kinematic mode, episodic semantics.
    random_start_fraction: float = 0.0
    random_start_clearance: float = 0.15
    random_start_region: str = "task"
    # semantics "trial" only: False marks a crash or an arrival as `terminated` (no bootstrap across
    # the reset); True leaves them unmarked, so the learner values the trial as one return
    trial_bootstrap: bool = False

    def __post_init__(self):
        def choice(name, value, options):
            if value not in options:
                raise ValueError(f"{name}={value!r} is not valid: use one of {list(options)}")
        choice("mode", self.mode, diffdrive.MODES)
        choice("robot", self.robot, diffdrive.ROBOTS)
        choice("semantics", self.semantics, SEMANTICS)
        choice("crash_source", self.crash_source, CRASH_SOURCES)
        choice("physics", self.physics, PHYSICS)
        choice("native_backend", self.native_backend, native.BACKENDS)
        choice("random_start_region", self.random_start_region, START_REGIONS)
        if isinstance(self.lidar, str):
            choice("lidar", self.lidar, lidar.PRESETS)
        elif not isinstance(self.lidar, lidar.LidarConfig):
            raise ValueError(f"lidar must be a preset name {list(lidar.PRESETS)} or a LidarConfig")
        for name in ("episode_length", "substeps"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("control_dt", "max_linear_cmd", "max_angular_cmd", "arrive_distance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.wheel_acceleration is not None and not self.wheel_acceleration > 0:
            raise ValueError(f"wheel_acceleration must be > 0 or None, got {self.wheel_acceleration}")
        if self.start_pose is not None:
            if len(self.start_pose) != 3:
                raise ValueError(f"start_pose must be (x, y, yaw), got {self.start_pose}")
            object.__setattr__(self, "start_pose", tuple(float(v) for v in self.start_pose))
        if self.target_rule is not None and not isinstance(self.target_rule, TargetRule):
            raise ValueError(f"target_rule must be a TargetRule or None (the world's), got {self.target_rule!r}")
        if not 0.0 <= self.random_start_fraction <= 1.0:
            raise ValueError(f"random_start_fraction must be in [0, 1], got {self.random_start_fraction}")
        if self.random_start_clearance < 0:
            raise ValueError(f"random_start_clearance must be >= 0, got {self.random_start_clearance}")
        if self.trial_bootstrap and self.semantics != "trial":
            raise ValueError(f"trial_bootstrap=True needs semantics='trial' (got {self.semantics!r})")
        if self.random_start_fraction > 0 and (self.mode != "kinematic" or self.semantics != "episodic"):
            raise ValueError(f"random_start_fraction > 0 needs mode='kinematic' and semantics='episodic' "
                             f"(got mode={self.mode!r}, semantics={self.semantics!r})")

    @property
    def lidar_config(self) -> lidar.LidarConfig:
        return lidar.PRESETS[self.lidar] if isinstance(self.lidar, str) else self.lidar


def wrap_angle(a):
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi


def action_to_command(action: jax.Array, cfg: NavConfig):
    """[-1, 1]^2 -> (linear m/s, angular rad/s, sigmoid-equivalent linear output)."""
    action = jnp.clip(action, -1.0, 1.0)
    angular = action[..., 0] * cfg.max_angular_cmd
    sigmoid = 0.5 * (action[..., 1] + 1.0)
    return sigmoid * cfg.max_linear_cmd, angular, sigmoid


def command_to_action(linear, angular, cfg: NavConfig):
    """Inverse of `action_to_command` (used to turn recorded /cmd_vel into actions)."""
    a0 = jnp.asarray(angular) / cfg.max_angular_cmd
    a1 = 2.0 * jnp.asarray(linear) / cfg.max_linear_cmd - 1.0
    return jnp.clip(jnp.stack([a0, a1], -1), -1.0, 1.0)


def target_geometry(x, y, yaw, target):
    distance = jnp.hypot(target[..., 0] - x, target[..., 1] - y)
    heading = jnp.arctan2(target[..., 1] - y, target[..., 0] - x)
    return distance, wrap_angle(heading - yaw)


def observation(ranges, distance, angle, linear_cmd, angular_cmd, range_max):
    """The study's state vector (see the module docstring)."""
    extra = jnp.stack([distance, angle, linear_cmd, angular_cmd], -1)
    return jnp.concatenate([ranges / range_max, extra], -1)


def reward_terms(ranges, prev_distance, distance, angular_cmd, linear_sigmoid, cfg: NavConfig,
                 range_max: float):
    """The original reward, term by term. Returns (dict of terms, crash, arrive)."""
    min_range = jnp.min(ranges, -1)
    crash = min_range < cfg.crash_range
    arrive = distance < cfg.arrive_distance
    terms = {
        "progress": cfg.progress_scale * (prev_distance - distance),
        "laser": jnp.sum(ranges / range_max, -1) - ranges.shape[-1],
        "collision": jnp.where(crash, cfg.crash_reward, jnp.where(min_range < cfg.near_range, cfg.near_reward, 0.0)),
        "angular": jnp.where(jnp.abs(angular_cmd) > cfg.angular_punish_above, cfg.angular_punish, 0.0),
        "linear": jnp.where(linear_sigmoid < cfg.linear_punish_below, cfg.linear_punish, 0.0),
        "arrive": jnp.where(arrive, cfg.arrive_reward, 0.0),
    }
    return terms, crash, arrive


def _pick(choices: tuple[float, ...], u):
    """One of `choices` with equal probability from u ~ U[0, 1) (the first for u < 1/n, ...)."""
    if len(choices) == 1:
        return jnp.float32(choices[0])
    if len(choices) == 2:
        return jnp.where(u < 0.5, jnp.float32(choices[0]), jnp.float32(choices[1]))
    index = jnp.clip(jnp.floor(u * len(choices)).astype(jnp.int32), 0, len(choices) - 1)
    return jnp.asarray(choices, jnp.float32)[index]


def target_from_uniform(u, rule: TargetRule):
    """A target from 4 U[0, 1) numbers: u[0], u[1] place it in the box, u[2], u[3] pick its centre."""
    cx, cy = _pick(rule.x_centres, u[2]), _pick(rule.y_centres, u[3])
    return jnp.stack([(u[0] - 0.5) * rule.size[0] + cx, (u[1] - 0.5) * rule.size[1] + cy])


def sample_target(rng, rule: TargetRule):
    return target_from_uniform(jax.random.uniform(rng, (4,)), rule)


def _hash32(x):
    """A 32-bit integer mixer (Wellons' lowbias32): full avalanche, a handful of ops."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def _draws(rng, num_beams: int, noise_draw: str = "exact", uniforms: int = 4):
    """One key -> (next key, N(0, 1) noise per beam, `uniforms` uniforms: 4 for a target, then extras).

    The key is split once per step (threefry); the per-beam numbers come from hashing
    the fresh key's words with the beam index. In a batch of thousands of envs, drawing
    them through threefry cost about a third of the whole step. `noise_draw`: how the
    beams' bits become N(0, 1) (`jaxnav.sim.noise`).
    """
    k_draw, k_next = jax.random.split(rng)
    words = jax.random.key_data(k_draw) if jnp.issubdtype(k_draw.dtype, jax.dtypes.prng_key) else k_draw
    # extra uniforms only append counters: the first num_beams + 4 numbers stay those of 4 uniforms
    counter = jnp.arange(num_beams + uniforms, dtype=jnp.uint32) * jnp.uint32(0x9E3779B9)
    bits = _hash32(_hash32(words[0].astype(jnp.uint32) ^ counter) ^ words[1].astype(jnp.uint32))
    # 24 high bits -> a uniform in the open interval (0, 1), so the inverse normal CDF stays finite
    u = noise_lib.uniform_open(bits[num_beams:])
    return k_next, noise_lib.standard_normal(bits[:num_beams], noise_draw), u


def _quat_to_mat(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class NavEnv(JaxnavEnv):
    """One TurtleBot3 in a static world. Pure `reset` / `step`; batch with `jax.vmap` or wrappers."""

    outcomes = NAVIGATION

    def __init__(self, config: NavConfig | None = None):
        self.config = cfg = config if config is not None else NavConfig()
        self.lidar_config = cfg.lidar_config
        self.mj_model: mujoco.MjModel = diffdrive.compose_model(cfg.world, cfg.robot, cfg.mode)
        self.mj_model.opt.timestep = cfg.control_dt / cfg.substeps if cfg.mode == "dynamic" else cfg.control_dt
        world_start, world_rule = world_task(self.mj_model)
        self.start_pose = cfg.start_pose if cfg.start_pose is not None else world_start
        self.target_rule = cfg.target_rule if cfg.target_rule is not None else world_rule
        for name, value in (("start_pose", self.start_pose), ("target_rule", self.target_rule)):
            if value is None:
                raise ValueError(f"world {cfg.world!r} states no {name} (MJCF <custom> numerics "
                                 f"{', '.join(k for k in _WORLD_TASK_KEYS if name.split('_')[0] in k)}): "
                                 f"pass {name}= to jaxnav.make / NavConfig")
        self.robot = diffdrive.robot_geometry(self.mj_model)
        self.geoms = world.static_geoms(self.mj_model)
        self.lidar = lidar.Lidar(self.lidar_config, self.geoms, scan_height=float(self.robot.scan_offset[2]))
        rects, circles = footprint.obstacle_shapes(self.geoms, self.robot.height)
        self._rects, self._circles = jnp.asarray(rects, jnp.float32), jnp.asarray(circles, jnp.float32)
        # this process's device: with jax.distributed, jax.devices()[0] (mjx's default) may be another host's
        self._mjx_model = mjx.put_model(self.mj_model, device=jax.local_devices()[0])
        self._target_mocap = int(self.mj_model.body("target").mocapid[0])
        self._native = native.NativeStepper(self.mj_model, cfg.substeps, backend=cfg.native_backend) \
            if cfg.mode == "dynamic" and cfg.physics == "native" else None
        # the start pose is fixed, so the scan seen there is too: cast it once, not at every reset
        self._data0 = self._start_data()
        x0, y0, yaw0 = self.start_pose
        self._start_raw = np.asarray(jax.jit(self._raw_scan)(self._data0, jnp.float32(x0), jnp.float32(y0),
                                                             jnp.float32(yaw0)))
        self.random_starts = self._free_poses() if cfg.random_start_fraction > 0 else None

    # ------------------------------------------------------------------ brax API
    @property
    def observation_space(self) -> spaces.Box:
        return spaces.Box(-math.inf, math.inf, (self.lidar_config.num_beams + 4,))

    @property
    def angle_observations(self) -> tuple[int, ...]:
        """Observation entries that are angles in radians, wrapped to [-pi, pi) (the angle to the target)."""
        return (self.lidar_config.num_beams + 1,)

    @property
    def action_space(self) -> spaces.Box:
        # (angular, linear) in [-1, 1]; the linear command is one-sided (see the module docstring)
        return spaces.Box(-1.0, 1.0, (2,), one_sided=(1,))

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        return self.config.control_dt

    @property
    def episode_length(self) -> int:
        return int(self.config.episode_length)

    def reset(self, rng: jax.Array) -> State:
        cfg = self.config
        random_starts = self.random_starts is not None
        k_next, noise, uniform = _draws(rng, self.lidar_config.num_beams, self.lidar_config.noise_draw,
                                        6 if random_starts else 4)
        target = target_from_uniform(uniform, self.target_rule)
        data = self._data0.replace(mocap_pos=self._data0.mocap_pos.at[self._target_mocap, :2].set(target))
        x, y, yaw = (jnp.float32(v) for v in self.start_pose)
        raw = jnp.asarray(self._start_raw)
        if random_starts:
            poses, scans = (jnp.asarray(a) for a in self.random_starts)
            index = jnp.clip(jnp.floor(uniform[5] * poses.shape[0]).astype(jnp.int32), 0, poses.shape[0] - 1)
            use = uniform[4] < cfg.random_start_fraction
            x, y, yaw = (jnp.where(use, poses[index, k], v) for k, v in enumerate((x, y, yaw)))
            raw = jnp.where(use, scans[index], raw)
            data = data.replace(qpos=data.qpos.at[:3].set(jnp.stack([x, y, yaw])))
        ranges = self.lidar_config.finalize(raw, noise)
        distance, angle = target_geometry(x, y, yaw, target)
        zero = jnp.zeros(())
        obs = observation(ranges, distance, angle, zero, zero, self.lidar_config.range_max)
        info = {
            "target": target, "prev_distance": distance, "velocity": jnp.zeros(2), keys.RNG: k_next,
            "step_count": jnp.zeros((), jnp.int32), keys.TERMINATED: zero, keys.TRUNCATED: zero, "ranges": ranges,
        }
        metrics = {"crash": zero, "crash_lidar": zero, "crash_overlap": zero, "arrive": zero,
                   "distance": distance, "min_range": jnp.min(ranges)}
        return State(pipeline_state=data, obs=obs, reward=zero, done=zero, metrics=metrics, info=info)

    def step(self, state: State, action: jax.Array) -> State:
        cfg = self.config
        if jnp.shape(action)[-1:] != (2,):
            raise ValueError(f"action must have shape (2,) = (angular, linear) in [-1, 1], got {jnp.shape(action)}")
        info = state.info
        k_next, noise, uniform = _draws(info[keys.RNG], self.lidar_config.num_beams,
                                        self.lidar_config.noise_draw)
        linear, angular, sigmoid = action_to_command(action, cfg)
        linear = jnp.clip(linear, -self.robot.max_linear, self.robot.max_linear)
        angular = jnp.clip(angular, -self.robot.max_angular, self.robot.max_angular)
        velocity = self._accelerate(info["velocity"], linear, angular)
        data = state.pipeline_state
        if cfg.mode == "kinematic":
            data = self._move_kinematic(data, velocity)
        else:
            data = self._move_dynamic(data, velocity)
        x, y, yaw = self.base_pose(data)
        raw = self._raw_scan(data, x, y, yaw)
        ranges = self.lidar_config.finalize(raw, noise)
        target = info["target"]
        distance, angle = target_geometry(x, y, yaw, target)
        terms, crash_lidar, arrive = reward_terms(ranges, info["prev_distance"], distance, angular, sigmoid, cfg,
                                                  self.lidar_config.range_max)
        crash_overlap = footprint.overlaps(x, y, yaw, self.robot.footprint_center, self.robot.footprint_half,
                                           self._rects, self._circles)
        crash = {"lidar": crash_lidar, "overlap": crash_overlap, "either": crash_lidar | crash_overlap}[cfg.crash_source]
        if cfg.crash_source != "lidar":  # the collision penalty follows the chosen crash signal
            terms["collision"] = jnp.where(crash, cfg.crash_reward, jnp.where(
                jnp.min(ranges) < cfg.near_range, cfg.near_reward, 0.0))
        reward = sum(terms.values())
        terminated = (crash | arrive).astype(jnp.float32)
        obs = observation(ranges, distance, angle, velocity[0], velocity[1], self.lidar_config.range_max)
        if cfg.semantics == "trial":
            # the original loop: a crash puts the robot back at the start, an arrival moves the target
            new_target = jnp.where(arrive, target_from_uniform(uniform, self.target_rule), target)
            start = self._data0
            data = jax.tree.map(lambda s, d: jnp.where(crash, s, d), start, data)
            data = data.replace(mocap_pos=data.mocap_pos.at[self._target_mocap, :2].set(new_target))
            velocity = jnp.where(crash, jnp.zeros(2), velocity)
            x, y, yaw = self.base_pose(data)
            start_ranges = self.lidar_config.finalize(jnp.asarray(self._start_raw), noise)
            ranges = jnp.where(crash, start_ranges, ranges)
            target = new_target
            distance, angle = target_geometry(x, y, yaw, target)
            obs = observation(ranges, distance, angle, velocity[0], velocity[1], self.lidar_config.range_max)
            done = jnp.zeros(())
            if cfg.trial_bootstrap:
                terminated = jnp.zeros(())
        else:
            done = terminated
        new_info = dict(info, target=target, prev_distance=distance, velocity=velocity, step_count=info["step_count"] + 1,
                        ranges=ranges, **{keys.RNG: k_next, keys.TERMINATED: terminated, keys.TRUNCATED: jnp.zeros(())})
        metrics = dict(state.metrics, crash=crash.astype(jnp.float32), crash_lidar=crash_lidar.astype(jnp.float32),
                       crash_overlap=crash_overlap.astype(jnp.float32), arrive=arrive.astype(jnp.float32),
                       distance=distance, min_range=jnp.min(ranges))
        return state.replace(pipeline_state=data, obs=obs, reward=reward, done=done, metrics=metrics, info=new_info)

    # ------------------------------------------------------------------ helpers
    def forward(self, data):
        """MJX kinematics for `data`: in kinematic mode `step` writes only qpos, qvel, time and
        mocap_pos (what the task needs), so body and site poses are brought up to date on request."""
        return mjx.kinematics(self._mjx_model, data)

    def check_num_envs(self, num_envs: int) -> None:
        """ValueError for a batch this task cannot run in reasonable time (called by the wrappers)."""
        cfg = self.config
        if cfg.mode == "dynamic" and cfg.physics == "mjx" and int(num_envs) > MJX_DYNAMIC_MAX_ENVS:
            raise ValueError(
                f"dynamic TurtleBot with physics='mjx' at num_envs={num_envs}: refused (MJX contact physics on "
                f"a CPU slows down with the batch, and 4096 envs did not finish its first call in minutes); "
                f"use physics='native' (MuJoCo C through mujoco.rollout) or at most {MJX_DYNAMIC_MAX_ENVS} envs")

    def reset_fields(self):
        """Names of pipeline_state fields that `step` changes (all of them in MJX dynamic mode)."""
        if self.config.mode == "kinematic":
            return ("qpos", "qvel", "time", "mocap_pos")
        if self._native is not None:  # the C engine's own data never reaches the JAX side
            return ("qpos", "qvel", "act", "time", "ctrl", "mocap_pos", "userdata")
        return None

    def position(self, state):
        x, y, _ = self.base_pose(state.pipeline_state)
        return jnp.stack([x, y], -1)

    def target_position(self, state):
        return state.info["target"]

    def base_pose(self, data):
        """(x, y, yaw) of base_footprint."""
        if self.config.mode == "kinematic":
            return data.qpos[0], data.qpos[1], data.qpos[2]
        q = data.qpos[3:7]
        yaw = jnp.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
        return data.qpos[0], data.qpos[1], yaw

    def _raw_scan(self, data, x, y, yaw):
        off = self.robot.scan_offset
        if self.config.mode == "kinematic":
            c, s = jnp.cos(yaw), jnp.sin(yaw)
            return self.lidar.cast_planar(x + c * off[0] - s * off[1], y + s * off[0] + c * off[1], yaw)
        frame = _quat_to_mat(data.qpos[3:7])
        return self.lidar.cast_3d(data.qpos[:3] + frame @ jnp.asarray(off, jnp.float32), frame)

    def _accelerate(self, velocity, linear, angular):
        if self.config.wheel_acceleration is None:
            return jnp.stack([linear, angular])
        # the drive plugin ramps each wheel's speed at a bounded rate
        half = 0.5 * self.robot.wheel_separation
        wheels_now = jnp.stack([velocity[0] - half * velocity[1], velocity[0] + half * velocity[1]])
        wheels_cmd = jnp.stack([linear - half * angular, linear + half * angular])
        limit = self.config.wheel_acceleration * self.config.control_dt
        wheels = wheels_now + jnp.clip(wheels_cmd - wheels_now, -limit, limit)
        return jnp.stack([0.5 * (wheels[0] + wheels[1]), (wheels[1] - wheels[0]) / (2 * half)])

    def _move_kinematic(self, data, velocity):
        v, w = velocity[0], velocity[1]
        dt = self.config.control_dt
        x, y, yaw = data.qpos[0], data.qpos[1], data.qpos[2]
        # exact arc for constant (v, w): chord v*dt*sinc(w*dt/2) along the mid-step heading
        half = 0.5 * w * dt
        chord = v * dt * jnp.sinc(half / jnp.pi)
        mid = yaw + half
        qpos = jnp.stack([x + chord * jnp.cos(mid), y + chord * jnp.sin(mid), wrap_angle(yaw + w * dt)])
        qvel = jnp.stack([v * jnp.cos(yaw + 2 * half), v * jnp.sin(yaw + 2 * half), w])
        return data.replace(qpos=qpos, qvel=qvel, time=data.time + dt)

    def _move_dynamic(self, data, velocity):
        half = 0.5 * self.robot.wheel_separation
        r = self.robot.wheel_radius
        ctrl = jnp.stack([velocity[0] - half * velocity[1], velocity[0] + half * velocity[1]]) / r
        data = data.replace(ctrl=ctrl)
        if self._native is not None:
            return self._native.advance(data, ctrl)  # userdata: the exact float64 state (jaxnav.sim.native)
        return jax.lax.fori_loop(0, self.config.substeps, lambda _, d: mjx.step(self._mjx_model, d), data)

    def _free_poses(self, count: int = 2048, seed: int = 0):
        """(poses [count, 3], raw scans [count, beams]) of random free poses for `random_start_fraction`:
        uniform in the box of `random_start_region` (fixed seed: the same table every time), kept
        where the footprint grown by `random_start_clearance` touches nothing and every beam reads
        beyond near_range (so a start is neither a crash nor penalised)."""
        cfg, rule = self.config, self.target_rule
        xs = [self.start_pose[0]] + [c + h * rule.size[0] / 2 for c in rule.x_centres for h in (-1, 1)]
        ys = [self.start_pose[1]] + [c + h * rule.size[1] / 2 for c in rule.y_centres for h in (-1, 1)]
        if cfg.random_start_region == "world":  # also every obstacle's extent (e.g. side corridors)
            rects, circles = np.asarray(self._rects), np.asarray(self._circles)
            cx, cy, c, s_, hx, hy = (rects[:, k] for k in range(6))
            ex, ey = np.abs(c) * hx + np.abs(s_) * hy, np.abs(s_) * hx + np.abs(c) * hy
            xs += list(cx - ex) + list(cx + ex) + list(circles[:, 0] - circles[:, 2]) + list(circles[:, 0] + circles[:, 2])
            ys += list(cy - ey) + list(cy + ey) + list(circles[:, 1] - circles[:, 2]) + list(circles[:, 1] + circles[:, 2])
        rng = np.random.default_rng(seed)
        cand = np.stack([rng.uniform(min(xs), max(xs), 8 * count), rng.uniform(min(ys), max(ys), 8 * count),
                         rng.uniform(-np.pi, np.pi, 8 * count)], -1).astype(np.float32)
        half = jnp.asarray(self.robot.footprint_half, jnp.float32) + cfg.random_start_clearance

        @jax.jit
        @jax.vmap
        def check(pose):
            x, y, yaw = pose[0], pose[1], pose[2]
            hit = footprint.overlaps(x, y, yaw, self.robot.footprint_center, half, self._rects, self._circles)
            raw = self._raw_scan(self._data0, x, y, yaw)  # kinematic: the planar cast reads only the pose
            return ~hit & (jnp.min(raw) > cfg.near_range), raw

        ok, raw = (np.asarray(a) for a in check(jnp.asarray(cand)))
        if ok.sum() < count:
            raise ValueError(f"random_start_fraction: only {int(ok.sum())} of {len(cand)} random poses in x "
                             f"[{min(xs):.1f}, {max(xs):.1f}], y [{min(ys):.1f}, {max(ys):.1f}] are free; "
                             f"lower random_start_clearance")
        keep = np.flatnonzero(ok)[:count]
        return cand[keep], raw[keep]

    def _start_data(self):
        x, y, yaw = self.start_pose
        d = mujoco.MjData(self.mj_model)
        if self.config.mode == "kinematic":
            d.qpos[:3] = [x, y, yaw]
        else:
            d.qpos[:3] = [x, y, 0.0]
            d.qpos[3:7] = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
        mujoco.mj_forward(self.mj_model, d)
        data = mjx.put_data(self.mj_model, d, device=jax.local_devices()[0])
        data = jax.tree.map(lambda a: a.astype(jnp.float32) if a.dtype == jnp.float64 else a, data)
        return data if self._native is None else self._native.attach(data, d)

    def world_outline(self, ax) -> bool:
        """Draw the obstacles top-down on a matplotlib axis."""
        footprint.draw_world(ax, self.geoms)
        return True
