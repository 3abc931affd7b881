"""Train the default corridor learner with what a real robot adds, score it in the clean simulator.

    python -m experiments.deploy_noise --seed 0 --out runs/deploy-noise-s0

Training env: `RobotNoise(corridor, drop_prob, latency_steps, wheel_noise)` with the lidar's range
noise at --lidar-sigma (defaults: 5 % dropped beams, one control step of latency, 5 % wheel-speed
noise, 2 cm range noise against the study's 1 cm). Learner: experiments.corridor's default for the
corridor (DDPG parallel_nstep, angle input as (cos, sin), 512 robots, restart after 8 evaluations
without a goal, stop at the first 20/20). Evaluation, in training and at the end: the clean task
(the study's 1 cm noise only), the 20 missions of PRNGKey(10_000 + seed). Writes summary.json and
policy.npz (the exported policy) into --out.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m experiments.deploy_noise", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None)
    p.add_argument("--drop-prob", type=float, default=0.05)
    p.add_argument("--latency-steps", type=int, default=1)
    p.add_argument("--wheel-noise", type=float, default=0.05)
    p.add_argument("--lidar-sigma", type=float, default=0.02)
    p.add_argument("--steps", type=int, default=2_000_000)
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    import jax

    import jaxnav
    from jaxnav import agents, export, trainer
    from jaxnav.envs.wrappers import RobotNoise

    out = args.out or os.path.join("runs", f"deploy-noise-s{args.seed}")
    os.makedirs(out, exist_ok=True)
    clean = jaxnav.make("corridor")
    noisy = RobotNoise(jaxnav.make("corridor", **{"lidar.noise_sigma": args.lidar_sigma}), args.drop_prob,
                       args.latency_steps, args.wheel_noise)
    num_envs = 512
    tcfg = trainer.TrainConfig(algo="ddpg", preset="parallel_nstep", num_envs=num_envs, total_steps=args.steps,
                               episode_length=1000, chunk_steps=max(1, 50_000 // num_envs), seed=args.seed,
                               eval_every=1, eval_steps=1000, until_solved=True, restart_after=8)
    acfg = agents.make_config("ddpg", "parallel_nstep", angle_inputs=tuple(clean.angle_observations))
    t0 = time.perf_counter()
    res = trainer.train(noisy, tcfg, acfg, out_dir=out, progress=not args.no_progress, env_name="corridor",
                        eval_env=clean, tensorboard=False)
    ev = trainer.evaluate(clean, "ddpg", acfg, res.carry.agent, jax.random.PRNGKey(10_000 + args.seed),
                          missions=20, episode_length=1000)
    export.export_agent(noisy, "ddpg", acfg, res.carry.agent, os.path.join(out, "policy.npz"), env_name="corridor",
                        source={"run": os.path.basename(out), "env_steps": res.env_steps, "seed": args.seed,
                                "training_noise": {"drop_prob": args.drop_prob, "latency_steps": args.latency_steps,
                                                   "wheel_noise": args.wheel_noise, "lidar_sigma": args.lidar_sigma}})
    names = list(res.loop.outcomes.names)
    summary = {"env": "corridor", "seed": args.seed, "training_noise": {
        "drop_prob": args.drop_prob, "latency_steps": args.latency_steps, "wheel_noise": args.wheel_noise,
        "lidar_sigma": args.lidar_sigma}, "env_steps": res.env_steps,
        "time_to_solve": res.time_to_solve, "eval_clean": {n: ev[n] for n in names} | {"missions": 20},
        "wall_s": round(time.perf_counter() - t0, 1), "agent_config": dataclasses.asdict(acfg)}
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1, default=str)
    print(f"deploy-noise seed {args.seed}: {res.env_steps:,d} env steps, solved: "
          f"{res.time_to_solve is not None}; clean eval {ev['success']}/20 success, {ev['collision']} collision")
    return summary


if __name__ == "__main__":
    from jaxnav import cli
    cli.run(main)
