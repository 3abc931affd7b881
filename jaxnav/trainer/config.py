"""The trainer's own settings and the checks that run before anything compiles."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Optional

from jaxnav import agents


@dataclass(frozen=True)
class TrainConfig:
    """The trainer's settings. The defaults are the corridor recipe's (`experiments.recipes`), the
    project's default run; each study's recipe sets its own."""
    algo: str = "ddpg"
    preset: str = "parallel_nstep"
    num_envs: int = 512
    total_steps: int = 2_000_000  # env transitions; rounded up to whole iterations (see schedule)
    episode_length: Optional[int] = None  # steps before the time limit; None: the task's episode_length
    chunk_steps: int = 97  # vector env steps per jitted chunk (about 50k transitions on 512 envs)
    seed: int = 0
    checkpoint_every: int = 0  # chunks between checkpoints (0: only at the end)
    # in-training evaluation: the deterministic policy on `eval_missions` fixed missions of up to
    # `eval_steps` steps (None: the task's episode_length) every `eval_every` chunks (0: off)
    eval_every: int = 0
    eval_missions: int = 20
    eval_steps: Optional[int] = None
    eval_seed: Optional[int] = None  # key of the fixed missions (None: 10_000 + seed)
    until_solved: bool = False  # stop at the first evaluation where every mission reaches the goal
    # Restart a stalled learner: after this many consecutive in-training evaluations that reached no
    # goal at all, the agent starts again from fresh networks, optimiser and exploration state (a key
    # folded from the seed and the restart count); the replay buffer, the observation normaliser and
    # the step budget carry on. 0: never. (Resets that keep the replay: Nikishin et al. 2022.)
    restart_after: int = 0

    def validate(self):
        if self.algo not in agents.list_agents():
            raise ValueError(f"unknown algorithm {self.algo!r}; known: {agents.list_agents()}")
        if self.num_envs <= 0:
            raise ValueError(f"num_envs must be > 0, got {self.num_envs}")
        if self.total_steps <= 0:
            raise ValueError(f"total_steps must be > 0, got {self.total_steps}")
        if self.episode_length is not None and self.episode_length <= 0:
            raise ValueError(f"episode_length must be > 0, got {self.episode_length}")
        if self.chunk_steps <= 0:
            raise ValueError(f"chunk_steps must be > 0, got {self.chunk_steps}")
        if self.checkpoint_every < 0:
            raise ValueError(f"checkpoint_every must be >= 0, got {self.checkpoint_every}")
        if self.eval_every < 0:
            raise ValueError(f"eval_every must be >= 0 (0: off), got {self.eval_every}")
        if self.eval_missions < 1:
            raise ValueError(f"eval_missions must be >= 1, got {self.eval_missions}")
        if self.eval_steps is not None and self.eval_steps < 1:
            raise ValueError(f"eval_steps must be >= 1, got {self.eval_steps}")
        if self.restart_after < 0:
            raise ValueError(f"restart_after must be >= 0 (0: never), got {self.restart_after}")
        if self.restart_after and self.eval_every == 0:
            raise ValueError("restart_after needs in-training evaluation: set eval_every > 0")
        if self.until_solved and self.eval_every == 0:
            raise ValueError("until_solved needs in-training evaluation: set eval_every > 0")
        return self


class Schedule(NamedTuple):
    chunk_iters: int      # iterations (update_every vector steps + a burst of updates) per chunk
    steps_per_chunk: int  # env transitions per chunk
    num_chunks: int


def schedule(tcfg: TrainConfig, acfg) -> Schedule:
    """Equal chunks of at most `chunk_steps` vector steps covering `total_steps`, rounded up to
    whole iterations (num_envs x update_every transitions) rather than whole chunks: of the
    chunk counts from the fewest up to twice that, the first that splits the iterations evenly,
    else the fewest (then at most num_chunks - 1 extra iterations). 100k steps on 512 envs with
    97-step chunks: 4 x 49 iterations = 100,352 steps, not 3 x 97 = 148,992."""
    per_iter = acfg.update_every * tcfg.num_envs
    max_iters = max(1, tcfg.chunk_steps // acfg.update_every)
    iters = max(1, math.ceil(tcfg.total_steps / per_iter))
    fewest = math.ceil(iters / max_iters)
    num_chunks = next((k for k in range(fewest, 2 * fewest + 1) if iters % k == 0), fewest)
    chunk_iters = math.ceil(iters / num_chunks)
    return Schedule(chunk_iters, chunk_iters * per_iter, num_chunks)


def check_configs(tcfg: TrainConfig, acfg, obs_space=None, action_space=None) -> None:
    """Everything that can be wrong with the inputs, before anything compiles (the spaces: the
    agent's own check, e.g. DDPG on a Discrete env)."""
    tcfg.validate()
    acfg.validate()
    if acfg.buffer_size < tcfg.num_envs:
        raise ValueError(f"buffer_size {acfg.buffer_size} is smaller than one vector step "
                         f"of num_envs={tcfg.num_envs} transitions")
    if acfg.learning_starts > acfg.buffer_size:
        raise ValueError(f"learning_starts {acfg.learning_starts} exceeds buffer_size "
                         f"{acfg.buffer_size}: training would never start")
    if action_space is not None:
        agents.check_spaces(tcfg.algo, obs_space, action_space)
