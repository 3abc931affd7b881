"""Off-policy trainer: jitted collect-and-update chunks over a batch of envs.

One chunk is a `lax.scan` of iterations; one iteration is `update_every`
vector env steps (act with exploration, step all envs, insert the N
transitions into replay) followed by `updates_per_step` gradient updates once
the buffer holds `learning_starts` transitions. Python runs only between
chunks: progress bar, metrics.csv, TensorBoard, checkpoints, NaN checks.

Env contract (any brax `Env`): single-env `reset(key)` / `step(state, action)`,
actions in [-1, 1]; `wrap_fn(env, num_envs, episode_length)` returns the
batched auto-resetting env whose `step` fills `info['next_obs']` (true s'
before reset), `info['terminated']`, `info['truncated']` and
`metrics['arrive']`, `metrics['crash']` (default `wrap_fn`:
`jaxnav.envs.wrappers.wrap_for_training`).

Demonstrations (`train(..., demos=, demo_cfg=)`): the replay becomes a
`jaxnav.demo_replay` buffer (mixed demo/agent sampling, or the study's one
prioritized buffer) inside the same jitted chunks; demonstrations count
toward `learning_starts`, so with enough of them updates start at once.

Checkpoints hold every array of the training carry (params, optimiser
states, replay, normaliser, env states, RNG key, counters) as an .npz of
numpy leaves plus a JSON header; a resumed run replays the same compiled
chunks from the same carry, so it ends bit-identical to a straight run.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import agents, replay

PyTree = Any
CHECKPOINT = "checkpoint.npz"
CSV_FIELDS = ["chunk", "env_steps", "updates", "wall_s", "steps_per_s", "episodes",
              "ep_return", "success_rate", "crash_rate", "step_reward", "arrivals", "crashes",
              "critic_loss", "actor_loss", "q_mean", "eps", "buffer_size", "demo_frac"]


@dataclass(frozen=True)
class TrainConfig:
    algo: str = "td3"
    preset: str = "parallel"
    num_envs: int = 1024
    total_steps: int = 1_000_000  # env transitions; rounded up to whole chunks
    episode_length: int = 500
    chunk_steps: int = 100  # vector env steps per jitted chunk
    seed: int = 0
    checkpoint_every: int = 0  # chunks between checkpoints (0: only at the end)
    eval_missions: int = 20

    def validate(self):
        if self.algo not in agents.ALGOS:
            raise ValueError(f"unknown algorithm {self.algo!r}; known: {sorted(agents.ALGOS)}")
        if self.num_envs <= 0:
            raise ValueError(f"num_envs must be > 0, got {self.num_envs}")
        if self.total_steps <= 0:
            raise ValueError(f"total_steps must be > 0, got {self.total_steps}")
        if self.episode_length <= 0:
            raise ValueError(f"episode_length must be > 0, got {self.episode_length}")
        if self.chunk_steps <= 0:
            raise ValueError(f"chunk_steps must be > 0, got {self.chunk_steps}")
        if self.checkpoint_every < 0:
            raise ValueError(f"checkpoint_every must be >= 0, got {self.checkpoint_every}")
        if self.eval_missions < 0:
            raise ValueError(f"eval_missions must be >= 0, got {self.eval_missions}")
        return self


def check_configs(tcfg: TrainConfig, acfg) -> None:
    """Everything that can be wrong with the inputs, before anything compiles."""
    tcfg.validate()
    acfg.validate()
    if acfg.buffer_size < tcfg.num_envs:
        raise ValueError(f"buffer_size {acfg.buffer_size} is smaller than one vector step "
                         f"of num_envs={tcfg.num_envs} transitions")
    if acfg.learning_starts > acfg.buffer_size:
        raise ValueError(f"learning_starts {acfg.learning_starts} exceeds buffer_size "
                         f"{acfg.buffer_size}: training would never start")


class Carry(NamedTuple):
    agent: PyTree
    buffer: replay.ReplayState
    env_state: PyTree
    new_episode: jax.Array  # [N] bool: env_state.obs starts a fresh episode
    ep_return: jax.Array  # [N]
    ep_arrived: jax.Array  # [N] float 0/1: arrived at least once this episode
    ep_crashed: jax.Array  # [N]
    key: jax.Array
    vsteps: jax.Array  # int32: vector env steps done


def _default_wrap(env, num_envs, episode_length):
    from jaxnav.envs.wrappers import wrap_for_training
    return wrap_for_training(env, num_envs=num_envs, episode_length=episode_length)


def init_carry(benv, algo, acfg, tcfg: TrainConfig, demos=None, demo_cfg=None) -> Carry:
    key = jax.random.PRNGKey(tcfg.seed)
    key, k_env, k_agent = jax.random.split(key, 3)
    env_state = benv.reset(k_env)
    n, obs_size = env_state.obs.shape
    action_size = benv.action_size
    agent = algo.init(acfg, k_agent, obs_size, action_size, n)
    example = replay.Transition(obs=jnp.zeros((obs_size,)), action=jnp.zeros((action_size,)),
                                reward=jnp.zeros(()), next_obs=jnp.zeros((obs_size,)),
                                terminated=jnp.zeros(()), truncated=jnp.zeros(()))
    if demos is None:
        buffer = replay.init(example, acfg.buffer_size)
    else:
        from jaxnav import demo_replay
        buffer = demo_replay.init(demo_cfg or demo_replay.DemoConfig(), example, acfg.buffer_size,
                                  demos)
    z = jnp.zeros((n,), jnp.float32)
    return Carry(agent, buffer, env_state, jnp.ones((n,), bool), z, z, z, key,
                 jnp.zeros((), jnp.int32))


def make_chunk_fn(benv, algo, acfg, num_envs: int, chunk_iters: int, demo_cfg=None) -> Callable:
    """Returns chunk(carry) -> (carry, per-iteration stats), not yet jitted.
    demo_cfg: the carry's buffer is a `jaxnav.demo_replay` state of that config."""
    if demo_cfg is not None:
        from jaxnav import demo_replay
    add_batch = replay.add_batch if demo_cfg is None else demo_replay.add_batch

    def env_step(c: Carry, _):
        key, k_act, k_rand = jax.random.split(c.key, 3)
        obs = c.env_state.obs
        agent = algo.observe(acfg, c.agent, obs)
        action, agent = algo.act(acfg, agent, obs, k_act, c.new_episode)
        if acfg.random_steps > 0:
            uniform = jax.random.uniform(k_rand, action.shape, minval=-1.0, maxval=1.0)
            action = jnp.where(c.vsteps * num_envs < acfg.random_steps, uniform, action)
        ns = benv.step(c.env_state, action)
        info = ns.info
        buffer = add_batch(c.buffer, replay.Transition(
            obs=obs, action=action, reward=ns.reward, next_obs=info["next_obs"],
            terminated=info["terminated"], truncated=info["truncated"]))
        arrive = ns.metrics["arrive"].astype(jnp.float32)
        crash = ns.metrics["crash"].astype(jnp.float32)
        done = ns.done.astype(jnp.float32)
        ret = c.ep_return + ns.reward
        arrived = jnp.maximum(c.ep_arrived, arrive)
        crashed = jnp.maximum(c.ep_crashed, crash)
        stats = {"episodes": jnp.sum(done), "ret_sum": jnp.sum(done * ret),
                 "success": jnp.sum(done * arrived), "crash": jnp.sum(done * crashed),
                 "reward_sum": jnp.sum(ns.reward), "arrivals": jnp.sum(arrive),
                 "crashes": jnp.sum(crash)}
        keep = 1.0 - done
        c = Carry(agent, buffer, ns, done > 0, ret * keep, arrived * keep, crashed * keep, key,
                  c.vsteps + 1)
        return c, stats

    def do_updates(agent, buffer, key):
        def one(agent, k):
            k_s, k_u = jax.random.split(k)
            batch = replay.sample(buffer, k_s, acfg.batch_size)
            return algo.update(acfg, agent, batch, k_u)

        agent, info = jax.lax.scan(one, agent, jax.random.split(key, acfg.updates_per_step))
        return agent, jax.tree.map(jnp.mean, info)

    info_zero = {"critic_loss": 0.0, "actor_loss": 0.0, "q_mean": 0.0, "actor_updated": 0.0}

    def iteration(c: Carry, _):
        c, stats = jax.lax.scan(env_step, c, None, length=acfg.update_every)
        stats = jax.tree.map(jnp.sum, stats)
        key, k_upd = jax.random.split(c.key)
        ready = c.buffer.size >= max(acfg.learning_starts, acfg.batch_size)
        if demo_cfg is None:
            agent, info = jax.lax.cond(
                ready, lambda a: do_updates(a, c.buffer, k_upd),
                lambda a: (a, jax.tree.map(lambda v: jnp.asarray(v, jnp.float32), info_zero)),
                c.agent)
            buffer = c.buffer
        else:  # sample with demos, update priorities
            agent, buffer, info = demo_replay.updates(demo_cfg, algo, acfg, c.agent, c.buffer,
                                                      k_upd, ready)
        info["updated"] = ready.astype(jnp.float32)
        info["eps"] = agent.explore.eps
        return c._replace(agent=agent, buffer=buffer, key=key), {**stats, **info}

    def chunk(c: Carry):
        return jax.lax.scan(iteration, c, None, length=chunk_iters)

    return chunk


