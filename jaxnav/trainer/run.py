"""Running the loop: `train` (one seed, with checkpoints, logs and exact resume) and `run_seeds`
(several seeds side by side as one vmapped, jitted chunk function: one compile for all).

Python runs only between chunks: progress bar, metrics.csv, TensorBoard, checkpoints,
NaN checks. Demonstrations (`demos=`, `demo_cfg=`) make the replay a demonstration
replay (`jaxnav.replay.demos`: mixed sampling, or the study's prioritized buffer) inside
the same jitted chunks; they count toward `learning_starts`, so with enough of them
updates start at once. A run with demonstrations resumes only when given the same
demonstrations again.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import agents
from jaxnav.replay import DemoConfig
from jaxnav.trainer import checkpoint, logging
from jaxnav.trainer.config import TrainConfig, check_configs, schedule
from jaxnav.trainer.loop import Carry, Loop, init, make_chunk, make_loop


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
    loop: Loop
    columns: list


def _tuplify(d: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}


def agent_config_from(meta: dict):
    """The agent config a checkpoint's header records."""
    tcfg = meta["train_config"]
    cls = type(agents.make_config(tcfg["algo"], tcfg["preset"]))
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(meta["agent_config"]) - known)
    if unknown:
        raise ValueError(f"checkpoint's agent config has fields {unknown} that {cls.__name__} does not know")
    return cls(**_tuplify(meta["agent_config"]))


def _columns(loop: Loop, compiled) -> tuple[list, list, list]:
    stats = compiled.out_info[1]
    info_cols = logging.info_columns(loop.algo, list(stats), loop.outcomes)
    metric_cols = list(jax.eval_shape(loop.algo.metrics, compiled.out_info[0].agent))
    return info_cols, metric_cols, logging.columns(loop.outcomes, info_cols, metric_cols, loop.replay.demos)


