"""Export a trained navigation agent as a NumPy policy file (`jaxnav.policy`).

    python -m jaxnav.export RUN_DIR --out policy.npz     # a run directory (checkpoint.npz)

works for every agent of the navigation envs: DDPG / TD3 (the actor) on `corridor` / `maze`
and DQN / QR-DQN (the Q-network, greedy) on the `robotis-stage<N>` envs (and on a NavEnv
under `DiscreteActions`, through `export_agent`). The file holds the network's weights, the
input transform the learner applies (observation normaliser, `angle_inputs` as (cos, sin)),
the observation layout, the action mapping to (v, w), the env and robot it was trained for
and a format version; see `jaxnav.policy` for its fields.

`export_agent(env, algo, acfg, agent_state, out)` exports a live agent; `export_run` reads a
run directory (its `checkpoint.npz` header names env, algo and agent config; a corridor run's
`env.json` its env overrides).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

import numpy as np

from jaxnav import policy as policy_lib

ENV_FILE = "env.json"   # experiments.corridor's record of a run's env overrides


class ExportError(ValueError):
    """A run or an agent that cannot be exported (one line, for the command)."""


def _unwrap(env):
    """(inner env, the DiscreteActions table or None) under any wrappers (`.env` chains)."""
    table, seen = None, env
    for _ in range(32):
        if hasattr(seen, "table") and table is None:
            table = np.asarray(seen.table, np.float32)
        if hasattr(seen, "config") and hasattr(seen, "lidar_config"):
            return seen, table
        if not hasattr(seen, "env"):
            break
        seen = seen.env
    raise ExportError(f"{type(env).__name__} is not a TurtleBot3 navigation env with a lidar (corridor, maze, "
                      f"robotis-stage<N>): nothing to export for a robot")


def layout_of(env) -> tuple[dict, dict, np.ndarray, np.ndarray | None]:
    """(observation layout, action mapping, beam angles, (v, w) action table or None) of `env`."""
    from jaxnav.envs import nav as nav_lib
    from jaxnav.envs.robotis import RobotisEnv, angular_velocity

    inner, table = _unwrap(env)
    lc, robot = inner.lidar_config, inner.robot
    angles = np.asarray(lc.angles, np.float64)
    limits = {"robot_max_linear": float(robot.max_linear), "robot_max_angular": float(robot.max_angular)}
    obs = {"beams": int(lc.num_beams), "angle_min": float(lc.angle_min), "angle_max": float(lc.angle_max),
           "reverse": bool(lc.reverse), "range_min": float(lc.range_min), "range_max": float(lc.range_max),
           "noise_sigma": float(lc.noise_sigma)}
    cfg = inner.config
    if isinstance(inner, RobotisEnv):
        n = int(cfg.num_actions)
        obs.update(kind="robotis", size=int(inner.state_size),
                   terms=["ranges (m)", "heading (rad, rounded 0.01)", "distance (m, rounded 0.01)"]
                   + (["min range (m, rounded 0.01)", "its beam index"] if inner.state_size == lc.num_beams + 4
                      else []))
        rows = np.stack([np.full(n, cfg.linear_velocity, np.float32),
                         np.asarray(angular_velocity(np.arange(n), cfg), np.float32)], -1)
        action = {"type": "discrete", "n": n, **limits}
        return obs, action, angles, rows
    obs.update(kind="nav", size=int(lc.num_beams + 4),
               terms=["ranges / range_max", "distance to the target (m)", "angle to the target (rad)",
                      "last linear command (m/s)", "last angular command (rad/s)"])
    action = {"max_linear_cmd": float(cfg.max_linear_cmd), "max_angular_cmd": float(cfg.max_angular_cmd), **limits}
    if table is None:
        return obs, {"type": "continuous", **action}, angles, None
    v, w, _ = nav_lib.action_to_command(table, cfg)
    rows = np.stack([np.clip(np.asarray(v), -robot.max_linear, robot.max_linear),
                     np.clip(np.asarray(w), -robot.max_angular, robot.max_angular)], -1).astype(np.float32)
    return obs, {"type": "discrete", "n": len(rows), "nav_actions": table.tolist(), **action}, angles, rows


def _mlp_arrays(layers, prefix="layer") -> dict:
    out = {}
    for i, layer in enumerate(layers):
        out[f"{prefix}{i}_w"] = np.asarray(layer["w"], np.float32)
        out[f"{prefix}{i}_b"] = np.asarray(layer["b"], np.float32)
        if "ln" in layer:
            out[f"{prefix}{i}_ln_scale"] = np.asarray(layer["ln"]["scale"], np.float32)
            out[f"{prefix}{i}_ln_bias"] = np.asarray(layer["ln"]["bias"], np.float32)
    return out


def network_of(algo: str, acfg, agent_state) -> tuple[dict, dict]:
    """(network description, arrays) of the agent's acting network."""
    import jax

    from jaxnav import networks as nets

    st = jax.device_get(agent_state)
    if algo in ("ddpg", "td3"):
        arrays = _mlp_arrays(st.actor)
        net = {"kind": "actor", "layers": len(st.actor), "activation": acfg.activation, "final_activation": "tanh",
               "heads": 1, "angle_inputs": [int(i) for i in acfg.angle_inputs],
               "normalize_obs": bool(acfg.normalize_obs)}
        if acfg.normalize_obs:
            norm = st.norm
            std = np.where(np.asarray(norm.count) > 0, np.asarray(nets.norm_std(norm)), 1.0)
            arrays.update(norm_mean=np.asarray(norm.mean, np.float32), norm_std=np.asarray(std, np.float32))
        return net, arrays
    if algo in ("dqn", "qrdqn"):
        heads = int(getattr(acfg, "n_quantiles", 1)) if algo == "qrdqn" else 1
        return ({"kind": "q", "layers": len(st.q), "activation": acfg.activation, "final_activation": "linear",
                 "heads": heads, "angle_inputs": [], "normalize_obs": False}, _mlp_arrays(st.q))
    raise ExportError(f"algo {algo!r}: export knows ddpg, td3, dqn and qrdqn")


