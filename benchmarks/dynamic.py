"""Dynamic-mode env steps/s, MJX physics against the native (mujoco.rollout) backend.

    python -m benchmarks.dynamic [--physics mjx,native] [--envs 1,64,256,1024] [--out FILE]

Same protocol as benchmarks.throughput: wrap_for_training (auto-reset, time limit),
random actions drawn inside one jitted lax.scan, first call (compile) timed apart,
best of 2 timed calls. Written after the MJX solver cap (iterations 10) landed, to
measure what it changed and what `physics="native"` gives.
"""
from __future__ import annotations

import argparse
import json
import os
import time


def measure(physics: str, num_envs: int) -> dict:
    import jax
    import jaxnav
    from jaxnav.envs import wrap_for_training

    env = jaxnav.make("corridor", mode="dynamic", physics=physics)
    steps = 20 if num_envs <= 64 else (5 if num_envs <= 256 else 2)
    benv = wrap_for_training(env, num_envs)
    state = jax.jit(benv.reset)(jax.random.PRNGKey(0))

    def body(s, key):
        return benv.step(s, jax.random.uniform(key, (num_envs, 2), minval=-1, maxval=1)), None

    run = jax.jit(lambda s, k: jax.lax.scan(body, s, jax.random.split(k, steps))[0])
    t0 = time.perf_counter()
    state = jax.block_until_ready(run(state, jax.random.PRNGKey(1)))
    first = time.perf_counter() - t0
    best = float("inf")
    for r in range(2):
        t0 = time.perf_counter()
        state = jax.block_until_ready(run(state, jax.random.PRNGKey(2 + r)))
        best = min(best, time.perf_counter() - t0)
    return {"physics": physics, "envs": num_envs, "steps_per_s": round(num_envs * steps / best),
            "first_call_s": round(first, 1), "load_average": os.getloadavg()[0]}


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.dynamic")
    p.add_argument("--physics", default="mjx,native")
    p.add_argument("--envs", default="1,64,256,1024")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    rows = []
    for physics in args.physics.split(","):
        for n in (int(x) for x in args.envs.split(",")):
            rows.append(measure(physics, n))
            print(json.dumps(rows[-1]), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rows, f, indent=1)
    return rows


if __name__ == "__main__":
    main()
