"""The jitted collect-and-update loop, without I/O: `Loop`, `Carry`, `init`, `make_chunk`.

One chunk is a `lax.scan` of iterations; one iteration is `update_every` vector env
steps (act with exploration, or the agent's warm-up action for the first `random_steps`
transitions; step all envs; insert the N transitions into replay) followed by
`updates_per_step` gradient updates once replay holds `learning_starts` transitions.

Env contract: single-env `reset(key)` / `step(state, action)`, with `observation_space`,
`action_space` and `outcomes` (a `jaxnav.envs.base.JaxnavEnv`; a plain brax Env gets
brax's conventions). `wrap_fn(env, num_envs, episode_length)` returns the batched
auto-resetting env whose `step` fills `info['next_obs']` (true s' before reset),
`info['terminated']` and `info['truncated']` (default: `jaxnav.envs.wrap_for_training`);
`state.metrics` carries the flag of each of the task's outcome events.

Per iteration the chunk reports (summed over its env steps) `episodes`, `ret_sum`,
`reward_sum`, for every outcome the episodes that ended with it, for every event outcome
`<name>_events` (steps that raised its flag), and (averaged over its updates) the agent's
update info, `updated` (whether updates ran) and, with demonstrations, `demo_frac`.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import Any, Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp

from jaxnav import agents, replay as replay_lib, spaces
from jaxnav.envs import base as env_base
from jaxnav.envs import keys
from jaxnav.replay import Replay, Transition
from jaxnav.trainer.config import TrainConfig, check_configs, schedule

PyTree = Any
# the per-sample outputs a prioritized replay consumes; never logged
PER_SAMPLE_KEYS = ("td_error", "q_sa", "q_pi")


class Carry(NamedTuple):
    agent: PyTree
    replay: PyTree         # the replay bundle's state
    env_state: PyTree
    new_episode: jax.Array  # [N] bool: env_state.obs starts a fresh episode
    ep_return: jax.Array    # [N]
    ep_events: tuple        # per outcome event, [N] float 0/1: raised at least once this episode
    key: jax.Array
    vsteps: jax.Array       # int32: vector env steps done
    updates: jax.Array      # int32: gradient updates done


@dataclass(frozen=True, eq=False)
class Loop:
    """The static pieces of a run: everything the jitted chunk closes over."""
    benv: Any
    algo: ModuleType     # the agent's module (its INFO_KEYS, for the log's columns)
    acfg: Any
    agent: agents.AgentFns  # the agent built once for acfg and the env's spaces (`jaxnav.agents.make`)
    replay: Replay
    outcomes: env_base.TaskOutcomes
    obs_space: spaces.Space
    action_space: spaces.Space
    num_envs: int
    chunk_iters: int
    episode_length: int


def default_wrap(env, num_envs: int, episode_length: int):
    from jaxnav.envs.wrappers import wrap_for_training
    return wrap_for_training(env, num_envs=num_envs, episode_length=episode_length)


def make_loop(env, tcfg: TrainConfig, acfg, demos=None, demo_cfg=None,
              wrap_fn: Optional[Callable] = None) -> Loop:
    """Check the inputs (before anything compiles) and build the run's static pieces."""
    obs_space, action_space = env_base.observation_space(env), env_base.action_space(env)
    check_configs(tcfg, acfg, obs_space, action_space)
    episode_length = tcfg.episode_length or env_base.episode_length(env)
    if episode_length is None:
        raise ValueError(f"{type(env).__name__} states no episode_length: set TrainConfig.episode_length")
    if demo_cfg is not None:
        demo_cfg.validate()
    benv = (wrap_fn or default_wrap)(env, tcfg.num_envs, episode_length)
    return Loop(benv=benv, algo=agents.get(tcfg.algo), acfg=acfg,
                agent=agents.make(tcfg.algo, acfg, obs_space, action_space),
                replay=replay_lib.make(acfg, demos, demo_cfg, tcfg.num_envs), outcomes=env_base.outcomes(env),
                obs_space=obs_space, action_space=action_space, num_envs=tcfg.num_envs,
                chunk_iters=schedule(tcfg, acfg).chunk_iters, episode_length=int(episode_length))


def example_transition(loop: Loop) -> Transition:
    """ONE transition of zeros in the env's shapes and dtypes (what shapes the replay buffer)."""
    obs = spaces.zeros(loop.obs_space)
    return Transition(obs=obs, action=spaces.zeros(loop.action_space), reward=jnp.zeros(()),
                      next_obs=obs, terminated=jnp.zeros(()), truncated=jnp.zeros(()))


