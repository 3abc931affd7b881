"""The simulator as a robot that speaks ROS 2 messages, and the closed loop through them.

`MessageSim(env, key, missions, steps)` holds the evaluation's missions (the same ones
`jaxnav.trainer.evaluate` draws from `key`). Each tick it hands out, per running mission, the
CDR bytes of a LaserScan (the env's filtered ranges, noise included) and of an Odometry (the
base pose and the applied velocity), and takes back the CDR bytes of a Twist, which it turns into
the env's action (continuous: the inverse of the env's action mapping; discrete: the table row
nearest the commanded angular velocity). Outcomes follow `evaluate`: a mission's first event
(success before collision), `otherwise` after `steps`.

`closed_loop(env, policy, key)` runs a `jaxnav.ros2.controller.Controller` per mission on the
decoded messages: the node's logic in the loop, the message path both ways.

    python -m jaxnav.ros2.sim --policy policy.npz [--env corridor] [--seed 0] [--missions 20]
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from jaxnav.demos import rosmsg
from jaxnav.ros2 import cdr

NS = 1_000_000_000


_COMPILED: dict = {}   # id(env) -> (env, batched reset, batched step): one compile per env and batch size


def _compiled(env):
    import jax
    hit = _COMPILED.get(id(env))
    if hit is None or hit[0] is not env:
        hit = _COMPILED[id(env)] = (env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step)))
    return hit[1], hit[2]


class MessageSim:
    """`select`: keep only these of the `missions` missions (e.g. one at a time for one robot node)."""

    def __init__(self, env, key, missions: int = 20, steps: int = 1000, start_ns: int = 0, select=None):
        import jax

        from jaxnav.envs import base as env_base
        from jaxnav.envs.robotis import RobotisEnv

        self.env, self.missions, self.steps = env, int(missions), int(steps)
        self.robotis = isinstance(env, RobotisEnv)
        self.outcomes = env_base.outcomes(env)
        self.dt_ns = int(round(float(env.dt) * NS))
        self.t_ns = int(start_ns)
        self.lidar = env.lidar_config
        angles = np.asarray(self.lidar.angles, np.float64)
        self.angle_min = float(angles[0])
        self.angle_increment = float((angles[-1] - angles[0]) / (len(angles) - 1)) if len(angles) > 1 else 0.0
        reset, self._step = _compiled(env)
        self.state = reset(jax.random.split(key, self.missions))
        if select is not None:
            idx = np.asarray(select, np.int64)
            self.state = jax.tree.map(lambda x: x[idx], self.state)
            self.missions = len(idx)
        self.alive = np.ones(self.missions, bool)
        self.outcome = [None] * self.missions
        self.mission_steps = [None] * self.missions
        self.tick = 0
        self._cmd = np.zeros((self.missions, 2), np.float32)
        if self.robotis:
            from jaxnav.envs.robotis import angular_velocity
            cfg = env.config
            self._w_table = np.asarray(angular_velocity(np.arange(cfg.num_actions), cfg), np.float32)
        self._read()

    def _read(self):
        import jax
        s = self.state   # only what the messages and outcomes need leaves the device (not the MJX data)
        if self.robotis:
            pose, ranges = s.info["pose"], s.obs[:, :self.lidar.num_beams]
            vel = None
        else:
            pose, ranges, vel = s.pipeline_state.qpos[:, :3], s.info["ranges"], s.info["velocity"]
        pose, ranges, vel, metrics, done = jax.device_get((pose, ranges, vel, s.metrics, s.done))
        self._pose = np.asarray(pose, np.float64)
        self._ranges = np.asarray(ranges, np.float32)
        self._vel = self._cmd.astype(np.float64) if vel is None else np.asarray(vel, np.float64)
        self._metrics = {k: np.asarray(v) for k, v in metrics.items()}
        self._done = np.asarray(done)

    @property
    def running(self) -> list[int]:
        return [int(m) for m in np.flatnonzero(self.alive)]

    @property
    def finished(self) -> bool:
        return not self.alive.any() or self.tick >= self.steps

    def pose(self, m: int) -> tuple[float, float, float]:
        return tuple(float(v) for v in self._pose[m])

    def target(self, m: int) -> tuple[float, float]:
        import jax
        return tuple(float(v) for v in np.asarray(jax.device_get(self.env.target_position(
            jax.tree.map(lambda x: x[m], self.state)))))

    def scan_msg(self, m: int) -> dict:
        return rosmsg.laser_scan(self.t_ns, self._ranges[m].tolist(), self.angle_min, self.angle_increment,
                                 self.lidar.range_min, self.lidar.range_max, scan_time=self.dt_ns / NS)

    def odom_msg(self, m: int) -> dict:
        x, y, yaw = self._pose[m]
        return rosmsg.odometry(self.t_ns, x, y, yaw, float(self._vel[m, 0]), float(self._vel[m, 1]))

    def sensor_bytes(self, m: int) -> tuple[bytes, bytes]:
        """CDR (LaserScan, Odometry) of mission m now."""
        return cdr.encode(rosmsg.LASER_SCAN, self.scan_msg(m)), cdr.encode(rosmsg.ODOMETRY, self.odom_msg(m))

    def goal_bytes(self, m: int) -> bytes:
        x, y = self.target(m)
        return cdr.encode(rosmsg.POSE_STAMPED, rosmsg.pose_stamped(self.t_ns, x, y))

    def _action(self, v: float, w: float):
        if self.robotis:
            return int(np.argmin(np.abs(self._w_table - np.float32(w))))
        cfg = self.env.config
        a0 = np.float32(w) / np.float32(cfg.max_angular_cmd)
        a1 = np.float32(2.0) * np.float32(v) / np.float32(cfg.max_linear_cmd) - np.float32(1.0)
        return np.clip(np.array([a0, a1], np.float32), -1.0, 1.0)

    def step(self, twists: dict) -> None:
        """Advance every mission one control step; `twists`: mission -> Twist CDR bytes (a running
        mission without one keeps its last command, as a robot does)."""
        import jax.numpy as jnp
        for m, data in twists.items():
            self._cmd[m] = cdr.twist_of(rosmsg.TWIST, cdr.decode(rosmsg.TWIST, data))
        acts = [self._action(*self._cmd[m]) for m in range(self.missions)]
        actions = jnp.asarray(np.asarray(acts, np.int32 if self.robotis else np.float32))
        self.state = self._step(self.state, actions)
        self.t_ns += self.dt_ns
        self.tick += 1
        self._read()
        for m in self.running:
            name = None
            for outcome, metric in self.outcomes.events:
                if self._metrics[metric][m] > 0:
                    name = outcome
                    break
            if name is None and self._done[m] > 0:
                name = self.outcomes.otherwise
            if name is not None:
                self.outcome[m], self.alive[m], self.mission_steps[m] = name, False, self.tick
        if self.tick >= self.steps:
            for m in self.running:
                self.outcome[m], self.alive[m], self.mission_steps[m] = self.outcomes.otherwise, False, self.tick

    def result(self) -> dict:
        names = list(self.outcomes.names)
        return {"missions": self.missions, **{n: sum(o == n for o in self.outcome) for n in names},
                "outcomes": list(self.outcome), "mission_steps": list(self.mission_steps)}


def closed_loop(env, policy, key, missions: int = 20, steps: int = 1000, only=None) -> dict:
    """Every mission (or those in `only`) driven by its own Controller through CDR messages both ways."""
    from jaxnav.ros2.controller import Controller

    sim = MessageSim(env, key, missions, steps, select=only)
    ctls = {}
    for m in range(sim.missions):
        ctls[m] = Controller(policy, stop_on_arrival=False)
        ctls[m].goal(cdr.decode(rosmsg.POSE_STAMPED, sim.goal_bytes(m)))
    statuses: dict[str, int] = {}
    while not sim.finished:
        twists = {}
        for m in sim.running:
            scan, odom = sim.sensor_bytes(m)
            ctl = ctls[m]
            ctl.odom(cdr.decode(rosmsg.ODOMETRY, odom), sim.t_ns)
            ctl.scan(cdr.decode(rosmsg.LASER_SCAN, scan), sim.t_ns)
            cmd = ctl.command(sim.t_ns)
            statuses[cmd.status] = statuses.get(cmd.status, 0) + 1
            twists[m] = cdr.encode(rosmsg.TWIST, rosmsg.twist(cmd.v, cmd.w))
        sim.step(twists)
    return {**sim.result(), "commands": statuses, "steps": sim.tick}


def main(argv=None) -> int:
    from jaxnav import cli
    p = cli.ArgumentParser(prog="python -m jaxnav.ros2.sim", description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", required=True, help="a policy file (python -m jaxnav.export) or a shipped name")
    p.add_argument("--env", default=None, help="env to drive (default: the one the policy was trained for)")
    p.add_argument("--seed", type=int, default=0, help="missions drawn from PRNGKey(10_000 + seed), as "
                   "experiments.corridor's evaluation (default 0)")
    p.add_argument("--key", type=int, default=None, help="the missions' PRNGKey itself (overrides --seed)")
    p.add_argument("--missions", type=int, default=20)
    p.add_argument("--steps", type=int, default=1000, help="steps per mission (default 1000)")
    args = p.parse_args(argv)
    import jax

    import jaxnav
    from jaxnav import policy as policy_lib
    pol = policy_lib.load(args.policy)
    env = jaxnav.make(args.env or pol.meta["env"], **({} if args.env else pol.meta.get("env_overrides", {})))
    key = jax.random.PRNGKey(args.key if args.key is not None else 10_000 + args.seed)
    res = closed_loop(env, pol, key, args.missions, args.steps)
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