# ---------------------------------------------------------------------------
# Checkpoints

def save_checkpoint(path: str, carry: Carry, meta: dict) -> None:
    leaves = [np.asarray(x) for x in jax.tree.leaves(jax.device_get(carry))]
    arrays = {f"leaf_{i:05d}": x for i, x in enumerate(leaves)}
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)  # atomic: a crash leaves the old checkpoint or the new one


def read_meta(path: str) -> dict:
    with np.load(path) as z:
        return json.loads(z["meta"].tobytes().decode())


def load_checkpoint(path: str, template: Carry) -> tuple[Carry, dict]:
    leaves_t, treedef = jax.tree.flatten(template)
    with np.load(path) as z:
        meta = json.loads(z["meta"].tobytes().decode())
        n = len([k for k in z.files if k.startswith("leaf_")])
        if n != len(leaves_t):
            raise ValueError(f"checkpoint {path} has {n} arrays, this configuration needs "
                             f"{len(leaves_t)}")
        leaves = []
        for i, t in enumerate(leaves_t):
            x = z[f"leaf_{i:05d}"]
            if x.shape != t.shape or x.dtype != t.dtype:
                raise ValueError(f"checkpoint array {i} is {x.shape} {x.dtype}, expected "
                                 f"{t.shape} {t.dtype}")
            leaves.append(jnp.asarray(x))
    return jax.tree.unflatten(treedef, leaves), meta


