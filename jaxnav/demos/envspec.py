"""What loading and recording need from an env, taken from the env itself.

The observation, the action mapping and the reward are the env's own functions
from :mod:`jaxnav.envs.nav`, evaluated on NumPy batches, so relabelled
demonstrations cannot drift from what the env computes.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np


def unwrap(env):
    """The NavEnv under any brax wrappers (they keep the inner env as ``.env``)."""
    seen = env
    for _ in range(32):
        if hasattr(seen, "config") and hasattr(seen, "lidar_config"):
            return seen
        if not hasattr(seen, "env"):
            break
        seen = seen.env
    raise TypeError(f"{type(env).__name__} is not a jaxnav navigation env (no config/lidar_config); "
                    f"demonstrations need one, e.g. jaxnav.make('corridor')")


@dataclass(frozen=True)
class EnvSpec:
    name: str
    env: Any                     # the unwrapped NavEnv
    angles: np.ndarray           # (B,) beam angles, robot frame, beam order
    range_min: float
    range_max: float
    dt: float
    max_linear: float            # robot limits the env clips commands to
    max_angular: float

    @property
    def num_beams(self) -> int:
        return len(self.angles)

    # --- the env's own functions on NumPy batches -----------------------------
    def action_from_cmd(self, linear, angular) -> np.ndarray:
        from jaxnav.envs import nav
        return np.asarray(nav.command_to_action(np.asarray(linear, np.float32),
                                                np.asarray(angular, np.float32),
                                                self.env.config), np.float32)

    def commands(self, action) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(linear, angular, sigmoid) the env applies for ``action``: after its
        [-1, 1] clip and the robot's velocity limits, as in ``NavEnv.step``."""
        from jaxnav.envs import nav
        lin, ang, sig = nav.action_to_command(np.asarray(action, np.float32), self.env.config)
        lin = np.clip(np.asarray(lin), -self.max_linear, self.max_linear)
        ang = np.clip(np.asarray(ang), -self.max_angular, self.max_angular)
        return lin, ang, np.asarray(sig)

    def geometry(self, pose, target) -> tuple[np.ndarray, np.ndarray]:
        from jaxnav.envs import nav
        pose = np.asarray(pose, np.float32)
        d, a = nav.target_geometry(pose[..., 0], pose[..., 1], pose[..., 2],
                                   np.asarray(target, np.float32))
        return np.asarray(d), np.asarray(a)

    def observation(self, ranges, distance, angle, linear, angular) -> np.ndarray:
        from jaxnav.envs import nav
        return np.asarray(nav.observation(
            np.asarray(ranges, np.float32), np.asarray(distance, np.float32),
            np.asarray(angle, np.float32), np.asarray(linear, np.float32),
            np.asarray(angular, np.float32), self.range_max), np.float32)

    def reward(self, next_ranges, prev_distance, distance, angular, sigmoid):
        """(reward, crash, arrive) of steps, by the env's reward terms."""
        from jaxnav.envs import nav
        terms, crash, arrive = nav.reward_terms(
            np.asarray(next_ranges, np.float32), np.asarray(prev_distance, np.float32),
            np.asarray(distance, np.float32), np.asarray(angular, np.float32),
            np.asarray(sigmoid, np.float32), self.env.config, self.range_max)
        reward = sum(np.asarray(v, np.float32) for v in terms.values())
        return np.asarray(reward, np.float32), np.asarray(crash), np.asarray(arrive)


def spec_of(env) -> EnvSpec:
    inner = unwrap(env)
    cfg, lc = inner.config, inner.lidar_config
    if getattr(cfg, "crash_source", "lidar") != "lidar":
        warnings.warn(f"env crash_source={cfg.crash_source!r}: recordings carry no footprint "
                      f"contacts, so relabelled crashes use the lidar rule", RuntimeWarning,
                      stacklevel=3)
    if getattr(cfg, "wheel_acceleration", None) is not None:
        warnings.warn("env ramps wheel speeds (wheel_acceleration); the relabelled observation "
                      "holds the commanded velocity, not the ramped one", RuntimeWarning,
                      stacklevel=3)
    name = cfg.world if isinstance(cfg.world, str) else str(cfg.world)
    return EnvSpec(name=name, env=inner, angles=np.asarray(lc.angles, np.float64),
                   range_min=float(lc.range_min), range_max=float(lc.range_max),
                   dt=float(cfg.control_dt), max_linear=float(inner.robot.max_linear),
                   max_angular=float(inner.robot.max_angular))


def settings_of(env) -> dict:
    """Env name + settings for a recording's metadata (JSON-able values)."""
    import dataclasses
    inner = unwrap(env)
    cfg = inner.config
    out = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if dataclasses.is_dataclass(v):
            v = dataclasses.asdict(v)
        out[f.name] = v
    lc = inner.lidar_config
    out["lidar_config"] = dataclasses.asdict(lc)
    # the task data the world supplies (MJCF <custom>) unless the config overrides it
    out["start_pose"] = list(inner.start_pose)
    out["target_rule"] = dataclasses.asdict(inner.target_rule)
    out["robot_max_linear"] = float(inner.robot.max_linear)
    out["robot_max_angular"] = float(inner.robot.max_angular)
    return out
