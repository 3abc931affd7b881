"""Whole-loop throughput: env steps/s of collect + replay + updates, per algo and env count.

    python -m benchmarks.training_loop                       # td3 + ddpg, parallel preset, 256/512/1024 envs
    python -m benchmarks.training_loop --algos td3 --num-envs 1024 --chunks 3

Each configuration is compiled once (compile time reported apart), run for one
warm-up chunk, then timed over --chunks chunks with learning already on (the
buffer is pre-filled past learning_starts by the warm-up chunk), so the number
includes every gradient update the preset does per vector step.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time


def measure(env, algo: str, preset: str, num_envs: int, chunk_steps: int, chunks: int, **overrides):
    import jax

    from jaxnav import agents, train

    acfg = agents.make_config(algo, preset, **overrides)
    # learning must already be on in the timed chunks
    acfg = dataclasses.replace(acfg, learning_starts=min(acfg.learning_starts, num_envs * chunk_steps // 2))
    tcfg = train.TrainConfig(algo=algo, preset=preset, num_envs=num_envs, total_steps=1,
                             chunk_steps=chunk_steps).validate()
    train.check_configs(tcfg, acfg)
    benv = train._default_wrap(env, num_envs, tcfg.episode_length)
    alg = agents.get(algo)
    carry = train.init_carry(benv, alg, acfg, tcfg)
    iters = max(1, chunk_steps // acfg.update_every)
    t0 = time.perf_counter()
    fn = jax.jit(train.make_chunk_fn(benv, alg, acfg, num_envs, iters)).lower(carry).compile()
    compile_s = time.perf_counter() - t0
    carry, out = fn(carry)
    jax.block_until_ready(out)
    t1 = time.perf_counter()
    for _ in range(chunks):
        carry, out = fn(carry)
    jax.block_until_ready(out)
    dt = time.perf_counter() - t1
    steps = chunks * iters * acfg.update_every * num_envs
    return {"algo": algo, "preset": preset, "num_envs": num_envs, "batch": acfg.batch_size,
            "updates_per_vector_step": acfg.updates_per_step / acfg.update_every,
            "env_steps_per_s": round(steps / dt), "updates_per_s": round(chunks * iters * acfg.updates_per_step / dt, 1),
            "compile_s": round(compile_s, 1)}


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.training_loop")
    p.add_argument("--env", default="corridor")
    p.add_argument("--algos", default="td3,ddpg")
    p.add_argument("--preset", default="parallel")
    p.add_argument("--num-envs", default="256,512,1024")
    p.add_argument("--chunk-steps", type=int, default=50)
    p.add_argument("--chunks", type=int, default=2)
    args = p.parse_args(argv)
    import jaxnav

    env = jaxnav.make(args.env)
    rows = []
    for algo in args.algos.split(","):
        for n in (int(x) for x in args.num_envs.split(",")):
            r = measure(env, algo, args.preset, n, args.chunk_steps, args.chunks)
            rows.append(r)
            print(json.dumps(r), flush=True)
    return rows


if __name__ == "__main__":
    main()
