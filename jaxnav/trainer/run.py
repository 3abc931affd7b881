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

import concurrent.futures
import dataclasses
import functools
import os
import time
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import agents
from jaxnav.replay import DemoConfig
from jaxnav.trainer import checkpoint, records
from jaxnav.trainer import resume as resume_lib
from jaxnav.trainer.config import TrainConfig, check_configs, schedule
from jaxnav.trainer.evaluate import make_evaluator, mission_outcomes
from jaxnav.trainer.loop import Carry, Loop, compiler_options, init, make_chunk, make_init, make_loop, pretrain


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
    # in-training evaluation (TrainConfig.eval_every): the first evaluation where every mission reached
    # the goal as {"env_steps", "wall_s" (since train() was called, compile included), "chunk"}, else None
    time_to_solve: Optional[dict] = None
    wall_s: float = 0.0   # train() from call to return: env build, compile, chunks, evaluations
    eval_s: float = 0.0   # in-training evaluations (compile included)
    # the compiled in-training evaluator (`evaluate.make_evaluator(..., per_mission=True, trajectories=True)`)
    # and its (missions, steps, eval seed): `evaluate(..., evaluator=)` reuses it for the same missions
    evaluator: Any = None
    eval_spec: Optional[tuple] = None
    # wall-clock instants (time.time()): "called" (train() called), "first_chunk" (the first chunk starts:
    # start-up ends), "solved" (the first all-goal evaluation, else None), "end" (the last chunk's end);
    # benchmarks.startup reads them
    timeline: Optional[dict] = None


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
    info_cols = records.info_columns(loop.algo, list(stats), loop.outcomes)
    metric_cols = list(jax.eval_shape(loop.agent.metrics, compiled.out_info[0].agent))
    return info_cols, metric_cols, records.columns(loop.outcomes, info_cols, metric_cols, loop.replay.demos)


def _eval_env(env, eval_env):
    """`eval_env` (default `env`), checked to have `env`'s observation and action spaces."""
    if eval_env is None:
        return env
    from jaxnav.envs import base as env_base
    for what in ("observation_space", "action_space"):
        a, b = getattr(env_base, what)(env), getattr(env_base, what)(eval_env)
        if a != b:
            raise ValueError(f"eval_env's {what} {b.describe()} differs from the training env's {a.describe()}")
    return eval_env


