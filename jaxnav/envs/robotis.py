"""The ROBOTIS TurtleBot3 DQN stages (robotis_dqn.md): `robotis-stage1` .. `robotis-stage4`, burger.

World: `models/worlds/robotis_stage<N>.xml` (walls, static cylinders, moving cylinders as mocap
bodies; the task data in `<custom>`: start pose, goal rules, rewards, obstacle motion).

State (26 values in stage 1, 28 in stages 2-4), the original's `getState`::

    [0:24]  lidar ranges in metres, 24 beams over 360 deg starting straight ahead (3.5 = no return)
    [24]    heading to the goal, wrap(atan2(goal - pos) - yaw), rounded to 0.01 rad
    [25]    distance to the goal, rounded to 0.01 m
    [26]    (stages 2-4) the minimum range, rounded to 0.01
    [27]    (stages 2-4) its beam index

Action: `Discrete(5)`, angular velocity ((5 - 1) / 2 - a) * 1.5 * 0.5 = {1.5, 0.75, 0, -0.75,
-1.5} rad/s with the linear velocity fixed at 0.15 m/s, held for one 5 Hz scan (0.2 s). The
robot moves kinematically along the exact arc.

Reward for action a (heading, distance: the rounded state values)::

    angle = -pi/4 + heading + pi/8 * a + pi/2
    yaw   = 1 - 4 * |0.5 - frac(0.25 + ((0.5 * angle) mod 2 pi) / pi)|
    r     = round(yaw * 5, 2) * 2 ** (distance / goal_distance_at_respawn)   (+ near_reward where min range < near_range, stage 4)

A collision (0.13 > min range) gives collision_reward (-200 in stage 1, -150 in 2-3, -500 in
4) and ends the episode (terminated); reaching the goal (distance < 0.2 m) gives goal_reward
(+200, 1000 in stage 4), respawns the goal and the episode goes on; 500 steps end it as a
truncation (the training wrapper's time limit). Outcomes: success (metric `goal`), collision
(`crash`), otherwise timeout; a training episode can hold many goals (`success_events`).

Goal respawn: stages 1-3 draw x, y from randrange(-12, 13) / 10, rejecting spots within 0.4
(per axis) of the cylinder spots or of (0, 0), or within 1 m (both axes) of the last goal:
here a uniform pick among the grid points the rules leave, which is what rejection sampling
draws. Stage 4 picks one of its 13 goals, never the last one again.

Moving obstacles: stage 3's four cylinders rotate rigidly about the origin at 0.5 rad/s;
stage 4's two cylinders follow their looping waypoint legs, one (dx, dy) per 0.1 s of
simulated time (the original scripts tick per model-states message plus a 0.1 s sleep: their
wall rate is approximate). The lidar sees them at this step's poses.

Differences from the original, on purpose: each episode (every reset, including auto-resets)
starts the robot at the start pose and draws a fresh goal by the respawn rule (the original
keeps its goal across a collision reset; its very first goal is (0.6, 0), `first_goal=True`
starts every episode there); after a goal the observation already points at the new goal
(the original returns the old goal's state once); moving obstacles restart with each episode.
"""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import State

from jaxnav import spaces
from jaxnav.envs import keys
from jaxnav.envs.base import JaxnavEnv, TaskOutcomes
from jaxnav.envs.nav import _draws, wrap_angle
from jaxnav.sim import diffdrive, footprint, lidar, world

STAGES = (1, 2, 3, 4)
# the stages whose world turns its cylinders about the origin (its `obstacle_rotation` numeric; a test
# keeps this in step with the worlds), so a config can refuse a speed for the others before any build
ROTATING_STAGES = (3,)
OUTCOMES = TaskOutcomes(events=(("success", "goal"), ("collision", "crash")), otherwise="timeout", goal="success")


