"""Train DDPG / TD3 on the study's corridor (or the maze), evaluate, plot.

    python -m experiments.corridor                  # the recipe: stops at the first 20/20 evaluation
    python -m experiments.corridor --env maze       # the maze (TD3; a budget of 4M env steps)
    python -m experiments.corridor --full           # the study's own run: DDPG hrse, 1 robot, 80k steps
    python -m experiments.corridor --resume runs/corridor-ddpg-parallel_nstep-s0
    python -m experiments.corridor --demos ../shared/data/hrse/human_data_1000.mat
    python -m experiments.corridor --compare        # the study's figures 6 / 7: with and without human data
    python -m experiments.corridor --time-to-solve  # env steps to 20/20 over seeds, with and without human data

Settings: the env's recipe (experiments/recipes.py), flags override it. After every chunk the
deterministic policy runs 20 fixed missions; metrics.csv, tb/, checkpoint.npz, the figures and
summary.json go to --out. --help-all lists every option.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import sys
import time

from experiments import recipes


def navigation_envs() -> list[str]:
    """The registered envs this command trains: navigation tasks (a NavConfig), not e.g. the biped."""
    import jaxnav
    from jaxnav.envs import _base_config
    from jaxnav.envs.nav import NavConfig
    return [n for n in jaxnav.list_envs() if isinstance(_base_config(n), NavConfig)]


def default_learner(env_name: str) -> recipes.Recipe:
    """What `python -m experiments.corridor --env NAME` trains without learner flags (also
    experiments.solve's): the env's recipe (`experiments.recipes`)."""
    return recipes.recipe(env_name)


def choose_learner(env_name: str, algo: str | None = None, preset: str | None = None, full: bool = False,
                   restart_after: int | None = None):
    """(algo, preset, restart_after, use_recipe) for the flags given (None: not given). The env's recipe
    (its learner, restart rule and env-dependent agent fields) applies unless --preset, another --algo or
    --full is given; another algorithm than the recipe's falls back to parallel_nstep.
    experiments.corridor and experiments.solve."""
    r = recipes.recipe(env_name, full)
    algo = algo or r.algo
    use_recipe = preset is None and algo == r.algo and not full
    preset = preset or (r.preset if algo == r.algo else "parallel_nstep")
    if restart_after is None:
        restart_after = r.restart_after if use_recipe else 0
    return algo, preset, restart_after, use_recipe


def env_learner_overrides(env_name: str, env, overrides: dict, demo_mode: str | None = None,
                          n_step: int = 1) -> dict:
    """Agent config fields the env's recipe sets from the env (angle_inputs), unless given with --set;
    with a demonstration replay that samples 1-step transitions only (`demo_mode` 'prioritized',
    --demo-replay hrse: the study's buffer) the preset's `n_step` returns step down to 1 rather than refuse the run."""
    return recipes.recipe(env_name).env_learner_overrides(env, overrides, demo_mode, n_step)


def parse_args(argv=None):
    from jaxnav import agents, cli

    p = cli.ArgumentParser(prog="python -m experiments.corridor", description=__doc__, usage="%(prog)s [options]",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=agents.list_agents(), default=None,
                   help="default: the recipe's (corridor ddpg, maze td3)")
    p.add_argument("--preset", default=None, help="hrse | keras_rl | parallel | parallel_nstep | ...")
    p.add_argument("--num-envs", type=int, default=None, help="robots trained side by side (default 512)")
    p.add_argument("--steps", type=int, default=None, help="env transitions in total (the step budget)")
    p.add_argument("--seed", type=int, default=0, help="fixes the run (default 0)")
    p.add_argument("--env", choices=navigation_envs(), default="corridor",
                   help="default corridor (other studies: their own commands)")
    p.add_argument("--world", default=None, metavar="FILE", help="a study world name or an MJCF file (default: the env's)")
    p.add_argument("--robot", default=None, metavar="NAME", help="robot model, e.g. burger (default: the env's)")
    p.add_argument("--out", default=None, help="run dir (default runs/<env>-<algo>-<preset>-s<seed>)")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR (with its settings)")
    p.add_argument("--full", action="store_true",
                   help="the study's scale: DDPG hrse, 1 env, 80k steps")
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
    p.add_argument("--no-progress", action="store_true", help="no progress line")
    p.add_argument("--demos", nargs="+", default=None, metavar="FILE",
                   help="demonstrations: MCAP, rosbag2 or .mat files")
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
    cli.add_agent_set(p, "batch_size=512 actor_lr=1e-3")
    p.add_argument("--random-starts", type=float, default=None, metavar="FRACTION",
                   help="training curriculum: this share of training episodes starts at a random free pose "
                        "(NavConfig.random_start_fraction); evaluation always uses the study's start "
                        "(default: the recipe's, 0)")
    p.add_argument("--restart-after", type=int, default=None, metavar="N",
                   help="restart the agent (fresh networks, replay kept) after N in-training evaluations in a "
                        "row without a goal (TrainConfig.restart_after; default: the env's, 0: never)")
    p.add_argument("--train-semantics", choices=("episodic", "trial", "trial-bootstrap"), default=None,
                   help="what ends a training episode: 'episodic' (crash and arrival) or 'trial' (the study's "
                        "original: a crash resets the robot to the start, an arrival draws a new target, only "
                        "the time limit ends it; 'trial-bootstrap': the same, and the learner's targets run on "
                        "through those resets); evaluation always runs episodic missions (default: episodic)")
    p.add_argument("--devices", type=int, default=None, metavar="N",
                   help="data-parallel over N devices (on CPU: N forced host devices; README 'Scaling')")
    p.add_argument("--compare", action="store_true",
                   help="figures 6 / 7 of the study over seeds (see --compare --help)")
    p.add_argument("--time-to-solve", action="store_true",
                   help="env steps to 20/20 over seeds (see --time-to-solve --help)")
    cli.brief_help(p, argv, HELP_OPTIONS, __doc__)
    return p.parse_args(argv)


# the options --help lists (--help-all: every one)
HELP_OPTIONS = ("env", "seed", "out", "algo", "preset", "num_envs", "steps", "resume", "full",
                "demos", "agent_set", "compare", "time_to_solve")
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
    # the study's two comparisons are commands of their own, reached from here (one command per study)
    if "--compare" in argv:
        from experiments import compare
        return compare.main([a for a in argv if a != "--compare"])
    if "--time-to-solve" in argv:
        from experiments import solve
        return solve.main([a for a in argv if a != "--time-to-solve"])
    from jaxnav.trainer import resume
    with resume.command("experiments.corridor"):  # recorded in the checkpoint: what a --resume checks first
        return _main(argv)


def _main(argv):
    from jaxnav.trainer import distributed, resume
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
    env_over = {**recipes.recipe(args.env, args.full).env_overrides, **env_over}
    import jax

    import jaxnav
    from jaxnav import agents, trainer

    recipe = recipes.recipe(args.env, args.full)
    algo, preset, restart_after, use_recipe = choose_learner(args.env, args.algo, args.preset, args.full,
                                                             args.restart_after)
    num_envs = args.num_envs if args.num_envs is not None else recipe.num_envs
    steps = args.steps if args.steps is not None else recipe.steps
    episode_length = args.episode_length if args.episode_length is not None else recipe.episode_length
    eval_every = args.eval_every if args.eval_every is not None else recipe.eval_every
    until_solved = args.until_solved if args.until_solved is not None else recipe.until_solved
    if until_solved and not eval_every:
        eval_every = 1
    chunk = args.chunk_steps or recipe.chunk_steps_for(num_envs)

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
        train_over = dict(recipe.train_env_overrides)  # the recipe's curriculum, if any; the flags win
        if args.random_starts is not None:
            if not 0.0 <= args.random_starts <= 1.0:
                raise cli.UsageError(f"--random-starts {args.random_starts}: a share of episodes, in [0, 1]")
            train_over.pop("random_start_fraction", None)
            if args.random_starts > 0:
                train_over["random_start_fraction"] = args.random_starts
        semantics = args.train_semantics or "episodic"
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
    # the in-training evaluator where it ran the same missions (nothing compiles again)
    same = res.eval_spec == (args.eval_missions, args.eval_steps, 10_000 + res.tcfg.seed)
    print(f"evaluating on {args.eval_missions} missions of up to {args.eval_steps} steps"
          f"{'' if same else ' (compiles first)'} ...", file=sys.stderr, flush=True)
    ev = trainer.evaluate(env, res.tcfg.algo, res.acfg, agent,
                          jax.random.PRNGKey(10_000 + res.tcfg.seed), missions=args.eval_missions,
                          episode_length=args.eval_steps, evaluator=res.evaluator if same else None)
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
        # wall-clock instants (time.time()) of train()'s call, its first chunk and the solve (benchmarks.startup)
        "timeline": res.timeline,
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