def train(env, tcfg: Optional[TrainConfig], acfg=None, out_dir: Optional[str] = None,
          resume: Optional[str] = None, wrap_fn: Optional[Callable] = None,
          progress: bool = True, tensorboard: bool = True,
          stop_after_chunks: Optional[int] = None, env_name: str = "", demos=None,
          demo_cfg: Optional[DemoConfig] = None, devices: Any = None,
          checkpoint_replay: Optional[bool] = None, eval_env=None) -> TrainResult:
    """Train `tcfg.algo` on `env` (an Env or a name for `jaxnav.make`).

    With `tcfg.eval_every` > 0 the deterministic policy is evaluated every that many chunks (and
    after the last) on `tcfg.eval_missions` fixed missions (`evaluate.make_evaluator`, compiled
    once); each evaluation adds `eval_<outcome>` counts, `eval_missions`, `eval_s`,
    `eval_elapsed_s` (seconds since train() was called) and `mission_outcomes` (one letter per
    mission, `evaluate.mission_codes`: which missions failed, not only how many) to that chunk's row. `tcfg.until_solved` stops at the first evaluation where every mission reached
    the task's goal (`TrainResult.time_to_solve`).

    resume: a run directory holding checkpoint.npz; its saved configurations are used (the
    ones passed here are ignored, except a `tcfg` that only lengthens the schedule:
    `jaxnav.trainer.resume.continuation`) and output goes to `out_dir` or, if None, back into that
    directory. Its env and every array's shape are checked against the header before anything
    compiles (`jaxnav.trainer.resume`: one-line ValueError). stop_after_chunks simulates an interruption (checkpoint, then return) for
    tests. demos: demonstration transitions (`jaxnav.demos.load`'s, or any `Transition`
    batch) learned from with `demo_cfg` (default `DemoConfig()`: 50/50 mixed sampling).
    devices: data-parallel over a device mesh (an int, devices or a Mesh; `jaxnav.trainer.distributed`).
    checkpoint_replay: False writes checkpoints without the replay buffer (much smaller; a
    resume from one is not bit-identical); None: True, or on resume the checkpoint's choice.
    eval_env: the task the in-training evaluation runs (default `env`), e.g. the study's task
    where `env` trains with a curriculum (NavConfig.random_start_fraction); same spaces as `env`.
    """
    t_call, cpu_call = time.perf_counter(), time.process_time()
    timeline = {"called": time.time(), "first_chunk": None, "solved": None}
    if resume is not None:
        ckpt = os.path.join(resume, checkpoint.CHECKPOINT)
        if not os.path.exists(ckpt):
            raise ValueError(f"--resume {resume}: no {checkpoint.CHECKPOINT} there")
        meta = checkpoint.read_meta(ckpt)
        checkpoint_replay = meta.get("replay_saved", True) if checkpoint_replay is None else checkpoint_replay
        tcfg = resume_lib.train_config(meta, tcfg)  # the checkpoint's, or its continuation (--steps)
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
    eval_env = _eval_env(env, eval_env)
    loop = make_loop(env, tcfg, acfg, demos, demo_cfg, wrap_fn)
    if resume is not None:  # the checkpoint's env and every array's shape, before anything compiles
        resume_lib.check_env(resume, meta, env)
        resume_lib.check_shapes(resume, meta, jax.eval_shape(lambda: init(loop, tcfg.seed)))
    n = tcfg.num_envs
    sched = schedule(tcfg, acfg)
    steps_per_chunk, num_chunks = sched.steps_per_chunk, sched.num_chunks

    start_chunk, prev_wall, solved_before = 0, 0.0, None
    # tcfg.restart_after: evaluations in a row without a goal, and restarts so far (checkpointed)
    stall = {"evals_without_goal": 0, "restarts": 0}
    if resume is not None:
        resume_meta = checkpoint.read_meta(os.path.join(resume, checkpoint.CHECKPOINT))
        start_chunk = resume_meta["chunk"]
        solved_before = resume_meta.get("time_to_solve")  # kept in every later checkpoint
        stall.update(resume_meta.get("restart_state", {}))
    bar = records.Progress(num_chunks * steps_per_chunk, loop.outcomes, enabled=progress)
    bar.note(records.schedule_note(tcfg.total_steps, sched, n) if start_chunk == 0 else None)

    pretrain_notes = []   # shown after the compile's progress line

    def first_carry():
        c = make_init(loop)(tcfg.seed)  # one compilation (eagerly: one per op, ~150)
        if resume is not None:   # a checkpoint is past any pretraining
            c, meta = checkpoint.load(os.path.join(resume, checkpoint.CHECKPOINT), c)
            return c, meta.get("wall_s", 0.0)
        c, pretrain_notes[:] = _pretrained(loop, c, demo_cfg)
        return c, 0.0

    t0 = time.perf_counter()
    with bar.compiling():
        loop, carry, prev_wall, chunk_fn, ev = _compile(loop, tcfg, eval_env, first_carry, devices)
    compile_s = time.perf_counter() - t0
    for text in pretrain_notes:
        bar.note(text)
    info_cols, _, fields = _columns(loop, chunk_fn)
    if tcfg.eval_every:
        if ev.fn is None:  # with devices: for the sharded carry's agent
            ev = _make_evaluation(loop, tcfg, eval_env, carry.agent)
        fields = fields + _eval_fields(loop.outcomes)
        fields = fields + (["restarts"] if tcfg.restart_after else [])
    time_to_solve, last_eval = None, {}

    meta_base = {"train_config": dataclasses.asdict(tcfg), "agent_config": dataclasses.asdict(acfg),
                 "algo": tcfg.algo, "env": env_name, "num_chunks": num_chunks,
                 "steps_per_chunk": steps_per_chunk, "outcomes": list(loop.outcomes.names),
                 "demo_config": dataclasses.asdict(demo_cfg) if demo_cfg is not None else None,
                 # the signature a --resume checks first (jaxnav.trainer.resume)
                 "command": resume_lib.current_command(), "env_config": resume_lib.env_signature(env)}
    ckpt_path = os.path.join(out_dir, checkpoint.CHECKPOINT) if out_dir else None
    # several processes: process 0 writes the run directory (the others join the checkpoint's gather)
    logger = records.Logger(out_dir if jax.process_index() == 0 else None, fields, start_chunk, tensorboard)
    history, train_s, eval_s = [], 0.0, ev.compile_s
    ep_window = []  # recent chunks' episode stats for a smoother progress line
    weights = dict(loop.agent.info_weights)
    saved = []

    def save(c, chunk_done, wall):
        if ckpt_path:
            if devices is not None:  # every process joins the gather; process 0 writes
                from jaxnav.trainer import distributed
                c = distributed.gather(c)
                if jax.process_index() != 0:
                    return
            sizes = checkpoint.save(ckpt_path, c, {**meta_base, "chunk": chunk_done, "wall_s": wall,
                                                   "env_steps": chunk_done * steps_per_chunk,
                                                   "restart_state": dict(stall),
                                                   "time_to_solve": solved_before or time_to_solve},
                                    replay=checkpoint_replay is not False)
            if not saved:  # the first one: say where and how big (a few runs can fill a disk)
                bar.note(checkpoint.describe(ckpt_path, sizes))
            saved.append(sizes)

    try:
        timeline["first_chunk"] = time.time()
        for ci in range(start_chunk, num_chunks):
            t1 = time.perf_counter()
            new_carry, out = chunk_fn(carry)
            out = jax.device_get(out)
            dt = time.perf_counter() - t1
            train_s += dt

            i = records.finite_rows_check(out, info_cols)
            if i is not None:
                step = (ci * sched.chunk_iters + i + 1) * acfg.update_every * n
                save(carry, ci, prev_wall + train_s)
                raise FloatingPointError(
                    f"non-finite loss at env step {step} (chunk {ci}, iteration {i}); last good "
                    f"checkpoint (env step {ci * steps_per_chunk}) saved"
                    + (f" in {ckpt_path}" if ckpt_path else " nowhere (no out_dir)"))
            carry = new_carry

            row = records.summarise(out, ci, steps_per_chunk, dt, prev_wall + train_s, int(carry.updates),
                                    int(loop.replay.size(carry.replay)),
                                    jax.device_get(loop.agent.metrics(carry.agent)), loop.outcomes, info_cols,
                                    weights)
            done_chunks = ci + 1
            solved = False
            if ev.fn is not None and (done_chunks % tcfg.eval_every == 0 or done_chunks == num_chunks):
                t_e = time.perf_counter()
                counts, _, positions, _ = jax.device_get(ev.fn(carry.agent, ev.key))
                dt_e = time.perf_counter() - t_e
                eval_s += dt_e
                last_eval, codes, solved, restart = _judge(loop, tcfg, counts, positions, stall,
                                                           time_to_solve is not None)
                last_eval.update(eval_s=round(dt_e, 3), eval_elapsed_s=round(time.perf_counter() - t_call, 1))
                row.update(last_eval, mission_outcomes=codes)
                if restart:
                    carry = carry._replace(agent=restarted_agent(loop, carry.agent, tcfg.seed, stall["restarts"]))
                    bar.note(f"no goal in {tcfg.restart_after} evaluations in a row: agent restarted "
                             f"(restart {stall['restarts']}) at env step {row['env_steps']:,}; replay kept")
                if solved and time_to_solve is None:
                    # 3 decimals, as metrics.csv: coarser rounding could put it past the run's own wall_s
                    timeline["solved"] = time.time()
                    time_to_solve = {"env_steps": row["env_steps"], "chunk": ci,
                                     "wall_s": round(time.perf_counter() - t_call, 3),
                                     # CPU seconds of this process (all threads): a load-independent cost
                                     "cpu_s": round(time.process_time() - cpu_call, 3)}
            if tcfg.restart_after:
                row["restarts"] = stall["restarts"]
            history.append(row)
            logger.write(row)
            ep_window = (ep_window + [row])[-10:]
            bar.update({**last_eval, **row}, ep_window)
            if solved and tcfg.until_solved and done_chunks < num_chunks:
                save(carry, done_chunks, prev_wall + train_s)
                break
            if tcfg.checkpoint_every and done_chunks % tcfg.checkpoint_every == 0 and done_chunks < num_chunks:
                save(carry, done_chunks, prev_wall + train_s)
            if stop_after_chunks is not None and done_chunks - start_chunk >= stop_after_chunks \
                    and done_chunks < num_chunks:
                save(carry, done_chunks, prev_wall + train_s)
                break
        else:
            save(carry, num_chunks, prev_wall + train_s)
    finally:
        timeline["end"] = time.time()
        logger.close()
        bar.close()
    return TrainResult(carry, history, tcfg, acfg, compile_s, train_s, int(carry.vsteps) * n, out_dir, loop,
                       fields, time_to_solve, time.perf_counter() - t_call, eval_s, ev.fn, ev.spec, timeline)