def init(loop: Loop, seed) -> Carry:
    """The first carry for `seed` (an int, or a traced int32 inside `jit` / `vmap`): call it through
    `make_init` (one compilation) rather than eagerly (about 150 single-op compilations)."""
    key = jax.random.PRNGKey(seed)
    key, k_env, k_agent = jax.random.split(key, 3)
    env_state = loop.benv.reset(k_env)
    n = env_state.obs.shape[0]
    agent = loop.agent.init(k_agent, n)
    z = jnp.zeros((n,), jnp.float32)
    return Carry(agent, loop.replay.init(example_transition(loop)), env_state, jnp.ones((n,), bool), z,
                 tuple(z for _ in loop.outcomes.events), key, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def compiler_options() -> dict:
    """XLA options of the first carry (`make_init`) and the training chunk: on CPU, LLVM's optimisation
    level 1 instead of XLA's default 2, which spends compile time on code that is no faster here.
    Measured on the corridor's default run (512 envs, DDPG parallel_nstep) on a 2-core CPU, CPU seconds
    of each compile, taken alternately in one process: the first carry 2.4-2.8 s against 3.1-3.7 s, the
    chunk 8.6 s against 9.7 s (and 10.3 s against 11.2 s) with its run no slower (2.3-2.7 CPU s
    against 2.7-2.8 s a chunk); the outputs of both are bit-identical to the default's (the pinned
    regression runs, tests/test_regression.py). The evaluator keeps the default: at level 1 an
    evaluation ran 0.25 s against 0.17 s. Other backends: XLA's defaults."""
    return {"xla_backend_optimization_level": 1} if jax.default_backend() == "cpu" else {}


def make_init(loop: Loop, batched: bool = False) -> Callable:
    """`init` for `loop` as one jitted function of the seed: `fn(seed) -> Carry` (one compilation per
    loop, compiled with `compiler_options`); `batched=True`: `fn(seeds)` for an int32 vector of seeds,
    carries stacked on a leading axis."""
    def one(seed):
        return init(loop, seed)
    return jax.jit(jax.vmap(one) if batched else one, compiler_options=compiler_options())


def update_step(algo, acfg, rp: Replay, agent, rstate, updates, key):
    """One gradient update of agent `algo` (an `AgentFns` bundle, or an agent module with its config
    `acfg`) from replay bundle `rp`: sample, update the
    agent (importance weights, demo mask and per-sample outputs as the replay kind needs), set
    priorities. `updates`: gradient updates done so far. Returns (agent, replay state, info)
    with scalar info (`demo_frac`, the batch's demonstration share, with demos)."""
    k_s, k_u = jax.random.split(key)
    batch, smp = rp.sample(rstate, k_s, updates)
    kwargs = {}
    if rp.weighted:
        kwargs["weights"] = smp.weight
    if rp.demos:
        kwargs["demo_mask"] = smp.is_demo
    if rp.per_sample:
        kwargs["per_sample"] = True
    if smp.discount is not None:  # n-step returns: each sample's own gamma^k
        kwargs["discount"] = smp.discount
    if isinstance(algo, agents.AgentFns):
        agent, info = algo.update(agent, batch, k_u, **kwargs)
    else:
        agent, info = algo.update(acfg, agent, batch, k_u, **kwargs)
    info = dict(info)
    if rp.per_sample:
        per_sample = {k: info.pop(k) for k in PER_SAMPLE_KEYS}
        rstate = rp.update_priorities(rstate, smp, per_sample)
        # prioritized batches over-sample large |Q|: report the self-normalised
        # importance-weighted mean, an estimate of the buffer's mean Q as uniform
        # replay reports it (exactly so in expectation at beta = 1)
        w = smp.weight
        info["q_mean"] = jnp.sum(w * per_sample["q_sa"]) / jnp.sum(w) / acfg.reward_scale
    if rp.demos:
        info["demo_frac"] = jnp.mean(smp.is_demo)
    return agent, rstate, info


def update_burst(algo, acfg, rp: Replay, agent, rstate, updates, key, ready):
    """`acfg.updates_per_step` `update_step`s when `ready` (a traced bool), else nothing; info
    averaged over the burst (zeros when skipped). Returns (agent, replay state, updates, info)."""
    def run(args):
        def one(c, k):
            a, s, u = c
            a, s, info = update_step(algo, acfg, rp, a, s, u, k)
            return (a, s, u + 1), info

        (a, s, u), info = jax.lax.scan(one, args, jax.random.split(key, acfg.updates_per_step))
        return a, s, u, jax.tree.map(jnp.mean, info)

    shapes = jax.eval_shape(run, (agent, rstate, updates))[3]

    def skip(args):
        return (*args, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes))

    return jax.lax.cond(ready, run, skip, (agent, rstate, updates))