def train(env, tcfg: Optional[TrainConfig], acfg=None, out_dir: Optional[str] = None,
          resume: Optional[str] = None, wrap_fn: Optional[Callable] = None,
          progress: bool = True, tensorboard: bool = True,
          stop_after_chunks: Optional[int] = None, env_name: str = "", demos=None,
          demo_cfg: Optional[DemoConfig] = None, devices: Any = None) -> TrainResult:
    """Train `tcfg.algo` on `env` (an Env or a name for `jaxnav.make`).

    resume: a run directory holding checkpoint.npz; its saved configurations are used (the
    ones passed here are ignored) and output goes to `out_dir` or, if None, back into that
    directory. stop_after_chunks simulates an interruption (checkpoint, then return) for
    tests. demos: demonstration transitions (`jaxnav.demos.load`'s, or any `Transition`
    batch) learned from with `demo_cfg` (default `DemoConfig()`: 50/50 mixed sampling).
    devices: data-parallel over a device mesh (an int, devices or a Mesh; `jaxnav.trainer.distributed`).
    """
    if resume is not None:
        ckpt = os.path.join(resume, checkpoint.CHECKPOINT)
        if not os.path.exists(ckpt):
            raise ValueError(f"--resume {resume}: no {checkpoint.CHECKPOINT} there")
        meta = checkpoint.read_meta(ckpt)
        tcfg = TrainConfig(**meta["train_config"])
        acfg = agent_config_from(meta)
        out_dir = out_dir or resume
        if meta.get("demo_config") is not None:
            if demos is None:
                raise ValueError(f"--resume {resume}: that run learned from demonstrations; "
                                 "pass the same demonstrations to resume it")
            demo_cfg = DemoConfig(**meta["demo_config"])
        elif demos is not None:
            raise ValueError(f"--resume {resume}: that run had no demonstrations")
    if demos is None:
        demo_cfg = None
    elif demo_cfg is None:
        demo_cfg = DemoConfig()
    if acfg is None:
        acfg = agents.make_config(tcfg.algo, tcfg.preset)
    check_configs(tcfg, acfg)  # before an env is built (building one compiles its scan)
    if isinstance(env, str):
        import jaxnav
        env_name = env_name or env
        env = jaxnav.make(env)
    loop = make_loop(env, tcfg, acfg, demos, demo_cfg, wrap_fn)
    n = tcfg.num_envs
    sched = schedule(tcfg, acfg)
    steps_per_chunk, num_chunks = sched.steps_per_chunk, sched.num_chunks

    carry = init(loop, tcfg.seed)
    start_chunk, prev_wall = 0, 0.0
    if resume is not None:
        carry, meta = checkpoint.load(os.path.join(resume, checkpoint.CHECKPOINT), carry)
        start_chunk, prev_wall = meta["chunk"], meta.get("wall_s", 0.0)

    t0 = time.perf_counter()
    if devices is None:
        chunk_fn = jax.jit(make_chunk(loop)).lower(carry).compile()
    else:  # env batch, replay and learner batch split over the devices (GSPMD)
        from jaxnav.trainer import distributed
        loop, carry, chunk_fn = distributed.compile_chunk(loop, carry, devices)
    compile_s = time.perf_counter() - t0
    info_cols, _, fields = _columns(loop, chunk_fn)

    meta_base = {"train_config": dataclasses.asdict(tcfg), "agent_config": dataclasses.asdict(acfg),
                 "algo": tcfg.algo, "env": env_name, "num_chunks": num_chunks,
                 "steps_per_chunk": steps_per_chunk, "outcomes": list(loop.outcomes.names),
                 "demo_config": dataclasses.asdict(demo_cfg) if demo_cfg is not None else None}
    ckpt_path = os.path.join(out_dir, checkpoint.CHECKPOINT) if out_dir else None
    logger = logging.Logger(out_dir, fields, start_chunk, tensorboard)
    history, train_s = [], 0.0
    ep_window = []  # recent chunks' episode stats for a smoother progress line
    weights = dict(getattr(loop.algo, "INFO_WEIGHTS", {}))

    def save(c, chunk_done, wall):
        if ckpt_path:
            if devices is not None:  # every process joins the gather; process 0 writes
                c = distributed.gather(c)
                if jax.process_index() != 0:
                    return
            checkpoint.save(ckpt_path, c, {**meta_base, "chunk": chunk_done, "wall_s": wall,
                                           "env_steps": chunk_done * steps_per_chunk})

    try:
        for ci in range(start_chunk, num_chunks):
            t1 = time.perf_counter()
            new_carry, out = chunk_fn(carry)
            out = jax.device_get(out)
            dt = time.perf_counter() - t1
            train_s += dt

            i = logging.finite_rows_check(out, info_cols)
            if i is not None:
                step = (ci * sched.chunk_iters + i + 1) * acfg.update_every * n
                save(carry, ci, prev_wall + train_s)
                raise FloatingPointError(
                    f"non-finite loss at env step {step} (chunk {ci}, iteration {i}); last good "
                    f"checkpoint (env step {ci * steps_per_chunk}) saved"
                    + (f" in {ckpt_path}" if ckpt_path else " nowhere (no out_dir)"))
            carry = new_carry

            row = logging.summarise(out, ci, steps_per_chunk, dt, prev_wall + train_s, int(carry.updates),
                                    int(loop.replay.size(carry.replay)),
                                    jax.device_get(loop.algo.metrics(carry.agent)), loop.outcomes, info_cols,
                                    weights)
            history.append(row)
            logger.write(row)
            ep_window = (ep_window + [row])[-10:]
            if progress:
                logging.progress(row, num_chunks * steps_per_chunk, ep_window, loop.outcomes)
            done_chunks = ci + 1
            if tcfg.checkpoint_every and done_chunks % tcfg.checkpoint_every == 0 and done_chunks < num_chunks:
                save(carry, done_chunks, prev_wall + train_s)
            if stop_after_chunks is not None and done_chunks - start_chunk >= stop_after_chunks \
                    and done_chunks < num_chunks:
                save(carry, done_chunks, prev_wall + train_s)
                break
        else:
            save(carry, num_chunks, prev_wall + train_s)
    finally:
        logger.close()
        if progress:
            sys.stdout.write("\n")
            sys.stdout.flush()
    return TrainResult(carry, history, tcfg, acfg, compile_s, train_s, int(carry.vsteps) * n, out_dir, loop,
                       fields)


