"""Dynamic-mode env steps/s, MJX physics against the native (mujoco.rollout) backend.

    python -m benchmarks.dynamic [--physics mjx,native] [--envs 1,64,256,1024] [--out DIR] [--name NAME]

Same protocol as benchmarks.throughput: wrap_for_training (auto-reset, time limit),
random actions drawn inside one jitted lax.scan, first call (compile) timed apart,
best of 2 timed calls. Written after the MJX solver cap (iterations 10) landed, to
measure what it changed and what `physics="native"` gives.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import time

from benchmarks import common

PHYSICS = ("mjx", "native")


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


def markdown(doc: dict) -> str:
    lines = [f"# Dynamic mode: {doc['name']}", "",
             f"{doc['timestamp']} | {doc['machine']['cpu_model']} | load average {doc['load_average_start']} "
             f"(start) -> {doc['load_average_end']} (end)", "",
             "Versions: " + ", ".join(f"{k} {v}" for k, v in doc["versions"].items()), "",
             "| physics | envs | steps/s | first call s |", "|---|---:|---:|---:|"]
    lines += [f"| {r['physics']} | {r['envs']} | {common.fmt_rate(r['steps_per_s'])} | {r['first_call_s']} |"
              for r in doc["results"]]
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = common.ArgumentParser(prog="python -m benchmarks.dynamic", description=__doc__.split("\n")[0] + """

    python -m benchmarks.dynamic                             # MJX and native physics (dynamic-cpu-2core.json)
    python -m benchmarks.dynamic --physics native --envs 1,256   # some rows
    python -m benchmarks.dynamic --quick                     # a smoke run into benchmarks/results/quick""",
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--physics", default="mjx,native", help="comma-separated: mjx, native")
    p.add_argument("--envs", default="1,64,256,1024", help="comma-separated batch sizes")
    p.add_argument("--name", default=None, help="results name (default dynamic-cpu-2core; dynamic-quick with --quick)")
    p.add_argument("--out", default=None, help="output directory (default benchmarks/results; with --quick "
                   "benchmarks/results/quick, which git ignores)")
    p.add_argument("--quick", action="store_true", help="native physics at 1 and 4 envs only (smoke test)")
    args = p.parse_args(argv)
    physics = common.choice_list("--physics", args.physics, PHYSICS)
    sizes = common.int_list("--envs", "1,4" if args.quick and args.envs == p.get_default("envs") else args.envs)
    if args.quick and args.physics == p.get_default("physics"):
        physics = ["native"]
    name = args.name or ("dynamic-quick" if args.quick else "dynamic-cpu-2core")
    common.check_name(name)
    out = common.out_dir(args.out, args.quick)
    doc = {"name": name, "quick": args.quick,
           "timestamp": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "machine": common.machine(), "versions": common.versions(),
           "load_average_start": common.load_average(), "results": []}
    for ph in physics:
        for n in sizes:
            doc["results"].append(measure(ph, n))
            print(json.dumps(doc["results"][-1]), flush=True)
    doc["load_average_end"] = common.load_average()
    (out / f"{name}.json").write_text(json.dumps(doc, indent=1) + "\n")
    (out / f"{name}.md").write_text(markdown(doc))
    print(f"wrote {out / (name + '.json')}, {name}.md", flush=True)
    return doc


if __name__ == "__main__":
    main()