# salt for the pretraining key: folded into the run's key, so the key stream of the run itself is
# the same with and without pretraining
_PRETRAIN_SALT = 0x9E7


def pretrain(loop: Loop, carry: Carry, num_updates: int, batched: bool = False):
    """`num_updates` gradient updates on the demonstrations alone, before the first env step
    (offline pretraining of actor and critic, as in DQfD and Nair et al.'s BC start): the mixed
    replay draws its whole batch from the demonstrations while the agent's buffer is empty.
    The update counter stays 0, so the demo-share anneal starts with the run. `batched`: the
    carry holds several seeds stacked on a leading axis (`run_seeds`), pretrained in one vmapped
    call (one compile for all of them). Returns (carry, per-update info stacked over the updates)."""
    if not loop.replay.demos or loop.replay.name != "mixed":
        raise ValueError(f"pretraining needs demonstrations in the mixed replay, got {loop.replay.name!r}")
    algo, acfg, rp = loop.agent, loop.acfg, loop.replay

    def run(agent, rstate, key):
        def one(a, k):
            a, _, info = update_step(algo, acfg, rp, a, rstate, jnp.zeros((), jnp.int32), k)
            return a, info
        return jax.lax.scan(one, agent, jax.random.split(jax.random.fold_in(key, _PRETRAIN_SALT), num_updates))

    agent, info = jax.jit(jax.vmap(run) if batched else run)(carry.agent, carry.replay, carry.key)
    return carry._replace(agent=agent), info


def make_chunk(loop: Loop) -> Callable:
    """chunk(carry) -> (carry, per-iteration stats), not yet jitted."""
    algo, acfg, benv, rp, n = loop.agent, loop.acfg, loop.benv, loop.replay, loop.num_envs
    events = loop.outcomes.events

    def env_step(c: Carry, _):
        key, k_act, k_rand = jax.random.split(c.key, 3)
        obs = c.env_state.obs
        agent = algo.observe(c.agent, obs)
        action, agent = algo.act(agent, obs, k_act, c.new_episode)
        if acfg.random_steps > 0:
            warm = algo.warmup_action(k_rand, n)
            action = jnp.where(c.vsteps * n < acfg.random_steps, warm, action)
        ns = benv.step(c.env_state, action)
        info = ns.info
        rstate = rp.add(c.replay, Transition(
            obs=obs, action=action, reward=ns.reward, next_obs=info[keys.NEXT_OBS],
            terminated=info[keys.TERMINATED], truncated=info[keys.TRUNCATED]))
        done = ns.done.astype(jnp.float32)
        ret = c.ep_return + ns.reward
        flags = tuple(ns.metrics[metric].astype(jnp.float32) for _, metric in events)
        seen = tuple(jnp.maximum(prev, f) for prev, f in zip(c.ep_events, flags))
        stats = {"episodes": jnp.sum(done), "ret_sum": jnp.sum(done * ret), "reward_sum": jnp.sum(ns.reward)}
        for (name, _), f, s in zip(events, flags, seen):
            stats[name] = jnp.sum(done * s)
            stats[f"{name}_events"] = jnp.sum(f)
        none = 1.0 - jnp.max(jnp.stack(seen), axis=0) if seen else jnp.ones_like(done)
        stats[loop.outcomes.otherwise] = jnp.sum(done * none)
        keep = 1.0 - done
        c = Carry(agent, rstate, ns, done > 0, ret * keep, tuple(s * keep for s in seen), key, c.vsteps + 1,
                  c.updates)
        return c, stats

    def iteration(c: Carry, _):
        c, stats = jax.lax.scan(env_step, c, None, length=acfg.update_every)
        stats = jax.tree.map(jnp.sum, stats)
        key, k_upd = jax.random.split(c.key)
        ready = rp.can_sample(c.replay, max(acfg.learning_starts, acfg.batch_size))
        agent, rstate, updates, info = update_burst(algo, acfg, rp, c.agent, c.replay, c.updates, k_upd, ready)
        info["updated"] = ready.astype(jnp.float32)
        return c._replace(agent=agent, replay=rstate, key=key, updates=updates), {**stats, **info}

    def chunk(c: Carry):
        return jax.lax.scan(iteration, c, None, length=loop.chunk_iters)

    return chunk