def export_agent(env, algo: str, acfg, agent_state, out, *, env_name: str = "", env_overrides=None,
                 source: dict | None = None) -> policy_lib.Policy:
    """Write `out` (a policy file) for `agent_state` of `algo` trained on `env`; returns it loaded."""
    obs, action, angles, table = layout_of(env)
    net, arrays = network_of(algo, acfg, agent_state)
    if (table is None) != (net["kind"] == "actor"):
        raise ExportError(f"{algo} on an env with a {'continuous' if table is None else 'discrete'} action space")
    inner, _ = _unwrap(env)
    cfg = inner.config
    collision = float(getattr(cfg, "crash_range", getattr(cfg, "collision_range", 0.0)))
    arrive = float(getattr(cfg, "arrive_distance", getattr(cfg, "goal_range", 0.0)))
    meta = {"env": env_name or getattr(cfg, "world", "") or "", "env_overrides": dict(env_overrides or {}),
            "robot": getattr(cfg, "robot", "burger"), "algo": algo, "control_dt": float(cfg.control_dt),
            "observation": obs, "network": net, "action": action,
            "safety": {"collision_distance": collision, "arrive_distance": arrive},
            "agent_config": _jsonable(dataclasses.asdict(acfg)), "source": source or {}}
    arrays["beam_angles"] = angles
    if table is not None:
        arrays["action_table"] = table
    policy_lib.save(out, meta, arrays)
    return policy_lib.load(out)


def _jsonable(x):
    return json.loads(json.dumps(x, default=lambda v: v.tolist() if hasattr(v, "tolist") else str(v)))