# ---------------------------------------------------------------------------
# Logging

class _Logger:
    def __init__(self, out_dir: Optional[str], resume_chunk: int, tensorboard: bool):
        self.out_dir = out_dir
        self.csv_path = os.path.join(out_dir, "metrics.csv") if out_dir else None
        self.tb = None
        if out_dir is None:
            return
        os.makedirs(out_dir, exist_ok=True)
        rows = []
        if resume_chunk > 0 and os.path.exists(self.csv_path):
            with open(self.csv_path) as f:
                rows = [r for r in csv.DictReader(f) if int(r["chunk"]) < resume_chunk]
        with open(self.csv_path, "w", newline="") as f:
            w = csv.DictWriter(f, CSV_FIELDS)
            w.writeheader()
            w.writerows(rows)
        if tensorboard:
            try:  # optional: tensorboardX comes with brax but is not a dependency of ours
                from tensorboardX import SummaryWriter
                self.tb = SummaryWriter(os.path.join(out_dir, "tb"))
            except Exception:  # noqa: BLE001
                self.tb = None

    def write(self, row: dict):
        if self.csv_path is None:
            return
        with open(self.csv_path, "a", newline="") as f:
            csv.DictWriter(f, CSV_FIELDS).writerow({k: row.get(k, "") for k in CSV_FIELDS})
        if self.tb is not None:
            for k, v in row.items():
                if k not in ("chunk", "env_steps") and isinstance(v, (int, float)) and math.isfinite(v):
                    self.tb.add_scalar(f"train/{k}", v, row["env_steps"])
            self.tb.flush()

    def close(self):
        if self.tb is not None:
            self.tb.close()


