"""Biped throughput: jaxnav's biped (MJX or native physics) against bare MuJoCo C on the same MJCF.

    python -m benchmarks.biped [--envs 1,64,1024,4096] [--mjx-envs 1,64] [--native-backends ffi,callback]
                               [--rounds 1] [--out benchmarks/results/biped-cpu-2core]

Rows, each in its own subprocess (so peak RSS is that row's):
* jaxnav-native-ffi / jaxnav-native-callback / jaxnav-mjx: `jaxnav.make("biped", physics=...,
  native_backend=...)` (native physics through the XLA FFI custom call or through
  jax.pure_callback into mujoco.rollout; jaxnav/sim/native.py) under `wrap_for_training`
  (auto-reset, time limit), a fixed CPG action, `steps` vector steps in one jitted lax.scan;
  the first call (compile) timed apart, then the best of 2 timed calls.
* bare-native: `mujoco.rollout.Rollout(nthread=all cores)` stepping the same models/robots/sarah.xml
  with the same 10 physics steps per control step and constant controls, no Python in the loop:
  the CPU peer (mjx_pitfalls.md).
Env steps/s are control steps (10 physics steps of 5 ms each). Load average is recorded with
every row: other sessions share these 2 cores, so compare ratios within one run; `--rounds R`
repeats the whole interleaved plan R times and each row's ratio is to the bare row of its round.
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


def jaxnav_runner(physics: str, n: int, native_backend: str = "auto"):
    """(name, run(): one timed call, env steps per call, compile-and-first-call seconds).
    native_backend "ffi-f32" / "callback-f32": that backend with native_exact=False (every control
    step restarts from the float32 state: the older, less exact behaviour)."""
    import jax
    import jax.numpy as jnp

    import jaxnav
    from jaxnav.envs import wrap_for_training
    backend, _, f32 = native_backend.partition("-")
    env = jaxnav.make("biped", physics=physics, native_backend=backend, native_exact=not f32)
    name = "jaxnav-mjx" if physics == "mjx" else f"jaxnav-native-{env._native.backend}" + ("-f32" if f32 else "")
    benv = wrap_for_training(env, n)
    steps = _steps(n)
    action = jnp.tile(jnp.array([0.2, -0.8, 0.0]), (n, 1))
    box = [jax.jit(benv.reset)(jax.random.PRNGKey(0))]
    scan = jax.jit(lambda s: jax.lax.scan(lambda s, _: (benv.step(s, action), None), s, None, length=steps)[0])

    def run():
        box[0] = jax.block_until_ready(scan(box[0]))
    t0 = time.perf_counter()
    run()
    return name, run, n * steps, time.perf_counter() - t0


def bare_runner(n: int):
    """mujoco.rollout on all cores, the same MJCF, 10 physics steps per control step, constant controls."""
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
    pool = rollout.Rollout(nthread=nthread)
    t0 = time.perf_counter()
    pool.rollout(m, datas, state, ctrl[:, :substeps], nstep=substeps)
    first = time.perf_counter() - t0

    def run():
        pool.rollout(m, datas, state, ctrl, nstep=steps * substeps)
    return "bare-native", run, n * steps, first


def _best(run, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best


def _rss_load() -> dict:
    import resource
    return {"peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
            "load_average": round(os.getloadavg()[0], 2)}


def row_jaxnav(physics: str, n: int, native_backend: str = "auto") -> dict:
    name, run, per_call, first = jaxnav_runner(physics, n, native_backend)
    best = _best(run, 2)
    return {"backend": name, "envs": n, "env_steps_per_s": round(per_call / best),
            "first_call_s": round(first, 1), "compile_and_first_run_s": round(first, 1), **_rss_load()}


def row_bare(n: int) -> dict:
    name, run, per_call, first = bare_runner(n)
    best = _best(run, 2)
    return {"backend": name, "envs": n, "env_steps_per_s": round(per_call / best), "first_call_s": round(first, 2),
            "threads": os.cpu_count() or 1, **_rss_load()}


def rows_interleaved(n: int, backends: list, repeats: int) -> list:
    """All runners in one process, timed in turn `repeats` times (bare, then each jaxnav backend, ...;
    the order rotated by one each turn):
    a change in the machine's load hits every backend alike. Per backend: best and median call; the
    ratio to bare is the median over repeats of (bare call time / this call time) in the same turn."""
    import statistics
    runners = [bare_runner(n)] + [jaxnav_runner("native", n, b) for b in backends]
    times = {name: [] for name, *_ in runners}
    cpu = {name: [] for name, *_ in runners}
    for turn in range(repeats):
        # each turn starts one runner later, so no backend always runs right after another one
        for name, run, _per, _first in runners[turn % len(runners):] + runners[:turn % len(runners)]:
            t0, c0 = time.perf_counter(), time.process_time()
            run()
            times[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    bare = times["bare-native"]
    rows = []
    for name, _run, per_call, first in runners:
        t = times[name]
        rows.append({"backend": name, "envs": n, "env_steps_per_s": round(per_call / min(t)),
                     "median_env_steps_per_s": round(per_call / statistics.median(t)),
                     "vs_bare_paired_median": round(statistics.median(b / x for b, x in zip(bare, t)), 3),
                     "vs_bare_paired_min": round(min(b / x for b, x in zip(bare, t)), 3),
                     "vs_bare_paired_max": round(max(b / x for b, x in zip(bare, t)), 3),
                     # CPU seconds (all threads) per env step: the work done, whatever the others' load
                     "cpu_us_per_env_step": round(1e6 * statistics.median(cpu[name]) / per_call, 1),
                     "repeats": repeats, "first_call_s": round(first, 2), "mode": "interleaved", **_rss_load()})
    return rows


def _child(spec: str) -> None:
    backend, n = spec.split(":", 1)
    if backend.startswith("mix"):  # mix-R:N:b1,b2 (interleaved, R repeats)
        n, names = n.split(":")
        for row in rows_interleaved(int(n), names.split(","), int(backend.split("-")[1])):
            print("ROW " + json.dumps(row), flush=True)
        return
    if backend == "bare":
        row = row_bare(int(n))
    elif backend == "mjx":
        row = row_jaxnav("mjx", int(n))
    else:
        row = row_jaxnav("native", int(n), native_backend=backend)
    print("ROW " + json.dumps(row), flush=True)


def measure(backend: str, n: int, timeout: float) -> dict:
    try:
        out = subprocess.run([sys.executable, "-m", "benchmarks.biped", "--child", f"{backend}:{n}"],
                             capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        name = {"bare": "bare-native", "mjx": "jaxnav-mjx"}.get(backend, f"jaxnav-native-{backend}")
        return {"backend": name, "envs": n, "env_steps_per_s": None, "timed_out_after_s": timeout,
                "load_average": round(os.getloadavg()[0], 2)}
    for line in out.stdout.splitlines():
        if line.startswith("ROW "):
            return json.loads(line[4:])
    raise RuntimeError(f"row {backend}:{n} failed:\n{out.stderr[-2000:]}")


def measure_interleaved(n: int, backends: list, repeats: int, timeout: float) -> list:
    try:
        out = subprocess.run([sys.executable, "-m", "benchmarks.biped", "--child",
                              f"mix-{repeats}:{n}:{','.join(backends)}"], capture_output=True, text=True,
                             timeout=timeout)
    except subprocess.TimeoutExpired:
        return [{"backend": "interleaved", "envs": n, "env_steps_per_s": None, "timed_out_after_s": timeout,
                 "load_average": round(os.getloadavg()[0], 2)}]
    rows = [json.loads(line[4:]) for line in out.stdout.splitlines() if line.startswith("ROW ")]
    if not rows:
        raise RuntimeError(f"interleaved rows at {n} envs failed:\n{out.stderr[-2000:]}")
    return rows


def markdown(rows: list, meta: dict) -> str:
    bare = {(r.get("round", 1), r["envs"]): r["env_steps_per_s"] for r in rows if r["backend"] == "bare-native"}
    lines = [f"# Biped throughput ({meta['machine']}, {meta['date']})", "",
             f"`{meta['command']}`. Env steps = control steps of 10 x 5 ms physics steps. "
             "Other sessions shared the cores: see the load column.", "",
             "| round | backend | envs | env steps/s | vs bare native C (same round) | CPU us / env step "
             "| first call (compile) s | peak RSS MB | load |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        sps = r["env_steps_per_s"]
        b = bare.get((r.get("round", 1), r["envs"]))
        ratio = f"{sps / b:.2f}x" if sps and b else "-"
        if "vs_bare_paired_median" in r:  # interleaved: the paired per-turn ratio, median (min-max)
            ratio = (f"{r['vs_bare_paired_median']:.2f}x ({r['vs_bare_paired_min']:.2f}-{r['vs_bare_paired_max']:.2f}, "
                     f"{r['repeats']} paired calls)")
        lines.append(f"| {r.get('round', 1)} | {r['backend']} | {r['envs']} | {sps if sps else 'timed out after %ss' % r.get('timed_out_after_s')} "
                     f"| {ratio} | {r.get('cpu_us_per_env_step', '-')} | {r.get('first_call_s', '-')} | {r.get('peak_rss_mb', '-')} | {r['load_average']} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = common.ArgumentParser(prog="python -m benchmarks.biped")
    p.add_argument("--envs", default="1,64,1024,4096", help="batch sizes for native and bare rows")
    p.add_argument("--mjx-envs", default="1,64", help="batch sizes for MJX rows ('' for none)")
    p.add_argument("--native-backends", default="ffi,callback",
                   help="native physics backends to measure (ffi, callback, and ffi-f32 / callback-f32: "
                        "without the exact float64 state; '' for none)")
    p.add_argument("--rounds", type=int, default=1, help="repeat the whole interleaved plan this many times")
    p.add_argument("--interleaved", type=int, default=0, metavar="K",
                   help="K > 0: per batch size one process times bare and the native backends in turn K times "
                        "(paired ratios; no MJX rows); 0: each row in its own process")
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
    common.check_positive(args, "rounds")
    common.check_positive(args, "interleaved", allow_zero=True)
    backends = [b for b in args.native_backends.split(",") if b]
    for b in backends:
        if b not in ("ffi", "callback", "ffi-f32", "callback-f32"):
            p.error(f"--native-backends: {b!r} is not valid: use ffi, callback, ffi-f32, callback-f32")
    common.out_prefix(args.out)
    # interleaved per batch size, so a change in the machine's load hits the rows compared together alike
    plan = [(b, n) for n in sorted(set(envs) | set(mjx_envs))
            for b in ("bare", *backends, "mjx") if (n in mjx_envs if b == "mjx" else n in envs)]
    rows = []
    if args.interleaved:
        if not backends:
            p.error("--interleaved needs at least one of --native-backends")
        plan = [("mix", n) for n in sorted(set(envs))]
    for rnd, (backend, n) in ((r, x) for r in range(1, args.rounds + 1) for x in plan):
        got = measure_interleaved(n, backends, args.interleaved, args.row_timeout) if backend == "mix" \
            else [measure(backend, n, args.row_timeout)]
        for row in got:
            rows.append({"round": rnd, **row})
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
