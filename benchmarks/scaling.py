"""Scaling over devices (and processes): env steps/s of the corridor env and of the whole TD3 loop.

    python -m benchmarks.scaling [--devices 1,2] [--num-envs 4096] [--out DIR] [--name NAME]
                                 [--draws exact,table] [--kinds env,update,train] [--no-train]
                                 [--one-core] [--rounds R] [--processes 2] [--quick]

Every row runs in a fresh process, because the number of CPU devices
(`--xla_force_host_platform_device_count`, set by `jaxnav.trainer.distributed.set_host_device_count`)
is fixed when JAX starts. The rows alternate over device counts (1, 2, 1, 2, ... with --rounds) so a
change of machine load hits both sides; ratios are taken within one run.

* ``env``: `wrap_for_training(jaxnav.make("corridor", mode="kinematic"), num_envs=N)` with the lidar
  noise on (`noise_draw` exact or table), the state split over a 1-D mesh of D devices
  (NamedSharding), one jitted `lax.scan` of T steps with random actions drawn inside; median over
  repeats after a warm-up call; compile time apart.
* ``train``: `jaxnav.trainer.train(..., devices=D)`, TD3 preset `parallel` (batch 1024, 2 updates per
  vector step) at N envs: the trainer's per-chunk env steps/s over chunks in which every iteration
  already updated (replay past `learning_starts`).
* ``update``: the TD3 `parallel` learner alone: `updates` gradient updates of its batch (1024) in one
  jitted `lax.scan` on a fixed batch, the batch split over the D devices and the agent replicated
  (the trainer's own layout). Its rate is stated as the env steps per second that the loop could take
  if its updates were the only cost (updates/s x num_envs x update_every / updates_per_step): the
  learner's bound on the `train` row. Like the env rows it records the cores the process kept busy, and
  `--one-core` adds a 1-device row pinned to one core: how much of the machine one device already uses
  (CPU seconds also count XLA's threads waiting for work, so cores busy alone overstates it).
* ``--processes P``: an extra env row (and train row unless --no-train) from P local processes over
  loopback (`jax.distributed`, gloo), one device each; the rate is the global one (all processes' envs).

Writes NAME.json ({"rows": [...]}: kind, devices, processes, num_envs, env_steps_per_s, min/max,
load averages, versions) and NAME.md into --out (default benchmarks/results/).
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import socket
import subprocess
import sys
import time

from benchmarks import common

MODULE = "benchmarks.scaling"


# ============================================================== workers (one per row, in a fresh process)

def _start(p: dict):
    """Before JAX starts: the device count, then jax.distributed for multi-process rows."""
    from jaxnav.trainer import distributed
    if p.get("cores") and hasattr(os, "sched_setaffinity"):  # a reference row pinned to that many cores
        os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:p["cores"]])
    if os.environ.get("JAX_PLATFORMS", "cpu").split(",")[0] in ("", "cpu"):
        distributed.set_host_device_count(p["local_devices"])
    if p.get("processes", 1) > 1:
        distributed.initialize(f"127.0.0.1:{p['port']}", p["processes"], p["process_id"])
    return distributed


def env_worker(p: dict) -> dict:
    distributed = _start(p)
    import jax
    import jax.numpy as jnp
    from jax.sharding import NamedSharding, PartitionSpec as P

    import jaxnav
    from jaxnav.envs import wrap_for_training

    n, T, repeats = p["num_envs"], p["T"], p["repeats"]
    env = jaxnav.make("corridor", mode="kinematic", **{"lidar.noise_draw": p["noise_draw"]})
    mesh = distributed.make_mesh(p["devices"])
    split = NamedSharding(mesh, P(distributed.AXIS))
    per_device = p.get("partition", "gspmd") == "shard_map"
    # gspmd: one global batch, XLA partitions it (the auto-reset's gather over finished envs and its
    # batch-wide branch then cross devices every step); shard_map: each device steps its own n / D envs
    benv = wrap_for_training(env, num_envs=n // p["devices"] if per_device else n)

    def constrain(tree):
        if per_device:
            return tree
        return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, split)
                            if getattr(x, "ndim", 0) >= 1 and x.shape[0] == n else x, tree)

    def rollout(state, key):
        def body(carry, k):
            s, ret = carry
            a = constrain(jax.random.uniform(k, (s.obs.shape[0], 2), minval=-1.0, maxval=1.0))
            s = constrain(benv.step(s, a))
            return (s, ret + jnp.sum(s.reward)), None
        (state, ret), _ = jax.lax.scan(body, (state, jnp.zeros(())), jax.random.split(key, T))
        return state, ret

    if per_device:
        from jax import shard_map
        keyed = NamedSharding(mesh, P(distributed.AXIS))
        reset = jax.jit(shard_map(lambda k: benv.reset(k[0]), mesh=mesh, in_specs=P(distributed.AXIS),
                                  out_specs=P(distributed.AXIS), check_vma=False))
        state = reset(distributed.place(jax.random.split(jax.random.PRNGKey(0), p["devices"]), keyed))
        shardings = jax.tree.map(lambda x: x.sharding, state)

        def one_device(state, keys):
            state, ret = rollout(state, keys[0])
            return state, ret[None]
        step_fn = shard_map(one_device, mesh=mesh, in_specs=(P(distributed.AXIS), P(distributed.AXIS)),
                            out_specs=(P(distributed.AXIS), P(distributed.AXIS)), check_vma=False)
        key_sharding = keyed

        def make_key(seed):
            return distributed.place(jax.random.split(jax.random.PRNGKey(seed), p["devices"]), keyed)
    else:
        state = jax.jit(benv.reset)(jax.random.PRNGKey(0))
        shardings = jax.tree.map(lambda x: split if getattr(x, "ndim", 0) >= 1 and x.shape[0] == n
                                 else NamedSharding(mesh, P()), state)
        state = distributed.place(state, shardings)
        step_fn, key_sharding = rollout, NamedSharding(mesh, P())

        def make_key(seed):
            return distributed.place(jax.random.PRNGKey(seed), key_sharding)
    key = make_key(1)
    t = time.perf_counter()
    fn = jax.jit(step_fn, in_shardings=(shardings, key_sharding),
                 out_shardings=(shardings, key_sharding if per_device else NamedSharding(mesh, P())),
                 donate_argnums=0).lower(state, key).compile()
    compile_s = time.perf_counter() - t
    state, ret = fn(state, key)
    jax.block_until_ready(ret)
    times, cpu = [], []
    for r in range(repeats):
        k = make_key(2 + r)
        t, c = time.perf_counter(), time.process_time()
        state, ret = fn(state, k)
        jax.block_until_ready((state, ret))
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    rates = [n * T / x for x in times]
    # cores this process kept busy (CPU seconds of all its threads / wall): one XLA device already
    # runs a step's fusions on more than one core, which bounds what a second device can add
    return {**p, "env_steps_per_s": common.stats(rates), "cpu_per_wall": round(sum(cpu) / sum(times), 2),
            "compile_s": compile_s, "T": T,
            "devices": len(jax.devices()), "device": str(jax.devices()[0]), "peak_rss_mb": common.peak_rss_mb()}


def train_worker(p: dict) -> dict:
    distributed = _start(p)
    import jax

    import jaxnav
    from jaxnav import agents
    from jaxnav.trainer import TrainConfig, train

    n, chunk_steps, measure = p["num_envs"], p["chunk_steps"], p["measure_chunks"]
    acfg = agents.make_config("td3", p["preset"], **p.get("agent_overrides", {}))
    env = jaxnav.make("corridor", mode="kinematic", **{"lidar.noise_draw": p["noise_draw"]})
    per_chunk = chunk_steps * n
    warm = math.ceil((acfg.learning_starts + acfg.update_every * n) / per_chunk) + 1
    tcfg = TrainConfig(algo="td3", preset=p["preset"], num_envs=n, chunk_steps=chunk_steps,
                       total_steps=(warm + measure) * per_chunk, seed=0)
    res = train(env, tcfg, acfg, out_dir=None, progress=False, tensorboard=False, devices=p["devices"])
    rates = common.full_update_rates(res.history, chunk_steps, acfg, measure)
    return {**p, "env_steps_per_s": common.stats(rates), "compile_s": res.compile_s, "warmup_chunks": warm,
            "measured_chunks": len(rates), "updates": int(res.carry.updates), "batch_size": acfg.batch_size,
            "devices": len(jax.devices()), "device": str(jax.devices()[0]), "peak_rss_mb": common.peak_rss_mb()}


def update_worker(p: dict) -> dict:
    distributed = _start(p)
    import jax
    from jax.sharding import NamedSharding, PartitionSpec as P

    import jaxnav
    from jaxnav import agents
    from jaxnav.envs import base as env_base

    env = jaxnav.make("corridor", mode="kinematic")
    obs_space, action_space = env_base.observation_space(env), env_base.action_space(env)
    algo, acfg = agents.get("td3"), agents.make_config("td3", p["preset"], **p.get("agent_overrides", {}))
    n, batch_size, U = p["num_envs"], acfg.batch_size, p["updates"]
    agent = algo.init(acfg, jax.random.PRNGKey(0), obs_space, action_space, n)
    batch = common.random_transitions(jax.random.PRNGKey(1), (batch_size,), obs_space.shape[0],
                                      action_space.shape[0])
    mesh = distributed.make_mesh(p["devices"])
    rep, split = NamedSharding(mesh, P()), NamedSharding(mesh, P(distributed.AXIS))
    agent, batch = distributed.place(agent, jax.tree.map(lambda _: rep, agent)), \
        distributed.place(batch, jax.tree.map(lambda _: split, batch))

    def updates(agent, batch, key):
        def one(a, k):
            a, info = algo.update(acfg, a, batch, k)
            return a, info["critic_loss"]
        return jax.lax.scan(one, agent, jax.random.split(key, U))

    key = distributed.place(jax.random.PRNGKey(2), rep)
    t = time.perf_counter()
    fn = jax.jit(updates, in_shardings=(rep, split, rep), out_shardings=(rep, rep)).lower(agent, batch, key).compile()
    compile_s = time.perf_counter() - t
    jax.block_until_ready(fn(agent, batch, key))
    times, cpu = [], []
    for r in range(p["repeats"]):
        k = distributed.place(jax.random.PRNGKey(3 + r), rep)
        t, c = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn(agent, batch, k))
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    per_update_env_steps = n * acfg.update_every / acfg.updates_per_step
    rates = [U * per_update_env_steps / x for x in times]
    return {**p, "env_steps_per_s": common.stats(rates), "updates_per_s": common.stats([U / x for x in times]),
            "cpu_per_wall": round(sum(cpu) / sum(times), 2), "compile_s": compile_s, "batch_size": batch_size,
            "devices": len(jax.devices()), "device": str(jax.devices()[0]), "peak_rss_mb": common.peak_rss_mb()}


# ============================================================== driver

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_processes(job: dict, processes: int, timeout: float) -> dict:
    """Start `processes` workers over loopback; the row is process 0's (rates are global)."""
    port = _free_port()
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    procs = []
    for i in range(processes):
        p = dict(job, processes=processes, process_id=i, port=port)
        procs.append(subprocess.Popen([sys.executable, "-m", MODULE, "--worker", json.dumps(p)], env=env,
                                      cwd=str(common.RESULTS_DIR.parents[1]), stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True))
    outs = []
    try:
        for pr in procs:
            outs.append(pr.communicate(timeout=timeout)[0])
    except subprocess.TimeoutExpired:
        for pr in procs:
            pr.kill()
        return {**job, "processes": processes, "error": f"timed out after {timeout:.0f} s"}
    for line in outs[0].splitlines():
        if line.startswith(common.RESULT_TAG):
            return json.loads(line[len(common.RESULT_TAG):])
    return {**job, "processes": processes, "error": f"process 0 gave no result: {outs[0][-1500:]}"}