@dataclass
class SeedsResult:
    rows: list            # per seed, the per-chunk rows (`jaxnav.trainer.logging.summarise`)
    carry: Carry          # the seeds' carries, stacked on a leading axis
    compile_s: float
    chunks_s: float
    loop: Loop
    columns: list


def run_seeds(env, tcfg: TrainConfig, acfg, seeds: Sequence[int], demos=None,
              demo_cfg: Optional[DemoConfig] = None, wrap_fn: Optional[Callable] = None,
              num_chunks: Optional[int] = None, label: str = "",
              on_chunk: Optional[Callable[[int, int, list, float], None]] = None) -> SeedsResult:
    """Train one configuration on several seeds at once: each seed's carry is built as in
    `train` and stacked, and one `jit(vmap(chunk))` steps them all (one compile).

    num_chunks: default from `tcfg.total_steps`. on_chunk(ci, num_chunks, rows of this
    chunk per seed, seconds so far) is called after every chunk (progress output). No files
    are written; a non-finite loss raises FloatingPointError naming the seed and chunk.
    """
    if len(seeds) < 1 or len(set(seeds)) != len(seeds):
        raise ValueError(f"need one or more distinct seeds, got {list(seeds)}")
    loop = make_loop(env, tcfg, acfg, demos, demo_cfg if demos is not None else None, wrap_fn)
    sched = schedule(tcfg, acfg)
    num_chunks = num_chunks or sched.num_chunks
    carries = [init(loop, s) for s in seeds]
    carry = jax.tree.map(lambda *x: jnp.stack(x), *carries)
    del carries
    t0 = time.perf_counter()
    fn = jax.jit(jax.vmap(make_chunk(loop))).lower(carry).compile()
    compile_s = time.perf_counter() - t0
    stats = jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape[1:], s.dtype), fn.out_info[1])
    info_cols = logging.info_columns(loop.algo, list(stats), loop.outcomes)
    metric_cols = list(jax.eval_shape(jax.vmap(loop.algo.metrics), fn.out_info[0].agent))
    fields = logging.columns(loop.outcomes, info_cols, metric_cols, loop.replay.demos)
    weights = dict(getattr(loop.algo, "INFO_WEIGHTS", {}))
    rows = [[] for _ in seeds]
    t_chunks = 0.0
    for ci in range(num_chunks):
        t1 = time.perf_counter()
        carry, out = fn(carry)
        out = jax.device_get(out)
        dt = time.perf_counter() - t1
        t_chunks += dt
        upd = np.asarray(jax.device_get(carry.updates))
        size = np.asarray(jax.device_get(jax.vmap(loop.replay.size)(carry.replay)))
        metrics = jax.device_get(jax.vmap(loop.algo.metrics)(carry.agent))
        for i, seed in enumerate(seeds):
            o = jax.tree.map(lambda x: x[i], out)
            if logging.finite_rows_check(o, info_cols) is not None:
                raise FloatingPointError(f"{label} seed {seed}: non-finite loss in chunk {ci}")
            rows[i].append(logging.summarise(o, ci, sched.steps_per_chunk, dt, t_chunks, int(upd[i]), int(size[i]),
                                             {k: v[i] for k, v in metrics.items()}, loop.outcomes, info_cols,
                                             weights))
        if on_chunk is not None:
            on_chunk(ci, num_chunks, [r[-1] for r in rows], t_chunks)
    return SeedsResult(rows, carry, compile_s, t_chunks, loop, fields)


__all__ = ["TrainResult", "train", "SeedsResult", "run_seeds", "agent_config_from"]