class _Evaluation(NamedTuple):
    fn: Any = None            # the compiled evaluator (None: no in-training evaluation)
    key: Any = None           # its missions' key
    spec: Optional[tuple] = None  # (missions, steps, eval seed): `TrainResult.eval_spec`
    compile_s: float = 0.0


def _make_evaluation(loop: Loop, tcfg: TrainConfig, eval_env, example_agent) -> _Evaluation:
    """The in-training evaluator of `train`, compiled once: `tcfg.eval_missions` missions from the key
    10_000 + seed (or `tcfg.eval_seed`), of `tcfg.eval_steps` steps (default: the task's episode)."""
    from jaxnav.envs import base as env_base
    t0 = time.perf_counter()
    steps = int(tcfg.eval_steps or env_base.episode_length(eval_env) or loop.episode_length)
    seed = 10_000 + tcfg.seed if tcfg.eval_seed is None else tcfg.eval_seed
    key = jax.random.PRNGKey(seed)
    fn = make_evaluator(eval_env, loop.agent, loop.acfg, tcfg.eval_missions, steps, key, example_agent,
                        per_mission=True, trajectories=True)
    return _Evaluation(fn, key, (tcfg.eval_missions, steps, seed), time.perf_counter() - t0)


def _compile(loop: Loop, tcfg: TrainConfig, eval_env, first_carry: Callable, devices=None):
    """Build the first carry (`first_carry() -> (carry, wall_s so far)`) and compile the chunk and the
    evaluator. Returns (loop, carry, wall_s so far, compiled chunk, `_Evaluation`)."""
    if devices is not None:  # env batch, replay and learner batch split over the devices (GSPMD)
        from jaxnav.trainer import distributed
        carry, prev_wall = first_carry()
        loop, carry, chunk_fn = distributed.compile_chunk(loop, carry, devices)
        return loop, carry, prev_wall, chunk_fn, _Evaluation()  # the evaluator: once the carry is sharded
    # The chunk compiles from the carry's shapes on a second thread while this one builds the carry and
    # compiles the evaluator: XLA compiles without the GIL, so on 2 cores start-up takes about the
    # chunk's compile alone.
    shapes = jax.eval_shape(lambda: init(loop, tcfg.seed))
    ev = _Evaluation()
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        compiling = pool.submit(lambda: jax.jit(make_chunk(loop)).lower(shapes).compile(compiler_options()))
        try:
            carry, prev_wall = first_carry()
            if tcfg.eval_every:
                ev = _make_evaluation(loop, tcfg, eval_env, carry.agent)
        finally:
            chunk_fn = compiling.result()
    return loop, carry, prev_wall, chunk_fn, ev


