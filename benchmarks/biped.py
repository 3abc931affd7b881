"""Biped throughput: jaxnav's biped (MJX or native physics) against bare MuJoCo C on the same MJCF.

    python -m benchmarks.biped [--envs 1,64,1024,4096] [--mjx-envs 1,64] [--out benchmarks/results/biped-cpu-2core]

Rows, each in its own subprocess (so peak RSS is that row's):
* jaxnav-native / jaxnav-mjx: `jaxnav.make("biped", physics=...)` under `wrap_for_training`
  (auto-reset, time limit), a fixed CPG action, `steps` vector steps in one jitted lax.scan;
  the first call (compile) timed apart, then the best of 2 timed calls.
* bare-native: `mujoco.rollout.Rollout(nthread=all cores)` stepping the same models/robots/sarah.xml
  with the same 10 physics steps per control step and constant controls, no Python in the loop:
  the CPU peer (mjx_pitfalls.md).
Env steps/s are control steps (10 physics steps of 5 ms each). Load average is recorded with
every row: other sessions share these 2 cores, so compare ratios within one run.
A row that does not finish within --row-timeout s is recorded as such.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from benchmarks import common


def _steps(n: int) -> int:
    return max(2, min(200, 20_000 // n))


def row_jaxnav(physics: str, n: int) -> dict:
    import resource

    import jax
    import jax.numpy as jnp

    import jaxnav
    from jaxnav.envs import wrap_for_training
    env = jaxnav.make("biped", physics=physics)
    benv = wrap_for_training(env, n)
    steps = _steps(n)
    action = jnp.tile(jnp.array([0.2, -0.8, 0.0]), (n, 1))
    state = jax.jit(benv.reset)(jax.random.PRNGKey(0))
    run = jax.jit(lambda s: jax.lax.scan(lambda s, _: (benv.step(s, action), None), s, None, length=steps)[0])
    t0 = time.perf_counter()
    state = jax.block_until_ready(run(state))
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(2):
        t0 = time.perf_counter()
        state = jax.block_until_ready(run(state))
        best = min(best, time.perf_counter() - t0)
    return {"backend": f"jaxnav-{physics}", "envs": n, "env_steps_per_s": round(n * steps / best),
            "first_call_s": round(first, 1), "compile_and_first_run_s": round(first, 1),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
            "load_average": round(os.getloadavg()[0], 2)}


def row_bare(n: int) -> dict:
    import resource

    import mujoco
    import numpy as np
    from mujoco import rollout

    from jaxnav.envs import biped
    m = biped.load_model()
    substeps = biped.BipedConfig().substeps
    nthread = os.cpu_count() or 1
    d = mujoco.MjData(m)
    for _ in range(400):
        mujoco.mj_step(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s0, spec)
    steps = _steps(n)
    state = np.tile(s0, (n, 1))
    ctrl = np.zeros((n, steps * substeps, m.nu))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    t0 = time.perf_counter()
    with rollout.Rollout(nthread=nthread) as pool:
        pool.rollout(m, datas, state, ctrl[:, :substeps], nstep=substeps)
        first = time.perf_counter() - t0
        best = float("inf")
        for _ in range(2):
            t0 = time.perf_counter()
            pool.rollout(m, datas, state, ctrl, nstep=steps * substeps)
            best = min(best, time.perf_counter() - t0)
    return {"backend": "bare-native", "envs": n, "env_steps_per_s": round(n * steps / best),
            "first_call_s": round(first, 2), "threads": nthread,
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
            "load_average": round(os.getloadavg()[0], 2)}


def _child(spec: str) -> None:
    backend, n = spec.split(":")
    row = row_bare(int(n)) if backend == "bare" else row_jaxnav(backend, int(n))
    print("ROW " + json.dumps(row), flush=True)


def measure(backend: str, n: int, timeout: float) -> dict:
    try:
        out = subprocess.run([sys.executable, "-m", "benchmarks.biped", "--child", f"{backend}:{n}"],
                             capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        name = "bare-native" if backend == "bare" else f"jaxnav-{backend}"
        return {"backend": name, "envs": n, "env_steps_per_s": None, "timed_out_after_s": timeout,
                "load_average": round(os.getloadavg()[0], 2)}
    for line in out.stdout.splitlines():
        if line.startswith("ROW "):
            return json.loads(line[4:])
    raise RuntimeError(f"row {backend}:{n} failed:\n{out.stderr[-2000:]}")


def markdown(rows: list, meta: dict) -> str:
    bare = {r["envs"]: r["env_steps_per_s"] for r in rows if r["backend"] == "bare-native"}
    lines = [f"# Biped throughput ({meta['machine']}, {meta['date']})", "",
             f"`{meta['command']}`. Env steps = control steps of 10 x 5 ms physics steps. "
             "Other sessions shared the cores: see the load column.", "",
             "| backend | envs | env steps/s | vs bare native C | first call (compile) s | peak RSS MB | load |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        sps = r["env_steps_per_s"]
        ratio = f"{sps / bare[r['envs']]:.2f}x" if sps and bare.get(r["envs"]) else "-"
        lines.append(f"| {r['backend']} | {r['envs']} | {sps if sps else 'timed out after %ss' % r.get('timed_out_after_s')} "
                     f"| {ratio} | {r.get('first_call_s', '-')} | {r.get('peak_rss_mb', '-')} | {r['load_average']} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = common.ArgumentParser(prog="python -m benchmarks.biped")
    p.add_argument("--envs", default="1,64,1024,4096", help="batch sizes for native and bare rows")
    p.add_argument("--mjx-envs", default="1,64", help="batch sizes for MJX rows ('' for none)")
    p.add_argument("--row-timeout", type=float, default=240.0)
    p.add_argument("--out", default=None, help="path prefix: writes PREFIX.json and PREFIX.md")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        return _child(args.child)
    # empty items skipped ('' for none)
    envs, mjx_envs = ([] if not t.strip(",") else common.int_list(f, ",".join(x for x in t.split(",") if x))
                      for f, t in (("--envs", args.envs), ("--mjx-envs", args.mjx_envs)))
    common.check_positive(args, "row_timeout")
    common.out_prefix(args.out)
    # interleaved per batch size, so a change in the machine's load hits the rows compared together alike
    plan = [(b, n) for n in sorted(set(envs) | set(mjx_envs))
            for b in ("bare", "native", "mjx") if (n in mjx_envs if b == "mjx" else n in envs)]
    rows = []
    for backend, n in plan:
        rows.append(measure(backend, n, args.row_timeout))
        print(json.dumps(rows[-1]), flush=True)
    import platform
    meta = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
            "date": time.strftime("%Y-%m-%dT%H:%MZ", time.gmtime()),
            "command": "python -m benchmarks.biped " + " ".join(argv if argv is not None else sys.argv[1:])}
    if args.out:
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out + ".json", "w") as f:
            json.dump({**meta, "rows": rows}, f, indent=1)
        with open(args.out + ".md", "w") as f:
            f.write(markdown(rows, meta))
    return rows


if __name__ == "__main__":
    common.run(main)
