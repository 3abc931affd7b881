"""Train DDPG / TD3 to balance the SARAH-like biped under pushes, test it the study's way, plot.

    python -m experiments.biped                        # default: the ankle model, seed 0, learning from the ankle feedback
    python -m experiments.biped --seeds 0 1 2          # three seeds, one after the other
    python -m experiments.biped --demos none           # pure RL on the ankle model (the ankle recipe alone)
    python -m experiments.biped --model study          # the study's robot (rigid feet, 3 CPG actions), pure RL
    python -m experiments.biped --model study --full   # the study's scale: keras-rl DDPG, 1 env, 1M steps
    python -m experiments.biped --resume runs/biped-td3-parallel-s0
    python -m experiments.biped --baselines            # the passive stand against push magnitude (no training)
    python -m experiments.biped --robustness runs/biped-td3-parallel-s0   # learned vs passive against push magnitude
    python -m experiments.biped --search 20            # CEM over constant and feedback policies at fixed pushes

The task is `jaxnav.make("biped", ankles=True)` by default (jaxnav/envs/biped.py; `--model ankles`, the
ankle extension, a difference from the study: an actuated ankle pitch per foot, 18 observations, a 4th
action for the ankles), on which standing still falls to the default pushes; `--model study` is the
study's robot (16 observations, 3 CPG actions), on which standing still survives them. Both: the
study's reward and alive band, alternating pushes. On the ankle model with the parallel preset the
ankle recipe (ANKLE_RECIPE) applies, and with it, unless `--demos none`, demonstrations of the
hand-tuned ankle feedback (DEMO_RECIPE). Training runs in `jaxnav.trainer.train`
in --evals segments (each ends in a checkpoint and exact resume); after each, the
deterministic policy runs the study's test (in-training: its own episodes, key 20000 + seed):
--test-episodes episodes of up to 3000 steps under pushes from both directions (the first
push's direction alternates between episodes). Training stops at the first in-training test
that passes (--no-until-solved: never early). Then the final test (the headline, `eval` in
summary.json) runs the study's test on fresh episodes (key 10000 + seed). Solved: every test
episode survives 3000 steps with reward > 30 (the study's success bar). time_to_solve is the
training wall time (compile included) at the first in-training test that passed, if the final
test passed too, else null.

Writes into --out (default runs/biped-<algo>-<preset>-s<seed>): metrics.csv, tb/
(TensorBoard), checkpoint.npz, reward_curve.png, test_table.png (the study's table 4.2),
episode.png (one test episode: CoM height, four foot forces, CPG parameters, pushes),
filmstrip.png where offscreen OpenGL works, summary.json (`eval`: the final test with its
balance metrics, `eval.balance` per episode and `eval.balance_summary`); with several seeds also
runs/biped-<algo>-<preset>-seeds.json and reward_curve_seeds.png.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import time

# Measured on this project's 2-core CPU (README "Biped balance"): native physics, 64 envs.
DEFAULTS = dict(algo="td3", preset="parallel", num_envs=32, steps=150_000)
# the parallel preset shrunk for 16 observations and 3 actions on a loaded 2-core CPU: the update
# (not the native physics) is what costs; batch 1024 x 2 updates of 256-wide nets per vector step
# ran at 47 env steps/s with 16 envs under load 18; 256 envs x 1 update per vector step gave only 254
# updates in 70k steps (nothing learned). gamma 0.98: the study's 0.9 sees 10 steps (0.5 s) ahead,
# shorter than a fall.
# sigma_max 0.2 (the preset's 0.5): with the "stand" CPG mapping noise of 0.5 on the amplitude
# walks the robot into a fall within a few steps, so training episodes rarely met a push
PARALLEL_OVERRIDES = dict(actor_hidden=(64, 64), critic_hidden=(64, 64), batch_size=256, buffer_size=200_000,
                          learning_starts=5_000, updates_per_step=1, gamma=0.98, sigma_max=0.2)
# the training push curriculum: twice as many pushes per step of experience as the test's
# (period 2.5 s instead of 5 s, the first at 1.5 s instead of 3 s); same magnitudes
TRAIN_PUSH = dict(push_period=2.5, push_start=1.5)
# the ankle extension's recipe (--ankles with the parallel preset; explicit flags win), measured on seed 0
# (docs/biped.md). Exploration: the hip offset and the ankle act on the body within a control step or
# two, and white noise of sigma 0.1 on them topples even the hand-tuned ankle feedback in 2-3 s of the
# training pushes, so they explore at a quarter of the per-env sigma (F and A at the full sigma: F moves
# nothing at A = 0, and a[1] < 0 keeps A at 0 whatever the noise). Replay ratio: 16 envs x 4 updates of
# 256 per vector step (64 samples per transition against the default 32 x 1: 8), without which seed 0
# learned nothing in 150k steps. preact_penalty 0.5 keeps the actor near the zero action (which stands)
# until the critic says otherwise. The training reward's posture term (BipedConfig.posture_weight 0.5):
# a dense signal of a coming fall. 10 in-training tests (every 20k steps), so that training stops soon after it first
# passes (the policy drifts off again later in some runs).
ANKLE_RECIPE = dict(agent=dict(noise_scale=(1.0, 1.0, 0.25, 0.25), updates_per_step=4, preact_penalty=0.5),
                    num_envs=16, evals=10, posture_weight=0.5)
# --demos feedback (the ankle extension): the hand-tuned ankle feedback's transitions, recorded in the
# training env (its pushes and reward) with exploration noise of 0.1 x the recipe's noise_scale (so the
# recording also holds states the feedback alone would not reach, without toppling it), in a mixed replay
# (a quarter of every batch), with 2,000 updates on the demonstrations alone first and a behaviour-cloning
# term on the actor (bc_weight 100 x the squared distance to the demonstrated action, so the actor loss is
# mostly cloning, with TD3's -Q beside it, as in TD3+BC). Measured on seeds 0-2 (docs/biped.md): the
# Q filter of Nair et al. 2018 (clone only where the critic rates the demonstration higher) passes 2 of 3
# seeds at bc_weight 100 and 1 of 3 at 10: the critic, wrong early on, vetoes the cloning
DEMO_RECIPE = dict(steps=32_000, num_envs=16, noise_std=(0.1, 0.1, 0.025, 0.025),
                   replay=dict(demo_fraction=0.25, pretrain_updates=2_000),
                   agent=dict(bc_weight=100.0, bc_q_filter=False))
DEMO_KEY = 30_000        # + seed: the demonstrations' episodes
# the study's run (sarah_biped.md): keras-rl DDPG, its nets, OU noise, 1 env, 1,000,000 steps
FULL = dict(algo="ddpg", preset="keras_rl", num_envs=1, steps=1_000_000)
SUCCESS_REWARD = 30.0    # the study's success bar
TEST_KEY, VAL_KEY = 10_000, 20_000  # + seed: the final test's episodes, the in-training tests' episodes
TEST_STEPS = 3000        # the study's test episode cap


def parse_args(argv=None):
    from jaxnav import agents, cli
    p = cli.ArgumentParser(prog="python -m experiments.biped", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=agents.list_agents(), default=None)
    p.add_argument("--preset", default=None, help="keras_rl | parallel | hrse")
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--steps", type=int, default=None, help="env transitions in total, per seed")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--physics", choices=("native", "mjx"), default="native")
    p.add_argument("--push", type=float, default=None, help="push magnitude, N (default: the task's)")
    p.add_argument("--model", choices=("ankles", "study"), default=None,
                   help="ankles (default; with --full: study): an ankle pitch per foot, a 4th action (not the "
                        "study's robot; docs/biped.md); study: the study's robot, rigid feet")
    p.add_argument("--ankles", dest="model", action="store_const", const="ankles", help="= --model ankles")
    p.add_argument("--train-push-period", type=float, default=None,
                   help=f"s between pushes in training (default {TRAIN_PUSH['push_period']}, with --full the "
                        "task's; the test always uses the task's 5 s)")
    p.add_argument("--train-push-start", type=float, default=None,
                   help=f"s: the first push in training (default {TRAIN_PUSH['push_start']}, with --full the "
                        "task's; the test: the task's 3 s)")
    p.add_argument("--train-push-randomization", type=float, default=None,
                   help="r in training: each push's magnitude x U[1 - r, 1 + r] (default: the task's 0.25, as the test)")
    p.add_argument("--sigma-max", type=float, default=None,
                   help="exploration noise: per-env Gaussian sigma drawn from [sigma_min, this] "
                        "(default: the parallel preset's override, 0.2)")
    p.add_argument("--reward", choices=("study", "shaped"), default="shaped",
                   help="training reward: the study's, or the study's + --alive-bonus per step "
                        "(the test always scores the study's)")
    # 1 per step: as much as the study's reward pays per step in the first 2 s (c + 1e-6), where
    # every early fall happens, so that staying up is worth more than the F = 3 Hz bonus alone
    p.add_argument("--alive-bonus", type=float, default=1.0)
    p.add_argument("--posture-weight", type=float, default=None,
                   help="--reward shaped: minus this x the central body's distance to a fall (excursion, height "
                        "drop, speed; BipedConfig.posture_weight) per step (default 0, with --ankles the ankle recipe's)")
    p.add_argument("--demos", choices=("feedback", "none"), default=None,
                   help="feedback (default on the ankle model): learn from the hand-tuned ankle feedback's "
                        "transitions too (DEMO_RECIPE); none: pure RL")
    p.add_argument("--demo-steps", type=int, default=None,
                   help=f"--demos: transitions recorded (default {DEMO_RECIPE['steps']:,d})")
    cli.add_agent_set(p, "updates_per_step=2 noise_rho=0.5")
    p.add_argument("--full", action="store_true", help="the study's scale (explicit flags win)")
    p.add_argument("--out", default=None)
    p.add_argument("--resume", default=None, metavar="DIR")
    p.add_argument("--evals", type=int, default=None,
                   help="training segments, each followed by an in-training test (its own episodes; default 5, "
                        "with --ankles the ankle recipe's 10)")
    p.add_argument("--no-until-solved", action="store_true",
                   help="train all --steps even after an in-training test passed (default: stop there)")
    p.add_argument("--test-episodes", type=int, default=10)
    p.add_argument("--test-steps", type=int, default=TEST_STEPS, help="steps per test episode (the study's 3000)")
    p.add_argument("--chunk-steps", type=int, default=None)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-filmstrip", action="store_true")
    p.add_argument("--baselines", action="store_true",
                   help="no training: the study's test of the zero action and a grid of constant actions at each "
                        "--magnitudes push; writes OUT/baselines.json (default runs/biped-baselines) and a figure")
    p.add_argument("--robustness", default=None, metavar="RUN_DIR",
                   help="no training: survival and study reward against push magnitude for RUN_DIR's policy, the "
                        "zero action and the best constant action; writes RUN_DIR/robustness.json and .png")
    p.add_argument("--baselines-from", default=None, metavar="JSON",
                   help="--robustness: take the zero / constant actions' rows from this baselines.json where its "
                        "test matches (same magnitudes, episodes, steps, key) instead of recomputing them")
    p.add_argument("--search", type=float, nargs="+", default=None, metavar="N",
                   help="no training: the cross-entropy method over constant (open-loop) and feedback policies at "
                        "each push magnitude N, each result then run on the study's test; writes OUT/search.json")
    p.add_argument("--search-iterations", type=int, default=12)
    p.add_argument("--magnitudes", type=float, nargs="+", default=list(MAGNITUDES),
                   help="push magnitudes (N) of --baselines and --robustness")
    cli.brief_help(p, argv, ("algo", "preset", "seeds", "steps", "push", "model", "demos", "full", "out", "resume"),
                   __doc__)
    args = p.parse_args(argv)
    cli.check(args, positive=("num_envs", "steps", "demo_steps", "evals", "test_episodes", "test_steps", "chunk_steps", "train_push_period"),
              nonnegative=("push", "train_push_start", "sigma_max", "posture_weight"), out_dir="out", resume="resume")
    if args.resume and len(args.seeds) > 1:
        p.error("--resume continues one run: give one seed")
    if args.resume and os.path.exists(os.path.join(args.resume, "summary.json")):
        # a run resumes on its own robot and with its own demonstrations unless the flags say otherwise
        with open(os.path.join(args.resume, "summary.json")) as f:
            done = json.load(f)
        if args.model is None and isinstance(done.get("env_config"), dict):
            args.model = "ankles" if done["env_config"].get("ankles") else "study"
        if args.demos is None and "demos" in done:
            args.demos = "feedback" if done["demos"] else "none"
        if args.demo_steps is None and done.get("demos") and args.demos in (None, "feedback"):
            args.demo_steps = int(done["demos"]["transitions"])
    if args.model is None:
        args.model = "study" if args.full else "ankles"
    args.ankles = args.model == "ankles"
    if args.demos == "feedback" and not args.ankles:
        p.error("--demos feedback: the ankle feedback drives the ankle extension; it needs --model ankles")
    if args.demos is None:
        args.demos = "feedback" if ankle_recipe(args) else "none"
    args.demos = None if args.demos == "none" else args.demos
    if args.demo_steps is not None and not args.demos:
        p.error("--demo-steps needs --demos feedback")
    if args.evals is None:
        args.evals = ANKLE_RECIPE["evals"] if ankle_recipe(args) else 5
    return args


def ankle_recipe(args, preset: str | None = None) -> bool:
    """Whether ANKLE_RECIPE applies: --ankles with the parallel preset, not --full."""
    return bool(args.ankles) and not args.full and (preset or args.preset or DEFAULTS["preset"]) == "parallel"


def env_overrides(args, training: bool) -> dict:
    over = {"physics": args.physics}
    if args.ankles:
        over["ankles"] = True
    if args.push is not None:
        over["push_magnitude"] = args.push
    if training and args.reward == "shaped":
        over.update(reward="shaped", alive_bonus=args.alive_bonus)
        w = args.posture_weight if args.posture_weight is not None else \
            (ANKLE_RECIPE["posture_weight"] if ankle_recipe(args) else 0.0)
        if w:
            over["posture_weight"] = w
    if training and args.train_push_randomization is not None:
        over["push_randomization"] = args.train_push_randomization
    if training:
        for flag, key in (("train_push_period", "push_period"), ("train_push_start", "push_start")):
            value = getattr(args, flag)
            if value is None and not args.full:
                value = TRAIN_PUSH[key]
            if value is not None:
                over[key] = value
    return over


def test_episodes(env, algo, acfg, agent_state, key, episodes: int = 10, steps: int = TEST_STEPS):
    """The study's test: the deterministic policy for `episodes` episodes of up to `steps` steps,
    scored with the env's reward; episode i's first push goes +x for even i, -x for odd i (so
    both directions come first). Returns a dict (rewards, steps, survived, push counts per
    direction survived, balance metrics) and the traces of episode 0 (per-step metrics)."""
    from jaxnav import agents
    agent = agents.get(algo) if isinstance(algo, str) else algo
    cache_key = ("agent", id(env), algo if isinstance(algo, str) else id(algo), acfg, episodes, steps)
    run = _TEST_FNS.get(cache_key)
    if run is None:
        run = _TEST_FNS[cache_key] = _rollout_fn(env, lambda st, obs: agent.policy(acfg, st, obs), 1, episodes,
                                                  steps)
    out = run(agent_state, key)
    return _test_results(env, out, 1, episodes, steps)[0], _trace(out)


def test_constant(env, actions, key, episodes: int = 10, steps: int = TEST_STEPS):
    """The study's test of constant actions (one row of `actions` [C, 3] per policy), every policy
    on the same episodes. Returns a list of C result dicts (as `test_episodes`)."""
    import jax.numpy as jnp
    actions = jnp.asarray(actions, jnp.float32).reshape(-1, env.action_space.shape[0])
    c = actions.shape[0]
    cache_key = ("constant", id(env), c, episodes, steps)
    run = _TEST_FNS.get(cache_key)
    if run is None:
        run = _TEST_FNS[cache_key] = _rollout_fn(
            env, lambda acts, obs: jnp.repeat(acts, episodes, axis=0), c, episodes, steps)
    return _test_results(env, run(actions, key), c, episodes, steps)


def test_policies(env, policy, params, n_policies: int, key, episodes: int = 10, steps: int = TEST_STEPS):
    """The study's test of `n_policies` policies `policy(params, obs [n_policies * episodes, 16])`
    -> actions (policy-major rows), every policy on the same episodes. A list of result dicts."""
    cache_key = ("policies", id(env), policy, n_policies, episodes, steps)
    run = _TEST_FNS.get(cache_key)
    if run is None:
        run = _TEST_FNS[cache_key] = _rollout_fn(env, policy, n_policies, episodes, steps)
    return _test_results(env, run(params, key), n_policies, episodes, steps)


_TEST_FNS = {}  # compiled test rollouts, one per (kind, env, policy, shapes)
TRACE_KEYS = ("com_z", "push", "freq", "amp", "offset", "force_LF", "force_LB", "force_RF", "force_RB")


def _rollout_fn(env, policy, n_policies, episodes, steps):
    """A jitted rollout of n_policies x episodes envs (policy-major; every policy meets the same
    `episodes` episodes: the same reset keys, first push +x for even episodes, -x for odd), that
    stops as soon as every episode has ended. policy(params, obs) -> actions."""
    import jax
    import jax.numpy as jnp

    from jaxnav.envs import biped as task
    u = env
    n = n_policies * episodes

    def run(params, key):
        s = jax.vmap(env.reset)(jax.random.split(key, episodes))
        sign = jnp.where(jnp.arange(episodes) % 2 == 0, 1.0, -1.0)
        s = s.replace(info=dict(s.info, push_sign=sign))
        s = jax.tree.map(lambda x: jnp.broadcast_to(x, (n_policies,) + x.shape).reshape((n,) + x.shape[1:]), s)
        x0 = s.pipeline_state.qpos[:, 0]
        z = jnp.zeros(n)
        trace = {k: jnp.zeros(steps) for k in TRACE_KEYS + ("alive",)}

        def cond(c):
            return (c[0] < steps) & jnp.any(c[2] > 0)

        def body(c):
            t, s, alive, ret, k, pos, neg, m, trace = c
            ns = jax.vmap(u.step)(s, policy(params, s.obs))
            push = ns.metrics["push"]
            q, qd = ns.pipeline_state.qpos, ns.pipeline_state.qvel
            m = task.metrics_update(m, alive, t.astype(jnp.float32), q[:, 2], q[:, 0] - x0, qd[:, 0],
                                    ns.obs[:, 4], push)
            trace = {key_: trace[key_].at[t].set(ns.metrics[key_][0]) for key_ in TRACE_KEYS} | \
                {"alive": trace["alive"].at[t].set(alive[0])}
            return (t + 1, ns, alive * (1.0 - ns.done), ret + alive * ns.reward, k + alive,
                    pos + alive * (push > 0), neg + alive * (push < 0), m, trace)

        c = (jnp.zeros((), jnp.int32), s, jnp.ones(n), z, z, z, z, task.metrics_init(n), trace)
        _, _, alive, ret, k, pos, neg, m, trace = jax.lax.while_loop(cond, body, c)
        return alive, ret, k, pos, neg, m, trace
    return jax.jit(run)


def _trace(out):
    import jax
    import numpy as np
    return {k: np.asarray(v) for k, v in jax.device_get(out[-1]).items()}


def _test_results(env, out, n_policies, episodes, steps):
    import jax

    from jaxnav.envs import biped as task
    alive, ret, n, pos, neg, m, _ = jax.device_get(out)
    res = []
    for i in range(n_policies):
        sl = slice(i * episodes, (i + 1) * episodes)
        r, _ = _test_result(env, alive[sl], ret[sl], n[sl], pos[sl], neg[sl], {}, episodes, steps)
        r["balance"] = task.metrics_summary({k: v[sl] for k, v in m.items()}, env.dt)
        r["balance_summary"] = balance_summary(r["balance"])
        res.append(r)
    return res


def balance_summary(b: dict) -> dict:
    """Over a test's episodes: the lowest central-body height, its mean, the largest horizontal
    excursion, pushes recovered of pushes met, and the mean and longest recovery time."""
    import numpy as np
    vals = lambda k: [v for v in b[k] if v is not None]  # noqa: E731
    rec = vals("recover_mean_s")
    weights = [n for n, v in zip(b["pushes_recovered"], b["recover_mean_s"]) if v is not None]
    return {"z_min": min(vals("z_min"), default=None),
            "z_mean": round(float(np.mean(vals("z_mean"))), 4) if vals("z_mean") else None,
            "x_max": max(vals("x_max"), default=None),
            "pushes": int(sum(b["pushes"])), "pushes_recovered": int(sum(b["pushes_recovered"])),
            "recover_mean_s": round(float(np.average(rec, weights=weights)), 3) if rec else None,
            "recover_max_s": max(vals("recover_max_s"), default=None)}


def _test_result(env, alive, ret, n, pos, neg, trace, episodes, steps):
    import numpy as np
    dt = env.dt
    rewards = [round(float(r), 2) for r in ret]
    survived = [bool(a > 0) and int(k) == steps for a, k in zip(alive, n)]
    res = {"episodes": episodes, "survived": int(sum(survived)), "rewards": rewards,
           "mean_reward": float(np.mean(ret)), "steps": [int(k) for k in n],
           "solved_episodes": int(sum(s and r > SUCCESS_REWARD for s, r in zip(survived, ret))),
           # steps under a push (each push lasts push_duration / dt steps), per direction, while alive
           "push_steps_pos": [int(k) for k in pos], "push_steps_neg": [int(k) for k in neg],
           "dt": dt, "test_steps": steps}
    res["solved"] = res["solved_episodes"] == episodes
    return res, {k: np.asarray(v) for k, v in trace.items()}


# the passive stand's grid: (F Hz, A, O rad) through the "stand" CPG mapping; (3, 0, 0) is the zero action
CONSTANT_GRID = tuple((f, amp, o) for f in (1.0, 3.0) for amp in (0.0, 0.15) for o in (-0.1, 0.0, 0.1))
MAGNITUDES = (0.0, 10.0, 20.0, 25.0, 30.0, 40.0, 50.0)   # N: the robustness curve's push magnitudes


# with the ankle extension the grid also holds the ankle target (rad): each (F, A, O) at each of these
ANKLE_GRID = (-0.1, 0.0, 0.1)


def cpg_action(freq: float, amp: float, offset: float, cfg=None, ankle: float | None = None,
               ankle_max: float = 0.3) -> list:
    """The action in [-1, 1]^3 whose "stand"-mapping CPG targets are (F, A, O) (jaxnav.sim.cpg);
    with `ankle` (rad, the ankle extension) a 4th value, ankle / ankle_max."""
    from jaxnav.sim import cpg
    cfg = cfg or cpg.CPGConfig()
    a0 = (freq - cfg.f_center) / (cfg.f_center if freq < cfg.f_center else cfg.f_max - cfg.f_center)
    return [float(a0), float(amp), float(offset / cfg.o_max)] + ([] if ankle is None else [float(ankle / ankle_max)])


def passive_baselines(magnitudes=MAGNITUDES, grid=CONSTANT_GRID, episodes: int = 10, steps: int = TEST_STEPS,
                      key: int = TEST_KEY, physics: str = "native", progress: bool = True,
                      ankles: bool = False) -> dict:
    """The study's test of every constant action of `grid` at each push magnitude: the zero action
    and the best constant action (most episodes survived, then the highest mean study reward).
    With `ankles` (the ankle extension) every grid point at each ankle target of ANKLE_GRID, and the
    hand-tuned ankle feedback (ANKLE_FEEDBACK, key `ankle_feedback`) on the same episodes."""
    import jax

    import jaxnav
    if ankles:
        grid = tuple(g + (k,) for g in grid for k in ANKLE_GRID)
        actions = [cpg_action(*g[:3], ankle=g[3]) for g in grid]
    else:
        actions = [cpg_action(*g) for g in grid]
    out = {"test": {"episodes": episodes, "steps": steps, "key": key, "physics": physics,
                    "first_push": "+x in even episodes, -x in odd", "ankles": ankles},
           "grid": [{"F_hz": g[0], "A": g[1], "O_rad": g[2], **({"ankle_rad": g[3]} if ankles else {}),
                     "action": act} for g, act in zip(grid, actions)],
           "magnitudes": list(magnitudes), "zero": [], "best_constant": [], "all": []}
    if ankles:
        out["ankle_feedback"] = []
        out["ankle_feedback_gains"] = dict(ANKLE_FEEDBACK)
    z0 = (3.0, 0.0, 0.0) + ((0.0,) if ankles else ())
    zero = grid.index(z0) if z0 in grid else None
    for mag in magnitudes:
        t0 = time.perf_counter()
        env = jaxnav.make("biped", physics=physics, reward="study", push_magnitude=float(mag), ankles=ankles)
        res = test_constant(env, actions, jax.random.PRNGKey(key), episodes=episodes, steps=steps)
        row = lambda i: {"F_hz": grid[i][0], "A": grid[i][1], "O_rad": grid[i][2],  # noqa: E731
                         **({"ankle_rad": grid[i][3]} if ankles else {}), **_short(res[i])}
        out["all"].append([row(i) for i in range(len(res))])
        best = best_constant(out["all"][-1])
        out["best_constant"].append(out["all"][-1][best])
        if zero is not None:
            out["zero"].append(row(zero))
        if ankles:
            fb = test_policies(env, *ankle_feedback(env), 1, jax.random.PRNGKey(key), episodes=episodes,
                               steps=steps)[0]
            out["ankle_feedback"].append(_short(fb))
            if progress:
                print(f"  push {mag:g} N: ankle feedback {fb['survived']}/{episodes} ({fb['mean_reward']:.1f})",
                      flush=True)
        if progress:
            z = f"zero {res[zero]['survived']}/{episodes} ({res[zero]['mean_reward']:.1f}), " if zero is not None else ""
            print(f"  push {mag:g} N: {z}best constant F {grid[best][0]:g} Hz A {grid[best][1]:g} O "
                  f"{grid[best][2]:g} rad {res[best]['survived']}/{episodes} ({res[best]['mean_reward']:.1f}) "
                  f"[{time.perf_counter() - t0:.0f} s]", flush=True)
    return out


def best_constant(rows: list) -> int:
    """Index of the best row: most episodes survived, then the highest mean study reward (to 0.01),
    then the smallest change from the zero action (|O|, A, |F - 3 Hz|)."""
    return max(range(len(rows)), key=lambda i: (rows[i]["survived"], round(rows[i]["mean_reward"], 2),
                                                -abs(rows[i]["O_rad"]), -rows[i]["A"], -abs(rows[i]["F_hz"] - 3.0),
                                                -abs(rows[i].get("ankle_rad", 0.0))))


def _short(r: dict) -> dict:
    return {k: r[k] for k in ("survived", "mean_reward", "rewards", "steps", "solved_episodes", "balance_summary")}


# the closed-loop search's features: gyro (3), accelerometer (3), L / R hip pitch (2), against the
# standing robot's reading, each over a typical size under a push (rad/s, m/s^2, rad)
FEATURES = (3, 4, 5, 0, 1, 2, 12, 13)
FEATURE_SCALE = (1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 0.1, 0.1)
# with the ankle extension also the foot forces (N / 10: LF, LB, RF, RB, over a typical change of
# 5 = 50 N) and the L / R ankle angles (rad)
FEATURES_ANKLES = FEATURES + (6, 7, 8, 9, 16, 17)
FEATURE_SCALE_ANKLES = FEATURE_SCALE + (5.0, 5.0, 5.0, 5.0, 0.1, 0.1)


def features(ankles: bool = False):
    return (FEATURES_ANKLES, FEATURE_SCALE_ANKLES) if ankles else (FEATURES, FEATURE_SCALE)


def feedback_policy(obs_rest, ankles: bool = False):
    """policy(theta [P, K, nf + 1], obs [P * E, 16 or 18]): F at 3 Hz, A and O (and with `ankles`
    the ankle target: K = 3) from a linear map of the features (through tanh); theta[:, :, nf] are
    the biases. With zero weights it is a constant action."""
    import jax.numpy as jnp
    feats, scales = features(ankles)
    idx = jnp.asarray(feats)
    scale = jnp.asarray(scales)
    nf = len(feats)

    def policy(theta, obs):
        f = (obs[:, idx] - obs_rest[idx]) / scale
        th = jnp.repeat(theta, obs.shape[0] // theta.shape[0], axis=0)
        out = jnp.tanh(jnp.einsum("nkf,nf->nk", th[:, :, :nf], f) + th[:, :, nf])
        return jnp.concatenate([jnp.zeros((obs.shape[0], 1)), out], axis=1)
    return policy


# A hand-tuned ankle feedback (the ankle extension; a member of the "feedback" family, so `feedback_policy`
# runs it): the ankle target in rad, before the tanh, is 0.292 x the pitch rate (rad/s) + 0.016 x the
# front-minus-back foot force over the weight + 0.016 x the forward acceleration in g + 0.781 x the mean
# hip angle - 0.248 x the mean ankle angle (rad), all against the standing robot's reading. The gains
# were tuned by hand with a small cross-entropy search on CPU MuJoCo (alternating pushes of exactly
# 27 N for 30 s); it rides out alternating pushes of exactly 28 N where the zero action falls from
# 22 N, and the study's test at 20 N (pushes of 15-25 N) where the zero action falls (docs/biped.md).
ANKLE_FEEDBACK = dict(pitch_rate=0.292, cop=0.016, accel_x=0.016, hip=0.781, ankle=-0.248)


def ankle_feedback_theta(gains: dict = ANKLE_FEEDBACK, ankle_max: float = 0.3):
    """theta [3, 15] of `feedback_policy(obs_rest, ankles=True)` for the ANKLE_FEEDBACK controller:
    F at 3 Hz, A at 0 (a[1] = tanh(-1) < 0), O at 0, the ankle from the gains above."""
    import numpy as np
    feats, scale = features(True)
    th = np.zeros((3, len(feats) + 1))
    th[0, len(feats)] = -1.0
    col = {obs: i for i, obs in enumerate(feats)}
    unit = lambda obs: scale[col[obs]] / ankle_max  # noqa: E731  (feature units -> action units)
    th[2, col[4]] = gains["pitch_rate"] * unit(4)                                # gyro y
    th[2, col[0]] = gains["accel_x"] / 9.81 * unit(0)                            # accelerometer x
    for obs, sign in ((6, 1), (7, -1), (8, 1), (9, -1)):                         # LF, LB, RF, RB (N / 10)
        th[2, col[obs]] = sign * gains["cop"] * 10.0 / biped_weight() * unit(obs)
    for obs in (12, 13):                                                         # L / R hip pitch
        th[2, col[obs]] = 0.5 * gains["hip"] * unit(obs)
    for obs in (16, 17):                                                         # L / R ankle
        th[2, col[obs]] = 0.5 * gains["ankle"] * unit(obs)
    return th


def ankle_feedback(env):
    """The hand-tuned ankle feedback on `env` (the ankle model), against its standing robot's reading:
    (policy, params) for `test_policies` (one policy) or `policy(params, obs)`."""
    import jax
    import jax.numpy as jnp
    return (feedback_policy(env.reset(jax.random.PRNGKey(0)).obs, True),
            jnp.asarray([ankle_feedback_theta()], jnp.float32))


def feedback_demos(train_env, steps: int, seed: int):
    """DEMO_RECIPE's demonstrations: `steps` transitions (rounded up to whole vector steps) of the
    hand-tuned ankle feedback in `train_env`."""
    import jax

    from jaxnav.demos import scripted
    policy, theta = ankle_feedback(train_env)
    n = DEMO_RECIPE["num_envs"]
    return scripted.record(train_env, lambda obs: policy(theta, obs), num_envs=n, steps=-(-steps // n),
                           key=jax.random.PRNGKey(DEMO_KEY + seed), noise_std=DEMO_RECIPE["noise_std"])


def biped_weight() -> float:
    """The robot's weight (N): its mass (the ankle model's equals sarah.xml's) times g."""
    import numpy as np

    from jaxnav.envs import biped as task
    m = task.load_model("sarah_ankles")
    return float(np.sum(m.body_mass) * -m.opt.gravity[2])