def plan(args) -> list[dict]:
    devices = [int(d) for d in args.devices.split(",")]
    draws = args.draws.split(",")
    partitions = args.partitions.split(",")
    env_T = 10 if args.quick else 50
    kinds = ("env",) if args.no_train else tuple(args.kinds.split(","))
    jobs = []
    for _ in range(args.rounds):
        for draw in draws if "env" in kinds else ():
            env = dict(kind="env", processes=1, num_envs=args.num_envs, noise_draw=draw, T=env_T,
                       repeats=2 if args.quick else 5)
            for d in devices:
                for part in partitions if d > 1 else ["gspmd"]:  # one device: nothing to partition
                    jobs.append(dict(env, devices=d, local_devices=d, partition=part))
            if args.one_core:
                jobs.append(dict(env, devices=1, local_devices=1, partition="gspmd", cores=1))
        if "update" in kinds:
            update = dict(kind="update", processes=1, num_envs=args.num_envs, preset="parallel",
                          updates=4 if args.quick else 20, repeats=2 if args.quick else 5)
            jobs += [dict(update, devices=d, local_devices=d) for d in devices]
            if args.one_core:
                jobs.append(dict(update, devices=1, local_devices=1, cores=1))
        if "train" in kinds:
            for d in devices:
                jobs.append(dict(kind="train", devices=d, local_devices=d, processes=1, num_envs=args.num_envs,
                                 noise_draw=draws[-1], preset="parallel", chunk_steps=2 if args.quick else 10,
                                 measure_chunks=1 if args.quick else 3,
                                 agent_overrides=dict(learning_starts=args.num_envs) if args.quick else {}))
    if args.processes > 1:
        for kind in [k for k in ("env", "train") if k in kinds]:
            base = next(j for j in jobs if j["kind"] == kind)
            jobs.append(dict(base, devices=args.processes, local_devices=1, processes=args.processes,
                             **({"partition": "gspmd"} if kind == "env" else {})))
    return jobs