def _eval_fields(outcomes) -> list[str]:
    """metrics.csv columns of an in-training evaluation (train and run_seeds write the same ones)."""
    return [f"eval_{n}" for n in outcomes.names] + ["eval_missions", "eval_s", "eval_elapsed_s", "mission_outcomes"]


def _pretrained(loop: Loop, carry: Carry, demo_cfg: Optional[DemoConfig],
                batched: bool = False) -> tuple[Carry, list]:
    """The carry after `demo_cfg.pretrain_updates` updates on the demonstrations alone (none: as
    given), and a note for the progress output. `batched`: seeds stacked (`loop.pretrain`)."""
    num = demo_cfg.pretrain_updates if demo_cfg is not None else 0
    if not num:
        return carry, []
    t0 = time.perf_counter()
    carry, info = pretrain(loop, carry, num, batched=batched)
    losses = {k: float(jnp.mean(v[..., -1])) for k, v in info.items() if k in ("critic_loss", "actor_loss")}
    return carry, [f"pretrained on the demonstrations: {num} updates in {time.perf_counter() - t0:.1f} s"
                   + "".join(f", last {k} {v:.3g}" for k, v in losses.items())]


def _judge(loop: Loop, tcfg: TrainConfig, counts, positions, stall: dict, solved_before: bool):
    """One seed's in-training evaluation judged, as `train` and `run_seeds` both do: (the row's fields
    `eval_<outcome>` and `eval_missions`, the missions' outcome letters, whether every mission reached the
    goal, whether the agent restarts now). A restart comes after `tcfg.restart_after` evaluations in a
    row without any goal, in a seed that has not solved (`stall` counts them, in place)."""
    names, goal = loop.outcomes.names, loop.outcomes.goal
    fields = {f"eval_{n}": int(c) for n, c in zip(names, counts)}
    fields["eval_missions"] = tcfg.eval_missions
    solved = goal is not None and fields[f"eval_{goal}"] == tcfg.eval_missions
    restart = (bool(tcfg.restart_after) and goal is not None and not solved and not solved_before
               and _restart_due(stall, fields[f"eval_{goal}"], tcfg.restart_after))
    return fields, mission_outcomes(positions, names), solved, restart