@dataclasses.dataclass(frozen=True)
class RobotisConfig:
    stage: int = 1
    world: str | None = None              # None: models/worlds/robotis_stage<stage>.xml
    episode_length: int = 500
    control_dt: float = 0.2               # one 5 Hz scan per step
    linear_velocity: float = 0.15
    max_angular: float = 1.5
    num_actions: int = 5
    collision_range: float = 0.13
    goal_range: float = 0.2
    noise_sigma: float = 0.01             # lidar range noise (m)
    first_goal: bool = False              # True: every episode starts with the first goal (0.6, 0)
    obstacle_rotation: float | None = None  # rad/s of a rotating stage's cylinders (None: the world's, stage 3: 0.5)

    def __post_init__(self):
        if self.stage not in STAGES:
            raise ValueError(f"stage={self.stage!r} is not valid: use one of {list(STAGES)}")
        if self.episode_length < 1 or self.num_actions < 2:
            raise ValueError("episode_length must be >= 1 and num_actions >= 2")
        for name in ("control_dt", "linear_velocity", "max_angular", "collision_range", "goal_range"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.noise_sigma < 0:
            raise ValueError(f"noise_sigma must be >= 0, got {self.noise_sigma}")
        problem = obstacle_rotation_problem(self.stage, self.obstacle_rotation, self.world is not None)
        if problem:
            raise ValueError(f"obstacle_rotation={self.obstacle_rotation}: {problem}")


def obstacle_rotation_problem(stage: int, rotation: float | None, own_world: bool = False) -> str | None:
    """Why `obstacle_rotation` cannot be `rotation` for `stage` (None: it can). Phrased without the
    field's name, so RobotisConfig and the CLIs' --obstacle-rotation each put their own name before it.
    With its own world (`own_world`) the stage check waits for the build, which reads the world's numerics."""
    if rotation is None:
        return None
    if rotation < 0:
        return "must be >= 0 rad/s"
    if not own_world and stage not in ROTATING_STAGES:
        return (f"stage {stage}'s obstacles do not rotate (only stage "
                f"{' / '.join(map(str, ROTATING_STAGES))}'s do)")
    return None


def yaw_reward(heading, num_actions: int = 5):
    """The original's yaw_reward list, one value per action [..., num_actions]."""
    i = jnp.arange(num_actions, dtype=jnp.float32)
    angle = -jnp.pi / 4 + heading[..., None] + jnp.pi / 8 * i + jnp.pi / 2
    x = 0.25 + jnp.mod(0.5 * angle, 2 * jnp.pi) / jnp.pi
    return 1.0 - 4.0 * jnp.abs(0.5 - (x - jnp.floor(x)))


def round2(x):
    return jnp.round(x * 100.0) / 100.0


def shaped_reward(heading, distance, goal_distance, action, num_actions: int = 5):
    """round(yaw[a] * 5, 2) * 2 ** (distance / goal_distance) (rounded heading and distance)."""
    yaw = jnp.take_along_axis(yaw_reward(heading, num_actions), jnp.asarray(action)[..., None], -1)[..., 0]
    return round2(yaw * 5.0) * 2.0 ** (distance / goal_distance)


def angular_velocity(action, cfg: RobotisConfig):
    return ((cfg.num_actions - 1) / 2 - action) * cfg.max_angular * 0.5


class RobotisEnv(JaxnavEnv):
    """One burger in a ROBOTIS stage. Pure `reset` / `step`; `pipeline_state` is None (a
    kinematic pose in `info`); `mj_model` is the composed world for oracles and renderers."""

    outcomes = OUTCOMES

    def __init__(self, config: RobotisConfig | None = None):
        self.config = cfg = config if config is not None else RobotisConfig()
        self.mj_model = diffdrive.compose_model(cfg.world or f"robotis_stage{cfg.stage}", "burger", "kinematic")
        m = self.mj_model
        have = {m.numeric(i).name: np.asarray(m.numeric(i).data, np.float64) for i in range(m.nnumeric)}
        self.task = have
        self.start_pose = tuple(float(v) for v in have["start_pose"])
        self.state_size = int(have["state_size"][0])
        self.collision_reward = float(have["collision_reward"][0])
        self.goal_reward = float(have["goal_reward"][0])
        self.near_reward = float(have["near_reward"][0])
        self.near_range = float(have["near_range"][0])
        self.robot = diffdrive.robot_geometry(m)
        self.lidar_config = dataclasses.replace(lidar.ROBOTIS, noise_sigma=cfg.noise_sigma)
        self.geoms = world.static_geoms(m)
        scan_z = float(self.robot.scan_offset[2])
        self.lidar = lidar.Lidar(self.lidar_config, self.geoms, scan_height=scan_z)
        # goal candidates: the stage 1-3 grid or the stage 4 list
        if "goal_list_x" in have:
            self._goals = np.stack([have["goal_list_x"], have["goal_list_y"]], -1)
            self._last_margin = None
        else:
            lo, hi, step = have["goal_grid"]
            g = np.round(np.arange(lo, hi + step / 2, step), 6)
            xx, yy = np.meshgrid(g, g, indexing="ij")
            cand = np.stack([xx.ravel(), yy.ravel()], -1)
            excl = have["goal_exclude"].reshape(-1, 2)
            margin = float(have["goal_exclude_margin"][0])
            bad = np.any(np.all(np.abs(cand[:, None] - excl[None]) <= margin + 1e-9, -1), -1)
            self._goals = cand[~bad]
            self._last_margin = float(have["goal_last_margin"][0])
        self._first_goal = np.asarray(have["first_goal"], np.float32)
        # moving obstacles: mocap cylinders cut by the scan plane
        movers = []
        for b in range(m.nbody):
            if m.body_mocapid[b] < 0 or m.body(b).name == "target":
                continue
            g = int(m.body_geomadr[b])
            if int(m.geom_type[g]) != lidar.CYLINDER:
                raise ValueError(f"moving obstacle {m.body(b).name!r} must be a cylinder")
            r, h = m.geom_size[g, :2]
            if abs(scan_z - m.body_pos[b, 2]) > h:
                raise ValueError(f"moving obstacle {m.body(b).name!r} does not reach the scan plane")
            movers.append((m.body(b).name, int(m.body_mocapid[b]), m.body_pos[b, :2].copy(), float(r)))
        self.movers = movers
        self._mover_xy0 = np.array([p for _, _, p, _ in movers], np.float32).reshape(-1, 2)
        self._mover_r2 = np.array([r * r for *_, r in movers], np.float32)
        self._rotation = float(have["obstacle_rotation"][0]) if "obstacle_rotation" in have else 0.0
        if cfg.obstacle_rotation is not None:
            if "obstacle_rotation" not in have:
                raise ValueError(f"obstacle_rotation={cfg.obstacle_rotation}: this world's obstacles do not rotate "
                                 f"(it has no obstacle_rotation numeric)")
            self._rotation = float(cfg.obstacle_rotation)
        legs = [have.get(f"{name}_legs") for name, *_ in movers]
        self._legs = None
        if any(leg is not None for leg in legs):
            if any(leg is None for leg in legs):
                raise ValueError("every moving obstacle needs its <name>_legs numeric, or none does")
            n = max(len(leg) // 4 for leg in legs)
            arr = np.zeros((len(legs), n, 4), np.float32)
            counts = []
            for i, leg in enumerate(legs):
                leg = leg.reshape(-1, 4)
                arr[i, :len(leg)] = leg
                counts.append(len(leg))
            self._legs, self._leg_counts = arr, np.array(counts, np.int32)
            self._ticks = int(round(cfg.control_dt / float(have["obstacle_tick"][0])))
        self._start_raw = None

    # ------------------------------------------------------------------ spaces
    observation_space = property(lambda self: spaces.Box(-math.inf, math.inf, (self.state_size,)))
    action_space = property(lambda self: spaces.Discrete(self.config.num_actions))
    dt = property(lambda self: self.config.control_dt)
    episode_length = property(lambda self: int(self.config.episode_length))

    # ------------------------------------------------------------------ pieces
    def obstacles_at(self, info):
        """(M, 2) positions of the moving obstacles in this state."""
        return info["movers"]

    @property
    def goal_candidates(self) -> np.ndarray:
        """(G, 2) the goal respawn candidates (the stage 1-3 grid less its exclusions, or the stage 4
        list); missions draw their goals uniformly from these."""
        return self._goals.copy()

    @property
    def obstacle_rotation(self) -> float:
        """The moving cylinders' speed about the origin in rad/s (stage 3; 0: nothing rotates)."""
        return self._rotation

    def move_obstacles(self, movers, legs_idx, t):
        """The moving obstacles' (M, 2) positions and leg indices at time t (s) from those at the
        previous step: stage 3 rotates about the origin, stage 4 walks its legs; static otherwise."""
        if self._rotation:
            a = self._rotation * t
            c, s = jnp.cos(a), jnp.sin(a)
            xy0 = jnp.asarray(self._mover_xy0)
            return jnp.stack([c * xy0[:, 0] - s * xy0[:, 1], s * xy0[:, 0] + c * xy0[:, 1]], -1), legs_idx
        if self._legs is None:
            return movers, legs_idx
        legs, counts = jnp.asarray(self._legs), jnp.asarray(self._leg_counts)
        rows = jnp.arange(legs.shape[0])
        for _ in range(self._ticks):
            leg = legs[rows, legs_idx]                        # (M, 4): dx, dy, x, y
            movers = movers + leg[:, :2]
            there = jnp.all(jnp.abs(movers - leg[:, 2:]) < 0.05, -1)
            legs_idx = jnp.where(there, (legs_idx + 1) % counts, legs_idx)
        return movers, legs_idx

    def _circles(self, movers):
        if not self.movers:
            return None
        return jnp.concatenate([movers, jnp.asarray(self._mover_r2)[:, None]], -1)

    def scan(self, x, y, yaw, movers, noise=None):
        """Lidar ranges (m) from the burger at base pose (x, y, yaw) with the obstacles at `movers`."""
        off = self.robot.scan_offset
        c, s = jnp.cos(yaw), jnp.sin(yaw)
        raw = self.lidar.cast_planar(x + c * off[0] - s * off[1], y + s * off[0] + c * off[1], yaw,
                                     self._circles(movers))
        return self.lidar_config.finalize(raw, noise)

    def _pick_goal(self, u, last):
        goals = jnp.asarray(self._goals, jnp.float32)
        if self._last_margin is None:   # stage 4: any list entry but the last one
            ok = jnp.any(jnp.abs(goals - last) > 1e-6, -1)
        else:
            ok = ~jnp.all(jnp.abs(goals - last) < self._last_margin, -1)
        # the k-th allowed candidate, k uniform: what rejection sampling draws
        k = jnp.floor(u * jnp.sum(ok)).astype(jnp.int32)
        idx = jnp.argmax(jnp.cumsum(ok) > k)
        return goals[idx]

    def _observe(self, ranges, x, y, yaw, goal):
        heading = round2(wrap_angle(jnp.arctan2(goal[1] - y, goal[0] - x) - yaw))
        distance = round2(jnp.hypot(goal[0] - x, goal[1] - y))
        parts = [ranges, heading[None], distance[None]]
        if self.state_size == 28:
            parts += [round2(jnp.min(ranges))[None], jnp.argmin(ranges).astype(jnp.float32)[None]]
        return jnp.concatenate(parts), heading, distance

    # ------------------------------------------------------------------ brax API
    def reset(self, rng) -> State:
        k_next, noise, u = _draws(rng, self.lidar_config.num_beams)
        x, y, yaw = (jnp.float32(v) for v in self.start_pose)
        far = jnp.full((2,), 1e3, jnp.float32)
        goal = jnp.asarray(self._first_goal) if self.config.first_goal else self._pick_goal(u[0], far)
        movers = jnp.asarray(self._mover_xy0)
        legs_idx = jnp.zeros((len(self.movers),), jnp.int32)
        ranges = self.scan(x, y, yaw, movers, noise)
        obs, heading, distance = self._observe(ranges, x, y, yaw, goal)
        zero = jnp.zeros(())
        info = {"pose": jnp.stack([x, y, yaw]), "goal": goal, "goal_distance": jnp.maximum(distance, 0.01),
                "movers": movers, "legs": legs_idx, "time": zero, "step_count": jnp.zeros((), jnp.int32),
                keys.RNG: k_next, keys.TERMINATED: zero, keys.TRUNCATED: zero}
        metrics = {"goal": zero, "crash": zero, "distance": distance, "min_range": jnp.min(ranges)}
        return State(pipeline_state=None, obs=obs, reward=zero, done=zero, metrics=metrics, info=info)

    def step(self, state: State, action) -> State:
        cfg, info = self.config, state.info
        k_next, noise, u = _draws(info[keys.RNG], self.lidar_config.num_beams)
        action = jnp.asarray(action, jnp.int32)
        v, w = jnp.float32(cfg.linear_velocity), angular_velocity(action, cfg).astype(jnp.float32)
        x, y, yaw = info["pose"][0], info["pose"][1], info["pose"][2]
        dt = cfg.control_dt
        half = 0.5 * w * dt
        chord = v * dt * jnp.sinc(half / jnp.pi)
        x, y, yaw = x + chord * jnp.cos(yaw + half), y + chord * jnp.sin(yaw + half), wrap_angle(yaw + w * dt)
        t = info["time"] + dt
        movers, legs_idx = self.move_obstacles(info["movers"], info["legs"], t)
        ranges = self.scan(x, y, yaw, movers, noise)
        goal = info["goal"]
        _, heading, distance = self._observe(ranges, x, y, yaw, goal)
        min_range = jnp.min(ranges)
        crash = min_range < cfg.collision_range
        reached = distance < cfg.goal_range
        reward = shaped_reward(heading, distance, info["goal_distance"], action, cfg.num_actions)
        reward = reward + jnp.where(round2(min_range) < self.near_range, self.near_reward, 0.0)
        reward = jnp.where(reached, self.goal_reward, jnp.where(crash, self.collision_reward, reward))
        new_goal = jnp.where(reached, self._pick_goal(u[0], goal), goal)
        obs, _, new_distance = self._observe(ranges, x, y, yaw, new_goal)
        goal_distance = jnp.where(reached, jnp.maximum(new_distance, 0.01), info["goal_distance"])
        terminated = crash.astype(jnp.float32)
        new_info = dict(info, pose=jnp.stack([x, y, yaw]), goal=new_goal, goal_distance=goal_distance, movers=movers,
                        legs=legs_idx, time=t, step_count=info["step_count"] + 1,
                        **{keys.RNG: k_next, keys.TERMINATED: terminated, keys.TRUNCATED: jnp.zeros(())})
        metrics = {"goal": reached.astype(jnp.float32), "crash": terminated, "distance": distance, "min_range": min_range}
        return state.replace(obs=obs, reward=reward.astype(jnp.float32), done=terminated, metrics=metrics,
                             info=new_info)

    # ------------------------------------------------------------------ evaluation, plots
    def position(self, state):
        return state.info["pose"][:2]

    def target_position(self, state):
        return state.info["goal"]

    def world_outline(self, ax) -> bool:
        footprint.draw_world(ax, self.geoms)
        for _, _, (x, y), r in self.movers:
            ax.add_patch(__import__("matplotlib").patches.Circle((x, y), r, fill=False, ls="--", color="0.4"))
        return True


def make_stage(config: RobotisConfig) -> RobotisEnv:
    return RobotisEnv(config)


def mj_ray_oracle(env: RobotisEnv, x: float, y: float, yaw: float, movers) -> np.ndarray:
    """The same scan through CPU MuJoCo: the robot's planar joints and the mocap bodies set, mj_ray cast."""
    m = env.mj_model
    d = mujoco.MjData(m)
    d.qpos[:3] = [x, y, yaw]
    for (name, mocap, _, _), (mx, my) in zip(env.movers, np.asarray(movers)):
        d.mocap_pos[mocap, :2] = [mx, my]
        d.mocap_pos[mocap, 2] = m.body(name).pos[2]
    mujoco.mj_forward(m, d)
    return lidar.mj_ray_scan(m, d, "base_scan", env.lidar_config)