def _fmt(x, spec):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


# ---------------------------------------------------------------------------
# Training

@dataclass
class TrainResult:
    carry: Carry
    history: list
    tcfg: TrainConfig
    acfg: Any
    compile_s: float
    train_s: float
    env_steps: int
    out_dir: Optional[str]


def _ensure_env(env):
    if isinstance(env, str):
        import jaxnav
        return jaxnav.make(env)
    return env


def train(env, tcfg: TrainConfig, acfg=None, out_dir: Optional[str] = None,
          resume: Optional[str] = None, wrap_fn: Optional[Callable] = None,
          progress: bool = True, tensorboard: bool = True,
          stop_after_chunks: Optional[int] = None, env_name: str = "", demos=None,
          demo_cfg=None) -> TrainResult:
    """Train `tcfg.algo` on `env` (an Env or a name for `jaxnav.make`).

    resume: a run directory holding checkpoint.npz; its saved configurations
    are used (the ones passed here are ignored) and output goes to `out_dir`
    or, if None, back into that directory. stop_after_chunks simulates an
    interruption (checkpoint, then return) for tests.
    demos: demonstration transitions (`jaxnav.demos.load`'s, or a replay
    `Transition` batch) learned from through `jaxnav.demo_replay` with
    `demo_cfg` (default `DemoConfig()`: 50/50 mixed sampling). A run with
    demonstrations resumes only when given the same demonstrations again.
    """
    if resume is not None:
        ckpt = os.path.join(resume, CHECKPOINT)
        if not os.path.exists(ckpt):
            raise ValueError(f"--resume {resume}: no {CHECKPOINT} there")
        meta = read_meta(ckpt)
        tcfg = TrainConfig(**meta["train_config"])
        acfg = type(agents.make_config(tcfg.algo, tcfg.preset))(**_tuplify(meta["agent_config"]))
        out_dir = out_dir or resume
        if meta.get("demo_config") is not None:
            if demos is None:
                raise ValueError(f"--resume {resume}: that run learned from demonstrations; "
                                 "pass the same demonstrations to resume it")
            from jaxnav import demo_replay
            demo_cfg = demo_replay.DemoConfig(**meta["demo_config"])
        elif demos is not None:
            raise ValueError(f"--resume {resume}: that run had no demonstrations")
    if demos is not None and demo_cfg is None:
        from jaxnav import demo_replay
        demo_cfg = demo_replay.DemoConfig()
    if demo_cfg is not None:
        demo_cfg.validate()
    if acfg is None:
        acfg = agents.make_config(tcfg.algo, tcfg.preset)
    check_configs(tcfg, acfg)
    algo = agents.get(tcfg.algo)
    env = _ensure_env(env)
    benv = (wrap_fn or _default_wrap)(env, tcfg.num_envs, tcfg.episode_length)

    n = tcfg.num_envs
    chunk_iters = max(1, tcfg.chunk_steps // acfg.update_every)
    steps_per_chunk = chunk_iters * acfg.update_every * n
    num_chunks = max(1, math.ceil(tcfg.total_steps / steps_per_chunk))

    carry = init_carry(benv, algo, acfg, tcfg, demos, demo_cfg if demos is not None else None)
    if demos is None:
        demo_cfg = None
    start_chunk, prev_wall = 0, 0.0
    if resume is not None:
        carry, meta = load_checkpoint(os.path.join(resume, CHECKPOINT), carry)
        start_chunk, prev_wall = meta["chunk"], meta.get("wall_s", 0.0)

    t0 = time.perf_counter()
    chunk_fn = jax.jit(make_chunk_fn(benv, algo, acfg, n, chunk_iters, demo_cfg)).lower(carry).compile()
    compile_s = time.perf_counter() - t0

    meta_base = {"train_config": dataclasses.asdict(tcfg), "agent_config": dataclasses.asdict(acfg),
                 "algo": tcfg.algo, "env": env_name, "num_chunks": num_chunks,
                 "steps_per_chunk": steps_per_chunk,
                 "demo_config": dataclasses.asdict(demo_cfg) if demo_cfg is not None else None}
    ckpt_path = os.path.join(out_dir, CHECKPOINT) if out_dir else None
    logger = _Logger(out_dir, start_chunk, tensorboard)
    history, train_s = [], 0.0
    ep_window = []  # recent chunks' episode stats for a smoother progress line

    def checkpoint(c, chunk_done, wall):
        if ckpt_path:
            save_checkpoint(ckpt_path, c, {**meta_base, "chunk": chunk_done, "wall_s": wall,
                                           "env_steps": chunk_done * steps_per_chunk})

    try:
        for ci in range(start_chunk, num_chunks):
            t1 = time.perf_counter()
            new_carry, out = chunk_fn(carry)
            out = jax.device_get(out)
            dt = time.perf_counter() - t1
            train_s += dt

            closs, aloss = np.asarray(out["critic_loss"]), np.asarray(out["actor_loss"])
            bad = ~(np.isfinite(closs) & np.isfinite(aloss) & np.isfinite(np.asarray(out["q_mean"])))
            if bad.any():
                i = int(np.argmax(bad))
                step = (ci * chunk_iters + i + 1) * acfg.update_every * n
                checkpoint(carry, ci, prev_wall + train_s)
                raise FloatingPointError(
                    f"non-finite loss at env step {step} (chunk {ci}, iteration {i}); last good "
                    f"checkpoint (env step {ci * steps_per_chunk}) saved"
                    + (f" in {ckpt_path}" if ckpt_path else " nowhere (no out_dir)"))
            carry = new_carry

            row = _summarise(out, ci, steps_per_chunk, dt, prev_wall + train_s, int(carry.agent.updates),
                             int(carry.buffer.size))
            history.append(row)
            logger.write(row)
            ep_window = (ep_window + [row])[-10:]
            if progress:
                _progress(row, num_chunks * steps_per_chunk, ep_window)
            done_chunks = ci + 1
            if tcfg.checkpoint_every and done_chunks % tcfg.checkpoint_every == 0 and done_chunks < num_chunks:
                checkpoint(carry, done_chunks, prev_wall + train_s)
            if stop_after_chunks is not None and done_chunks - start_chunk >= stop_after_chunks \
                    and done_chunks < num_chunks:
                checkpoint(carry, done_chunks, prev_wall + train_s)
                break
        else:
            checkpoint(carry, num_chunks, prev_wall + train_s)
    finally:
        logger.close()
        if progress:
            sys.stdout.write("\n")
            sys.stdout.flush()
    return TrainResult(carry, history, tcfg, acfg, compile_s, train_s,
                       int(carry.vsteps) * n, out_dir)


def _tuplify(d: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def _summarise(out, ci, steps_per_chunk, dt, wall, updates, buffer_size) -> dict:
    eps = float(np.sum(out["episodes"]))
    upd = np.asarray(out["updated"])
    nu = float(upd.sum())

    def upd_mean(k, w=upd):
        return float(np.sum(np.asarray(out[k]) * w) / max(float(np.sum(w)), 1.0)) if nu else float("nan")

    act_w = upd * np.asarray(out["actor_updated"])
    return {
        "chunk": ci, "env_steps": (ci + 1) * steps_per_chunk, "updates": updates,
        "wall_s": round(wall, 3), "steps_per_s": steps_per_chunk / max(dt, 1e-9),
        "episodes": int(eps),
        "ep_return": float(np.sum(out["ret_sum"]) / eps) if eps else float("nan"),
        "success_rate": float(np.sum(out["success"]) / eps) if eps else float("nan"),
        "crash_rate": float(np.sum(out["crash"]) / eps) if eps else float("nan"),
        "step_reward": float(np.sum(out["reward_sum"]) / steps_per_chunk),
        "arrivals": int(np.sum(out["arrivals"])), "crashes": int(np.sum(out["crashes"])),
        "critic_loss": upd_mean("critic_loss"), "actor_loss": upd_mean("actor_loss", act_w),
        "q_mean": upd_mean("q_mean"), "eps": float(np.asarray(out["eps"])[-1]),
        "buffer_size": buffer_size,
        "demo_frac": upd_mean("demo_frac") if "demo_frac" in out else "",
    }


def _progress(row, total_steps, window):
    eps = sum(r["episodes"] for r in window)

    def wavg(k):
        if not eps:
            return None
        return sum(r[k] * r["episodes"] for r in window if r["episodes"]) / eps

    frac = row["env_steps"] / total_steps
    bar = "#" * int(24 * frac) + "." * (24 - int(24 * frac))
    line = (f"\r[{bar}] {row['env_steps']:>10,d}/{total_steps:,d} steps "
            f"{row['steps_per_s']:>8,.0f} st/s  ret {_fmt(wavg('ep_return'), '8.1f')}  "
            f"succ {_fmt(wavg('success_rate'), '5.2f')}  crash {_fmt(wavg('crash_rate'), '5.2f')}  "
            f"Q {_fmt(row['q_mean'], '7.2f')}  ")
    sys.stdout.write(line)
    sys.stdout.flush()


# ---------------------------------------------------------------------------
# Evaluation

def robot_xy(env, state):
    """Planar robot position [M, 2] of a batch of M states, or None if the env shows none."""
    if hasattr(env, "base_pose") and state.pipeline_state is not None:
        x, y, _ = jax.vmap(env.base_pose)(state.pipeline_state)
        return jnp.stack([x, y], -1)
    for k in ("pos", "xy", "robot_xy", "position"):
        if k in state.info:
            return state.info[k][..., :2]
    return None


def target_xy(env, state):
    for k in ("target", "goal", "target_xy"):
        if k in state.info:
            return state.info[k][..., :2]
    return None


def evaluate(env, algo_name: str, acfg, agent_state, key, missions: int = 20,
             episode_length: int = 500) -> dict:
    """Deterministic policy on `missions` random missions of the single env.

    Outcome of a mission: its first event, arrival (success) or crash
    (collision); neither within `episode_length` steps is a timeout.
    Each mission stops at its first event or when the env reports done.
    """
    env = _ensure_env(env)
    algo = agents.get(algo_name)
    dt = float(getattr(env, "dt", 0.1))

    @jax.jit
    def run(agent_state, key):
        s0 = jax.vmap(env.reset)(jax.random.split(key, missions))
        xy0 = robot_xy(env, s0)
        tgt0 = target_xy(env, s0)

        def step(carry, _):
            s, alive, outcome, steps = carry
            a = algo.policy(acfg, agent_state, s.obs)
            ns = jax.vmap(env.step)(s, a)
            arrive = ns.metrics["arrive"] > 0
            crash = ns.metrics["crash"] > 0
            ended = ns.done > 0
            # 1 success, 2 collision, 3 ended otherwise; 0 still running
            ev = jnp.where(arrive, 1, jnp.where(crash, 2, jnp.where(ended, 3, 0)))
            outcome = jnp.where(alive & (ev > 0), ev, outcome)
            steps = steps + alive.astype(jnp.int32)
            alive_next = alive & (ev == 0)
            xy = robot_xy(env, ns)
            return (ns, alive_next, outcome, steps), (xy, alive)

        init = (s0, jnp.ones((missions,), bool), jnp.zeros((missions,), jnp.int32),
                jnp.zeros((missions,), jnp.int32))
        (_, _, outcome, steps), (xys, alive) = jax.lax.scan(step, init, None, length=episode_length)
        return outcome, steps, xy0, tgt0, xys, alive

    outcome, steps, xy0, tgt0, xys, alive = jax.device_get(run(agent_state, key))
    res = {"missions": missions,
           "success": int(np.sum(outcome == 1)), "collision": int(np.sum(outcome == 2)),
           "timeout": int(np.sum((outcome == 0) | (outcome == 3))),
           "mean_time_s": float(np.mean(steps) * dt), "dt": dt,
           "mean_success_time_s": float(np.mean(steps[outcome == 1]) * dt) if np.any(outcome == 1)
           else float("nan")}
    trajs = None
    if xy0 is not None:
        xys = np.concatenate([np.asarray(xy0)[None], np.asarray(xys)], 0)  # [T+1, M, 2]
        trajs = []
        path = []
        for m in range(missions):
            k = int(steps[m]) + 1
            tr = xys[:k, m]
            trajs.append(tr)
            path.append(float(np.sum(np.linalg.norm(np.diff(tr, axis=0), axis=1))))
        res["mean_path_length_m"] = float(np.mean(path))
        res["path_length_m"] = path
        ok = outcome == 1
        res["mean_success_path_m"] = float(np.mean(np.asarray(path)[ok])) if ok.any() else float("nan")
    else:
        res["mean_path_length_m"] = float("nan")
    res["outcomes"] = [["timeout", "success", "collision", "timeout"][int(o)] for o in outcome]
    res["_trajectories"] = trajs
    res["_targets"] = None if tgt0 is None else np.asarray(tgt0)
    return res


def draw_world(env, ax) -> bool:
    """Draw the env's obstacles when it offers `world_outline` (either drawing on
    an axis, `world_outline(ax)`, or returning patches / [K, 2] polygons)."""
    from matplotlib.patches import Patch

    fn = None
    for obj in (env, getattr(env, "unwrapped", None), getattr(env, "world", None)):
        if obj is not None and hasattr(obj, "world_outline"):
            fn = obj.world_outline
            break
    if fn is None:
        return False
    n_before = len(ax.patches) + len(ax.lines) + len(ax.collections)
    try:
        out = fn(ax)
    except TypeError:
        out = fn()
    drew = len(ax.patches) + len(ax.lines) + len(ax.collections) > n_before
    if isinstance(out, (list, tuple)):
        for sh in out:
            if isinstance(sh, Patch):
                ax.add_patch(sh)
                drew = True
            else:
                arr = np.asarray(sh, dtype=float)
                if arr.ndim == 2 and arr.shape[1] == 2:
                    ax.fill(arr[:, 0], arr[:, 1], color="0.6", alpha=0.8)
                    drew = True
    return drew


def plot_trajectories(env, result: dict, path: str, title: str = "") -> bool:
    """Top-down trajectories (green success, red collision, grey timeout). Returns
    whether the world outline was drawn."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 7))
    drew_world = draw_world(_ensure_env(env), ax)
    colors = {"success": "tab:green", "collision": "tab:red", "timeout": "0.5"}
    trajs = result.get("_trajectories") or []
    for tr, oc in zip(trajs, result["outcomes"]):
        ax.plot(tr[:, 0], tr[:, 1], color=colors[oc], lw=1.2, alpha=0.9)
        ax.plot(tr[-1, 0], tr[-1, 1], "x" if oc == "collision" else ".", color=colors[oc])
    if trajs:
        ax.plot(trajs[0][0, 0], trajs[0][0, 1], "ko", ms=6, label="start")
    tg = result.get("_targets")
    if tg is not None:
        ax.scatter(tg[:, 0], tg[:, 1], marker="*", s=90, c="gold", edgecolors="k", zorder=5,
                   label="targets")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{result['success']}/{result['missions']} success, "
                          f"{result['collision']} collision, {result['timeout']} timeout")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return drew_world
