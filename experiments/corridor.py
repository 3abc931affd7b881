"""Train DDPG / TD3 on the study's corridor (or maze), evaluate, plot.

    python -m experiments.corridor                      # default: solves it in about 1-2 min on 2 CPU cores
    python -m experiments.corridor --env maze           # the maze (budget about 10 min)
    python -m experiments.corridor --algo ddpg --preset hrse --num-envs 64
    python -m experiments.corridor --full               # the study's own run (see --full)
    python -m experiments.corridor --resume runs/corridor-ddpg-parallel_nstep-s0
    python -m experiments.corridor --demos demos/*.mcap     # learn from demonstrations too
    python -m experiments.corridor --demos ../shared/data/hrse/human_data_1000.mat --demo-replay hrse
    python -m experiments.corridor --compare                # DDPG vs DDPG + human data (experiments.compare)

--demos loads MCAP / rosbag2 / .mat files with `jaxnav.demos.load` and trains
in the same jitted trainer (`jaxnav.trainer`) through `jaxnav.replay.demos`: --demo-replay mixed
(default; --demo-fraction of every batch from the demonstrations, optionally
annealed to --demo-fraction-end over --anneal-updates), nair (1/8 of every
batch) or hrse (the study's prioritized buffer). --bc-weight adds the
Q-filtered behaviour-cloning loss on demonstration samples. --compare runs
`experiments.compare` with the remaining arguments (see its --help).

Writes into --out (default runs/<env>-<algo>-<preset>-s<seed>): metrics.csv,
tb/ (TensorBoard), checkpoint.npz, reward_curve.png, q_curve.png,
trajectories.png and summary.json.

Evaluation runs the deterministic policy on --eval-missions random missions
of up to --eval-steps steps (default 1000, twice the study's 500-step training
episode: at the robot's 0.26 m/s a 500-step trial covers 13 m, less than
the 10.5-15.5 m to many corridor targets). --env takes any registered env
(`jaxnav.list_envs()`); outcomes, metrics.csv columns and summary.json use the
task's outcome names (navigation: success, collision, timeout).
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import sys
import time

# Defaults measured on this project's 2-core CPU (README: "Solving the corridor and the maze"): TD3
# with n-step returns, 512 robots, training episodes of 1000 steps (the study's 500 are too short for
# targets 11-16 m away at 0.26 m/s), evaluated after every chunk (~50k transitions, ~0.2 s) on the 20 fixed
# missions, stopping at the first 20/20; the step budgets cap a run that does not solve at about
# 5 min (corridor) / 10 min (maze) on 2 cores.
DEFAULTS = dict(algo="td3", preset="parallel_nstep", num_envs=512, steps=2_000_000, episode_length=1000,
                eval_every=1, until_solved=True)
STEPS = {"maze": 4_000_000}  # per-env default budgets where they differ
# per-env default learners where they differ from DEFAULTS. The corridor trains DDPG (the study's
# algorithm) on parallel_nstep with its angle input as (cos, sin) (ANGLE_INPUTS) and restarts after 8
# evaluations without a goal (RESTART_AFTER). Measured on a 2-core AMD EPYC (README "Solving the
# corridor and the maze"), env steps to 20/20: seeds 0-4 0.15-0.25M (median 0.15M) against TD3
# parallel_c51's 0.25-0.74M (median 0.59M); seeds 5-9 0.20-1.23M. Without the angle input DDPG took
# 0.49-0.93M (median 0.79M), and there the study's human data does help (--demos: median 0.20M;
# README "The study's observation"). The maze keeps TD3 parallel_nstep (113-184 s on seeds 0-4;
# parallel_c51 took 300 s on its seed 0).
ALGOS: dict = {"corridor": "ddpg"}
PRESETS: dict = {}
# training-start curriculum per env (NavConfig.random_start_fraction; absent and --full: 0, the study's
# start). None by default: with 0.5 the corridor solved seeds 0-2 but not 3-4 (3 of 5, against 4 of 5
# without; docs/solve/README.md, "Training-start curriculum")
RANDOM_STARTS: dict = {}
# envs whose default learner feeds the angle to the target to the networks as (cos, sin)
# (`angle_inputs`, the env's `angle_observations`); the env's observation stays the study's. Off with
# `--set angle_inputs=` (empty); an explicit --preset, another --algo or --full leaves it off.
ANGLE_INPUTS: dict = {"corridor": True}
# TrainConfig.restart_after per env (absent: 0, never)
RESTART_AFTER: dict = {"corridor": 8}
# training-time semantics per env (NavConfig.semantics of the training env; absent: episodic)
TRAIN_SEMANTICS: dict = {}
# --full: the study's run (hrse_corridor.md): plain DDPG, its nets and schedule,
# one robot, 80k steps (160 trials x 500 steps).
FULL = dict(algo="ddpg", preset="hrse", num_envs=1, steps=80_000, episode_length=None, eval_every=0,
            until_solved=False)


@dataclasses.dataclass(frozen=True)
class DefaultLearner:
    """What `python -m experiments.corridor --env NAME` trains without learner flags (also
    experiments.solve's recipe): read from DEFAULTS, STEPS, ALGOS, PRESETS, RESTART_AFTER, RANDOM_STARTS and
    TRAIN_SEMANTICS; the agent fields it sets come from `env_learner_overrides`."""
    algo: str
    preset: str
    steps: int
    restart_after: int
    random_start_fraction: float
    train_semantics: str


def default_learner(env_name: str) -> DefaultLearner:
    return DefaultLearner(algo=ALGOS.get(env_name, DEFAULTS["algo"]), preset=PRESETS.get(env_name, DEFAULTS["preset"]),
                          steps=STEPS.get(env_name, DEFAULTS["steps"]),
                          restart_after=RESTART_AFTER.get(env_name, 0),
                          random_start_fraction=RANDOM_STARTS.get(env_name, 0.0),
                          train_semantics=TRAIN_SEMANTICS.get(env_name, "episodic"))


def choose_learner(env_name: str, algo: str | None = None, preset: str | None = None, full: bool = False,
                   restart_after: int | None = None):
    """(algo, preset, restart_after, use_recipe) for the flags given (None: not given). The env's own
    learner (`default_learner`: ALGOS, PRESETS, RESTART_AFTER, and `env_learner_overrides`) applies
    unless --preset, another --algo or --full is given; a TD3-only default preset (e.g. parallel_c51)
    falls back to parallel_nstep for another algorithm. experiments.corridor and experiments.solve."""
    recipe = default_learner(env_name)
    algo = algo or (FULL["algo"] if full else recipe.algo)
    use_recipe = preset is None and algo == recipe.algo and not full
    preset = preset or (FULL["preset"] if full else recipe.preset if algo == recipe.algo else "parallel_nstep")
    if restart_after is None:
        restart_after = recipe.restart_after if use_recipe else 0
    return algo, preset, restart_after, use_recipe


def env_learner_overrides(env_name: str, env, overrides: dict, demo_mode: str | None = None,
                          n_step: int = 1) -> dict:
    """Agent config fields the env's default learner sets (ANGLE_INPUTS), unless given with --set;
    with a demonstration replay that samples 1-step transitions only (`demo_mode` 'prioritized',
    --demo-replay hrse: the study's buffer) the preset's `n_step` returns step down to 1 rather than refuse the run."""
    from jaxnav.replay import demos as demo_replay
    out = {}
    if ANGLE_INPUTS.get(env_name) and "angle_inputs" not in overrides:
        out["angle_inputs"] = tuple(env.angle_observations)
    one_step_demos = demo_mode is not None and not demo_replay.samples_n_step(demo_mode)
    if one_step_demos and n_step > 1 and "n_step" not in overrides:
        out["n_step"] = 1
    return out


def parse_args(argv=None):
    import jaxnav
    from jaxnav import agents, cli

    p = cli.ArgumentParser(prog="python -m experiments.corridor", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=agents.list_agents(), default=None,
                   help="default: the env's own learner (corridor: ddpg; maze and others: td3)")
    p.add_argument("--preset", default=None, help="hrse | keras_rl | parallel | parallel_nstep (default) | parallel_c51 (TD3 only)")
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--steps", type=int, default=None, help="env transitions in total")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env", choices=jaxnav.list_envs(), default="corridor")
    p.add_argument("--world", default=None, metavar="FILE", help="a study world name or an MJCF file (default: the env's)")
    p.add_argument("--robot", default=None, metavar="NAME", help="robot model, e.g. burger (default: the env's)")
    p.add_argument("--out", default=None)
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR from its checkpoint (its settings are used)")
    p.add_argument("--full", action="store_true",
                   help="the study's scale: DDPG, preset hrse, 1 env, 80k steps (explicit flags win)")
    p.add_argument("--episode-length", type=int, default=None,
                   help="steps per training episode (default 1000; --full: the task's, 500 for the study's worlds)")
    p.add_argument("--eval-every", type=int, default=None,
                   help="chunks between in-training evaluations on the --eval-missions fixed missions "
                        "(0: off; default 1, --full: 0)")
    p.add_argument("--until-solved", action=argparse.BooleanOptionalAction, default=None,
                   help="stop at the first evaluation where every mission reaches its target "
                        "(default on; --full: off)")
    p.add_argument("--chunk-steps", type=int, default=None,
                   help="vector env steps per jitted chunk (default: about 50k transitions)")
    p.add_argument("--checkpoint-every", type=int, default=10, help="chunks between checkpoints")
    p.add_argument("--checkpoint-no-replay", action="store_true",
                   help="checkpoints without the replay buffer: a few MB instead of up to ~120 MB, but a "
                        "--resume from one refills the buffer and is not bit-identical")
    p.add_argument("--eval-missions", type=int, default=20)
    p.add_argument("--eval-steps", type=int, default=1000)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--demos", nargs="+", default=None, metavar="FILE",
                   help="demonstrations: MCAP / rosbag2 / .mat files (jaxnav.demos.load)")
    p.add_argument("--demo-replay", default="mixed", help="jaxnav.replay.demos preset: mixed | nair | hrse")
    p.add_argument("--demo-fraction", type=float, default=None,
                   help="mixed replay: share of every batch from the demonstrations (default 0.5)")
    p.add_argument("--demo-fraction-end", type=float, default=None,
                   help="mixed replay: anneal the share linearly to this value ...")
    p.add_argument("--anneal-updates", type=int, default=0, help="... over this many gradient updates")
    p.add_argument("--pretrain-updates", type=int, default=0, metavar="N",
                   help="with --demos (mixed / nair replay): N gradient updates on the demonstrations alone "
                        "before the first env step")
    p.add_argument("--bc-weight", type=float, default=None,
                   help="Q-filtered behaviour cloning on demonstration samples (default 0: off)")
    p.add_argument("--set", nargs="+", default=None, metavar="KEY=VALUE", dest="agent_set",
                   help="agent config overrides on the preset, e.g. --set batch_size=512 actor_lr=1e-3 "
                        "(fields of the algorithm's config; recorded in the checkpoint and summary.json)")
    p.add_argument("--random-starts", type=float, default=None, metavar="FRACTION",
                   help="training curriculum: this share of training episodes starts at a random free pose "
                        "(NavConfig.random_start_fraction); evaluation always uses the study's start "
                        "(default: %s)" % (", ".join(f"{k} {v}" for k, v in RANDOM_STARTS.items()) or "0"))
    p.add_argument("--restart-after", type=int, default=None, metavar="N",
                   help="restart the agent (fresh networks, replay kept) after N in-training evaluations in a "
                        "row without a goal (TrainConfig.restart_after; default: the env's, 0: never)")
    p.add_argument("--train-semantics", choices=("episodic", "trial", "trial-bootstrap"), default=None,
                   help="what ends a training episode: 'episodic' (crash and arrival) or 'trial' (the study's "
                        "original: a crash resets the robot to the start, an arrival draws a new target, only "
                        "the time limit ends it; 'trial-bootstrap': the same, and the learner's targets run on "
                        "through those resets); evaluation always runs episodic missions (default: %s)"
                        % (", ".join(f"{k} {v}" for k, v in TRAIN_SEMANTICS.items()) or "episodic"))
    p.add_argument("--devices", type=int, default=None, metavar="N",
                   help="data-parallel over N devices (on CPU: N forced host devices; README 'Scaling')")
    p.add_argument("--compare", action="store_true",
                   help="run experiments.compare (plain DDPG vs DDPG + human data) instead")
    return p.parse_args(argv)


CLI_POSITIVE = ("num_envs", "steps", "episode_length", "chunk_steps", "eval_missions", "eval_steps")
ENV_FILE = "env.json"  # the run's --world / --robot, read back on --resume


def _env_file(run_dir):
    path = os.path.join(run_dir, ENV_FILE)
    if not os.path.exists(path):
        return {}
    with open(path) as f:
        return json.load(f)


def _finite(x):
    """NaN / inf -> None, so summary.json is strict JSON."""
    if isinstance(x, float):
        return x if x == x and abs(x) != float("inf") else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


def _demo_config(args):
    from jaxnav.replay import demos as demo_replay
    kw = {}
    if args.demo_fraction is not None:
        kw["demo_fraction"] = args.demo_fraction
    if args.demo_fraction_end is not None:
        kw.update(demo_fraction_end=args.demo_fraction_end, anneal_updates=args.anneal_updates)
    if args.pretrain_updates:
        kw["pretrain_updates"] = args.pretrain_updates
    return demo_replay.make_config(args.demo_replay, **kw)


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--compare" in argv:
        from experiments import compare
        return compare.main([a for a in argv if a != "--compare"])
    from jaxnav.trainer import distributed, resume
    resume.set_command("experiments.corridor")  # recorded in the checkpoint: what a --resume checks first
    distributed.prepare_cpu_devices(argv)  # before JAX starts; then jax.distributed from the environment
    distributed.initialize()
    args = parse_args(argv)
    from jaxnav import cli
    if args.resume and args.agent_set:
        raise cli.UsageError("--set with --resume: a resumed run keeps its checkpoint's agent config")
    if args.resume and args.train_semantics is not None:
        raise cli.UsageError("--train-semantics with --resume: a resumed run keeps its training env")
    if args.resume and args.random_starts is not None:
        raise cli.UsageError("--random-starts with --resume: a resumed run keeps its training env")
    cli.check(args, positive=CLI_POSITIVE, nonnegative=("checkpoint_every", "anneal_updates", "restart_after", "pretrain_updates"), out_dir="out",
              resume="resume", files=("demos",))
    if args.pretrain_updates and not args.demos:
        raise cli.UsageError("--pretrain-updates needs --demos: it trains on the demonstrations alone")
    env_over = cli.env_overrides(args.env, world=args.world, robot=args.robot)  # checked like jaxnav.make
    import jax

    import jaxnav
    from jaxnav import agents, trainer

    base = FULL if args.full else DEFAULTS
    recipe = default_learner(args.env)
    algo, preset, restart_after, use_recipe = choose_learner(args.env, args.algo, args.preset, args.full,
                                                             args.restart_after)
    num_envs = args.num_envs if args.num_envs is not None else base["num_envs"]
    steps = args.steps if args.steps is not None else (base["steps"] if args.full else recipe.steps)
    episode_length = args.episode_length if args.episode_length is not None else base["episode_length"]
    eval_every = args.eval_every if args.eval_every is not None else base["eval_every"]
    until_solved = args.until_solved if args.until_solved is not None else base["until_solved"]
    if until_solved and not eval_every:
        eval_every = 1
    chunk = args.chunk_steps or max(1, 50_000 // max(num_envs, 1))
    if args.full and args.chunk_steps is None:
        chunk = 5000

    plan = None
    if args.resume:  # the checkpoint's signature first (one line), and whether anything is left to train
        plan = resume.plan(args.resume, "experiments.corridor", steps=args.steps, algo=args.algo)
        if plan.finished:
            print(plan.message)
            return plan.previous or {}
        if jax.process_index() == 0 and resume.keep_solved_checkpoint(plan):
            print(f"{args.resume} was solved: its checkpoint is kept as {resume.SOLVED_CHECKPOINT}; training on "
                  f"to {plan.tcfg.total_steps:,d} env steps", file=sys.stderr)
        meta = plan.meta
        tcfg = plan.tcfg
        env_name = meta.get("env") or args.env
        env_file = _env_file(args.resume)
        env_over = env_file.get("overrides", {}) or env_over
        train_over = env_file.get("train_overrides", {})
        acfg = None
        out = args.out or args.resume
    else:
        tcfg = trainer.TrainConfig(algo=algo, preset=preset, num_envs=num_envs, total_steps=steps,
                                   episode_length=episode_length, chunk_steps=chunk, seed=args.seed,
                                   checkpoint_every=args.checkpoint_every, eval_every=eval_every,
                                   eval_missions=args.eval_missions, eval_steps=args.eval_steps,
                                   until_solved=until_solved,
                                   restart_after=restart_after)
        over = cli.agent_overrides(algo, preset, args.agent_set)  # typed and checked, before any compile
        if args.bc_weight is not None:
            over["bc_weight"] = args.bc_weight
        acfg = agents.make_config(algo, preset, **over)  # ValueError on a bad preset, before any compile
        trainer.check_configs(tcfg, acfg)
        env_name = args.env
        fraction = args.random_starts if args.random_starts is not None else (
            0.0 if args.full else recipe.random_start_fraction)
        if not 0.0 <= fraction <= 1.0:
            raise cli.UsageError(f"--random-starts {fraction}: a share of episodes, in [0, 1]")
        train_over = {"random_start_fraction": fraction} if fraction > 0 else {}
        semantics = args.train_semantics or ("episodic" if args.full else recipe.train_semantics)
        if semantics != "episodic":
            train_over.update(semantics="trial", trial_bootstrap=semantics == "trial-bootstrap")
        tag = f"-demos-{args.demo_replay}" if args.demos else ""
        out = args.out or os.path.join("runs", f"{env_name}-{algo}-{preset}{tag}-s{args.seed}")
    demo_cfg = _demo_config(args) if args.demos else None  # ValueError before any compile
    if args.resume and not args.demos and os.path.exists(os.path.join(args.resume, "demos.json")):
        with open(os.path.join(args.resume, "demos.json")) as f:
            args.demos = json.load(f)["paths"]  # the run's own demonstrations
    if args.eval_missions < 1 or args.eval_steps < 1:
        raise ValueError("--eval-missions and --eval-steps must be >= 1")

    env = jaxnav.make(env_name, **env_over)  # the study's task: what every evaluation runs
    if acfg is not None and use_recipe:
        recipe_over = env_learner_overrides(env_name, env, over, demo_cfg.mode if demo_cfg else None,
                                            getattr(acfg, "n_step", 1))
        if "n_step" in recipe_over:
            print(f"--demo-replay {args.demo_replay} samples 1-step transitions: the default learner's n_step "
                  f"{acfg.n_step} set to 1 (--set n_step=... to choose)", file=sys.stderr)
        acfg = dataclasses.replace(acfg, **recipe_over)
    train_env = jaxnav.make(env_name, **env_over, **train_over) if train_over else env
    writer = jax.process_index() == 0  # several processes (jax.distributed): process 0 writes the run directory
    if (env_over or train_over) and writer:
        os.makedirs(out, exist_ok=True)
        with open(os.path.join(out, ENV_FILE), "w") as f:
            json.dump({"env": env_name, "overrides": env_over, "train_overrides": train_over}, f)
    demos = None
    if args.demos:
        from jaxnav.demos import load
        demos = load(args.demos, env)
        if writer:
            os.makedirs(out, exist_ok=True)
            with open(os.path.join(out, "demos.json"), "w") as f:
                json.dump({"paths": [os.path.abspath(p) for p in args.demos], "transitions": demos.count}, f)
        print(f"{demos.count} demonstration transitions from {len(args.demos)} file(s)")
    devices = distributed.command_devices(args.devices)  # several processes: one run over all their devices
    t0 = time.perf_counter()
    res = trainer.train(train_env, tcfg, acfg, out_dir=out, resume=args.resume, progress=not args.no_progress,
                        env_name=env_name, demos=demos, demo_cfg=demo_cfg, devices=devices,
                        checkpoint_replay=False if args.checkpoint_no_replay else None, eval_env=env)
    t_train = time.perf_counter() - t0
    agent, updates = res.carry.agent, res.carry.updates
    if jax.process_count() > 1:  # every process joins the gather; process 0 evaluates and writes
        agent, updates = distributed.gather((agent, updates))
        if not writer:
            print(f"process {jax.process_index()} of {jax.process_count()}: trained {res.env_steps:,d} env steps; "
                  f"process 0 writes {out}")
            return {}

    t1 = time.perf_counter()
    print(f"evaluating on {args.eval_missions} missions of up to {args.eval_steps} steps (compiles first) ...",
          file=sys.stderr, flush=True)
    ev = trainer.evaluate(env, res.tcfg.algo, res.acfg, agent,
                          jax.random.PRNGKey(10_000 + res.tcfg.seed), missions=args.eval_missions,
                          episode_length=args.eval_steps)
    t_eval = time.perf_counter() - t1
    names = res.loop.outcomes.names
    counts = ", ".join(f"{ev[n]}/{ev['missions']} {n}" if i == 0 else f"{ev[n]} {n}" for i, n in enumerate(names))
    title = f"{env_name} {res.tcfg.algo}/{res.tcfg.preset} x{res.tcfg.num_envs}"
    world = trainer.plot_trajectories(env, ev, os.path.join(out, "trajectories.png"), title=f"{title}: {counts}")
    with open(os.path.join(out, "metrics.csv")) as f:
        rows = list(csv.DictReader(f))
    trainer.plot_curves(rows, out, title, names)

    hist = res.history
    # the compiled chunk's steady-state speed: skip the first chunk (cache warm-up)
    sps = [r["steps_per_s"] for r in hist[1:]] or [r["steps_per_s"] for r in hist]
    summary = {
        "env": env_name, "algo": res.tcfg.algo, "preset": res.tcfg.preset,
        "num_envs": res.tcfg.num_envs, "seed": res.tcfg.seed, "env_steps": res.env_steps,
        "devices": devices or 1, "processes": jax.process_count(),
        "updates": int(updates), "outcomes": list(names),
        "wall_s": {"train_and_compile": round(t_train, 1), "compile": round(res.compile_s, 1),
                   "chunks": round(res.train_s, 1), "in_training_eval": round(res.eval_s, 1),
                   "eval": round(t_eval, 1)},
        # the first in-training evaluation with every mission at its target (null: not solved)
        "time_to_solve": ({"env_steps": res.time_to_solve["env_steps"], "wall_s": res.time_to_solve["wall_s"]}
                          if res.time_to_solve else None),
        # per evaluation: the counts, and each mission's outcome as one letter (S success, C collision,
        # T timeout) in the order of `mission_targets`, the same missions as the final evaluation's
        "evaluations": [{"env_steps": r["env_steps"], "wall_s": r["eval_elapsed_s"],
                         **{n: r[f"eval_{n}"] for n in names}, "missions": r.get("mission_outcomes")}
                        for r in hist if "eval_missions" in r],
        "mission_targets": None if ev.get("_targets") is None
        else [[round(float(v), 3) for v in target] for target in ev["_targets"]],
        "env_steps_per_s": round(sorted(sps)[len(sps) // 2], 1) if sps else None,
        "final_chunk": {k: hist[-1][k] for k in ("ep_return", *(f"{n}_rate" for n in names), "q_mean")
                        if k in hist[-1]} if hist else None,
        "eval": {k: v for k, v in ev.items() if not k.startswith("_")},
        "eval_steps": args.eval_steps, "world_drawn": world,
        "training_env_overrides": train_over,  # e.g. the random-start curriculum (evaluation: the study's task)
        "restarts": hist[-1].get("restarts", 0) if hist else 0,  # TrainConfig.restart_after: learner restarts in the run
        "load_average": [round(x, 2) for x in os.getloadavg()],  # timings on a shared machine
        "demos": {"paths": args.demos, "transitions": demos.count,
                  "demo_replay": trainer.read_meta(os.path.join(out, trainer.CHECKPOINT)).get("demo_config")}
        if demos is not None else None,
        "train_config": dataclasses.asdict(res.tcfg), "agent_config": dataclasses.asdict(res.acfg),
        "checkpoint_mb": round(os.path.getsize(os.path.join(out, trainer.CHECKPOINT)) / 2 ** 20, 1),
    }
    if plan is not None:  # the earlier results stay: first time to solve, evaluations, `continuations`
        summary = resume.record(summary, plan)
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(_finite(summary), f, indent=1)
    tts = res.time_to_solve
    solved = (f"solved at {tts['env_steps']:,d} env steps, {tts['wall_s']:.0f} s" if tts
              else "not solved" if res.tcfg.eval_every else "")
    print(f"{title}: {res.env_steps:,d} env steps in {t_train:.0f} s (compile {res.compile_s:.0f} s), "
          f"{solved + '; ' if solved else ''}eval {counts}, mean path {ev['mean_path_length_m']:.1f} m; wrote {out} "
          f"(checkpoint {summary['checkpoint_mb']:.1f} MB)")
    return summary


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
