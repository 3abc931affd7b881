"""The reward-shaping study's task (reward_shaping.md): `reward-shaping`, a Kobuki-like
differential drive driving from (0, 0) to (5.5, 5.5), optionally past a box at (-1, 0.2).

Observation: the (x, y) of the gyro link, (0.056, 0.062) from the base centre in the base
frame, declared Box(-10, 10) as the original; the heading is not observed (as the study).

Action: `Discrete(9)` for MultiDiscrete([3, 3]): index i = 3 * l + r, each wheel
l, r in {0: forward, 1: stop, 2: backward} = (+1, 0, -1) x 20 rad/s; Kobuki wheels radius
0.035 m, separation 0.230 m (both forward: 0.7 m/s; opposite: 6.09 rad/s).

Motion: the wheels' speeds are applied exactly (kinematic, no wheel dynamics). The original
steps PyBullet once (1/240 s) per action; here an action is held for `physics_steps` = 24 of
those steps (0.1 s, integrated as one exact arc) so an episode has ~100 decisions rather
than ~2700: a documented change, `physics_steps=1` gives the original's step.

The box (half extents 0.3 m) blocks: a move that would bring the base's circle (radius
0.175 m, the Kobuki's) into it keeps the old position (the turn still happens) and raises
the `collision` metric; it does not end the episode.

Episode: ends on reaching the target (gyro within `arrive_radius` = 0.3 m: success), on
leaving the declared [-10, 10]^2 box (terminal), or at `episode_length` = 400 steps (40 s,
about 3.6 times the straight-line time; a truncation). The original's cap was effectively
unbounded (10M steps).

Rewards (`reward=`):
* ``"negative"`` (the study's): -||pos - target||^2 every step, and -100 at the end of an
  episode that does not reach the target (out of bounds, or the time limit).
* ``"positive"`` (ours; the study's formula is not published): progress-based,
  `progress_scale` (10) x (previous distance - distance) every step, +100 on reaching the
  target, -100 at an end without reaching it.
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from brax.envs.base import State, Wrapper

from jaxnav import spaces
from jaxnav.envs import keys
from jaxnav.envs.base import JaxnavEnv, TaskOutcomes
from jaxnav.envs.nav import wrap_angle

REWARDS = ("negative", "positive")
OUTCOMES = TaskOutcomes(events=(("success", "arrive"), ("out_of_bounds", "out")), otherwise="timeout",
                        goal="success")
WHEELS = ((1, 1), (1, 0), (1, -1), (0, 1), (0, 0), (0, -1), (-1, 1), (-1, 0), (-1, -1))  # (left, right) per index


@dataclasses.dataclass(frozen=True)
class RewardShapingConfig:
    reward: str = "negative"
    obstacle: bool = False
    start: tuple[float, float] = (0.0, 0.0)
    start_yaw: float = 0.0
    target: tuple[float, float] = (5.5, 5.5)
    box_center: tuple[float, float] = (-1.0, 0.2)
    box_half: float = 0.3
    robot_radius: float = 0.175
    gyro_offset: tuple[float, float] = (0.056, 0.062)
    wheel_speed: float = 20.0              # rad/s
    wheel_radius: float = 0.035
    wheel_separation: float = 0.230
    physics_dt: float = 1.0 / 240.0
    physics_steps: int = 24                # physics steps per action (0.1 s)
    episode_length: int = 400
    arrive_radius: float = 0.3
    bound: float = 10.0
    end_penalty: float = -100.0
    goal_reward: float = 100.0             # "positive" only
    progress_scale: float = 10.0           # "positive": reward per metre of progress
    observe_heading: bool = False          # True: obs (x, y, cos yaw, sin yaw) (not the study's)

    def __post_init__(self):
        if self.reward not in REWARDS:
            raise ValueError(f"reward={self.reward!r} is not valid: use one of {list(REWARDS)}")
        for name in ("physics_steps", "episode_length"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("wheel_speed", "wheel_radius", "wheel_separation", "physics_dt", "arrive_radius", "bound"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")


def wheel_speeds(action, cfg: RewardShapingConfig):
    """Discrete index -> (left, right) wheel speeds in rad/s."""
    table = jnp.asarray(WHEELS, jnp.float32) * cfg.wheel_speed
    return table[action]


def reward_terms(distance, prev_distance, arrived, failed_end, cfg: RewardShapingConfig) -> dict:
    """The reward, term by term (see the module docstring)."""
    if cfg.reward == "negative":
        return {"distance": -distance ** 2, "end": jnp.where(failed_end, cfg.end_penalty, 0.0)}
    return {"progress": cfg.progress_scale * (prev_distance - distance),
            "goal": jnp.where(arrived, cfg.goal_reward, 0.0), "end": jnp.where(failed_end, cfg.end_penalty, 0.0)}


class RewardShapingEnv(JaxnavEnv):
    outcomes = OUTCOMES

    def __init__(self, config: RewardShapingConfig | None = None):
        self.config = config if config is not None else RewardShapingConfig()

    observation_space = property(lambda self: spaces.Box(-self.config.bound, self.config.bound,
                                                         (4 if self.config.observe_heading else 2,)))
    action_space = property(lambda self: spaces.Discrete(9))
    dt = property(lambda self: self.config.physics_dt * self.config.physics_steps)
    episode_length = property(lambda self: int(self.config.episode_length))

    def gyro(self, pose):
        ox, oy = self.config.gyro_offset
        c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
        return jnp.stack([pose[0] + c * ox - s * oy, pose[1] + s * ox + c * oy])

    def _blocked(self, x, y):
        if not self.config.obstacle:
            return jnp.asarray(False)
        cfg = self.config
        dx = jnp.maximum(jnp.abs(x - cfg.box_center[0]) - cfg.box_half, 0.0)
        dy = jnp.maximum(jnp.abs(y - cfg.box_center[1]) - cfg.box_half, 0.0)
        return dx * dx + dy * dy < cfg.robot_radius ** 2

    def reset(self, rng) -> State:
        cfg = self.config
        pose = jnp.array([cfg.start[0], cfg.start[1], cfg.start_yaw], jnp.float32)
        pos = self.gyro(pose)
        distance = jnp.linalg.norm(pos - jnp.asarray(cfg.target, jnp.float32))
        zero = jnp.zeros(())
        info = {"pose": pose, "distance": distance, "initial_distance": distance,
                "steps": jnp.zeros((), jnp.int32), keys.RNG: rng, keys.TERMINATED: zero, keys.TRUNCATED: zero}
        metrics = {"arrive": zero, "out": zero, "collision": zero, "distance": distance}
        return State(None, self._obs(pos, pose), zero, zero, metrics, info)

    def _obs(self, pos, pose):
        obs = jnp.clip(pos, -self.config.bound, self.config.bound)
        if self.config.observe_heading:
            obs = jnp.concatenate([obs, jnp.stack([jnp.cos(pose[2]), jnp.sin(pose[2])])])
        return obs

    def step(self, state: State, action) -> State:
        cfg, info = self.config, state.info
        wl, wr = wheel_speeds(jnp.asarray(action, jnp.int32), cfg)
        v = cfg.wheel_radius * (wl + wr) / 2
        w = cfg.wheel_radius * (wr - wl) / cfg.wheel_separation
        dt = cfg.physics_dt * cfg.physics_steps
        x, y, yaw = info["pose"][0], info["pose"][1], info["pose"][2]
        half = 0.5 * w * dt
        chord = v * dt * jnp.sinc(half / jnp.pi)
        nx, ny = x + chord * jnp.cos(yaw + half), y + chord * jnp.sin(yaw + half)
        blocked = self._blocked(nx, ny)
        nx, ny = jnp.where(blocked, x, nx), jnp.where(blocked, y, ny)
        pose = jnp.stack([nx, ny, wrap_angle(yaw + w * dt)])
        pos = self.gyro(pose)
        distance = jnp.linalg.norm(pos - jnp.asarray(cfg.target, jnp.float32))
        arrived = distance < cfg.arrive_radius
        out = jnp.any(jnp.abs(pos) > cfg.bound)
        steps = info["steps"] + 1
        # the step the training wrapper's time limit will end (the env counts the same steps)
        last = steps >= cfg.episode_length
        failed_end = (out | last) & ~arrived
        terms = reward_terms(distance, info["distance"], arrived, failed_end, cfg)
        terminated = (arrived | out).astype(jnp.float32)
        new_info = dict(info, pose=pose, distance=distance, steps=steps,
                        **{keys.TERMINATED: terminated, keys.TRUNCATED: jnp.zeros(())})
        metrics = {"arrive": arrived.astype(jnp.float32), "out": out.astype(jnp.float32),
                   "collision": blocked.astype(jnp.float32), "distance": distance}
        return state.replace(obs=self._obs(pos, pose), reward=sum(terms.values()).astype(jnp.float32),
                             done=terminated, metrics=metrics, info=new_info)

    def position(self, state):
        return state.info["pose"][:2]

    def target_position(self, state):
        return jnp.asarray(self.config.target, jnp.float32)

    def world_outline(self, ax) -> bool:
        import matplotlib.patches as mp
        cfg = self.config
        if cfg.obstacle:
            ax.add_patch(mp.Rectangle((cfg.box_center[0] - cfg.box_half, cfg.box_center[1] - cfg.box_half),
                                      2 * cfg.box_half, 2 * cfg.box_half, color="0.5"))
        ax.add_patch(mp.Circle(cfg.target, cfg.arrive_radius, fill=False, color="tab:green"))
        return True


class StayValueShaping(Wrapper):
    """Potential-based shaping for the learner (Ng, Harada & Russell 1999) with the potential
    Phi(s) = -d(s)^2 / (1 - gamma): the discounted return of never moving again under the negative
    reward. Each step's reward becomes r + gamma (1 - terminated) Phi(s') - Phi(s), so along any
    episode the shaped return is the study's return minus Phi(start) (a constant): every policy keeps
    its rank and Q'(s, a) = Q(s, a) - Phi(s) has the same argmax in every state (a terminal state's
    potential is 0, as the theorem needs; a truncation bootstraps Q'(s'), consistent with it).
    Equivalently (Wiewiora 2003) it starts the learner's Q at "the value of staying put" rather than 0.

    Why: the study's -d^2 per step makes Q(s, .) of order -d^2 / (1 - gamma) (thousands far from
    the target) while the actions differ by a few units near it; shaped, the per-step reward is
    (d^2 - d'^2) / (1 - gamma), the progress on d^2, and Q' is of order one near the target. The
    env and its reward stay the study's: the wrapper is the learner's recipe, applied to training
    only (the evaluation drives the unshaped env). `gamma` must be the agent's discount. d is the
    env's own `info['distance']` (the square root of minus the reward's distance term).
    """

    def __init__(self, env, gamma: float, scale: float = 1.0):
        super().__init__(env)
        if not 0 < float(gamma) < 1:
            raise ValueError(f"gamma must be in (0, 1), got {gamma}")
        self.gamma, self.scale = float(gamma), float(scale)

    def potential(self, state):
        return -self.scale * state.info["distance"] ** 2 / (1.0 - self.gamma)

    def step(self, state, action):
        nstate = self.env.step(state, action)
        terminated = nstate.info[keys.TERMINATED]
        shaped = self.gamma * (1.0 - terminated) * self.potential(nstate) - self.potential(state)
        return nstate.replace(reward=(nstate.reward + shaped).astype(jnp.float32))


def accuracy(final_distance, initial_distance, radius: float = 0.3) -> dict:
    """The two accuracies the README defines: mean of 1 - final / initial distance, and the
    share of episodes ending within `radius` of the target; `per_episode`: each 1 - final / initial."""
    import numpy as np
    f, i = np.asarray(final_distance, float), np.asarray(initial_distance, float)
    per_episode = 1.0 - f / i
    return {"accuracy": float(np.mean(per_episode)), "within_radius": float(np.mean(f < radius)),
            "per_episode": [float(x) for x in per_episode]}


__all__ = ["RewardShapingConfig", "RewardShapingEnv", "StayValueShaping", "reward_terms", "wheel_speeds", "accuracy"]