def _restart_due(stall: dict, goals_reached: int, restart_after: int) -> bool:
    """Count one unsolved evaluation into `stall` ({"evals_without_goal", "restarts"}, updated in place):
    True (and one more restart counted) when it makes `restart_after` in a row without a goal."""
    stall["evals_without_goal"] = 0 if goals_reached else stall["evals_without_goal"] + 1
    if stall["evals_without_goal"] < restart_after:
        return False
    stall["restarts"] += 1
    stall["evals_without_goal"] = 0
    return True


def restarted_agent(loop: Loop, agent, seed: int, restart: int):
    """A fresh agent (networks, optimiser, exploration) for `TrainConfig.restart_after`, from a key folded
    from the seed and the restart count; the observation normaliser (`norm`, where the agent has one)
    is kept, so the replay's observations keep their scale. One compilation per loop."""
    return _restart_fn(loop)(agent, jnp.asarray(seed, jnp.int32), jnp.asarray(restart, jnp.int32))


@functools.lru_cache(maxsize=8)
def _restart_fn(loop: Loop):
    def fn(agent, seed, restart):
        key = jax.random.fold_in(jax.random.PRNGKey(seed), 1_000_003 + restart)
        fresh = loop.agent.init(key, loop.num_envs)
        if hasattr(agent, "norm") and hasattr(fresh, "_replace"):
            fresh = fresh._replace(norm=agent.norm)
        # the same structure, shapes and dtypes as before, so the compiled chunk runs it as it is
        return jax.tree.map(lambda new, old: jnp.asarray(new, old.dtype).reshape(old.shape), fresh, agent)
    return jax.jit(fn)


@dataclass
class SeedsResult:
    rows: list            # per seed, the per-chunk rows (`jaxnav.trainer.records.summarise`)
    carry: Carry          # the seeds' carries, stacked on a leading axis
    compile_s: float
    chunks_s: float
    loop: Loop
    columns: list
    # per seed (with tcfg.eval_every): the first all-goal evaluation {"env_steps", "wall_s", "chunk"}
    # (wall_s: since run_seeds was called, all seeds sharing the machine), or None
    time_to_solve: Optional[list] = None
    # per seed (with tcfg.eval_every): its agent state at that first all-goal evaluation (host
    # arrays), or None: what an early-stopping user keeps when later updates undo the solve
    solved_agents: Optional[list] = None