def _label(r: dict) -> str:
    return (f"{r['kind']} devices={r['devices']} processes={r['processes']} draw={r.get('noise_draw')}"
            + (f" partition={r['partition']}" if r.get("partition") else ""))


def summarise(rows: list[dict]) -> list[dict]:
    """Median over rounds per (kind, draw, devices, processes), with the ratio to 1 device of the same kind."""
    groups: dict = {}
    for r in rows:
        if "error" not in r:
            groups.setdefault((r["kind"], r.get("noise_draw"), r["devices"], r["processes"],
                               r.get("partition") or "-", r.get("cores") or 0), []).append(r)
    table = []
    for (kind, draw, d, p, part, cores), rs in sorted(groups.items()):
        med = sorted(x["env_steps_per_s"]["median"] for x in rs)[len(rs) // 2]
        cpu = [x["cpu_per_wall"] for x in rs if x.get("cpu_per_wall") is not None]
        table.append(dict(kind=kind, noise_draw=draw, devices=d, processes=p, partition=part,
                          cores=cores or None, cpu_per_wall=sorted(cpu)[len(cpu) // 2] if cpu else None,
                          num_envs=rs[0]["num_envs"],
                          env_steps_per_s=med, rounds=len(rs),
                          load=[x.get("load_average_after") for x in rs]))
    for t in table:
        one = next((u for u in table if u["kind"] == t["kind"] and u["noise_draw"] == t["noise_draw"]
                    and u["devices"] == 1 and u["processes"] == 1 and not u["cores"]), None)
        t["vs_one_device"] = t["env_steps_per_s"] / one["env_steps_per_s"] if one else None
    return table


GOALS = (("env", 2e6, 1.8, "corridor kinematic, noise on, >= 4096 envs: >= 2M env steps/s and >= 1.8x one device"),
         ("train", None, 1.6, "whole TD3 loop at 4096 envs: >= 1.6x one device"))


def markdown(doc: dict) -> str:
    m = doc["machine"]
    lines = [f"# Scaling over devices and processes: {doc['name']}", "",
             f"{doc['timestamp']} | {m['cpu_model']} | {m['logical_cores']} logical cores | load average "
             f"{doc['load_average_start']} (start) -> {doc['load_average_end']} (end) | jax "
             f"{doc['versions'].get('jax')} | `{doc['command']}`", "",
             "Median over rounds of each row's median rate; ratio to one device of the same kind and noise draw "
             "in the same run. Load = 1-min load average after each round's row.", "",
             "| kind | noise draw | devices | processes | partition | envs | env steps/s | vs 1 device | cores busy | load |",
             "|---|---|---:|---:|---|---:|---:|---:|---:|---|"]
    for t in doc["table"]:
        ratio = f"{t['vs_one_device']:.2f}x" if t["vs_one_device"] else "-"
        load = ", ".join(f"{x[0]:.1f}" for x in t["load"] if x)
        part = t.get("partition", "-") + (f", pinned to {t['cores']} core" if t.get("cores") else "")
        busy = f"{t['cpu_per_wall']:.2f}" if t.get("cpu_per_wall") is not None else "-"
        lines.append(f"| {t['kind']} | {t['noise_draw'] or '-'} | {t['devices']} | {t['processes']} | "
                     f"{part} | {t['num_envs']} | "
                     f"{common.fmt_rate(t['env_steps_per_s'])} | {ratio} | {busy} | {load} |")
    errors = [r for r in doc["rows"] if "error" in r]
    for r in errors:
        lines.append(f"\nerror in {_label(r)}: {r['error'][-300:]}")
    pinned = [(t, u) for t in doc["table"] if t["devices"] == 1 and t["processes"] == 1 and t["cores"]
              for u in doc["table"] if u["kind"] == t["kind"] and u["noise_draw"] == t["noise_draw"]
              and u["devices"] == 1 and u["processes"] == 1 and not u["cores"]]
    if pinned:
        lines += ["", "How much of the machine one device already uses (a second device can only add what it leaves "
                      "idle; CPU seconds also count XLA's threads waiting for work, so cores busy alone overstates it):"]
        for t, u in pinned:
            lines.append(f"- {t['kind']}{', draw ' + t['noise_draw'] if t['noise_draw'] else ''}: one device pinned "
                         f"to {t['cores']} core runs {common.fmt_rate(t['env_steps_per_s'])}, unpinned "
                         f"{common.fmt_rate(u['env_steps_per_s'])}: the other cores already give one device "
                         f"{u['env_steps_per_s'] / t['env_steps_per_s']:.2f}x")
    lines += ["", "Goals (this 2-core CPU):"]
    for kind, rate, ratio, text in GOALS:
        best = [t for t in doc["table"] if t["kind"] == kind and t["processes"] == 1 and t["devices"] > 1
                and t["num_envs"] >= 4096]
        if not best:
            lines.append(f"- {text}: not measured in this run")
            continue
        b = max(best, key=lambda t: t["env_steps_per_s"])
        ok = (rate is None or b["env_steps_per_s"] >= rate) and (b["vs_one_device"] or 0) >= ratio
        lines.append(f"- {text}: {'reached' if ok else 'not reached'} ({common.fmt_rate(b['env_steps_per_s'])} "
                     f"env steps/s, {b['vs_one_device']:.2f}x, {b['devices']} devices, draw {b['noise_draw']})")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = common.ArgumentParser(prog="python -m benchmarks.scaling", description=__doc__.split("\n")[0] + """

    python -m benchmarks.scaling                                   # 1 and 2 devices, env and TD3 loop
    python -m benchmarks.scaling --kinds env,update --one-core     # + the learner alone, + one pinned core
    python -m benchmarks.scaling --devices 1,2 --processes 2       # + 2-process rows over loopback""",
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--devices", default="1,2", help="comma-separated device counts (default 1,2)")
    ap.add_argument("--num-envs", type=int, default=4096)
    ap.add_argument("--draws", default="exact,table", help="lidar noise draws for the env rows (jaxnav.sim.noise)")
    ap.add_argument("--partitions", default="gspmd,shard_map",
                    help="env rows on > 1 device: gspmd (one global batch split by XLA) and/or shard_map "
                         "(each device steps its own envs, no cross-device traffic)")
    ap.add_argument("--one-core", action="store_true",
                    help="add a 1-device env row pinned to one core (how much of the machine one device already uses)")
    ap.add_argument("--rounds", type=int, default=1, help="repeat the sweep (alternating device counts)")
    ap.add_argument("--processes", type=int, default=1, help="add rows from P local processes x 1 device")
    ap.add_argument("--kinds", default="env,update,train",
                    help="which rows: env (the env step), update (the TD3 learner alone), train (the whole loop)")
    ap.add_argument("--no-train", action="store_true", help="env rows only (the same as --kinds env)")
    ap.add_argument("--quick", action="store_true", help="tiny rows for a smoke test (< 1 min on a quiet machine)")
    ap.add_argument("--name", default=None, help="results name (default scaling-cpu-2core, scaling-quick)")
    ap.add_argument("--out", default=str(common.RESULTS_DIR), help="output directory")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        p = json.loads(args.worker)
        common.emit({"env": env_worker, "update": update_worker, "train": train_worker}[p["kind"]](p))
        return 0
    devices = common.int_list("--devices", args.devices)
    common.check_positive(args, "num_envs", "rounds", "processes")
    if any(args.num_envs % d for d in devices + [args.processes]):
        common.usage_error(f"--num-envs {args.num_envs}: must be a multiple of every device count {devices} "
                           f"and of --processes {args.processes}")
    common.choice_list("--draws", args.draws, ("exact", "table"))
    common.choice_list("--partitions", args.partitions, ("gspmd", "shard_map"))
    common.choice_list("--kinds", args.kinds, ("env", "update", "train"))
    name = args.name or ("scaling-quick" if args.quick else "scaling-cpu-2core")
    common.check_name(name)
    out = common.out_dir(args.out)
    doc = {"name": name, "command": "python -m benchmarks.scaling " + " ".join(argv if argv is not None
                                                                                 else sys.argv[1:]),
           "timestamp": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "machine": common.machine(), "versions": common.versions(), "load_average_start": common.load_average(),
           "uptime_start": common.uptime_line(), "rows": []}
    t0 = time.perf_counter()
    timeout = 300 if args.quick else 600
    for job in plan(args):
        t = time.perf_counter()
        if job["processes"] > 1:
            res = run_processes(job, job["processes"], timeout)
        else:
            res = common.run_worker(MODULE, job, timeout=timeout)
        res["load_average_after"] = common.load_average()
        res["versions"] = doc["versions"]
        doc["rows"].append(res)
        if "error" in res:
            print(f"{_label(job)}: ERROR {res['error'][-500:]}", flush=True)
        else:
            s = res["env_steps_per_s"]
            print(f"{_label(res)} envs={res['num_envs']}: {common.fmt_rate(s['median'])} env steps/s "
                  f"[{common.fmt_rate(s['min'])}-{common.fmt_rate(s['max'])}] compile {res['compile_s']:.1f}s "
                  f"({time.perf_counter() - t:.0f}s, load {res['load_average_after']})", flush=True)
    doc["wall_s"] = time.perf_counter() - t0
    doc["load_average_end"] = common.load_average()
    doc["table"] = summarise(doc["rows"])
    (out / f"{name}.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    (out / f"{name}.md").write_text(markdown(doc))
    print(markdown(doc))
    print(f"wrote {out / name}.json/.md in {doc['wall_s']:.0f} s")
    return 0 if all("error" not in r for r in doc["rows"]) else 1


if __name__ == "__main__":
    common.run(main)
