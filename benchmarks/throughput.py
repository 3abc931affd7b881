"""Env steps per second: jaxnav (JAX / MJX, batched, auto-reset) against native MuJoCo C and single-env loops.

    python -m benchmarks.throughput [--quick] [--name NAME] [--out DIR] [--repeats R]

One *step* is one 0.1 s control step of one robot: motion (exact planar arc in kinematic mode, 20 MJX
physics substeps of 5 ms in dynamic mode), a 24-beam lidar scan, the reward and, for the jaxnav rows,
the time limit and fresh auto-reset of `jaxnav.envs.wrap_for_training`.

Rows (every measured row runs in a fresh subprocess, so each one's peak RSS is its own):

* ``jax``: `wrap_for_training(jaxnav.make(world, mode=mode), num_envs=N)`; one jitted `lax.scan` over T
  steps with uniform random actions in [-1, 1] drawn inside the scan; compile time (lower + compile of
  that scan) reported apart from the timed runs; median / min / max over repeats after one warm-up call.
* ``native``: MuJoCo C through `mujoco.rollout` on all cores (one MjData per thread) stepping the same
  compiled world + robot (`compose_xml(world, robot, mode)`) plus 24 `rangefinder` sensors on sites at the
  `base_scan` pose with the lidar's beam angles (checked equal to jaxnav's scan at the start pose).
  No reward, no resets, no noise: it only moves robots and casts rays, so it is the cheaper side.
  - kinematic: the planar model (slide x, slide y, hinge yaw), its 0.1 s timestep, with three velocity
    actuators added on the planar joints (open-loop random world-frame velocities; rollout cannot close the
    unicycle loop), one `mj_step` (with the 24 rangefinders) per control step.
  - dynamic: the wheeled free-base model with its wheel velocity actuators, 5 ms timestep, wheel commands
    from random (v, w) held for the 20 substeps of a control step.  Three variants:
    ``lidar_per_control_step`` (the peer: 19 substeps with sensors disabled, then one with the 24
    rangefinders, as two rollout calls per control step), ``lidar_every_substep`` (one rollout; MuJoCo
    computes sensors at every substep: 20x the rays) and ``physics_only`` (sensors disabled).
* ``pyloop``: a plain Python loop over one `mujoco.MjData` (what a Gazebo/PyBullet-style single-env loop
  costs): random action, `mj_step` (kinematic: qvel set from the unicycle command; dynamic: wheel ctrl and
  20 substeps), `jaxnav.sim.lidar.mj_ray_scan` (24 `mj_ray` calls), range filter + noise, reward terms,
  crash / time-limit reset.
* reference: Gazebo at real time with 0.1 s steps = 10 steps/s; CoppeliaSim 17-22 steps/s (the studies'
  reported rates).  Not measured here.

Memory: each worker (one per row, except under --quick, where all rows share one process) reports ru_maxrss (peak RSS of its whole process: Python, jax, XLA compilation and
the batch) and the RSS after building the env but before batching; the marginal memory per 1000 envs is
the slope of peak RSS between the two largest batch sizes of a sweep.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import pathlib
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np

from benchmarks import common

MODULE = "benchmarks.throughput"
ROBOT = "waffle_pi"
GAZEBO = 10.0
COPPELIA = (17.0, 22.0)

FULL = {
    ("corridor", "kinematic"): [1, 16, 256, 1024, 4096, 16384],
    ("maze", "kinematic"): [1, 16, 256, 1024, 4096, 16384],
    ("corridor", "dynamic"): [1, 16, 64, 256],
}
QUICK = {
    ("corridor", "kinematic"): [1, 64],
}
# native rows for pairs that have no jax row in --quick (dynamic MJX alone compiles for ~45 s)
QUICK_NATIVE_EXTRA = {("corridor", "dynamic"): [4]}


def rollout_length(mode: str, n: int, quick: bool) -> int:
    """Control steps per timed call: enough work per call, bounded for the small batches."""
    if mode == "dynamic":
        target, lo, hi = (40, 2, 5) if quick else (800, 5, 50)
    else:
        target, lo, hi = (20_000, 10, 200) if quick else (400_000, 20, 2000)
    return int(min(hi, max(lo, math.ceil(target / n))))


# ============================================================== jax worker

def jax_worker(p: dict) -> dict:
    import jax
    import jax.numpy as jnp

    import jaxnav
    from jaxnav.envs import wrap_for_training

    n, T, repeats = p["n"], p["T"], p["repeats"]
    t = time.perf_counter()
    overrides = {}
    if "noise_sigma" in p:  # what-if row: the same env with another lidar noise level
        import dataclasses
        from jaxnav.sim import lidar as L
        overrides["lidar"] = dataclasses.replace(L.PRESETS["hrse"], noise_sigma=float(p["noise_sigma"]))
    env = jaxnav.make(p["world"], mode=p["mode"], robot=ROBOT, **overrides)
    make_s = time.perf_counter() - t
    rss_env = common.current_rss_mb()
    peak_env = common.peak_rss_mb()
    benv = wrap_for_training(env, num_envs=n)

    def rollout(state, key):
        def body(carry, k):
            s, ret, ended = carry
            a = jax.random.uniform(k, (n, 2), minval=-1.0, maxval=1.0)
            s = benv.step(s, a)
            return (s, ret + jnp.sum(s.reward), ended + jnp.sum(s.done)), None
        zero = jnp.zeros((), jnp.float32)
        (state, ret, ended), _ = jax.lax.scan(body, (state, zero, zero), jax.random.split(key, T))
        return state, ret, ended

    t = time.perf_counter()
    state = jax.jit(benv.reset)(jax.random.PRNGKey(0))
    jax.block_until_ready(state)
    reset_s = time.perf_counter() - t
    t = time.perf_counter()
    compiled = jax.jit(rollout, donate_argnums=0).lower(state, jax.random.PRNGKey(1)).compile()
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    state, ret, ended = compiled(state, jax.random.PRNGKey(2))
    jax.block_until_ready(ret)
    first_s = time.perf_counter() - t
    times = []
    for r in range(repeats):
        t = time.perf_counter()
        state, ret, ended = compiled(state, jax.random.PRNGKey(3 + r))
        jax.block_until_ready((state, ret))
        times.append(time.perf_counter() - t)
    rates = [n * T / x for x in times]
    return {**p, "steps_per_s": common.stats(rates), "times_s": times, "compile_s": compile_s,
            "reset_compile_and_run_s": reset_s, "first_call_s": first_s, "make_s": make_s,
            "episodes_ended_last_call": float(ended), "mean_reward_last_call": float(ret) / (n * T),
            "rss_after_env_mb": rss_env, "peak_rss_before_batch_mb": peak_env,
            "peak_rss_mb": common.peak_rss_mb(), "device": str(jax.devices()[0])}


# ============================================================== native MuJoCo C

def rangefinder_xml(world: str, mode: str, angles) -> str:
    """compose_xml(world, robot, mode) plus one rangefinder per beam at the base_scan pose."""
    from jaxnav.sim import diffdrive

    root = ET.fromstring(diffdrive.compose_xml(world, ROBOT, mode))
    base = site = None
    for body in root.iter("body"):
        s = body.find("site[@name='base_scan']")
        if s is not None:
            base, site = body, s
    sensor = root.find("sensor")
    if sensor is None:
        sensor = ET.SubElement(root, "sensor")
    for k, a in enumerate(angles):
        ET.SubElement(base, "site", name=f"beam_{k}", pos=site.get("pos"), size="0.005",
                      zaxis=f"{math.cos(a):.12f} {math.sin(a):.12f} 0")
        ET.SubElement(sensor, "rangefinder", name=f"beam_{k}", site=f"beam_{k}")
    for geom in root.iter("geom"):
        if geom.get("name") == "target":
            # rangefinders see every geom group; mj_ray skips only fully transparent geoms, and jaxnav's
            # lidar (like the study's) does not see the target marker
            geom.set("rgba", "0 0 0 0")
    if mode == "kinematic":
        act = root.find("actuator")
        if act is None:
            act = ET.SubElement(root, "actuator")
        for j in ("root_x", "root_y", "root_yaw"):
            ET.SubElement(act, "velocity", name=f"drive_{j}", joint=j, kv="100")
    return ET.tostring(root, encoding="unicode")


def _start_state(m, mode, start_pose):
    import mujoco
    d = mujoco.MjData(m)
    x, y, yaw = start_pose
    if mode == "kinematic":
        d.qpos[:3] = [x, y, yaw]
    else:
        d.qpos[:3] = [x, y, 0.0]
        d.qpos[3:7] = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    return d, state


def _commands(rng, n, T, cfg, robot):
    a = rng.uniform(-1.0, 1.0, size=(n, T, 2))
    linear = np.clip(0.5 * (a[..., 1] + 1.0) * cfg.max_linear_cmd, -robot.max_linear, robot.max_linear)
    angular = np.clip(a[..., 0] * cfg.max_angular_cmd, -robot.max_angular, robot.max_angular)
    return linear, angular


def native_worker(p: dict) -> dict:
    import mujoco
    from mujoco import rollout as mjr

    import jaxnav

    n, T, repeats, mode = p["n"], p["T"], p["repeats"], p["mode"]
    env = jaxnav.make(p["world"], mode=mode, robot=ROBOT)
    cfg = env.config
    m = mujoco.MjModel.from_xml_string(rangefinder_xml(p["world"], mode, env.lidar_config.angles))
    m.opt.timestep = env.mj_model.opt.timestep
    d0, s0 = _start_state(m, mode, env.start_pose)
    raw = np.where(d0.sensordata < 0, np.inf, d0.sensordata)
    start_scan_max_abs_diff = float(np.max(np.abs(np.where(np.isinf(raw), -1, raw)
                                                  - np.where(np.isinf(env._start_raw), -1, env._start_raw))))
    nthread = p.get("nthread") or os.cpu_count()
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    rng = np.random.default_rng(0)
    linear, angular = _commands(rng, n, T, cfg, env.robot)
    init = np.tile(s0, (n, 1))
    variant = p["variant"]
    nsens = m.nsensordata
    rows = p.get("chunk_rows", 1_000_000)

    with mjr.Rollout(nthread=nthread if nthread > 1 else 0) as pool:
        if mode == "kinematic":
            # open loop: random world-frame velocities of unicycle magnitude
            heading = rng.uniform(-np.pi, np.pi, size=(n, T))
            ctrl = np.stack([linear * np.cos(heading), linear * np.sin(heading), angular], -1)
            chunk = max(1, min(T, rows // n))
            sbuf = np.empty((n, chunk, len(s0)))
            dbuf = np.empty((n, chunk, nsens))

            def run_once():
                state = init
                for t0 in range(0, T, chunk):
                    k = min(chunk, T - t0)
                    sb, db = (sbuf, dbuf) if k == chunk else (np.empty((n, k, len(s0))), np.empty((n, k, nsens)))
                    pool.rollout(m, datas, state, ctrl[:, t0:t0 + k], state=sb, sensordata=db)
                    state = sb[:, -1]
                return db
        else:
            half, r = 0.5 * env.robot.wheel_separation, env.robot.wheel_radius
            wheels = np.stack([linear - half * angular, linear + half * angular], -1) / r   # (n, T, 2)
            S = cfg.substeps
            m_quiet = mujoco.MjModel.from_xml_string(rangefinder_xml(p["world"], mode, env.lidar_config.angles))
            m_quiet.opt.timestep = m.opt.timestep
            m_quiet.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
            datas_quiet = [mujoco.MjData(m_quiet) for _ in range(nthread)]
            if variant == "lidar_per_control_step":
                sb_q, db_q = np.empty((n, S - 1, len(s0))), np.empty((n, S - 1, nsens))
                sb_1, db_1 = np.empty((n, 1, len(s0))), np.empty((n, 1, nsens))

                def run_once():
                    state = init
                    for t in range(T):
                        c = wheels[:, t:t + 1]
                        pool.rollout(m_quiet, datas_quiet, state, c, nstep=S - 1, state=sb_q, sensordata=db_q)
                        pool.rollout(m, datas, sb_q[:, -1], c, nstep=1, state=sb_1, sensordata=db_1)
                        state = sb_1[:, -1]
                    return db_1
            else:
                model, dat = (m, datas) if variant == "lidar_every_substep" else (m_quiet, datas_quiet)
                ctrl = np.repeat(wheels, S, axis=1)
                chunk = max(1, min(T, rows // (n * S)))
                sbuf, dbuf = np.empty((n, chunk * S, len(s0))), np.empty((n, chunk * S, nsens))

                def run_once():
                    state = init
                    for t0 in range(0, T, chunk):
                        k = min(chunk, T - t0)
                        sb, db = (sbuf, dbuf) if k == chunk else (np.empty((n, k * S, len(s0))),
                                                                  np.empty((n, k * S, nsens)))
                        pool.rollout(model, dat, state, ctrl[:, t0 * S:(t0 + k) * S], state=sb, sensordata=db)
                        state = sb[:, -1]
                    return db

        first_s = common.timed(run_once)
        # cheap rows get more repeats (about 1 s of timed work) so the median means something
        repeats = max(repeats, min(20, math.ceil(1.0 / max(first_s, 1e-6))))
        times = [common.timed(run_once) for _ in range(repeats)]
        last = run_once()
    rates = [n * T / x for x in times]
    return {**p, "repeats_run": repeats, "nthread": nthread, "steps_per_s": common.stats(rates), "times_s": times, "first_call_s": first_s,
            "start_scan_max_abs_diff_vs_jaxnav": start_scan_max_abs_diff,
            "finite_beams_last_step": float(np.mean(last[:, -1] >= 0)),
            "peak_rss_mb": common.peak_rss_mb()}


# ============================================================== single-env Python loop

def pyloop_worker(p: dict) -> dict:
    import mujoco

    import jaxnav
    from jaxnav.sim.lidar import mj_ray_scan
    from jaxnav.sim.diffdrive import compose_model

    mode, duration, repeats = p["mode"], p["duration_s"], p["repeats"]
    env = jaxnav.make(p["world"], mode=mode, robot=ROBOT)
    cfg, lc, robot = env.config, env.lidar_config, env.robot
    m = compose_model(p["world"], ROBOT, mode)
    m.opt.timestep = env.mj_model.opt.timestep
    d = mujoco.MjData(m)
    x0, y0, yaw0 = env.start_pose
    half, r = 0.5 * robot.wheel_separation, robot.wheel_radius
    rng = np.random.default_rng(0)
    target = np.array([14.0, 0.0])

    def reset():
        mujoco.mj_resetData(m, d)
        if mode == "kinematic":
            d.qpos[:3] = [x0, y0, yaw0]
        else:
            d.qpos[:3] = [x0, y0, 0.0]
            d.qpos[3:7] = [math.cos(yaw0 / 2), 0, 0, math.sin(yaw0 / 2)]
        mujoco.mj_forward(m, d)

    def yaw_of():
        if mode == "kinematic":
            return d.qpos[2]
        q = d.qpos[3:7]
        return math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))

    state = {"steps": 0, "prev": float(np.hypot(*(target - [x0, y0]))), "episodes": 0}

    def step():
        a = rng.uniform(-1.0, 1.0, 2)
        lin = min(max(0.5 * (a[1] + 1.0) * cfg.max_linear_cmd, -robot.max_linear), robot.max_linear)
        ang = min(max(a[0] * cfg.max_angular_cmd, -robot.max_angular), robot.max_angular)
        if mode == "kinematic":
            yaw = d.qpos[2]
            d.qvel[:] = [lin * math.cos(yaw), lin * math.sin(yaw), ang]
            mujoco.mj_step(m, d)
        else:
            d.ctrl[:] = [(lin - half * ang) / r, (lin + half * ang) / r]
            for _ in range(cfg.substeps):
                mujoco.mj_step(m, d)
        raw = mj_ray_scan(m, d, "base_scan", lc)
        ranges = np.clip(np.where(raw <= lc.range_max, raw, lc.range_max)
                         + lc.noise_sigma * rng.standard_normal(lc.num_beams), lc.range_min, lc.range_max)
        dist = float(np.hypot(target[0] - d.qpos[0], target[1] - d.qpos[1]))
        mn = ranges.min()
        crash = mn < cfg.crash_range
        reward = (cfg.progress_scale * (state["prev"] - dist) + ranges.sum() / lc.range_max - lc.num_beams
                  + (cfg.crash_reward if crash else cfg.near_reward if mn < cfg.near_range else 0.0)
                  + (cfg.angular_punish if abs(ang) > cfg.angular_punish_above else 0.0))
        _ = math.atan2(target[1] - d.qpos[1], target[0] - d.qpos[0]) - yaw_of()
        state["prev"] = dist
        state["steps"] += 1
        if crash or dist < cfg.arrive_distance or state["steps"] >= cfg.episode_length:
            reset()
            state["steps"], state["episodes"] = 0, state["episodes"] + 1
            state["prev"] = float(np.hypot(*(target - [x0, y0])))
        return reward

    reset()

    def run_for(seconds):
        k, t0 = 0, time.perf_counter()
        while True:
            for _ in range(10):
                step()
            k += 10
            el = time.perf_counter() - t0
            if el >= seconds:
                return k / el

    run_for(min(0.2, duration))
    rates = [run_for(duration) for _ in range(repeats)]
    return {**p, "steps_per_s": common.stats(rates), "episodes_ended": state["episodes"],
            "peak_rss_mb": common.peak_rss_mb()}


# ============================================================== MJX physics alone (dynamic explanation)

def mjx_physics_worker(p: dict) -> dict:
    """One `mjx.step` (5 ms) of the dynamic model, batched: physics steps/s without lidar, reward or reset."""
    import jax
    from mujoco import mjx

    import jaxnav

    n, S, repeats = p["n"], p["physics_steps"], p["repeats"]
    env = jaxnav.make(p["world"], mode="dynamic", robot=ROBOT)
    model = env._mjx_model
    if p.get("opt"):  # what-if row: solver settings other than the env's
        for k, v in p["opt"].items():
            setattr(env.mj_model.opt, k, v)
        model = mjx.put_model(env.mj_model)
    opt = {k: getattr(env.mj_model.opt, k) for k in ("iterations", "ls_iterations", "tolerance")}
    data = jax.vmap(lambda _: env._data0)(np.arange(n))
    ctrl = np.full((n, 2), 3.0, np.float32)
    data = data.replace(ctrl=ctrl)

    def run(d):
        return jax.lax.fori_loop(0, S, lambda _, x: jax.vmap(mjx.step, in_axes=(None, 0))(model, x), d)

    t = time.perf_counter()
    compiled = jax.jit(run).lower(data).compile()
    compile_s = time.perf_counter() - t
    data = compiled(data)
    jax.block_until_ready(data)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        data = compiled(data)
        jax.block_until_ready(data)
        times.append(time.perf_counter() - t)
    rates = [n * S / x for x in times]
    return {**p, "physics_steps_per_s": common.stats(rates), "compile_s": compile_s, "solver_opt": opt,
            "mean_base_height_m": float(np.mean(np.asarray(data.qpos)[:, 2])),
            "finite": bool(np.all(np.isfinite(np.asarray(data.qpos)))), "peak_rss_mb": common.peak_rss_mb()}


def native_physics_rate(row: dict) -> float:
    return row["steps_per_s"]["median"] * 20


def batch_worker(p: dict) -> dict:
    """Several rows in one process (--quick: one interpreter start-up instead of one per row; peak RSS is
    then cumulative over the rows run so far, and each row says so)."""
    out = []
    for job in p["jobs"]:
        try:
            out.append({**WORKERS[job["kind"]](job), "rss_note": "cumulative: rows shared one process (--quick)"})
        except Exception as e:  # noqa: BLE001 - report the row as failed, go on with the others
            out.append({**job, "error": f"{type(e).__name__}: {e}"})
    return {"kind": "batch", "results": out}


WORKERS = {"jax": jax_worker, "native": native_worker, "pyloop": pyloop_worker, "mjx_physics": mjx_physics_worker,
           "batch": batch_worker}


# ============================================================== orchestration

def plan(quick: bool, repeats: int | None):
    sweep = QUICK if quick else FULL
    rep_k = repeats or (2 if quick else 5)
    rep_d = repeats or (2 if quick else 3)
    jobs = []
    for (world, mode), sizes in sweep.items():
        for n in sizes:
            T = rollout_length(mode, n, quick)
            rep = rep_d if mode == "dynamic" else rep_k
            jobs.append(dict(kind="jax", world=world, mode=mode, n=n, T=T, repeats=rep))
    native_pairs = dict(sweep)
    if quick:
        native_pairs.update(QUICK_NATIVE_EXTRA)
    for (world, mode), sizes in native_pairs.items():
        variants = ["rays_every_step"] if mode == "kinematic" else (
            ["lidar_per_control_step"] if quick else ["lidar_per_control_step", "lidar_every_substep", "physics_only"])
        for n in sizes:
            T = rollout_length(mode, n, quick)
            rep = rep_d if mode == "dynamic" else rep_k
            for v in variants:
                jobs.append(dict(kind="native", world=world, mode=mode, n=n, T=T, repeats=rep, variant=v))
    for (world, mode) in {**native_pairs}:
        jobs.append(dict(kind="pyloop", world=world, mode=mode, duration_s=0.2 if quick else 2.0,
                         repeats=2 if quick else 3))
    if not quick:
        jobs.append(dict(kind="mjx_physics", world="corridor", n=256, physics_steps=40, repeats=3))
        # what-if rows (not the env as shipped): cheaper MJX solver caps; no lidar noise
        jobs.append(dict(kind="mjx_physics", world="corridor", n=256, physics_steps=40, repeats=3,
                         opt={"iterations": 4, "ls_iterations": 8}, what_if="MJX solver iterations 4, ls_iterations 8"))
        jobs.append(dict(kind="jax", world="corridor", mode="kinematic", n=4096, T=rollout_length("kinematic", 4096, False),
                         repeats=rep_k, noise_sigma=0.0, what_if="lidar noise_sigma = 0"))
    return jobs


def _key(r):
    return (r["world"], r["mode"])


def analyse(results: list[dict]) -> dict:
    ok = [r for r in results if "error" not in r and "what_if" not in r]
    jax_rows = [r for r in ok if r["kind"] == "jax"]
    native = [r for r in ok if r["kind"] == "native"]
    pyloop = {_key(r): r for r in ok if r["kind"] == "pyloop"}
    peer_variant = {"kinematic": "rays_every_step", "dynamic": "lidar_per_control_step"}

    def native_at(world, mode, n, variant=None):
        v = variant or peer_variant[mode]
        for r in native:
            if (r["world"], r["mode"], r["n"], r["variant"]) == (world, mode, n, v):
                return r["steps_per_s"]["median"]
        return None

    def native_best(world, mode, variant=None):
        v = variant or peer_variant[mode]
        vals = [r["steps_per_s"]["median"] for r in native if (r["world"], r["mode"], r["variant"]) == (world, mode, v)]
        return max(vals) if vals else None

    ratios = []
    for r in jax_rows:
        s = r["steps_per_s"]["median"]
        w, mo, n = r["world"], r["mode"], r["n"]
        row = {"world": w, "mode": mo, "n": n, "steps_per_s": s}
        same = native_at(w, mo, n)
        best = native_best(w, mo)
        row["vs_native_same_n"] = s / same if same else None
        row["vs_native_best_n"] = s / best if best else None
        if mo == "dynamic":
            po = native_at(w, mo, n, "physics_only")
            row["vs_native_physics_only_same_n"] = s / po if po else None
        py = pyloop.get((w, mo))
        row["vs_python_loop"] = s / py["steps_per_s"]["median"] if py else None
        row["vs_gazebo_10"] = s / GAZEBO
        row["vs_coppeliasim_22"] = s / COPPELIA[1]
        row["vs_coppeliasim_17"] = s / COPPELIA[0]
        ratios.append(row)

    memory = {}
    for key in sorted({_key(r) for r in jax_rows}):
        rows = sorted((r for r in jax_rows if _key(r) == key), key=lambda r: r["n"])
        entry = {"per_batch": [{"n": r["n"], "peak_rss_mb": round(r["peak_rss_mb"], 1),
                                "peak_rss_before_batch_mb": round(r["peak_rss_before_batch_mb"], 1),
                                "peak_minus_before_batch_per_1000_envs_mb":
                                    round((r["peak_rss_mb"] - r["peak_rss_before_batch_mb"]) * 1000 / r["n"], 2)}
                               for r in rows]}
        # a slope needs >= 3 batch sizes spread over >= 8x (the largest three): two points, or
        # N = 1 against 64, measure the compile-time peak's noise, not the batch
        top = rows[-3:]
        slope = common.fit_slope([r["n"] for r in top], [r["peak_rss_mb"] for r in top])
        entry["marginal_between"] = [r["n"] for r in top]
        if slope is not None:
            entry["marginal_mb_per_1000_envs"] = round(slope * 1000, 2)
        memory[f"{key[0]}/{key[1]}"] = entry

    targets = {}
    k4096 = [r for r in jax_rows if (r["world"], r["mode"], r["n"]) == ("corridor", "kinematic", 4096)]
    if k4096:
        s = k4096[0]["steps_per_s"]["median"]
        nat = native_at("corridor", "kinematic", 4096)
        targets["corridor_kinematic_4096"] = {
            "steps_per_s": s, "target": 1_000_000, "reached": s >= 1_000_000,
            "native_same_n": nat, "ahead_of_native_same_n": (s > nat) if nat else None,
            "native_best_n": native_best("corridor", "kinematic"),
            "ahead_of_native_best_n": (s > native_best("corridor", "kinematic")) if nat else None}
    dyn = [r for r in jax_rows if (r["world"], r["mode"]) == ("corridor", "dynamic")]
    if dyn:
        best = max(dyn, key=lambda r: r["steps_per_s"]["median"])
        nb = native_best("corridor", "dynamic")
        entry = {"best_jax_steps_per_s": best["steps_per_s"]["median"], "best_jax_n": best["n"],
                 "best_native_steps_per_s": nb, "ahead_of_native": (best["steps_per_s"]["median"] > nb) if nb else None,
                 "best_native_physics_only_steps_per_s": native_best("corridor", "dynamic", "physics_only")}
        mp = [r for r in ok if r["kind"] == "mjx_physics"]
        wi = [r for r in results if "error" not in r and r["kind"] == "mjx_physics" and "what_if" in r]
        if mp:
            po = native_at("corridor", "dynamic", mp[0]["n"], "physics_only")
            entry["explanation"] = {
                "mjx_physics_steps_per_s_at_n": mp[0]["physics_steps_per_s"]["median"], "n": mp[0]["n"],
                "mjx_solver_opt": mp[0].get("solver_opt"),
                "native_physics_steps_per_s_at_n": po * 20 if po else None,
                "mjx_physics_steps_per_s_what_if": {r["what_if"]: r["physics_steps_per_s"]["median"] for r in wi},
                "note": "one 5 ms physics step (mjx.step vs mj_step, no lidar/reward/reset) of the same model at the "
                        "same batch size; a control step is 20 of them"}
        targets["corridor_dynamic"] = entry
    return {"ratios": ratios, "memory": memory, "targets": targets}


def markdown(doc: dict) -> str:
    res = [r for r in doc["results"] if "error" not in r]
    m = doc["machine"]
    lines = [f"# Throughput: {doc['name']}", "",
             f"{doc['timestamp']} | {m['cpu_model']} | {m['logical_cores']} logical cores | "
             f"load average {doc['load_average_start']} (start) -> {doc['load_average_end']} (end) | "
             f"wall {doc['wall_s']:.0f} s", "",
             "Versions: " + ", ".join(f"{k} {v}" for k, v in doc["versions"].items()), "",
             "One step = one 0.1 s control step of one robot with a 24-beam lidar. Median over repeats "
             "[min - max]. Rows are described in `benchmarks/throughput.py`.", "",
             "## jaxnav (jit + lax.scan, wrap_for_training auto-reset)", "",
             "| world | mode | envs | T | steps/s | [min - max] | compile s | peak RSS MB | vs native same N "
             "| vs native best N | vs Python loop | vs Gazebo 10/s |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    ratio = {(r["world"], r["mode"], r["n"]): r for r in doc["analysis"]["ratios"]}

    def x(v):
        return "-" if v is None else (f"{v:,.0f}x" if v >= 100 else f"{v:.2f}x")

    for r in sorted((r for r in res if r["kind"] == "jax" and "what_if" not in r), key=lambda r: (r["mode"], r["world"], r["n"])):
        s, q = r["steps_per_s"], ratio[(r["world"], r["mode"], r["n"])]
        lines.append(f"| {r['world']} | {r['mode']} | {r['n']} | {r['T']} | {common.fmt_rate(s['median'])} | "
                     f"{common.fmt_rate(s['min'])} - {common.fmt_rate(s['max'])} | {r['compile_s']:.1f} | "
                     f"{r['peak_rss_mb']:.0f} | {x(q['vs_native_same_n'])} | {x(q['vs_native_best_n'])} | "
                     f"{x(q['vs_python_loop'])} | {x(q['vs_gazebo_10'])} |")
    lines += ["", "## Native MuJoCo C (mujoco.rollout, all cores)", "",
              "| world | mode | variant | envs | T | steps/s | [min - max] | threads |",
              "|---|---|---|---:|---:|---:|---:|---:|"]
    for r in sorted((r for r in res if r["kind"] == "native"), key=lambda r: (r["mode"], r["world"], r["variant"], r["n"])):
        s = r["steps_per_s"]
        lines.append(f"| {r['world']} | {r['mode']} | {r['variant']} | {r['n']} | {r['T']} | "
                     f"{common.fmt_rate(s['median'])} | {common.fmt_rate(s['min'])} - {common.fmt_rate(s['max'])} | "
                     f"{r['nthread']} |")
    lines += ["", "## Single-env Python loop (one MjData, mj_step + 24 mj_ray)", "",
              "| world | mode | steps/s | [min - max] |", "|---|---|---:|---:|"]
    for r in (r for r in res if r["kind"] == "pyloop"):
        s = r["steps_per_s"]
        lines.append(f"| {r['world']} | {r['mode']} | {common.fmt_rate(s['median'])} | "
                     f"{common.fmt_rate(s['min'])} - {common.fmt_rate(s['max'])} |")
    lines += ["", "## Reference rates (reported by the studies, not measured)", "",
              f"Gazebo, real time at 0.1 s steps: {GAZEBO:.0f} steps/s; CoppeliaSim: {COPPELIA[0]:.0f}-{COPPELIA[1]:.0f} steps/s.",
              "", "## Memory (peak RSS, " + ("rows share one process in --quick: cumulative" if doc.get("quick")
                                            else "fresh process per row") + ")", ""]
    for key, e in doc["analysis"]["memory"].items():
        marg = e.get("marginal_mb_per_1000_envs")
        if marg is None:
            desc = (f"marginal not fitted (needs >= 3 batch sizes spread over >= 8x; have N = "
                    f"{[b['n'] for b in e['per_batch']]})")
        elif marg <= 0:
            desc = (f"marginal not resolvable (slope between N = {e.get('marginal_between')} is {marg} MB per 1000 "
                    f"envs: the batch is smaller than the run-to-run spread of the compile-time peak)")
        else:
            desc = (f"marginal {marg} MB per 1000 envs (least-squares slope of peak RSS over N = "
                    f"{e.get('marginal_between')})")
        lines.append(f"- {key}: {desc}; peak RSS by N: "
                     + ", ".join(f"{b['n']}: {b['peak_rss_mb']:.0f} MB" for b in e["per_batch"]))
    lines += ["", "Peak RSS is the whole worker process (Python, jax, XLA compilation, the batch): at small N it "
                  "is almost all fixed cost."]
    wi = [r for r in res if "what_if" in r]
    if wi:
        lines += ["", "## What-if rows (settings other than the shipped env's; not used in the ratios)", "",
                  "| what | row | rate/s | [min - max] |", "|---|---|---:|---:|"]
        for r in wi:
            s = r.get("steps_per_s") or r["physics_steps_per_s"]
            unit = "env steps" if "steps_per_s" in r else "5 ms physics steps"
            lines.append(f"| {r['what_if']} | {r['kind']} {r['world']} N={r['n']} ({unit}) | "
                         f"{common.fmt_rate(s['median'])} | {common.fmt_rate(s['min'])} - {common.fmt_rate(s['max'])} |")
    mp = [r for r in res if r["kind"] == "mjx_physics" and "what_if" not in r]
    for r in mp:
        s = r["physics_steps_per_s"]
        lines += ["", f"MJX physics alone (dynamic model, N = {r['n']}, solver {r.get('solver_opt')}): "
                      f"{common.fmt_rate(s['median'])} physics steps/s [{common.fmt_rate(s['min'])} - "
                      f"{common.fmt_rate(s['max'])}], compile {r['compile_s']:.1f} s."]
    if doc["analysis"]["targets"]:  # --quick and --only runs may measure none of the target rows
        lines += ["", "## Targets", "", "```json", json.dumps(doc["analysis"]["targets"], indent=2), "```"]
    errs = [r for r in doc["results"] if "error" in r]
    if errs:
        lines += ["", "## Failed rows", ""] + [f"- {r['kind']} {r.get('world')} {r.get('mode')} {r.get('n')}: "
                                               f"{r['error'][-400:]}" for r in errs]
    return "\n".join(lines) + "\n"


def plot(doc: dict, path: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = [r for r in doc["results"] if "error" not in r and "what_if" not in r]
    fig, ax = plt.subplots(figsize=(9, 6))
    groups = {}
    for r in res:
        if r["kind"] == "jax":
            groups.setdefault((f"jaxnav {r['world']} {r['mode']}", "-", "o"), []).append(r)
        elif r["kind"] == "native":
            groups.setdefault((f"MuJoCo C rollout {r['world']} {r['mode']} ({r['variant']})", "--", "s"), []).append(r)
    for (label, ls, mk), rows in sorted(groups.items()):
        rows = sorted(rows, key=lambda r: r["n"])
        n = [r["n"] for r in rows]
        med = [r["steps_per_s"]["median"] for r in rows]
        lo = [r["steps_per_s"]["median"] - r["steps_per_s"]["min"] for r in rows]
        hi = [r["steps_per_s"]["max"] - r["steps_per_s"]["median"] for r in rows]
        ax.errorbar(n, med, yerr=[lo, hi], ls=ls, marker=mk, label=label, capsize=3)
    for r in res:
        if r["kind"] == "pyloop":
            ax.axhline(r["steps_per_s"]["median"], ls=":", lw=1.2,
                       label=f"Python loop, 1 env, {r['world']} {r['mode']}", color="grey" if r["mode"] == "dynamic" else "k")
    ax.axhline(GAZEBO, color="tab:red", lw=2, label="Gazebo real time (10/s, reported)")
    ax.axhspan(*COPPELIA, color="tab:orange", alpha=0.4, label="CoppeliaSim 17-22/s (reported)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("batch size (envs)")
    ax.set_ylabel("env steps per second (0.1 s control steps)")
    la = doc["load_average_start"]
    ax.set_title(f"{doc['machine']['cpu_model']}, {doc['machine']['logical_cores']} cores, load {la}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = common.ArgumentParser(prog="python -m benchmarks.throughput", description=__doc__.split("\n")[0] + """

    python -m benchmarks.throughput                 # the full table (cpu-2core.json / .md / .png)
    python -m benchmarks.throughput --quick         # a tiny sweep, under a minute (CI's smoke test)
    python -m benchmarks.throughput --only jax      # only some kinds of rows""",
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny sweep (< 1 min), for CI smoke tests")
    ap.add_argument("--name", default=None, help="results name (default cpu-2core, or quick with --quick)")
    ap.add_argument("--out", default=None, help="output directory (default benchmarks/results; with --quick "
                    "benchmarks/results/quick, which git ignores)")
    ap.add_argument("--repeats", type=int, default=None, help="timed repeats per row")
    ap.add_argument("--only", default=None, help="comma-separated kinds to run (jax,native,pyloop,mjx_physics)")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.worker is not None:
        p = json.loads(args.worker)
        common.emit(WORKERS[p["kind"]](p))
        return 0

    name = args.name or ("quick" if args.quick else "cpu-2core")
    common.check_name(name)
    if args.repeats is not None and args.repeats < 1:
        common.usage_error(f"--repeats {args.repeats}: must be >= 1")
    kinds = common.choice_list("--only", args.only, set(WORKERS) - {"batch"}) if args.only else None
    out = common.out_dir(args.out, args.quick)
    jobs = plan(args.quick, args.repeats)
    if kinds:
        jobs = [j for j in jobs if j["kind"] in kinds]
    t_start = time.perf_counter()
    doc = {"name": name, "quick": args.quick,
           "timestamp": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "machine": common.machine(), "versions": common.versions(),
           "load_average_start": common.load_average(), "uptime_start": common.uptime_line(),
           "command": " ".join([sys.executable, "-m", MODULE] + (argv if argv is not None else sys.argv[1:])),
           "step_definition": "one 0.1 s control step of one robot: motion, 24-beam lidar, reward (+ auto-reset "
                              "for jaxnav rows)",
           "reference_rates": {"gazebo_real_time_0.1s": GAZEBO, "coppeliasim": list(COPPELIA)},
           "results": []}
    if args.quick:  # one process for all rows: start-up dominates such short rows
        t = time.perf_counter()
        batch = common.run_worker(MODULE, {"kind": "batch", "jobs": jobs}, timeout=600)
        outs = batch.get("results") or [{**j, "error": batch.get("error", "no result")} for j in jobs]
        print(f"quick rows in one process: {time.perf_counter() - t:.1f}s", flush=True)
    else:
        outs = None
    for i, job in enumerate(jobs):
        t = time.perf_counter()
        res = outs[i] if outs is not None else common.run_worker(MODULE, job, timeout=600)
        res["load_average_after"] = common.load_average()
        doc["results"].append(res)
        desc = " ".join(f"{k}={v}" for k, v in job.items() if k not in ("repeats",))
        if "error" in res:
            print(f"[{i + 1}/{len(jobs)}] {desc}: ERROR {res['error'][:500]}", flush=True)
        else:
            rate = res.get("steps_per_s") or res.get("physics_steps_per_s")
            extra = f" compile {res['compile_s']:.1f}s" if "compile_s" in res else ""
            print(f"[{i + 1}/{len(jobs)}] {desc}: {common.fmt_rate(rate['median'])}/s "
                  f"[{common.fmt_rate(rate['min'])}-{common.fmt_rate(rate['max'])}]{extra} "
                  f"({time.perf_counter() - t:.1f}s)", flush=True)
    doc["wall_s"] = time.perf_counter() - t_start
    doc["load_average_end"] = common.load_average()
    doc["uptime_end"] = common.uptime_line()
    doc["analysis"] = analyse(doc["results"])
    (out / f"{name}.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    (out / f"{name}.md").write_text(markdown(doc))
    plot(doc, out / f"{name}.png")
    print(f"wrote {out / (name + '.json')}, {name}.md, {name}.png in {doc['wall_s']:.0f} s", flush=True)
    return 0 if all("error" not in r for r in doc["results"]) else 1


if __name__ == "__main__":
    sys.exit(main())