# ------------------------------------------------------------------ reading a run
def agent_from_checkpoint(path: str, algo_mod, acfg, env, num_envs: int):
    """The agent state held in a trainer checkpoint: the carry's first field (`Carry.agent`),
    whose leaves come first in the file. Its structure comes from the agent's own `init`
    (shapes only, nothing computed). The one place that knows the checkpoint's layout."""
    import jax

    from jaxnav.envs import base as env_base
    from jaxnav.trainer import checkpoint

    shapes = jax.eval_shape(lambda: algo_mod.init(acfg, jax.random.PRNGKey(0), env_base.observation_space(env),
                                                  env_base.action_space(env), num_envs))
    leaves_t, treedef = jax.tree.flatten(shapes)
    meta = checkpoint.read_meta(path)
    recipe = meta.get("recipe") or [{"kind": "plain"}] * len(leaves_t)
    out = []
    with np.load(path) as z:
        for i, t in enumerate(leaves_t):
            r, key = recipe[i], f"leaf_{i:05d}"
            if r["kind"] not in ("plain", "trimmed") or key not in z.files:
                raise ExportError(f"{path}: array {i} is not an agent array ({r['kind']}); a checkpoint of "
                                  f"another layout")
            x = z[key]
            if r["kind"] == "trimmed":
                full = np.zeros(r["shape"], x.dtype)
                full[:x.shape[0]] = x
                x = full
            if x.shape != t.shape or x.dtype != t.dtype:
                raise ExportError(f"{path}: array {i} is {x.shape} {x.dtype}, the {meta.get('algo')} agent needs "
                                  f"{t.shape} {t.dtype}: not this env / agent config")
            out.append(x)
    return jax.tree.unflatten(treedef, out)


def export_run(run_dir: str, out: str) -> policy_lib.Policy:
    """Export the agent of a training run directory (or its checkpoint.npz) to `out`."""
    import jaxnav
    from jaxnav import agents
    from jaxnav.trainer import checkpoint
    from jaxnav.trainer.run import agent_config_from

    path = run_dir if run_dir.endswith(".npz") else os.path.join(run_dir, checkpoint.CHECKPOINT)
    run_dir = os.path.dirname(path) if run_dir.endswith(".npz") else run_dir
    if not os.path.exists(path):
        raise ExportError(f"{run_dir}: no {checkpoint.CHECKPOINT} there (a training run's --out directory)")
    try:
        meta = checkpoint.read_meta(path)
    except Exception as exc:
        raise ExportError(f"{path}: not a jaxnav checkpoint ({type(exc).__name__}: {exc})") from None
    if "agent_config" not in meta or "train_config" not in meta:
        raise ExportError(f"{path}: not a training checkpoint (no agent_config / train_config in its header)")
    env_name = meta.get("env") or ""
    overrides = {}
    env_file = os.path.join(run_dir, ENV_FILE)
    if os.path.exists(env_file):
        with open(env_file) as f:
            info = json.load(f)
        env_name = env_name or info.get("env", "")
        overrides = info.get("overrides") or {}
    if not env_name:
        raise ExportError(f"{path}: its header names no env; export it with export_agent(env, ...)")
    algo = meta["algo"]
    acfg = agent_config_from(meta)
    env = jaxnav.make(env_name, **overrides)
    state = agent_from_checkpoint(path, agents.get(algo), acfg, env, int(meta["train_config"]["num_envs"]))
    source = {"run": os.path.basename(os.path.abspath(run_dir)), "env_steps": meta.get("env_steps"),
              "seed": meta["train_config"].get("seed"), "preset": meta["train_config"].get("preset")}
    return export_agent(env, algo, acfg, state, out, env_name=env_name, env_overrides=overrides, source=source)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m jaxnav.export", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="a training run directory (holding checkpoint.npz) or the checkpoint itself")
    p.add_argument("--out", default="policy.npz", help="the policy file to write (default policy.npz)")
    args = p.parse_args(argv)
    try:
        pol = export_run(args.run, args.out)
    except (ExportError, policy_lib.PolicyFileError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}: {pol.describe()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
