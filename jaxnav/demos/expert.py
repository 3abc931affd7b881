"""A hand-written demonstrator: gap-following toward the target.

It sees only what the policy sees (the lidar ranges and the target's distance
and bearing in the observation) and knows nothing of the map, so it is
imperfect but useful: it keeps clear of walls, heads for the widest clear gap
nearest the target's bearing, and slows down near obstacles.

    python -m jaxnav.demos.expert --env corridor --episodes 20 --out demos/expert.mcap
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from jaxnav.envs.nav import NavConfig
from jaxnav.sim.lidar import HRSE


@dataclass(frozen=True)
class GapFollower:
    """Defaults: the study's lidar range and the navigation task's command scales (`expert_for`
    reads them from an env)."""
    angles: np.ndarray            # beam angles of the env's lidar (robot frame)
    range_max: float = HRSE.range_max
    max_linear: float = NavConfig.max_linear_cmd    # m/s at action[1] = 1
    max_angular: float = NavConfig.max_angular_cmd  # rad/s at action[0] = 1
    half_width: float = 0.25      # m: half the swept corridor a heading must keep free
    want_clear: float = 1.2       # m of free space wanted along a heading
    gap_weight: float = 1.5       # rad of detour worth 1 m of missing clearance
    turn_gain: float = 1.8
    stop_range: float = 0.32      # m: closer than this, turn in place
    slow_over: float = 0.5        # m beyond stop_range over which speed ramps up

    def clearance(self, r, headings) -> np.ndarray:
        """Free distance along each heading for a robot ``half_width`` wide: the
        nearest lidar hit inside that swept corridor (range_max if none)."""
        rel = self.angles[None, :] - np.asarray(headings)[:, None]
        along = r[None, :] * np.cos(rel)
        lateral = np.abs(r[None, :] * np.sin(rel))
        blocking = (along > 0) & (lateral < self.half_width) & (r[None, :] < self.range_max - 1e-3)
        return np.min(np.where(blocking, along, self.range_max), axis=1)

    def __call__(self, obs) -> np.ndarray:
        """Observation (ranges / range_max, distance, bearing, ...) -> env action."""
        obs = np.asarray(obs, np.float64)
        n = len(self.angles)
        r = obs[:n] * self.range_max
        bearing = float(obs[n + 1])
        covers = self.angles.min() - 0.2 <= bearing <= self.angles.max() + 0.2
        if not covers:
            # target behind the scan: turn toward it, creeping only where free ahead
            heading = float(np.sign(bearing)) * np.pi / 2
        else:
            # candidate headings: every beam, plus the exact bearing (no zig-zag
            # between beams 7.8 deg apart when the way is clear)
            cand = np.append(self.angles, np.clip(bearing, self.angles.min(), self.angles.max()))
            clear = self.clearance(r, cand)
            cost = np.abs(cand - bearing) + self.gap_weight * np.maximum(
                0.0, self.want_clear - clear)
            # never head into a run too short to brake in, if any heading is longer
            blocked = clear < self.stop_range + self.slow_over * 0.6
            if not blocked.all():
                cost = np.where(blocked, np.inf, cost)
            heading = float(cand[int(np.argmin(cost))])
        front_min = float(self.clearance(r, [0.0])[0])
        side_min = float(r.min())
        angular = self.turn_gain * heading
        # push away from a close obstacle on one side
        if side_min < 0.5:
            side = float(np.sign(self.angles[int(np.argmin(r))]))
            angular -= side * (0.5 - side_min) * 4.0
        # full speed wherever it is safe: the study's 500-step trials leave little spare
        # time (13 m at 0.26 m/s for targets 11.5-16.5 m away)
        speed = np.clip((front_min - self.stop_range) / self.slow_over, 0.0, 1.0)
        speed *= np.clip(np.cos(heading), 0.0, 1.0)
        if not covers:
            speed = min(speed, 0.2)
        lin = speed * self.max_linear
        ang = np.clip(angular, -self.max_angular, self.max_angular)
        return np.array([ang / self.max_angular, 2.0 * lin / self.max_linear - 1.0], np.float32)


def expert_for(env) -> GapFollower:
    from .envspec import unwrap

    inner = unwrap(env)
    cfg, lc = inner.config, inner.lidar_config
    return GapFollower(angles=np.asarray(lc.angles, np.float64), range_max=float(lc.range_max),
                       max_linear=float(cfg.max_linear_cmd), max_angular=float(cfg.max_angular_cmd))


def run(env_name: str, episodes: int, out: str | None, seed: int = 0,
        max_steps: int | None = None, quiet: bool = False) -> dict:
    """Drive ``episodes`` episodes; record them to ``out`` when given. Returns counts."""
    import jax

    from .record import EpisodeRecorder, make_env

    env = make_env(env_name)
    policy = expert_for(env)
    max_steps = int(max_steps or env.episode_length)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    rec = EpisodeRecorder.create(env, out, env_name) if out else None
    counts = {"episodes": 0, "arrive": 0, "crash": 0, "timeout": 0, "steps": 0}
    key = jax.random.PRNGKey(seed)
    t0 = time.time()
    try:
        for ep in range(episodes):
            key, k = jax.random.split(key)
            state = reset(k)
            if rec:
                rec.begin(state)
            outcome = "timeout"
            for _ in range(max_steps):
                action = policy(np.asarray(state.obs))
                state2 = step(state, action)
                if rec:
                    rec.step(action, state2)
                state = state2
                counts["steps"] += 1
                if float(state.done):
                    outcome = "crash" if float(state.metrics["crash"]) else "arrive"
                    break
            if rec:
                rec.end(outcome != "timeout", outcome == "timeout", outcome)
            counts[outcome] += 1
            counts["episodes"] += 1
            if not quiet:
                print(f"episode {ep + 1}/{episodes}: {outcome}", flush=True)
    finally:
        if rec:
            rec.finish()
    counts["seconds"] = round(time.time() - t0, 1)
    counts["success_rate"] = counts["arrive"] / max(counts["episodes"], 1)
    return counts


def main(argv=None) -> int:
    import jaxnav
    from jaxnav import cli

    p = cli.ArgumentParser(prog="python -m jaxnav.demos.expert", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="corridor", choices=jaxnav.list_envs())
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--out", default=None, help="MCAP file to record (default: none)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-steps", type=int, default=None,
                   help="steps per episode (default: the env's episode_length)")
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args(argv)
    cli.check(a, positive=("episodes", "max_steps"), out_file="out", out_suffix=".mcap")
    c = run(a.env, a.episodes, a.out, a.seed, a.max_steps, a.quiet)
    print(f"success rate {c['success_rate']:.2f} ({c['arrive']}/{c['episodes']} arrived, "
          f"{c['crash']} crashed, {c['timeout']} timed out; {c['steps']} steps in "
          f"{c['seconds']} s)" + (f"; recorded to {a.out}" if a.out else ""))
    return 0


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
