"""Each study's recipe, in one place: the env and its overrides, the agent, its preset and overrides, the
trainer's settings, the evaluation and the stopping rule, as one frozen piece of data.

`python -m experiments.corridor` (the corridor and the maze; `--full` is the study's own run),
`experiments.solve`, `benchmarks.startup` and the tests read them from here:

    from experiments.recipes import recipe
    r = recipe("corridor")
    tcfg = r.train_config(seed=0)
    acfg = r.agent_config(env)          # the preset, its overrides and the env-dependent fields

Measured on this project's 2-core CPU (docs/corridor.md): the corridor trains DDPG on
parallel_nstep with its angle input as (cos, sin) and restarts after 8 evaluations without a goal;
env steps to 20/20 on seeds 0-4 0.15-0.25M (median 0.15M) against TD3 parallel_c51's 0.25-0.74M
(median 0.59M); without the angle input DDPG took 0.49-0.93M (median 0.79M). The maze keeps TD3
parallel_nstep (113-184 s on seeds 0-4). Both train on 512 robots with 1000-step episodes (the
study's 500 are too short for targets 11-16 m away at 0.26 m/s), evaluate after every chunk (about
50k transitions) on the 20 fixed missions and stop at the first 20/20; the step budgets cap a run
that does not solve at about 5 min (corridor) / 10 min (maze) on 2 cores. A training-start
curriculum (random_start_fraction 0.5) solved corridor seeds 0-2 but not 3-4 (3 of 5, against 4 of 5
without): off.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Optional


@dataclass(frozen=True)
class Recipe:
    name: str
    env: str                                   # jaxnav.make name: the study's task, what every evaluation runs
    algo: str
    preset: str
    env_overrides: dict = field(default_factory=dict)        # jaxnav.make keywords of the study's task
    train_env_overrides: dict = field(default_factory=dict)  # and of the training env on top (a curriculum)
    agent_overrides: dict = field(default_factory=dict)      # fields set on the preset
    # feed the env's angle observations (`angle_observations`) to the networks as (cos, sin)
    # (DDPGConfig.angle_inputs); the env's observation stays the study's
    angle_inputs: bool = False
    num_envs: int = 512
    steps: int = 2_000_000                     # env transitions in total
    episode_length: Optional[int] = 1000       # None: the task's
    chunk_steps: Optional[int] = None          # vector env steps per chunk (None: about 50k transitions)
    eval_every: int = 1                        # chunks between in-training evaluations (0: off)
    eval_missions: int = 20
    eval_steps: int = 1000                     # twice the study's 500-step episode
    until_solved: bool = True                  # stop at the first evaluation with every mission at its goal
    restart_after: int = 0                     # TrainConfig.restart_after
    checkpoint_every: int = 10

    def chunk_steps_for(self, num_envs: int) -> int:
        """Vector env steps per chunk on `num_envs` envs: the recipe's, else about 50k transitions."""
        return self.chunk_steps or max(1, 50_000 // max(num_envs, 1))

    def train_config(self, seed: int = 0, **overrides):
        """The recipe's `TrainConfig` for `seed` (fields in `overrides` win)."""
        from jaxnav.trainer.config import TrainConfig
        kw = dict(algo=self.algo, preset=self.preset, num_envs=self.num_envs, total_steps=self.steps,
                  episode_length=self.episode_length, chunk_steps=self.chunk_steps_for(self.num_envs), seed=seed,
                  checkpoint_every=self.checkpoint_every, eval_every=self.eval_every,
                  eval_missions=self.eval_missions, eval_steps=self.eval_steps, until_solved=self.until_solved,
                  restart_after=self.restart_after)
        return TrainConfig(**{**kw, **overrides})

    def env_learner_overrides(self, env, given: dict, demo_mode: Optional[str] = None, n_step: int = 1) -> dict:
        """The agent fields that depend on the env (angle_inputs) unless `given` sets them; with a
        demonstration replay that samples 1-step transitions only (`demo_mode` 'prioritized', the study's
        buffer) the preset's n-step returns step down to 1 rather than refuse the run."""
        from jaxnav.replay import demos as demo_replay
        out = {}
        if self.angle_inputs and "angle_inputs" not in given:
            out["angle_inputs"] = tuple(env.angle_observations)
        if demo_mode is not None and not demo_replay.samples_n_step(demo_mode) and n_step > 1 \
                and "n_step" not in given:
            out["n_step"] = 1
        return out

    def agent_config(self, env=None, **overrides):
        """The preset with the recipe's overrides, then `overrides`, then (with `env`) the env's fields."""
        from jaxnav import agents
        given = {**self.agent_overrides, **overrides}
        acfg = agents.make_config(self.algo, self.preset, **given)
        if env is not None:
            acfg = dataclasses.replace(acfg, **self.env_learner_overrides(env, given, n_step=acfg.n_step)).validate()
        return acfg


RECIPES = {
    "corridor": Recipe("corridor", env="corridor", algo="ddpg", preset="parallel_nstep", angle_inputs=True,
                       restart_after=8),
    "maze": Recipe("maze", env="maze", algo="td3", preset="parallel_nstep", steps=4_000_000),
    # the study's own run (hrse_corridor.md): plain DDPG, its nets and schedule, one robot, 80k steps
    # (160 trials x 500 steps), no in-training evaluation
    "corridor-full": Recipe("corridor-full", env="corridor", algo="ddpg", preset="hrse", num_envs=1,
                            steps=80_000, episode_length=None, chunk_steps=5000, eval_every=0,
                            until_solved=False),
}
# any other navigation env's default learner (`recipe(name)`): the maze's
OTHER_NAV = RECIPES["maze"]


def recipe(name: str, full: bool = False) -> Recipe:
    """The recipe of study env `name` (`full`: the study's own run, on that env); another navigation env
    gets the maze's learner on itself."""
    if full:
        return dataclasses.replace(RECIPES["corridor-full"], name=f"{name}-full", env=name)
    if name in RECIPES:
        return RECIPES[name]
    return dataclasses.replace(OTHER_NAV, name=name, env=name)