def policy_search(magnitude: float, family: str = "feedback", iterations: int = 12, population: int = 32,
                  episodes: int = 4, steps: int = 300, seed: int = 0, physics: str = "native",
                  progress: bool = True, ankles: bool = False) -> dict:
    """The cross-entropy method over one policy family at pushes of exactly `magnitude` N (no
    randomization; the first at 3 s): "constant" (open loop:
    A and O biases only) or "feedback" (A and O linear in gyro, accelerometer and hip angles). Each
    iteration scores `population` policies on the same `episodes` episodes of `steps` steps (first
    push +x in even episodes, -x in odd) by the mean steps survived plus the study reward / 1000,
    and refits a diagonal Gaussian to the best sixth. Returns the search's history and its mean."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxnav
    # every push exactly `magnitude` (no +-25 %): a policy that survives the top of the test's
    # randomization (1.25 x its magnitude) survives each of its pushes
    env = jaxnav.make("biped", physics=physics, reward="study", push_magnitude=float(magnitude), push_randomization=0.0,
                      ankles=ankles)
    rest = env.reset(jax.random.PRNGKey(0)).obs
    policy = feedback_policy(rest, ankles)
    rng = np.random.default_rng(seed)
    nf = len(features(ankles)[0])
    k = 3 if ankles else 2
    mu = np.zeros((k, nf + 1))
    mu[0, nf] = -1.0  # A's bias: a[1] <= 0 stands
    # the ankle model's 14 features x 3 outputs: a spread of 0.6 topples nearly every first population
    sd = np.full((k, nf + 1), (0.2 if ankles else 0.6) if family == "feedback" else 0.0)
    sd[:, nf] = 0.5
    n_elite = max(2, population // 6)
    history = []
    for it in range(iterations):
        t0 = time.perf_counter()
        theta = mu + sd * rng.standard_normal((population,) + mu.shape)
        theta[0] = mu
        res = test_policies(env, policy, jnp.asarray(theta, jnp.float32), population,
                            jax.random.PRNGKey(30_000 + 1000 * seed + it), episodes=episodes, steps=steps)
        score = np.array([np.mean(r["steps"]) + r["mean_reward"] / 1000 for r in res])
        elite = np.argsort(-score)[:n_elite]
        mu, sd = theta[elite].mean(0), theta[elite].std(0) + 0.02 * (sd > 0)
        history.append({"iteration": it, "mean_policy_survived": res[0]["survived"],
                        "best_survived": int(max(r["survived"] for r in res)),
                        "elite_mean_steps": float(np.mean([np.mean(res[i]["steps"]) for i in elite]))})
        if progress:
            print(f"  search {family} {magnitude:g} N, iteration {it}: mean policy {res[0]['survived']}/{episodes}, "
                  f"best {history[-1]['best_survived']}/{episodes}, elite mean steps "
                  f"{history[-1]['elite_mean_steps']:.0f}/{steps} [{time.perf_counter() - t0:.0f} s]", flush=True)
    return {"magnitude": magnitude, "family": family, "iterations": iterations, "population": population,
            "episodes": episodes, "steps": steps, "seed": seed, "ankles": ankles, "history": history, "theta": mu.tolist(),
            "policy": policy, "env": env}


def load_policy(run_dir: str, env):
    """(algo, agent config, agent state, seed) of the checkpoint in run_dir (a run of this command)."""
    from jaxnav import agents, export, trainer
    from jaxnav.trainer import checkpoint
    from jaxnav.trainer.run import agent_config_from
    path = os.path.join(run_dir, checkpoint.CHECKPOINT)
    if not os.path.exists(path):
        raise SystemExit(f"--robustness: no {checkpoint.CHECKPOINT} in {run_dir} (a run dir of python -m experiments.biped)")
    meta = checkpoint.read_meta(path)
    tcfg = trainer.TrainConfig(**meta["train_config"])
    acfg = agent_config_from(meta)
    # the agent's arrays alone (they come first in the file): the replay's layout, with or without
    # demonstrations, does not matter here
    state = export.agent_from_checkpoint(path, agents.get(tcfg.algo), acfg, env, tcfg.num_envs)
    return tcfg.algo, acfg, state, tcfg.seed


def robustness(run_dir: str, magnitudes=MAGNITUDES, episodes: int = 10, steps: int = TEST_STEPS,
               physics: str = "native", baselines: dict | None = None, progress: bool = True,
               ankles: bool = False) -> dict:
    """Survival and study reward against push magnitude for the learned policy of run_dir, the zero
    action and the best constant action of CONSTANT_GRID (per magnitude), all on the learned seed's
    final-test episodes (key 10000 + seed)."""
    import jax

    import jaxnav
    env0 = jaxnav.make("biped", physics=physics, reward="study", ankles=ankles)
    algo, acfg, agent, seed = load_policy(run_dir, env0)
    key = TEST_KEY + seed
    if baselines is None or baselines["magnitudes"] != list(magnitudes) or baselines["test"]["key"] != key \
            or baselines["test"]["episodes"] != episodes or baselines["test"]["steps"] != steps \
            or baselines["test"].get("ankles", False) != ankles:
        baselines = passive_baselines(magnitudes, episodes=episodes, steps=steps, key=key, physics=physics,
                                      progress=progress, ankles=ankles)
    learned = []
    for mag in magnitudes:
        env = jaxnav.make("biped", physics=physics, reward="study", push_magnitude=float(mag), ankles=ankles)
        r, _ = test_episodes(env, algo, acfg, agent, jax.random.PRNGKey(key), episodes=episodes, steps=steps)
        learned.append(_short(r))
        if progress:
            print(f"  push {mag:g} N: learned (seed {seed}) {r['survived']}/{episodes} ({r['mean_reward']:.1f})",
                  flush=True)
    return {"run_dir": run_dir, "seed": seed, "algo": algo, "magnitudes": list(magnitudes), "test": baselines["test"],
            "learned": learned, "zero": baselines["zero"], "best_constant": baselines["best_constant"]}


def plot_robustness(rob: dict, path: str) -> None:
    """Survival (episodes of the test) and mean study reward against push magnitude."""
    from jaxnav.trainer.plots import _agg
    plt = _agg()
    mags = rob["magnitudes"]
    n = rob["test"]["episodes"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    lines = [("learned", f"learned policy (seed {rob['seed']})", "C0", "o")] if "learned" in rob else []
    lines += [("zero", "zero action (F 3 Hz, A 0, O 0)", "C1", "s"), ("best_constant", "best constant action", "C2", "^")]
    for k, label, c, mk in lines:
        ax[0].plot(mags, [r["survived"] for r in rob[k]], color=c, marker=mk, label=label)
        ax[1].plot(mags, [r["mean_reward"] for r in rob[k]], color=c, marker=mk, label=label)
    ax[0].set_ylabel(f"episodes survived (of {n}, {rob['test']['steps']} steps)")
    ax[0].set_ylim(-0.3, n + 0.3)
    ax[1].set_ylabel("mean study reward per episode")
    for a in ax:
        a.set_xlabel("push magnitude (N, 0.2 s every 5 s, alternating)")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    who = f"learned policy of seed {rob['seed']}" if "learned" in rob else "passive stand"
    fig.suptitle(f"biped push robustness: {who} against the passive stand ({rob['test']['physics']} physics)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_test_table(ev: dict, path: str, title: str) -> None:
    """The study's table 4.2: per test episode, its reward and how it ended."""
    from jaxnav.trainer.plots import _agg
    plt = _agg()
    rows = [[str(i + 1), f"{r:.1f}", str(s), "survived" if s == ev["test_steps"] else f"fell at {s}",
             "yes" if (s == ev["test_steps"] and r > SUCCESS_REWARD) else "no"]
            for i, (r, s) in enumerate(zip(ev["rewards"], ev["steps"]))]
    fig, ax = plt.subplots(figsize=(6.4, 0.45 * len(rows) + 1.2))
    ax.axis("off")
    table = ax.table(cellText=rows, colLabels=["episode", "reward", "steps", "outcome", "success"],
                     loc="center", cellLoc="center")
    table.scale(1, 1.3)
    ax.set_title(f"{title}\nsurvived {ev['survived']}/{ev['episodes']}, mean reward {ev['mean_reward']:.1f} "
                 f"(study: best 25.4, success > 30)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_episode(trace: dict, dt: float, path: str, title: str) -> None:
    """One test episode as time series: CoM height, foot forces, CPG parameters, push markers."""
    import numpy as np

    from jaxnav.trainer.plots import _agg
    plt = _agg()
    n = int(np.sum(trace["alive"]))
    t = (np.arange(n) + 1) * dt
    fig, ax = plt.subplots(3, 1, figsize=(10, 7.5), sharex=True)
    ax[0].plot(t, trace["com_z"][:n], label="central body z")
    ax[0].axhspan(0.85, 1.0, color="tab:green", alpha=0.08, label="alive band")
    ax[0].set_ylabel("m")
    for k, c in (("LF", "C0"), ("LB", "C1"), ("RF", "C2"), ("RB", "C3")):
        ax[1].plot(t, trace[f"force_{k}"][:n], color=c, lw=0.8, label=k)
    ax[1].set_ylabel("foot force (N)")
    ax[2].plot(t, trace["freq"][:n], label="F (Hz)")
    ax[2].plot(t, trace["amp"][:n], label="A")
    ax[2].plot(t, trace["offset"][:n], label="O (rad)")
    ax[2].set_xlabel("s")
    push = trace["push"][:n]
    for a in ax:
        for sign, c in ((1, "tab:red"), (-1, "tab:purple")):
            on = np.sign(push) == sign
            starts = np.flatnonzero(on & ~np.r_[False, on[:-1]])
            for s in starts:
                a.axvline(t[s], color=c, alpha=0.4, lw=1)
        a.legend(loc="upper right", fontsize=7, ncol=4)
    ax[0].set_title(title + " (red: +x pushes, purple: -x)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_seed_curves(runs: dict, path: str, title: str) -> None:
    import numpy as np

    from jaxnav.trainer.plots import _agg
    plt = _agg()
    fig, ax = plt.subplots(figsize=(7, 4))
    for seed, rows in runs.items():
        x = np.array([float(r["env_steps"]) for r in rows])
        y = np.array([float(r["ep_return"]) if r["ep_return"] not in ("", None) else np.nan for r in rows])
        ax.plot(x, y, label=f"seed {seed}")
    ax.axhline(SUCCESS_REWARD, color="k", ls="--", lw=0.8, label="success bar 30")
    ax.set_xlabel("env steps")
    ax.set_ylabel("training episode return")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def filmstrip(env, path: str, frames: int = 6) -> bool:
    """A few rendered frames of the standing robot; False (and nothing written) where offscreen
    OpenGL is not available."""
    import mujoco

    from jaxnav import render
    m = env.mj_model
    d = mujoco.MjData(m)
    renderer = render.offscreen_renderer(m, 240, 320, what="filmstrip.png")
    if renderer is None:
        return False
    import numpy as np

    from jaxnav.trainer.plots import _agg
    plt = _agg()
    cam = mujoco.MjvCamera()  # a side view (the pushes are along x), the whole robot in frame
    cam.lookat[:] = (0.0, 0.0, 0.55)
    cam.distance, cam.azimuth, cam.elevation = 2.4, 90.0, -10.0
    imgs = []
    for _ in range(frames):
        for _ in range(40):
            mujoco.mj_step(m, d)
        renderer.update_scene(d, camera=cam)
        imgs.append(renderer.render())
    renderer.close()
    fig, ax = plt.subplots(1, frames, figsize=(2 * frames, 2))
    for a, im in zip(ax, imgs):
        a.imshow(np.asarray(im))
        a.axis("off")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def _finite(x):
    if isinstance(x, float):
        return x if x == x and abs(x) != float("inf") else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def run_seed(args, seed: int) -> dict:
    t_start, cpu_start = time.perf_counter(), time.process_time()
    import jax

    import jaxnav
    from jaxnav import agents, cli, trainer

    base = FULL if args.full else DEFAULTS
    algo = args.algo or base["algo"]
    preset = args.preset or base["preset"]
    num_envs = args.num_envs if args.num_envs is not None else \
        ANKLE_RECIPE["num_envs"] if ankle_recipe(args, preset) else base["num_envs"]
    steps = args.steps if args.steps is not None else base["steps"]
    chunk = args.chunk_steps or max(1, 10_000 // num_envs)
    out = args.out if args.out and len(args.seeds) == 1 else os.path.join(
        args.out or "runs", f"biped-{algo}-{preset}-s{seed}") if not args.resume else (args.out or args.resume)
    plan = None
    if args.resume:  # the checkpoint's signature first (one line), and whether anything is left to train
        from jaxnav.trainer import resume as resume_lib
        plan = resume_lib.plan(args.resume, "experiments.biped", steps=args.steps, algo=args.algo)
        if plan.finished:
            print(plan.message)
            return dict(plan.previous or {}, _rows=[], _out=out)
        resume_lib.keep_solved_checkpoint(plan)
        tcfg = plan.tcfg
        acfg = None
    else:
        tcfg = trainer.TrainConfig(algo=algo, preset=preset, num_envs=num_envs, total_steps=steps,
                                   chunk_steps=chunk, seed=seed, checkpoint_every=0)
        over = dict(PARALLEL_OVERRIDES) if preset == "parallel" and not args.full else {}
        if ankle_recipe(args, preset):
            over.update(ANKLE_RECIPE["agent"])
        if args.sigma_max is not None:
            over["sigma_max"] = args.sigma_max
            over["sigma_min"] = min(args.sigma_max, over.get("sigma_min", agents.make_config(algo, preset).sigma_min))
        if args.demos:
            over.update(DEMO_RECIPE["agent"])
        if args.agent_set:
            over.update(cli.agent_overrides(algo, preset, args.agent_set, flag="--set"))
        acfg = agents.make_config(algo, preset, **over)
        trainer.check_configs(tcfg, acfg)
    train_env = jaxnav.make("biped", **env_overrides(args, training=True))
    test_env = jaxnav.make("biped", **env_overrides(args, training=False))
    demos = demo_cfg = None
    if args.demos:
        from jaxnav.replay.demos import DemoConfig
        t0 = time.perf_counter()
        demo_steps = args.demo_steps or DEMO_RECIPE["steps"]
        # the run's own seed (a resumed run: its checkpoint's), so a resume sees the same demonstrations
        demos = feedback_demos(train_env, demo_steps, tcfg.seed)
        demo_cfg = DemoConfig(**DEMO_RECIPE["replay"])
        ended = int(demos.terminated.sum())
        print(f"  demonstrations: {demos.count:,d} transitions of the ankle feedback, {ended} falls "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    sched = trainer.schedule(tcfg, acfg or agents.make_config(tcfg.algo, tcfg.preset))
    per_segment = max(1, -(-sched.num_chunks // args.evals))

    evals, solved_at, wall, res = [], None, 0.0, None
    resume = args.resume
    stopped_early = False
    while True:
        t0 = time.perf_counter()
        res = trainer.train(train_env, tcfg, acfg, out_dir=out, resume=resume, progress=not args.no_progress,
                            env_name="biped", stop_after_chunks=per_segment, demos=demos, demo_cfg=demo_cfg)
        wall += time.perf_counter() - t0
        if not res.history and evals:
            break
        chunks_done = res.history[-1]["chunk"] + 1 if res.history else sched.num_chunks
        t1 = time.perf_counter()
        # in-training test: the study's test on its own episodes (key 20000 + seed), not the final's
        val, _ = test_episodes(test_env, res.tcfg.algo, res.acfg, res.carry.agent,
                               jax.random.PRNGKey(VAL_KEY + res.tcfg.seed), episodes=args.test_episodes,
                               steps=args.test_steps)
        t_eval = time.perf_counter() - t1
        evals.append({"env_steps": chunks_done * sched.steps_per_chunk, "train_wall_s": round(wall, 1),
                      "eval_s": round(t_eval, 1), "survived": val["survived"], "mean_reward": val["mean_reward"],
                      "solved": val["solved"]})
        print(f"  eval after {evals[-1]['env_steps']:,d} steps ({wall:.0f} s): survived {val['survived']}/"
              f"{val['episodes']}, mean reward {val['mean_reward']:.1f}, solved {val['solved']}", flush=True)
        if val["solved"] and solved_at is None:
            solved_at = wall
        resume, acfg = out, None
        if chunks_done >= sched.num_chunks:
            break
        if val["solved"] and not args.no_until_solved:
            stopped_early = True
            break
    # the final test (the headline): the study's test on fresh episodes (key 10000 + seed)
    t1 = time.perf_counter()
    ev, trace = test_episodes(test_env, res.tcfg.algo, res.acfg, res.carry.agent,
                              jax.random.PRNGKey(TEST_KEY + res.tcfg.seed), episodes=args.test_episodes,
                              steps=args.test_steps)
    test_s = time.perf_counter() - t1
    print(f"  final test ({test_s:.0f} s): survived {ev['survived']}/{ev['episodes']}, mean reward "
          f"{ev['mean_reward']:.1f}, solved {ev['solved']}", flush=True)
    if not ev["solved"]:
        solved_at = None  # only a policy that passes the final test counts as solved

    title = f"biped {res.tcfg.algo}/{res.tcfg.preset} x{res.tcfg.num_envs} seed {res.tcfg.seed}"
    with open(os.path.join(out, "metrics.csv")) as f:
        rows = list(csv.DictReader(f))
    trainer.plot_curves(rows, out, title, res.loop.outcomes.names)
    plot_test_table(ev, os.path.join(out, "test_table.png"), title)
    plot_episode(trace, ev["dt"], os.path.join(out, "episode.png"), title + ": test episode 1")
    film = False if args.no_filmstrip else filmstrip(test_env, os.path.join(out, "filmstrip.png"))
    sps = [float(r["steps_per_s"]) for r in rows[1:]] or [float(r["steps_per_s"]) for r in rows]
    summary = {
        "env": "biped", "algo": res.tcfg.algo, "preset": res.tcfg.preset, "num_envs": res.tcfg.num_envs,
        "seed": res.tcfg.seed, "physics": args.physics, "env_steps": res.env_steps,
        "train_reward": args.reward, "alive_bonus": args.alive_bonus if args.reward == "shaped" else 0.0,
        "posture_weight": train_env.config.posture_weight,
        "push": dataclasses.asdict(test_env.config)["push_magnitude"],
        "wall_s": {"train_and_compile": round(wall, 1), "compile_last_segment": round(res.compile_s, 1),
                   "evals": round(sum(e["eval_s"] for e in evals), 1), "final_test": round(test_s, 1),
                   "total": round(time.perf_counter() - t_start, 1),
                   # CPU seconds of this process (all its threads): a load-independent measure on a shared machine
                   "cpu_total": round(time.process_time() - cpu_start, 1)},
        "stopped_early": stopped_early,
        "demos": None if demos is None else {
            "source": "ankle feedback (ANKLE_FEEDBACK)", "transitions": demos.count,
            "falls": int(demos.terminated.sum()), "noise_std": list(DEMO_RECIPE["noise_std"]),
            "key": DEMO_KEY + res.tcfg.seed, "replay": dataclasses.asdict(demo_cfg)},
        "env_steps_per_s": round(sorted(sps)[len(sps) // 2], 1) if sps else None,
        "eval": ev, "evals": evals, "time_to_solve": round(solved_at, 1) if solved_at is not None else None,
        "filmstrip": film,
        "train_config": dataclasses.asdict(res.tcfg), "agent_config": dataclasses.asdict(res.acfg),
        "env_config": {k: v for k, v in dataclasses.asdict(test_env.config).items() if k != "cpg"},
    }
    if plan is not None:  # the earlier results stay: first time to solve, evals, `continuations`
        from jaxnav.trainer import resume as resume_lib
        summary = resume_lib.record(summary, plan)
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(_finite(summary), f, indent=1)
    print(f"{title}: {res.env_steps:,d} env steps in {wall:.0f} s; test: survived {ev['survived']}/"
          f"{ev['episodes']}, rewards {ev['rewards']}; time_to_solve {summary['time_to_solve']}; wrote {out}")
    summary["_rows"] = rows
    summary["_out"] = out
    return summary


def main(argv=None):
    from jaxnav.trainer import resume
    with resume.command("experiments.biped"):  # recorded in the checkpoint: what a --resume checks first
        return _main(argv)


def _main(argv):
    args = parse_args(argv)
    if args.search:
        return _search(args)
    if args.baselines or args.robustness:
        return _curves(args)
    results = {seed: run_seed(args, seed) for seed in args.seeds}
    if len(results) > 1:
        first = next(iter(results.values()))
        tag = f"biped-{first['algo']}-{first['preset']}"
        folder = args.out or "runs"
        plot_seed_curves({s: r["_rows"] for s, r in results.items()}, os.path.join(folder, f"{tag}-seeds.png"),
                         f"{tag}: training return over seeds")
        agg = {str(s): {k: r[k] for k in ("eval", "time_to_solve", "env_steps", "wall_s")}
               for s, r in results.items()}
        with open(os.path.join(folder, f"{tag}-seeds.json"), "w") as f:
            json.dump(_finite(agg), f, indent=1)
    return {s: {k: v for k, v in r.items() if not k.startswith("_")} for s, r in results.items()}


def _search(args) -> dict:
    """--search: for each magnitude and family, CEM, then the study's test of the search's mean."""
    import jax
    import jax.numpy as jnp
    rows = []
    for mag in args.search:
        for family in ("constant", "feedback"):
            found = policy_search(mag, family, iterations=args.search_iterations, physics=args.physics,
                                  progress=not args.no_progress, ankles=args.ankles)
            test = test_policies(found.pop("env"), found.pop("policy"), jnp.asarray([found["theta"]], jnp.float32), 1,
                                 jax.random.PRNGKey(TEST_KEY), episodes=args.test_episodes, steps=args.test_steps)[0]
            found["test"] = _short(test)
            rows.append(found)
            if not args.no_progress:
                print(f"  {family} policy at {mag:g} N, the study's test: {test['survived']}/{test['episodes']}, "
                      f"mean study reward {test['mean_reward']:.1f}", flush=True)
    folder = args.out or os.path.join("runs", "biped-search")
    os.makedirs(folder, exist_ok=True)
    out = {"command": "python -m experiments.biped --search " + " ".join(f"{m:g}" for m in args.search)
           + (f" --search-iterations {args.search_iterations}" if args.search_iterations != 12 else "")
           + (" --ankles" if args.ankles else " --model study"),
           "features": {"obs_index": list(features(args.ankles)[0]), "scale": list(features(args.ankles)[1])},
           "test": {"episodes": args.test_episodes, "steps": args.test_steps, "key": TEST_KEY, "ankles": args.ankles},
           "searches": rows}
    with open(os.path.join(folder, "search.json"), "w") as f:
        json.dump(_finite(out), f, indent=1)
    print(f"wrote {os.path.join(folder, 'search.json')}")
    return out


def _curves(args) -> dict:
    """--baselines / --robustness (no training)."""
    if args.robustness:
        base = None
        if args.baselines_from:
            with open(args.baselines_from) as f:
                base = json.load(f)
        rob = robustness(args.robustness, args.magnitudes, args.test_episodes, args.test_steps, args.physics, base,
                         progress=not args.no_progress, ankles=args.ankles)
        folder, name = args.out or args.robustness, "robustness"
    else:
        rob = passive_baselines(args.magnitudes, episodes=args.test_episodes, steps=args.test_steps,
                                physics=args.physics, progress=not args.no_progress, ankles=args.ankles)
        folder, name = args.out or os.path.join("runs", "biped-baselines"), "baselines"
    os.makedirs(folder, exist_ok=True)
    rob["command"] = "python -m experiments.biped " + " ".join(_argv_for(args))
    with open(os.path.join(folder, f"{name}.json"), "w") as f:
        json.dump(_finite(rob), f, indent=1)
    plot_robustness(rob, os.path.join(folder, f"{name}.png"))
    print(f"wrote {os.path.join(folder, name)}.json and .png")
    return rob


def _argv_for(args) -> list:
    out = ["--robustness", args.robustness] if args.robustness else ["--baselines"]
    if list(args.magnitudes) != list(MAGNITUDES):
        out += ["--magnitudes", *[f"{m:g}" for m in args.magnitudes]]
    if args.test_episodes != 10:
        out += ["--test-episodes", str(args.test_episodes)]
    if args.test_steps != TEST_STEPS:
        out += ["--test-steps", str(args.test_steps)]
    out += ["--ankles"] if args.ankles else ["--model", "study"]
    return out


if __name__ == "__main__":
    from jaxnav import cli

    cli.run(main)