def run_seeds(env, tcfg: TrainConfig, acfg, seeds: Sequence[int], demos=None,
              demo_cfg: Optional[DemoConfig] = None, wrap_fn: Optional[Callable] = None,
              num_chunks: Optional[int] = None, label: str = "",
              on_chunk: Optional[Callable[[int, int, list, float], None]] = None,
              eval_env=None) -> SeedsResult:
    """Train one configuration on several seeds at once: each seed's carry is built as in
    `train` and stacked, and one `jit(vmap(chunk))` steps them all (one compile).

    num_chunks: default from `tcfg.total_steps`. on_chunk(ci, num_chunks, rows of this
    chunk per seed, seconds so far) is called after every chunk (progress output). No files
    are written; a non-finite loss raises FloatingPointError naming the seed and chunk.
    `tcfg.eval_every` evaluates every seed on its own fixed missions (key 10_000 + seed, or
    `tcfg.eval_seed`) as in `train` (one vmapped evaluator); `tcfg.until_solved` stops once every
    seed has solved (a solved seed keeps training until then). eval_env: as in `train`.
    """
    if len(seeds) < 1 or len(set(seeds)) != len(seeds):
        raise ValueError(f"need one or more distinct seeds, got {list(seeds)}")
    eval_env = _eval_env(env, eval_env)
    loop = make_loop(env, tcfg, acfg, demos, demo_cfg if demos is not None else None, wrap_fn)
    sched = schedule(tcfg, acfg)
    num_chunks = num_chunks or sched.num_chunks
    carry = make_init(loop, batched=True)(jnp.asarray(seeds, jnp.int32))  # one compilation for all seeds
    carry, _ = _pretrained(loop, carry, demo_cfg if demos is not None else None, batched=True)
    t0 = time.perf_counter()
    fn = jax.jit(jax.vmap(make_chunk(loop))).lower(carry).compile(compiler_options())
    compile_s = time.perf_counter() - t0
    stats = jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape[1:], s.dtype), fn.out_info[1])
    info_cols = records.info_columns(loop.algo, list(stats), loop.outcomes)
    metric_cols = list(jax.eval_shape(jax.vmap(loop.agent.metrics), fn.out_info[0].agent))
    fields = records.columns(loop.outcomes, info_cols, metric_cols, loop.replay.demos)
    weights = dict(loop.agent.info_weights)
    evaluator = None
    if tcfg.eval_every:
        from jaxnav.envs import base as env_base
        eval_steps = int(tcfg.eval_steps or env_base.episode_length(eval_env) or loop.episode_length)
        eval_keys = jnp.stack([jax.random.PRNGKey(10_000 + s if tcfg.eval_seed is None else tcfg.eval_seed)
                               for s in seeds])
        evaluator = make_evaluator(eval_env, loop.agent, acfg, tcfg.eval_missions, eval_steps, eval_keys,
                                   carry.agent, batched=True, per_mission=True)
        fields = fields + _eval_fields(loop.outcomes)
    solved_at = [None for _ in seeds]
    solved_agents = [None for _ in seeds]
    stalls = [{"evals_without_goal": 0, "restarts": 0} for _ in seeds]  # tcfg.restart_after, as in `train`
    if tcfg.restart_after:
        fields = fields + ["restarts"]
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
        metrics = jax.device_get(jax.vmap(loop.agent.metrics)(carry.agent))
        for i, seed in enumerate(seeds):
            o = jax.tree.map(lambda x: x[i], out)
            if records.finite_rows_check(o, info_cols) is not None:
                raise FloatingPointError(f"{label} seed {seed}: non-finite loss in chunk {ci}")
            rows[i].append(records.summarise(o, ci, sched.steps_per_chunk, dt, t_chunks, int(upd[i]), int(size[i]),
                                             {k: v[i] for k, v in metrics.items()}, loop.outcomes, info_cols,
                                             weights))
        if evaluator is not None and ((ci + 1) % tcfg.eval_every == 0 or ci + 1 == num_chunks):
            t_e = time.perf_counter()
            counts, _, positions = (np.asarray(a) for a in jax.device_get(evaluator(carry.agent, eval_keys)))
            dt_e = round(time.perf_counter() - t_e, 3)
            elapsed = round(time.perf_counter() - t0, 1)
            for i in range(len(seeds)):
                ev, codes, solved, restart = _judge(loop, tcfg, counts[i], positions[i], stalls[i],
                                                    solved_at[i] is not None)
                rows[i][-1].update(ev, eval_s=dt_e, eval_elapsed_s=elapsed, mission_outcomes=codes)
                if solved and solved_at[i] is None:
                    solved_at[i] = {"env_steps": rows[i][-1]["env_steps"], "chunk": ci, "wall_s": elapsed}
                    solved_agents[i] = jax.device_get(jax.tree.map(lambda x: x[i], carry.agent))
                if restart:
                    fresh = restarted_agent(loop, jax.tree.map(lambda x: x[i], carry.agent), seeds[i],
                                            stalls[i]["restarts"])
                    carry = carry._replace(agent=jax.tree.map(lambda x, f: x.at[i].set(f), carry.agent, fresh))
        if tcfg.restart_after:
            for i in range(len(seeds)):
                rows[i][-1]["restarts"] = stalls[i]["restarts"]
        if on_chunk is not None:
            on_chunk(ci, num_chunks, [r[-1] for r in rows], t_chunks)
        if tcfg.until_solved and all(x is not None for x in solved_at):
            break
    return SeedsResult(rows, carry, compile_s, t_chunks, loop, fields,
                       solved_at if evaluator is not None else None,
                       solved_agents if evaluator is not None else None)


__all__ = ["TrainResult", "train", "SeedsResult", "run_seeds", "agent_config_from"]
